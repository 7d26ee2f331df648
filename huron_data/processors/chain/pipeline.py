"""The chaining over a dataset: anchors of every episode, matches, materialized pairs, tables and manifest."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from huron_data.errors import ProcessingError, UsageError
from huron_data.processors.chain.anchors import ANCHOR_COLUMNS, anchors_table, camera_frames, episode_anchors
from huron_data.processors.chain.matches import match_anchors, matches_table
from huron_data.processors.chain.options import ChainOptions
from huron_data.processors.chain.se3 import flatten_se3

TABLES = ("chain_anchors", "chain_matches", "chain_pairs")
MANIFEST_KEY = "chains"


@dataclass
class ChainResult:
    anchors: pa.Table
    matches: pa.Table
    dropped_matches: int = 0
    episodes_without_tags: list[str] = field(default_factory=list)
    episodes_without_camera: list[str] = field(default_factory=list)
    index: object = None  # the ChainIndex the matches' n_valid_pairs were counted with


def _environments(ds) -> dict[str, str]:
    t = ds.episodes
    if t.num_rows == 0 or "environment" not in t.column_names:
        return {}
    return {e: (v or "") for e, v in zip(t["episode_id"].to_pylist(), t["environment"].to_pylist())}


def episode_frames(ds, episodes, camera: str) -> dict[str, dict]:
    """Per episode, the camera's frames with a pose (see :func:`camera_frames`); episodes without the camera are left out."""
    out = {}
    for eid in episodes:
        if camera not in ds.episode_meta(eid).get("cameras", {}):
            continue
        t = ds.table("frames", eid, columns=["camera", "frame_index", "t_ns", "x", "y", "yaw"])
        t = t.filter(pc.equal(t["camera"], camera))
        out[eid] = camera_frames(t)
    return out


def compute_chain(ds, options: ChainOptions, progress: bool = False) -> ChainResult:
    """Anchors of every episode and their matches, in memory."""
    from tqdm import tqdm

    cols: dict[str, list] = {c: [] for c in ANCHOR_COLUMNS}
    no_tags, no_camera = [], []
    known_cameras = ds.cameras()
    if ds.episode_ids and options.camera not in known_cameras:
        raise UsageError(
            f"dataset {ds.root} has no camera {options.camera!r} in any episode; use --camera with one of: "
            f"{', '.join(known_cameras) or 'none'}"
        )
    for eid in tqdm(ds.episode_ids, desc="chain: anchors", unit="episode", disable=not progress):
        ar = ds.table("ar_detections", eid)
        if ar.num_rows == 0:
            no_tags.append(eid)
            continue
        if options.camera not in ds.episode_meta(eid).get("cameras", {}):
            no_camera.append(eid)
            continue
        frames = ds.frames(eid, options.camera).select(["frame_index", "t_ns", "x", "y", "yaw"])
        got = episode_anchors(eid, ar, ds.table("odometry", eid), frames, options)
        for c in ANCHOR_COLUMNS:
            cols[c].extend(got[c])
    anchors = anchors_table(cols)
    result = match_anchors(anchors, _environments(ds), options)
    from huron_data.processors.chain.index import ChainIndex

    frames = episode_frames(ds, sorted(set(cols["episode_id"])), options.camera)
    index = ChainIndex.from_tables(ds.episode_ids, anchors, {"match_id": np.arange(len(result)), **result.columns}, frames, options)
    return ChainResult(
        anchors=anchors, matches=matches_table(result, index.n_valid), dropped_matches=result.dropped,
        episodes_without_tags=no_tags, episodes_without_camera=no_camera, index=index,
    )


def pairs_table(index, k: int, rng) -> pa.Table:
    """``k`` materialized pairs per match as the declared ``chain_pairs`` table."""
    from huron_data.format.schema import table_spec

    p = index.materialize(k, rng)
    n = len(p["match_id"])
    eps = np.asarray(index.episodes, dtype=object)
    data = {
        "pair_id": np.arange(n, dtype=np.int32),
        "match_id": p["match_id"],
        "tag_id": index.match_tag_id[p["match_id"]],
        "current_episode_id": eps[p["current_episode_idx"]].tolist() if n else [],
        "current_frame": p["current_frame"], "current_t_ns": p["current_t_ns"],
        "goal_episode_id": eps[p["goal_episode_idx"]].tolist() if n else [],
        "goal_frame": p["goal_frame"], "goal_t_ns": p["goal_t_ns"],
        "n_cr": p["n_cr"], "n_gr": p["n_gr"],
        "x": p["T_gt_xyyaw"][:, 0], "y": p["T_gt_xyyaw"][:, 1], "yaw": p["T_gt_xyyaw"][:, 2],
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


def stored_chain(ds, options: ChainOptions):
    """(anchors, matches) from ``derived/`` when ``chain`` ran with ``options`` on the current episodes, else None."""
    entry = ds.manifest.get("derived", {}).get(MANIFEST_KEY)
    if not entry or entry.get("options") != options.to_json() or entry.get("episodes") != ds.episode_ids:
        return None
    if not all(ds.has_table(name) for name in TABLES[:2]):
        return None
    return ds.derived_table("chain_anchors"), ds.derived_table("chain_matches")


def run_chain(ds, options: ChainOptions, materialize: int = 1, seed: int = 0, progress: bool = False) -> dict:
    """Compute and store the chain tables of ``ds`` and record options + summary under ``derived.chains``."""
    if materialize < 0:
        raise UsageError(f"--materialize must be >= 0, got {materialize}")
    if not ds.episode_ids:
        raise ProcessingError(f"dataset {ds.root} has no complete episode; convert recordings into it first")
    result = compute_chain(ds, options, progress=progress)
    index = result.index
    pairs = pairs_table(index, materialize, np.random.default_rng(seed))
    for name, table in (("chain_anchors", result.anchors), ("chain_matches", result.matches), ("chain_pairs", pairs)):
        ds.write_table(name, table)
    tags_one_episode = _tags_in_one_episode(result.anchors)
    summary = {
        "episodes": len(ds.episode_ids),
        "anchors": result.anchors.num_rows,
        "matches": result.matches.num_rows,
        "matches_with_pairs": index.n_matches,
        "dropped_matches": result.dropped_matches,
        "pairs_available": len(index),
        "pairs": pairs.num_rows,
        "episodes_without_tags": result.episodes_without_tags,
        "episodes_without_camera": result.episodes_without_camera,
        "tags_in_one_episode": tags_one_episode,
    }
    entry = {"options": options.to_json(), "materialize": int(materialize), "seed": int(seed),
             "episodes": ds.episode_ids, "tables": [f"derived/{t}.parquet" for t in TABLES], "summary": summary}
    with ds.manifest_transaction() as m:
        m.setdefault("derived", {})[MANIFEST_KEY] = entry
    return summary


def _tags_in_one_episode(anchors: pa.Table) -> list[int]:
    tags = anchors["tag_id"].to_numpy()
    eps = np.asarray(anchors["episode_id"].to_pylist(), dtype=object)
    return sorted(int(t) for t in np.unique(tags) if len(set(eps[tags == t])) == 1)
