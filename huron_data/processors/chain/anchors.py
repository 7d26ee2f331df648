"""Anchors: per episode, per pass of each AR tag, the detection (or robust mean) to chain on.

A *pass* is a run of detections of one ``tag_id`` with no gap longer than
``pass_gap_s``. Each detection implies a tag pose in the odometry frame,
``T_odom_tag = T_odom_base(t) . T_base_tag``; detections whose implied pose lies far
from the pass median (position) or medoid (orientation) are outliers. The
remaining ones are scored by distance, viewing angle, confidence and agreement,
and the anchor is placed on the camera frame nearest to the best one, with
``T_mc`` (the paper's tag pose seen from the robot, ``T_base_tag``) re-expressed
at that frame through the odometry.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import DTypeLike

from huron_data.geometry import (
    average_transforms,
    flatten_se3,
    interpolate_poses,
    rotation_angle,
    se2_to_se3,
    se3_from_pose,
    se3_inverse,
)
from huron_data.processors.chain.options import ChainOptions

ANCHOR_COLUMNS = (
    "episode_id",
    "tag_id",
    "pass_index",
    "pass_start_ns",
    "pass_end_ns",
    "n_detections",
    "n_inliers",
    "t_ns",
    "camera",
    "frame_index",
    "frame_t_ns",
    "odom_x",
    "odom_y",
    "odom_yaw",
    "T_base_tag",
    "tag_x",
    "tag_y",
    "tag_z",
    "distance_m",
    "view_angle_deg",
    "confidence",
    "score",
    "spread_m",
)


def nearest_index(t_sorted: np.ndarray, query: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """Index of the element of sorted ``t_sorted`` nearest to each query, -1 where none lies within the tolerance."""
    t_sorted = np.asarray(t_sorted, dtype=np.int64)
    query = np.asarray(query, dtype=np.int64)
    if len(t_sorted) == 0:
        return np.full(query.shape, -1, dtype=np.int64)
    hi = np.clip(np.searchsorted(t_sorted, query), 0, len(t_sorted) - 1)
    lo = np.clip(hi - 1, 0, len(t_sorted) - 1)
    pick = np.where(np.abs(t_sorted[lo] - query) <= np.abs(t_sorted[hi] - query), lo, hi)
    return np.where(np.abs(t_sorted[pick] - query) <= tolerance_ns, pick, -1)


def camera_frames(frames: pa.Table) -> dict[str, np.ndarray]:
    """Frames of one camera with a pose, sorted by time: frame_index, t_ns, pose [F, 3]."""
    keep = np.asarray(frames["x"].is_valid()) & np.asarray(frames["yaw"].is_valid())
    fi = np.asarray(frames["frame_index"].to_numpy(zero_copy_only=False), dtype=np.int64)[keep]
    t = np.asarray(frames["t_ns"].to_numpy(zero_copy_only=False), dtype=np.int64)[keep]
    pose = np.stack(
        [np.asarray(frames[c].to_numpy(zero_copy_only=False), dtype=float)[keep] for c in ("x", "y", "yaw")], axis=-1
    )
    order = np.argsort(t, kind="stable")
    return {"frame_index": fi[order], "t_ns": t[order], "pose": pose[order].reshape(-1, 3)}


def _col(table: pa.Table, name: str, dtype: DTypeLike = float) -> np.ndarray:
    return np.asarray(table[name].to_numpy(zero_copy_only=False), dtype=dtype)


def detection_geometry(ar: pa.Table, odometry: pa.Table, options: ChainOptions) -> dict[str, np.ndarray]:
    """Per-detection arrays: tag_id, t_ns, T_base_tag, T_odom_tag, distance, view angle, confidence, usable."""
    n = ar.num_rows
    base_ok = np.ones(n, dtype=bool)
    for c in ("bx", "by", "bz", "bqx", "bqy", "bqz", "bqw"):
        base_ok &= np.asarray(ar[c].is_valid())

    def filled(c: str) -> np.ndarray:
        return np.nan_to_num(np.asarray(ar[c].to_numpy(zero_copy_only=False), dtype=float), nan=0.0)

    bpos = np.stack([filled(c) for c in ("bx", "by", "bz")], axis=-1)
    bq = np.stack([filled(c) for c in ("bqx", "bqy", "bqz", "bqw")], axis=-1)
    bq[~base_ok] = (0.0, 0.0, 0.0, 1.0)
    T_base_tag = se3_from_pose(bpos, bq)
    spos = np.stack([_col(ar, c) for c in ("sx", "sy", "sz")], axis=-1)
    sq = np.stack([_col(ar, c) for c in ("sqx", "sqy", "sqz", "sqw")], axis=-1)
    sq_ok = np.linalg.norm(sq, axis=-1) > 1e-9
    sq[~sq_ok] = (0.0, 0.0, 0.0, 1.0)
    T_sensor_tag = se3_from_pose(spos, sq)
    distance = np.linalg.norm(spos, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        to_camera = -spos / distance[:, None]
    cos_view = np.einsum("ni,ni->n", T_sensor_tag[:, :3, 2], to_camera)
    view = np.degrees(np.arccos(np.clip(np.nan_to_num(cos_view, nan=-1.0), -1.0, 1.0)))
    t = _col(ar, "t_ns", np.int64)
    ot = _col(odometry, "t_ns", np.int64)
    order = np.argsort(ot, kind="stable")
    ox, oy, oyaw, pose_ok = interpolate_poses(
        t,
        ot[order],
        _col(odometry, "x")[order],
        _col(odometry, "y")[order],
        _col(odometry, "yaw")[order],
        tolerance_ns=options.pose_tolerance_ns,
    )
    T_odom_base = se2_to_se3(np.stack([ox, oy, oyaw], axis=-1))
    T_odom_tag = np.matmul(T_odom_base, T_base_tag)
    usable = (
        base_ok
        & sq_ok
        & pose_ok
        & np.isfinite(distance)
        & (distance >= options.min_range_m)
        & (distance <= options.max_range_m)
        & (view <= options.max_view_angle_deg)
    )
    return {
        "tag_id": _col(ar, "tag_id", np.int64),
        "t_ns": t,
        "T_base_tag": T_base_tag,
        "T_odom_tag": T_odom_tag,
        "distance": distance,
        "view_deg": view,
        "confidence": _col(ar, "confidence"),
        "usable": usable,
        "base_ok": base_ok,
    }


def split_passes(tag_id: np.ndarray, t_ns: np.ndarray, gap_ns: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Row order sorted by (tag, time) and the row indices of each pass in that order."""
    order = np.lexsort((t_ns, tag_id))
    tg, tt = tag_id[order], t_ns[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = (tg[1:] != tg[:-1]) | (np.diff(tt) > gap_ns)
    starts = np.flatnonzero(new)
    return order, np.split(order, starts[1:]) if len(order) else []


def _score_pass(
    g: dict[str, np.ndarray], rows: np.ndarray, options: ChainOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inlier mask and scores of one pass's usable rows (a robust median/medoid consensus)."""
    pos = g["T_odom_tag"][rows, :3, 3]
    rot = g["T_odom_tag"][rows, :3, :3]
    med = np.median(pos, axis=0)
    dev_pos = np.linalg.norm(pos - med, axis=1)
    if len(rows) > 2:
        pair = rotation_angle(rot[:, None], rot[None, :])
        medoid = int(np.argmin(np.median(pair, axis=1)))
        dev_ang = np.degrees(pair[medoid])
    else:
        dev_ang = np.zeros(len(rows))
    inlier = (dev_pos <= options.outlier_position_m) & (dev_ang <= options.outlier_angle_deg)
    span = options.max_range_m - options.min_range_m
    s_dist = np.clip(1.0 - (g["distance"][rows] - options.min_range_m) / span, 0.0, 1.0)
    s_view = np.cos(np.radians(g["view_deg"][rows]))
    conf = g["confidence"][rows]
    s_conf = 0.5 + 0.5 * (conf / conf.max() if conf.max() > 0 else np.ones(len(rows)))
    s_agree = np.exp(-0.5 * (dev_pos / 0.1) ** 2) * np.exp(-0.5 * (dev_ang / 5.0) ** 2)
    score = s_dist * s_view * s_conf * s_agree
    return inlier, score, dev_pos


def episode_anchors(
    episode_id: str,
    ar: pa.Table,
    odometry: pa.Table,
    frames: pa.Table,
    options: ChainOptions,
    camera: str | None = None,
) -> dict[str, list]:
    """The anchors of one episode as columns (see ``schemas/tables/chain_anchors.yaml``, without anchor_id).

    ``frames`` are the rows of the frames table of ``options.camera`` (any order).
    """
    camera = camera or options.camera
    out: dict[str, list] = {c: [] for c in ANCHOR_COLUMNS}
    if ar.num_rows == 0:
        return out
    g = detection_geometry(ar, odometry, options)
    cam = camera_frames(frames)
    tol = options.frame_tolerance_ns
    _, passes = split_passes(g["tag_id"], g["t_ns"], int(round(options.pass_gap_s * 1e9)))
    pass_counter: dict[int, int] = {}
    for rows in passes:
        tag = int(g["tag_id"][rows[0]])
        k = pass_counter.get(tag, 0)
        pass_counter[tag] = k + 1
        use = rows[g["usable"][rows]]
        if len(use) < options.min_detections:
            continue
        inlier, score, dev_pos = _score_pass(g, use, options)
        fidx = nearest_index(cam["t_ns"], g["t_ns"][use], tol)
        candidates = inlier & (fidx >= 0)
        if inlier.sum() < options.min_detections or not candidates.any():
            continue
        best = int(np.argmax(np.where(candidates, score, -np.inf)))
        if options.average:
            T_odom_tag = average_transforms(g["T_odom_tag"][use[inlier]], score[inlier] + 1e-9)
        else:
            T_odom_tag = g["T_odom_tag"][use[best]]
        f = int(fidx[best])
        frame_pose = cam["pose"][f]
        T_mc = se3_inverse(se2_to_se3(frame_pose)) @ T_odom_tag
        r = use[best]
        out["episode_id"].append(episode_id)
        out["tag_id"].append(tag)
        out["pass_index"].append(k)
        out["pass_start_ns"].append(int(g["t_ns"][rows].min()))
        out["pass_end_ns"].append(int(g["t_ns"][rows].max()))
        out["n_detections"].append(len(rows))
        out["n_inliers"].append(int(inlier.sum()))
        out["t_ns"].append(int(g["t_ns"][r]))
        out["camera"].append(camera)
        out["frame_index"].append(int(cam["frame_index"][f]))
        out["frame_t_ns"].append(int(cam["t_ns"][f]))
        out["odom_x"].append(float(frame_pose[0]))
        out["odom_y"].append(float(frame_pose[1]))
        out["odom_yaw"].append(float(frame_pose[2]))
        out["T_base_tag"].append(flatten_se3(T_mc).tolist())
        out["tag_x"].append(float(T_mc[0, 3]))
        out["tag_y"].append(float(T_mc[1, 3]))
        out["tag_z"].append(float(T_mc[2, 3]))
        out["distance_m"].append(float(g["distance"][r]))
        out["view_angle_deg"].append(float(g["view_deg"][r]))
        out["confidence"].append(int(g["confidence"][r]))
        out["score"].append(float(score[best]))
        out["spread_m"].append(float(np.sqrt(np.mean(dev_pos[inlier] ** 2))))
    return out


def anchors_table(columns: dict[str, list]) -> pa.Table:
    """Columns from :func:`episode_anchors` (concatenated) as the declared ``chain_anchors`` table."""
    from huron_data.format.schema import table_spec

    n = len(columns["episode_id"])
    data = {"anchor_id": np.arange(n, dtype=np.int32), **columns}
    schema = table_spec("chain_anchors").arrow_schema()
    return pa.table({f.name: pa.array(data[f.name], type=f.type) for f in schema}, schema=schema)
