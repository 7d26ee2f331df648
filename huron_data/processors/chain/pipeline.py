"""The chain stage: anchors of every episode (on the runner), matches, materialized pairs, tables and manifest."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow as pa

from huron_data.errors import DiskFullError, ProcessingError
from huron_data.format.manifest import writer_lock
from huron_data.format.meta import ChainEpisodeResult, ChainSummary, DerivedEntry, Manifest
from huron_data.format.outputs import stage_run
from huron_data.format.reader import Dataset
from huron_data.format.schema import table_spec
from huron_data.geometry import flatten_se3
from huron_data.processors.chain.compute import MANIFEST_KEY, NO_TAGS, TABLES, ChainParts, compute_parts
from huron_data.processors.chain.index import ChainIndex
from huron_data.processors.chain.matches import matches_table
from huron_data.processors.chain.options import ChainOptions
from huron_data.processors.tags.table import tags_state
from huron_data.runner import Executor, make_executor
from huron_data.stage import EpisodeResult, StageReport


@dataclass
class ChainResult:
    """The chain of a dataset in memory: the two declared tables and the index the pair counts come from."""

    anchors: pa.Table
    matches: pa.Table
    index: ChainIndex
    dropped_matches: int = 0
    episodes_without_tags: list[str] = field(default_factory=list)
    episodes_without_camera: list[str] = field(default_factory=list)


def compute_chain(
    ds: Dataset, options: ChainOptions, *, executor: Executor | None = None, progress: bool = False
) -> ChainResult:
    """Anchors of every episode and their matches, in memory (nothing is written)."""
    parts = compute_parts(ds, options, executor=executor, progress=progress)
    parts.raise_first_failure()
    return _result(ds, parts, options)


def _result(ds: Dataset, parts: ChainParts, options: ChainOptions) -> ChainResult:
    index = ChainIndex.from_parts(ds.episode_ids, parts, options)
    no_tags = parts.skipped(NO_TAGS)
    no_camera = [e for e, a in parts.per_episode.items() if a.skipped is not None and a.skipped != NO_TAGS]
    return ChainResult(
        anchors=parts.anchors,
        matches=matches_table(parts.matches, index.n_valid),
        index=index,
        dropped_matches=parts.matches.dropped,
        episodes_without_tags=no_tags,
        episodes_without_camera=no_camera,
    )


def pairs_table(index: ChainIndex, k: int, rng: np.random.Generator | int | None) -> pa.Table:
    """``k`` materialized pairs per match as the declared ``chain_pairs`` table."""
    p = index.materialize(k, rng)
    n = len(p["match_id"])
    eps = np.asarray(index.episodes, dtype=object)
    data = {
        "pair_id": np.arange(n, dtype=np.int32),
        "match_id": p["match_id"],
        "tag_id": index.match_tag_id[p["match_id"]],
        "current_episode_id": eps[p["current_episode_idx"]].tolist() if n else [],
        "current_frame": p["current_frame"],
        "current_t_ns": p["current_t_ns"],
        "goal_episode_id": eps[p["goal_episode_idx"]].tolist() if n else [],
        "goal_frame": p["goal_frame"],
        "goal_t_ns": p["goal_t_ns"],
        "n_cr": p["n_cr"],
        "n_gr": p["n_gr"],
        "x": p["T_gt_xyyaw"][:, 0],
        "y": p["T_gt_xyyaw"][:, 1],
        "yaw": p["T_gt_xyyaw"][:, 2],
    }
    schema = table_spec("chain_pairs").arrow_schema()
    arrays = []
    for f in schema:
        if f.name == "T_gt":
            flat = pa.array(flatten_se3(p["T_gt"]).reshape(-1), type=pa.float64())
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, 16))
        else:
            arrays.append(pa.array(data[f.name], type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


@dataclass
class ChainReport(StageReport[ChainSummary]):
    """What ``run_chain`` did: per episode ``done`` (value a :class:`ChainEpisodeResult` with its anchors),
    ``skipped`` (no AR detections, no camera) or ``failed``; ``summary`` as recorded under ``derived.chains``;
    ``seconds`` the run's wall time."""

    stage: ClassVar[str] = "chain"

    summary: ChainSummary = field(default_factory=ChainSummary)
    seconds: float = 0.0

    def notes(self) -> list[str]:
        """What the chaining left out, one line each (the command line prints them on stderr)."""
        s = self.summary
        why = {r.episode_id: r.reason for r in self.skipped}
        out = [f"episode {eid}: {why[eid]}, skipped" for eid in (*s.episodes_without_tags, *s.episodes_without_camera)]
        if s.tags_in_one_episode:
            out.append(f"tags seen in one episode only (no match): {', '.join(map(str, s.tags_in_one_episode))}")
        return out

    def lines(self) -> list[str]:
        s = self.summary
        return [
            f"chain: {s.episodes} episodes, {s.anchors} anchors, {s.matches} matches "
            f"({s.dropped_matches} dropped by the tilt/z check, {s.matches_with_pairs} with pairs), "
            f"{s.pairs_available} chained pairs available, {s.pairs} materialized in {self.dataset}/derived; "
            f"{self.seconds:.2f} s"
        ]


