"""2D LiDAR person detector: legs and bodies in one scan.

The scan is cut into segments where consecutive returns jump apart (or a return is
invalid). A segment is a *leg* when its width is 0.05-0.25 m and a *body* when it is
0.25-0.6 m (two legs seen as one blob, a person in a skirt, a child); it must also be
a foreground object: nearer than at least one neighbour across its edges, so that
slivers of wall seen between two legs are not taken for legs. Legs closer than
``pair_distance`` are paired greedily (nearest first) into one person at the midpoint
of their centres; a leg left alone is a person with a lower score (the other leg hidden).

Leg centres are the segment's centroid pushed back by one leg radius along the ray
(the beams hit the near surface of a roughly cylindrical leg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class LidarOptions:
    """The LiDAR detector's parameters (nested in the pedestrians options as ``lidar``)."""

    jump: float = 0.12  # [m] gap between consecutive returns that starts a new segment
    jump_per_m: float = 0.02  # extra gap allowed per metre of range
    leg_width: tuple[float, float] = (0.04, 0.25)
    body_width: tuple[float, float] = (0.25, 0.60)
    leg_radius: float = 0.06
    pair_distance: float = 0.50
    min_points: int = 2
    max_range: float = 8.0
    min_range: float = 0.25


@dataclass(frozen=True)
class LidarDetection:
    """A person candidate in the laser frame: centre (x, y), kind (legs | leg | body), score, beam span."""

    x: float
    y: float
    kind: str
    score: float
    width: float
    i0: int
    i1: int

    @property
    def bearing(self) -> float:
        return float(np.arctan2(self.y, self.x))

    @property
    def range(self) -> float:
        return float(np.hypot(self.x, self.y))


def scan_points(
    ranges: ArrayLike, angle_min: float, angle_increment: float, range_min: float, range_max: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, valid) of every beam in the scan frame; invalid beams are NaN."""
    r = np.asarray(ranges, dtype=np.float64)
    a = angle_min + np.arange(len(r)) * angle_increment
    valid = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    x = np.where(valid, r * np.cos(a), np.nan)
    y = np.where(valid, r * np.sin(a), np.nan)
    return x, y, valid


def segment_scan(
    r: np.ndarray, valid: np.ndarray, angle_increment: float, params: LidarOptions, full_turn: bool
) -> list[tuple[int, int]]:
    """Segments [(i0, i1)] (inclusive, indices may wrap past the end on a full turn) of valid returns."""
    n = len(r)
    idx = np.arange(n)
    nxt = (idx + 1) % n
    dtheta = abs(angle_increment)
    rr = np.where(valid, r, np.nan)
    with np.errstate(invalid="ignore"):
        # distance between consecutive returns (law of cosines)
        d = np.sqrt(rr**2 + rr[nxt] ** 2 - 2 * rr * rr[nxt] * np.cos(dtheta))
        limit = params.jump + params.jump_per_m * np.fmin(rr, rr[nxt])
        joined = valid & valid[nxt] & (d <= limit)
    if not full_turn:
        joined[-1] = False
    if joined.all():
        return []
    # start at a break so that segments crossing the end of the array stay whole
    start = int(np.argmin(joined)) + 1
    segs, cur = [], None
    for k in range(n):
        i = (start + k) % n
        if not valid[i]:
            if cur is not None:
                segs.append(cur)
                cur = None
            continue
        if cur is None:
            cur = [i, i]
        cur[1] = i
        if not joined[i]:
            segs.append(cur)
            cur = None
    if cur is not None:
        segs.append(cur)
    return [(a, b) for a, b in segs]


def detect_people(
    ranges: ArrayLike,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    params: LidarOptions = LidarOptions(),
) -> list[LidarDetection]:
    """Person candidates in one scan (laser frame)."""
    r = np.asarray(ranges, dtype=np.float64)
    n = len(r)
    if n < 3:
        return []
    x, y, valid = scan_points(r, angle_min, angle_increment, range_min, range_max)
    full_turn = abs(n * angle_increment) >= 2 * np.pi - 1.5 * abs(angle_increment)
    legs, bodies = [], []
    for i0, i1 in segment_scan(r, valid, angle_increment, params, full_turn):
        ids = np.arange(i0, i1 + 1) if i1 >= i0 else np.r_[np.arange(i0, n), np.arange(0, i1 + 1)]
        if len(ids) < params.min_points:
            continue
        px, py, pr = x[ids], y[ids], r[ids]
        mean_r = float(pr.mean())
        if not params.min_range <= mean_r <= params.max_range:
            continue
        width = float(np.hypot(px[-1] - px[0], py[-1] - py[0]))
        # beams cut a leg narrower than it is: add one beam footprint
        width += mean_r * abs(angle_increment)
        before, after = (i0 - 1) % n, (i1 + 1) % n
        if not full_turn and (i0 == 0 or i1 == n - 1):
            continue
        near_edge = [(not valid[j]) or (r[j] - mean_r > params.jump) for j in (before, after)]
        far_edge = [valid[j] and (mean_r - r[j] > params.jump) for j in (before, after)]
        if not any(near_edge) or all(far_edge):
            continue
        cx, cy = float(px.mean()), float(py.mean())
        norm = np.hypot(cx, cy)
        if params.leg_width[0] <= width < params.leg_width[1]:
            push = params.leg_radius * 0.7
            legs.append((cx + push * cx / norm, cy + push * cy / norm, width, i0, i1))
        elif params.body_width[0] <= width <= params.body_width[1]:
            push = params.leg_radius
            bodies.append((cx + push * cx / norm, cy + push * cy / norm, width, i0, i1))
    out = []
    used: set[int] = set()
    if len(legs) > 1:
        pts = np.array([[lg[0], lg[1]] for lg in legs])
        dist = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
        iu, ju = np.triu_indices(len(legs), 1)
        order = np.argsort(dist[iu, ju])
        for k in order:
            i, j = int(iu[k]), int(ju[k])
            if dist[i, j] > params.pair_distance:
                break
            if i in used or j in used:
                continue
            used.update((i, j))
            a, b = legs[i], legs[j]
            out.append(
                LidarDetection(
                    0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), "legs", 0.9, float(dist[i, j]) + a[2], a[3], b[4]
                )
            )
    for k, lg in enumerate(legs):
        if k not in used:
            out.append(LidarDetection(lg[0], lg[1], "leg", 0.5, lg[2], lg[3], lg[4]))
    for b in bodies:
        out.append(LidarDetection(b[0], b[1], "body", 0.7, b[2], b[3], b[4]))
    return out
