"""Anchor matches: two passes of one tag give the relative pose of their anchor frames.

``T_c_g = T_mc . T_mg^-1`` (SE(3)) is the goal anchor frame seen from the current
anchor frame. Both robots stand on the same floor, so its planar reduction
(x, y, yaw) is kept and its residuals, the tilt of its z axis and its z offset,
flag tag estimates that are tilted or inconsistent: above ``max_tilt_deg`` /
``max_dz_m`` the match is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from numpy.typing import DTypeLike

from huron_data.geometry import se3_inverse, se3_to_se2, unflatten_se3
from huron_data.processors.chain.options import ChainOptions


@dataclass
class MatchResult:
    """Kept matches as columns (declared ``chain_matches`` without n_valid_pairs) and the count dropped."""

    columns: dict[str, np.ndarray]
    dropped: int

    def __len__(self) -> int:
        return len(self.columns["current_anchor_id"])


def anchor_arrays(anchors: pa.Table) -> dict[str, np.ndarray]:
    """The anchor columns matching and sampling need, as numpy arrays."""
    rows = np.asarray(anchors["T_base_tag"].combine_chunks().flatten().to_numpy(), dtype=float)
    return {
        "anchor_id": np.asarray(anchors["anchor_id"].to_numpy(), dtype=np.int64),
        "episode_id": np.asarray(anchors["episode_id"].to_pylist(), dtype=object),
        "tag_id": np.asarray(anchors["tag_id"].to_numpy(), dtype=np.int64),
        "frame_index": np.asarray(anchors["frame_index"].to_numpy(), dtype=np.int64),
        "frame_t_ns": np.asarray(anchors["frame_t_ns"].to_numpy(), dtype=np.int64),
        "T_mc": unflatten_se3(rows.reshape(-1, 16)),
    }


def match_anchors(anchors: pa.Table, environments: dict[str, str], options: ChainOptions) -> MatchResult:
    """All ordered pairs of anchors of the same (environment, tag) in different episodes (any other pass with laps)."""
    a = anchor_arrays(anchors)
    n = len(a["anchor_id"])
    env = np.asarray([environments.get(e, "") or "" for e in a["episode_id"]], dtype=object)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("ci", "gi", "pose", "tilt", "dz")}
    dropped = 0
    if n:
        keys = np.asarray([f"{e}\x00{t}" for e, t in zip(env, a["tag_id"])], dtype=object)
        _, group = np.unique(keys, return_inverse=True)
        ep_codes = np.unique(a["episode_id"], return_inverse=True)[1]
        order = np.argsort(group, kind="stable")
        bounds = np.flatnonzero(np.diff(group[order])) + 1
        max_tilt = np.radians(options.max_tilt_deg)
        inv = se3_inverse(a["T_mc"])
        for members in np.split(order, bounds):
            if len(members) < 2:
                continue
            grid_c, grid_g = np.meshgrid(members, members, indexing="ij")
            ci, gi = grid_c.ravel(), grid_g.ravel()
            keep = ci != gi
            if not options.laps:
                keep &= ep_codes[ci] != ep_codes[gi]
            ci, gi = ci[keep], gi[keep]
            if not len(ci):
                continue
            T_cg = np.matmul(a["T_mc"][ci], inv[gi])
            pose, tilt, dz = se3_to_se2(T_cg)
            ok = (tilt <= max_tilt) & (np.abs(dz) <= options.max_dz_m)
            dropped += int((~ok).sum())
            for k, v in (("ci", ci[ok]), ("gi", gi[ok]), ("pose", pose[ok]), ("tilt", tilt[ok]), ("dz", dz[ok])):
                cols[k].append(v)

    def cat(k: str, shape: tuple[int, ...] = (0,), dtype: DTypeLike = float) -> np.ndarray:
        return np.concatenate(cols[k]) if cols[k] else np.zeros(shape, dtype=dtype)

    ci, gi = cat("ci", dtype=np.int64), cat("gi", dtype=np.int64)
    pose = cat("pose", (0, 3))
    columns = {
        "tag_id": a["tag_id"][ci],
        "environment": env[ci] if n else np.zeros(0, dtype=object),
        "current_anchor_id": a["anchor_id"][ci],
        "goal_anchor_id": a["anchor_id"][gi],
        "current_episode_id": a["episode_id"][ci] if n else np.zeros(0, dtype=object),
        "goal_episode_id": a["episode_id"][gi] if n else np.zeros(0, dtype=object),
        "current_frame": a["frame_index"][ci],
        "goal_frame": a["frame_index"][gi],
        "x": pose[:, 0],
        "y": pose[:, 1],
        "yaw": pose[:, 2],
        "tilt_deg": np.degrees(cat("tilt")),
        "dz_m": cat("dz"),
        "same_episode": (a["episode_id"][ci] == a["episode_id"][gi]).astype(bool) if n else np.zeros(0, dtype=bool),
    }
    return MatchResult(columns=columns, dropped=dropped)


def matches_table(result: MatchResult, n_valid_pairs: np.ndarray) -> pa.Table:
    from huron_data.format.schema import table_spec

    m = len(result)
    data = {
        "match_id": np.arange(m, dtype=np.int32),
        **result.columns,
        "n_valid_pairs": np.asarray(n_valid_pairs, dtype=np.int32),
    }
    schema = table_spec("chain_matches").arrow_schema()
    arrays = []
    for f in schema:
        v = data[f.name]
        arrays.append(pa.array(v.tolist() if v.dtype == object else v, type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)