def run_chain(
    dataset: Dataset | str | Path, options: ChainOptions, *, executor: Executor | None = None, progress: bool = True
) -> ChainReport:
    """Compute and store the chain tables of ``dataset``; record options and summary under ``derived.chains``.

    The anchors of each episode are one task on ``executor`` (default: ``options.workers`` local processes);
    matching and the pairs run here. When an episode fails nothing is written (see ``report.failed``).
    The run holds the dataset's writer lock; ``derived.chains`` is removed before the tables are replaced
    and written again after them, so a killed run leaves no entry describing tables it did not finish.
    """
    start = time.perf_counter()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    with writer_lock(ds.root, "chain") as writer:
        ds.manifest = Manifest.load(ds.root)
        report = _run_chain(ds, options, executor, progress, writer.token)
    report.seconds = time.perf_counter() - start
    return report


def _run_chain(ds: Dataset, options: ChainOptions, executor: Executor | None, progress: bool, run: str) -> ChainReport:
    if not ds.episode_ids:
        raise ProcessingError(f"dataset {ds.root} has no complete episode; convert recordings into it first")
    report = ChainReport(ds.root)
    parts = compute_parts(ds, options, executor=executor or make_executor("local", options.workers), progress=progress)
    for eid in ds.episode_ids:
        if eid in parts.failed:
            report.results.append(EpisodeResult(eid, "failed", str(parts.failed[eid]), value=None))
            continue
        got = parts.per_episode[eid]
        if got.skipped is not None:
            report.results.append(EpisodeResult(eid, "skipped", got.skipped, value=None))
        else:
            anchors = ChainEpisodeResult(anchors=len(got.columns["episode_id"]))
            report.results.append(EpisodeResult(eid, "done", value=anchors))
    disk_full = [e for e in parts.failed.values() if isinstance(e, DiskFullError)]
    if disk_full:
        raise disk_full[0]
    if parts.failed:
        report.warnings.append(f"chain tables not written: {len(parts.failed)} episode(s) failed")
        return report
    result = _result(ds, parts, options)
    index = result.index
    pairs = pairs_table(index, options.materialize, np.random.default_rng(options.seed))
    if MANIFEST_KEY in ds.manifest.derived:
        with ds.manifest_transaction() as m:
            m.derived.pop(MANIFEST_KEY, None)
    # the three tables are one result: each lists this run, and derived.chains names the run once all are written
    with stage_run(MANIFEST_KEY, run):
        for name, table in (
            ("chain_anchors", result.anchors),
            ("chain_matches", result.matches),
            ("chain_pairs", pairs),
        ):
            ds.write_table(name, table)
    report.summary = ChainSummary(
        episodes=len(ds.episode_ids),
        anchors=result.anchors.num_rows,
        matches=result.matches.num_rows,
        matches_with_pairs=index.n_matches,
        dropped_matches=result.dropped_matches,
        pairs_available=len(index),
        pairs=pairs.num_rows,
        episodes_without_tags=tuple(result.episodes_without_tags),
        episodes_without_camera=tuple(result.episodes_without_camera),
        tags_in_one_episode=tuple(_tags_in_one_episode(result.anchors)),
        detections=str(options.detections),
        tags_state=tags_state(ds),
    )
    entry = DerivedEntry(
        options=options.to_json(),
        options_key=options.key,
        extra={"tables": [f"derived/{t}.parquet" for t in TABLES], "run": run},
    )
    for r in report.results:
        entry.put(r.episode_id, r.value if r.status == "done" else ChainEpisodeResult(skipped=r.reason))
    entry.put_summary(report.summary)
    with ds.manifest_transaction() as m:
        m.derived[MANIFEST_KEY] = entry
    return report


def _tags_in_one_episode(anchors: pa.Table) -> list[int]:
    tags = anchors["tag_id"].to_numpy()
    eps = np.asarray(anchors["episode_id"].to_pylist(), dtype=object)
    return sorted(int(t) for t in np.unique(tags) if len(set(eps[tags == t])) == 1)
