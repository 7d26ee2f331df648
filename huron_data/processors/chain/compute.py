"""The chaining's view of a dataset: per-episode anchors on the one runner, matches, stored tables.

:func:`compute_parts` computes the anchors of every episode as one task each
(:func:`episode_anchor_task`, through :func:`huron_data.runner.run_tasks`) and
matches them across episodes in this process. :func:`stored_chain` returns the
tables ``huron-data chain`` wrote when they were made with equivalent options.
The index (:mod:`.index`) and the stage (:mod:`.pipeline`) build on these; this
module imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from huron_data.errors import HuronError, UsageError
from huron_data.format.layout import MANIFEST
from huron_data.format.meta import ChainSummary
from huron_data.format.reader import Dataset
from huron_data.processors.chain.anchors import ANCHOR_COLUMNS, anchors_table, camera_frames, episode_anchors
from huron_data.processors.chain.matches import MatchResult, match_anchors
from huron_data.processors.chain.options import PAIR_FIELDS, ChainOptions
from huron_data.processors.tags.table import episode_tag_detections, tags_state
from huron_data.runner import Executor, Task, run_tasks

TABLES = ("chain_anchors", "chain_matches", "chain_pairs")
MANIFEST_KEY = "chains"
NO_TAGS = "no AR tag detections"


@dataclass
class EpisodeAnchors:
    """The anchors of one episode (columns of :func:`episode_anchors`) and its camera frames, or why it has none."""

    episode_id: str
    columns: dict[str, list] = field(default_factory=dict)
    frames: dict[str, np.ndarray] | None = None
    skipped: str | None = None


def episode_anchor_task(root: str, episode_id: str, options: ChainOptions) -> EpisodeAnchors:
    """One task of the chaining: the anchors of episode ``episode_id`` of the dataset at ``root``."""
    ds = Dataset(root)
    ar = episode_tag_detections(ds, episode_id, options.detections)
    if ar.num_rows == 0:
        return EpisodeAnchors(episode_id, skipped=NO_TAGS)
    if options.camera not in ds.episode_meta(episode_id).cameras:
        return EpisodeAnchors(episode_id, skipped=f"no camera {options.camera!r}")
    frames = ds.frames(episode_id, options.camera).select(["frame_index", "t_ns", "x", "y", "yaw"])
    columns = episode_anchors(episode_id, ar, ds.table("odometry", episode_id), frames, options)
    return EpisodeAnchors(episode_id, columns, camera_frames(frames))


@dataclass
class ChainParts:
    """Anchors and matches of a dataset, in memory, with what each episode gave.

    ``per_episode`` holds the episodes whose task ran (in episode order), ``failed``
    the errors of those whose task raised a :class:`~huron_data.errors.HuronError`.
    """

    anchors: pa.Table
    matches: MatchResult
    frames: dict[str, dict[str, np.ndarray]]
    per_episode: dict[str, EpisodeAnchors]
    failed: dict[str, HuronError] = field(default_factory=dict)

    def match_columns(self) -> dict[str, Any]:
        """The match columns with their ids, as :meth:`ChainIndex.from_tables` takes them."""
        return {"match_id": np.arange(len(self.matches)), **self.matches.columns}

    def skipped(self, reason: str) -> list[str]:
        """Episodes skipped for ``reason`` (e.g. :data:`NO_TAGS`)."""
        return [e for e, a in self.per_episode.items() if a.skipped == reason]

    def raise_first_failure(self) -> None:
        for error in self.failed.values():
            raise error


def environments(ds: Dataset) -> dict[str, str]:
    """Episode id -> environment label (``episodes.environment``; empty when unlabelled)."""
    t = ds.episodes
    if t.num_rows == 0 or "environment" not in t.column_names:
        return {}
    return {e: (v or "") for e, v in zip(t["episode_id"].to_pylist(), t["environment"].to_pylist())}


def check_camera(ds: Dataset, options: ChainOptions) -> None:
    """A :class:`UsageError` when no episode of ``ds`` has the camera the options name."""
    known = ds.cameras()
    if ds.episode_ids and options.camera not in known:
        raise UsageError(
            f"dataset {ds.root} has no camera {options.camera!r} in any episode; set camera to one of: "
            f"{', '.join(known) or 'none'}"
        )


def compute_parts(
    ds: Dataset, options: ChainOptions, *, executor: Executor | None = None, progress: bool = False
) -> ChainParts:
    """Anchors of every episode (one task each, on ``executor``) and their matches."""
    check_camera(ds, options)
    tasks = [Task(eid, episode_anchor_task, (str(ds.root), eid, options)) for eid in ds.episode_ids]
    got: dict[str, EpisodeAnchors] = {}
    failed: dict[str, HuronError] = {}
    for out in run_tasks(
        tasks, executor, desc="chain: anchors", unit="episode", progress=progress, reads=[ds.root / MANIFEST]
    ):
        if out.error is not None:
            failed[out.key] = out.error
        else:
            got[out.key] = out.value
    per_episode = {eid: got[eid] for eid in ds.episode_ids if eid in got}  # episode order: stable anchor ids
    cols: dict[str, list] = {c: [] for c in ANCHOR_COLUMNS}
    frames = {}
    for eid, a in per_episode.items():
        if a.skipped is not None:
            continue
        for c in ANCHOR_COLUMNS:
            cols[c].extend(a.columns[c])
        if a.columns["episode_id"] and a.frames is not None:
            frames[eid] = a.frames
    anchors = anchors_table(cols)
    return ChainParts(anchors, match_anchors(anchors, environments(ds), options), frames, per_episode, failed)


def episode_frames(ds: Dataset, episodes: list[str], camera: str) -> dict[str, dict[str, np.ndarray]]:
    """Per episode, the camera's frames with a pose (see :func:`camera_frames`); episodes without it are left out."""
    out = {}
    for eid in episodes:
        if camera not in ds.episode_meta(eid).cameras:
            continue
        t = ds.table("frames", eid, columns=["camera", "frame_index", "t_ns", "x", "y", "yaw"])
        t = t.filter(pc.equal(t["camera"], camera))
        out[eid] = camera_frames(t)
    return out


def _chain_relevant(options_json: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in options_json.items() if k not in PAIR_FIELDS}


def stored_chain(ds: Dataset, options: ChainOptions) -> tuple[pa.Table, pa.Table] | None:
    """(anchors, matches) from ``derived/`` when ``chain`` ran with equivalent options on the current episodes.

    Options that only change the materialized pairs (:data:`PAIR_FIELDS`) do not matter here.
    """
    entry = ds.manifest.derived.get(MANIFEST_KEY)
    if entry is None or _chain_relevant(entry.options) != _chain_relevant(options.to_json()):
        return None
    if list(entry.episodes) != ds.episode_ids:
        return None
    if options.detections != "recorded" and entry.summary_as(ChainSummary).tags_state != tags_state(ds):
        return None  # the image-found tags changed since
    if not all(ds.has_table(name) for name in TABLES[:2]):
        return None
    return ds.derived_table("chain_anchors"), ds.derived_table("chain_matches")
