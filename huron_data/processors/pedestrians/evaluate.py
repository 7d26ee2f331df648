"""Scoring extracted pedestrians against the ground truth of a synthetic recording.

Odometry drifts, so the comparison is made in the robot frame at each instant:
the true pedestrian relative to the true robot pose, against the estimate relative
to the odometry pose at the same time. Truth instants are the spherical camera
stamps of ``pedestrians.parquet`` in the truth folder. A true pedestrian *counts*
when it lies within ``max_range`` of the robot with a clear line of sight past the
walls. Estimates and truths are matched per instant by the Hungarian method with
a ``match_distance`` gate; an identity switch is a true pedestrian matched to a
track other than the one it was last matched to (as in CLEAR-MOT).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment

from huron_data.errors import UsageError
from huron_data.geometry import interpolate_poses, points_to_frame_2d

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
    from huron_data.sim.world import World


def _world_of(truth_dir: Path) -> tuple[np.ndarray, type[World]] | None:
    from huron_data.sim.world import World

    wj = truth_dir.parent / "world.json"
    if not wj.is_file():
        return None
    doc = json.loads(wj.read_text())
    walls = doc.get("walls")
    if walls is None:
        return None
    return np.asarray(walls, dtype=float).reshape(-1, 2, 2), World


def evaluate_episode(
    ds: Dataset,
    episode: str,
    truth_dir: str | Path,
    max_range: float = 5.0,
    match_distance: float = 0.5,
    time_tolerance_ns: int = 70_000_000,
) -> dict[str, float | int | None]:
    """Position RMSE [m], recall and precision within ``max_range``, identity switches, track-seconds."""
    from huron_data.sim.synth import load_truth
    from huron_data.sim.world import line_of_sight

    truth_dir = Path(truth_dir)
    truth = load_truth(truth_dir)
    walls = _world_of(truth_dir)
    rob = truth["robot"].to_pydict()
    rt, rx, ry, ryaw = (np.asarray(rob[k]) for k in ("t_ns", "x", "y", "yaw"))
    tp = truth["pedestrians"].to_pydict()
    t_truth = np.asarray(tp["t_ns"], dtype=np.int64)
    pid = np.asarray(tp["ped_id"])
    pxy = np.stack([np.asarray(tp["x"]), np.asarray(tp["y"])], axis=1)

    est = ds.table("pedestrians", episode).to_pydict()
    odo = ds.table("odometry", episode).to_pydict()
    et = np.asarray(est["t_ns"], dtype=np.int64)
    etid = np.asarray(est["track_id"], dtype=np.int64)
    exy = np.zeros((0, 2))
    if len(et):
        exy = np.stack([np.asarray(est["x"], dtype=float), np.asarray(est["y"], dtype=float)], axis=1)
    if len(odo["t_ns"]) == 0:
        raise UsageError(f"episode {episode!r} has no odometry; the truth comparison needs it")
    ot, ox, oy, oyaw = (np.asarray(odo[k]) for k in ("t_ns", "x", "y", "yaw"))

    sq_err, n_truth, n_match, n_est, switches = [], 0, 0, 0, 0
    last_track: dict[int, int] = {}
    matched_seconds = 0.0
    times = np.unique(t_truth)
    dt_s = float(np.median(np.diff(times))) * 1e-9 if len(times) > 1 else 0.0
    for t in times:
        x, y, yaw, ok = interpolate_poses(np.array([t]), rt, rx, ry, ryaw)
        ex, ey, eyaw, eok = interpolate_poses(np.array([t]), ot, ox, oy, oyaw)
        if not (ok[0] and eok[0]):
            continue
        sel = t_truth == t
        ids = pid[sel]
        rel = points_to_frame_2d(np.array([x[0], y[0], yaw[0]]), pxy[sel])
        dist = np.hypot(rel[:, 0], rel[:, 1])
        keep = dist <= max_range
        if walls is not None:
            keep &= np.array([line_of_sight((x[0], y[0]), p, walls[0]) for p in pxy[sel]], dtype=bool)
        rel, ids = rel[keep], ids[keep]
        # estimate of each track at t: its row nearest in time (rows are 10 Hz scans and camera frames)
        near = np.abs(et - t) <= time_tolerance_ns
        cand_t, cand_id, cand_xy = et[near], etid[near], exy[near]
        tracks, pts = [], []
        for tid in np.unique(cand_id):
            m = cand_id == tid
            j = int(np.argmin(np.abs(cand_t[m] - t)))
            tracks.append(int(tid))
            pts.append(cand_xy[m][j])
        erel = points_to_frame_2d(np.array([ex[0], ey[0], eyaw[0]]), np.array(pts)) if pts else np.zeros((0, 2))
        in_range = np.hypot(erel[:, 0], erel[:, 1]) <= max_range if len(erel) else np.zeros(0, bool)
        n_truth += len(rel)
        n_est += int(in_range.sum())
        if len(rel) == 0 or len(erel) == 0:
            continue
        cost = np.hypot(rel[:, None, 0] - erel[None, :, 0], rel[:, None, 1] - erel[None, :, 1])
        ri, ci = linear_sum_assignment(np.where(cost <= match_distance, cost, 1e6))
        for i, j in zip(ri, ci):
            if cost[i, j] > match_distance:
                continue
            n_match += 1
            sq_err.append(cost[i, j] ** 2)
            matched_seconds += dt_s
            p = int(ids[i])
            if p in last_track and last_track[p] != tracks[j]:
                switches += 1
            last_track[p] = tracks[j]
    track_seconds = 0.0
    for tid in np.unique(etid):
        tt = et[etid == tid]
        track_seconds += (tt.max() - tt.min()) * 1e-9
    return {
        "rmse_m": float(np.sqrt(np.mean(sq_err))) if sq_err else None,
        "recall": n_match / n_truth if n_truth else None,
        "precision": n_match / n_est if n_est else None,
        "truth_instances": n_truth,
        "matches": n_match,
        "id_switches": switches,
        "matched_seconds": matched_seconds,
        "track_seconds": track_seconds,
        "switches_per_100_track_s": 100.0 * switches / matched_seconds if matched_seconds else None,
    }


def combine(results: list[dict]) -> dict:
    """Pooled figures over episodes."""
    n_truth = sum(r["truth_instances"] for r in results)
    n_match = sum(r["matches"] for r in results)
    se = sum((r["rmse_m"] or 0.0) ** 2 * r["matches"] for r in results)
    sw = sum(r["id_switches"] for r in results)
    ms = sum(r["matched_seconds"] for r in results)
    prec_den = sum(r["matches"] / r["precision"] for r in results if r["precision"])
    return {
        "rmse_m": float(np.sqrt(se / n_match)) if n_match else None,
        "recall": n_match / n_truth if n_truth else None,
        "precision": n_match / prec_den if prec_den else None,
        "id_switches": sw,
        "matched_seconds": ms,
        "switches_per_100_track_s": 100.0 * sw / ms if ms else None,
    }
