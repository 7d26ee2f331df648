"""Sampling by time (numpy only): the time grid, windows of nearest frames, pedestrian selection.

Real logs have jitter, gaps and dropped frames, so nothing here assumes a fixed
rate. A wanted time ``t + k * period`` takes the nearest row in time, and only
when that row lies within ``tolerance`` of it; otherwise the step is missing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def nearest(t_sorted: np.ndarray, query: np.ndarray, tol_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest element of sorted ``t_sorted`` to every ``query`` and whether it is within ``tol_ns``."""
    t_sorted = np.asarray(t_sorted, dtype=np.int64)
    query = np.asarray(query, dtype=np.int64)
    n = len(t_sorted)
    if n == 0:
        return np.zeros(query.shape, dtype=np.int64), np.zeros(query.shape, dtype=bool)
    hi = np.clip(np.searchsorted(t_sorted, query, side="left"), 0, n - 1)
    lo = np.clip(hi - 1, 0, n - 1)
    d_hi = np.abs(t_sorted[hi] - query)
    d_lo = np.abs(t_sorted[lo] - query)
    idx = np.where(d_lo <= d_hi, lo, hi)
    return idx, np.minimum(d_lo, d_hi) <= tol_ns


def grid_anchors(t_ns: np.ndarray, period_ns: int, tol_ns: int) -> np.ndarray:
    """Rows of ``t_ns`` (sorted frame times) that sample the stream at one per ``period_ns``.

    The grid starts at the first frame; each grid time takes its nearest frame within
    ``tol_ns``, and a grid time without one (a gap) gives no anchor.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    if len(t_ns) == 0:
        return np.zeros(0, dtype=np.int64)
    grid = t_ns[0] + np.arange((t_ns[-1] - t_ns[0]) // period_ns + 1, dtype=np.int64) * period_ns
    idx, ok = nearest(t_ns, grid, tol_ns)
    return np.unique(idx[ok])


def window(
    t_ns: np.ndarray, valid_rows: np.ndarray, anchor_t_ns: np.ndarray, offsets: np.ndarray, period_ns: int, tol_ns: int
) -> tuple[np.ndarray, np.ndarray]:
    """Rows [A, K] nearest to ``anchor_t + offsets * period``, and whether each is within tolerance and valid."""
    query = np.asarray(anchor_t_ns, dtype=np.int64)[:, None] + np.asarray(offsets, dtype=np.int64)[None, :] * period_ns
    idx, ok = nearest(t_ns, query, tol_ns)
    if len(t_ns):
        ok &= np.asarray(valid_rows, dtype=bool)[idx]
    return idx, ok


class Tracks:
    """The pedestrian rows of one episode grouped by track, sorted by (track_id, t_ns)."""

    def __init__(
        self, track_id: ArrayLike, t_ns: ArrayLike, x: ArrayLike, y: ArrayLike, vx: ArrayLike, vy: ArrayLike
    ) -> None:
        order = np.lexsort((np.asarray(t_ns), np.asarray(track_id)))
        self.track_id = np.asarray(track_id, dtype=np.int64)[order]
        self.t_ns = np.asarray(t_ns, dtype=np.int64)[order]
        self.xy = np.stack([np.asarray(x, float)[order], np.asarray(y, float)[order]], axis=-1)
        self.speed = np.hypot(np.asarray(vx, float)[order], np.asarray(vy, float)[order])
        self.source_row = order
        ids, starts = np.unique(self.track_id, return_index=True)
        self.ids = ids
        self.bounds = np.append(starts, len(self.track_id))

    def __len__(self) -> int:
        return len(self.ids)


def select_pedestrians(
    tracks: Tracks,
    anchor_t_ns: ArrayLike,
    robot_xy: np.ndarray,
    offsets: ArrayLike,
    period_ns: int,
    tol_ns: int,
    max_distance: float,
    min_displacement: float,
    min_speed: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest non-stationary pedestrian whose track covers every step of the window, per anchor.

    ``offsets`` are the window's steps (0 = the anchor); ``robot_xy`` [A, 2] the robot at the
    anchors (same frame as the tracks). A pedestrian is non-stationary when it moves at least
    ``min_displacement`` between the window's first and last step or its mean speed over the
    window's rows exceeds ``min_speed``; nearest is measured at the anchor, and only within
    ``max_distance``. Returns (track_id [A] (-1 when none), rows [A, K] into the sorted tracks,
    found [A]).
    """
    anchor_t_ns = np.asarray(anchor_t_ns, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    a = len(anchor_t_ns)
    k0 = int(np.flatnonzero(offsets == 0)[0])
    best_d = np.full(a, np.inf)
    best_id = np.full(a, -1, dtype=np.int64)
    best_rows = np.zeros((a, len(offsets)), dtype=np.int64)
    lo_off, hi_off = int(offsets.min()) * period_ns, int(offsets.max()) * period_ns
    anchor_order = np.argsort(anchor_t_ns, kind="stable")
    sorted_t = anchor_t_ns[anchor_order]
    for j, tid in enumerate(tracks.ids):
        s, e = tracks.bounds[j], tracks.bounds[j + 1]
        tt = tracks.t_ns[s:e]
        first = np.searchsorted(sorted_t, tt[0] - lo_off - tol_ns, side="left")
        last = np.searchsorted(sorted_t, tt[-1] - hi_off + tol_ns, side="right")
        if last <= first:
            continue
        cand = anchor_order[first:last]
        rows, step_ok = window(tt, np.ones(len(tt), bool), anchor_t_ns[cand], offsets, period_ns, tol_ns)
        ok = step_ok.all(axis=1)
        if not ok.any():
            continue
        cand, rows = cand[ok], rows[ok] + s
        xy = tracks.xy[rows]
        moved = np.linalg.norm(xy[:, -1] - xy[:, 0], axis=-1)
        mean_speed = tracks.speed[rows].mean(axis=1)
        moving = (moved >= min_displacement) | (mean_speed > min_speed)
        d = np.linalg.norm(xy[:, k0] - robot_xy[cand], axis=-1)
        better = moving & (d <= max_distance) & (d < best_d[cand])
        cand, rows, d = cand[better], rows[better], d[better]
        best_d[cand] = d
        best_id[cand] = tid
        best_rows[cand] = rows
    return best_id, best_rows, best_id >= 0
