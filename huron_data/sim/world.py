"""The synthetic HuRoN-like world: floor plan (wall segments), AR tags and the route loop.

The world is fixed (no seed): every synthetic episode ("day") runs in the same
building with the same tags, as HuRoN's long-term anchors were. Frames follow
REP-103: world x east, y north, z up, metres.

Layout: a rectangular loop of 3 m wide corridors around an inner block, with a
16 m x 11 m hall (two pillars) opening off the south corridor. The route is the
corridor centre line, driven counter-clockwise (1.5 m from the outer walls), and
12 tags hang on the corridor walls about 10 m apart along it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from huron_data.geometry import matrix_to_quat, se3_from_pose
from huron_data.processors.tags.families import check_tag_id, family_name, marker_cells

WALL_HEIGHT = 2.5
TAG_SIZE = 0.2  # edge of the black square [m]
DEFAULT_TAG_FAMILY = "apriltag_36h11"
TAG_QUIET_ZONE_CELLS = 1  # white paper around the black square, in cells of the tag's pattern
TAG_HEIGHT = 0.4  # centre of the tag above the floor
TAG_SPACING = 10.0

_OUTER = [(0, 0), (14, 0), (14, -8), (30, -8), (30, 0), (44, 0), (44, 24), (0, 24)]
_INNER = [(3, 3), (41, 3), (41, 21), (3, 21)]
_PILLARS = [(18.0, -4.5), (26.0, -4.5)]
_PILLAR_HALF = 0.3
_ROUTE = [(1.5, 1.5), (42.5, 1.5), (42.5, 22.5), (1.5, 22.5)]
_PANEL = 6.0  # walls are split into panels of at most this length, each with its own colour


@dataclass(frozen=True)
class Tag:
    """A fiducial tag on a wall: ``T_world_tag`` has z out of the wall, y up, x to the viewer's right.

    ``family`` is a tag family of :mod:`huron_data.processors.tags.families` (canonical name);
    ``size`` the edge of the black square. The printed tag has a white quiet zone of
    :data:`TAG_QUIET_ZONE_CELLS` cells around the black square (:attr:`quiet_zone`, metres).
    """

    tag_id: int
    T_world_tag: np.ndarray
    wall: int  # index of the wall segment it is fixed on
    size: float = TAG_SIZE
    family: str = DEFAULT_TAG_FAMILY

    @property
    def position(self) -> np.ndarray:
        return self.T_world_tag[:3, 3]

    @property
    def quat(self) -> np.ndarray:
        return matrix_to_quat(self.T_world_tag[:3, :3])

    def pattern(self) -> np.ndarray:
        """The tag's cells ``[n + 2, n + 2]`` (1 = white, 0 = black), row 0 at the top: the family's
        marker of ``tag_id`` with its one-cell black border (the quiet zone not included)."""
        return marker_cells(self.family, self.tag_id)

    @property
    def cell(self) -> float:
        """Edge of one cell of the pattern [m]."""
        return self.size / self.pattern().shape[0]

    @property
    def quiet_zone(self) -> float:
        """Width of the white margin around the black square [m]."""
        return TAG_QUIET_ZONE_CELLS * self.cell

    def corners(self) -> np.ndarray:
        """The black square's corners in the world frame [4, 3]: top-left, top-right, bottom-right,
        bottom-left seen from the front (tag frame (-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0),
        (-s/2, -s/2, 0)), the order ``cv2.aruco`` reports them in."""
        h = self.size / 2.0
        local = np.array([[-h, h, 0.0, 1.0], [h, h, 0.0, 1.0], [h, -h, 0.0, 1.0], [-h, -h, 0.0, 1.0]])
        return (self.T_world_tag @ local.T).T[:, :3]


@dataclass(frozen=True)
class World:
    """Walls ``[W, 2, 2]`` (segments a->b), per-wall colours (BGR, 0..1), tags and the closed route."""

    walls: np.ndarray
    wall_colors: np.ndarray
    tags: tuple[Tag, ...]
    route: np.ndarray  # [R, 2] vertices of the closed loop, counter-clockwise
    wall_height: float = WALL_HEIGHT
    hall: tuple[float, float, float, float] = (14.0, -8.0, 30.0, 3.0)  # xmin, ymin, xmax, ymax
    extra: dict = field(default_factory=dict)

    @property
    def tag_family(self) -> str:
        """The family of the world's tags (:data:`DEFAULT_TAG_FAMILY` for a world without tags)."""
        return self.tags[0].family if self.tags else DEFAULT_TAG_FAMILY

    @property
    def route_length(self) -> float:
        return float(route_cumlen(self.route)[-1])

    def route_point(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Point(s) [..., 2] and heading(s) at arc length ``s`` (wrapped) along the route loop."""
        return route_point(self.route, s)

    def route_project(self, p: ArrayLike) -> float:
        """Arc length of the route point nearest to ``p``."""
        return route_project(self.route, p)

    def to_json(self) -> dict[str, Any]:
        return {
            "frame": "world (REP-103: x east, y north, z up; metres)",
            "wall_height": self.wall_height,
            "walls": self.walls.round(4).tolist(),
            "wall_colors_bgr": self.wall_colors.round(4).tolist(),
            "route": {
                "vertices": self.route.tolist(),
                "closed": True,
                "direction": "counter-clockwise",
                "length_m": round(self.route_length, 4),
            },
            "hall": list(self.hall),
            "tags": [
                {
                    "tag_id": t.tag_id,
                    "size": t.size,
                    "wall": t.wall,
                    "position": t.position.round(6).tolist(),
                    "quat_xyzw": t.quat.round(9).tolist(),
                    "T_world_tag": t.T_world_tag.round(9).tolist(),
                    "family": t.family,
                    "quiet_zone": round(t.quiet_zone, 6),
                    "pattern": t.pattern().tolist(),
                }
                for t in self.tags
            ],
            "tag_family": self.tag_family,
            "tag_convention": "ar_track_alvar: tag z out of the wall surface, y up, x to the right seen from the front",
        }

    def save_json(self, path: str | Path) -> None:
        """Write the world as JSON (one atomic replace: a reader never sees half of it)."""
        from huron_data.format.io import write_bytes_atomic

        write_bytes_atomic(Path(path), json.dumps(self.to_json(), indent=1).encode())


def _polygon_walls(points: Sequence[tuple[float, float]]) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    out: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
    n = len(points)
    for i in range(n):
        a, b = np.asarray(points[i], float), np.asarray(points[(i + 1) % n], float)
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / _PANEL)))
        for j in range(k):
            out.append((tuple(a + (b - a) * j / k), tuple(a + (b - a) * (j + 1) / k)))
    return out


def cast_rays(
    origin: ArrayLike, dirs: ArrayLike, walls: np.ndarray, max_range: float = np.inf
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2D ray casting from ``origin`` [2] along unit ``dirs`` [R, 2] against segments [W, 2, 2].

    Returns (distance [R], wall index [R] (-1 for no hit), position along the wall [R] in metres
    from its start). Misses give ``inf``.
    """
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    a = walls[:, 0, :]
    e = walls[:, 1, :] - a
    ao = a - o  # [W, 2]
    den = d[:, 0:1] * e[None, :, 1] - d[:, 1:2] * e[None, :, 0]  # cross(d, e) [R, W]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) * inv
        s = (ao[None, :, 0] * d[:, 1:2] - ao[None, :, 1] * d[:, 0:1]) * inv
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (s >= 0.0) & (s <= 1.0) & (t <= max_range)
    t = np.where(ok, t, np.inf)
    idx = np.argmin(t, axis=1)
    dist = t[np.arange(len(d)), idx]
    hit = np.isfinite(dist)
    along = s[np.arange(len(d)), idx] * np.linalg.norm(e[idx], axis=1)
    return dist, np.where(hit, idx, -1), np.where(hit, along, np.nan)


def cast_fan(origin: ArrayLike, angles: ArrayLike, walls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``cast_rays`` for a fan of rays at evenly spaced ``angles`` [R] (radians, a slice of a full turn).

    ``angles[k] = angles[0] + k * step`` with ``2*pi / |step|`` an integer (a full-turn grid, as the
    LiDAR beams and panorama columns are). Returns exactly what ``cast_rays(origin, [cos, sin](angles),
    walls)`` returns, but tests each ray only against the walls whose angular extent seen from
    ``origin`` contains it (a few per ray instead of all), so it costs a fraction of the brute force.
    Falls back to ``cast_rays`` for any other set of angles.
    """
    a = np.asarray(angles, dtype=np.float64)
    n = len(a)
    o = np.asarray(origin, dtype=np.float64)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    step = float(a[1] - a[0]) if n > 1 else 0.0
    period = 2.0 * np.pi / abs(step) if step != 0.0 else 0.0
    n_turn = int(round(period))
    if (
        n < 2
        or n_turn < n
        or abs(period - n_turn) > 1e-6 * n_turn
        or np.max(np.abs(np.diff(a) - step)) > 1e-9 * max(1.0, abs(step))
    ):
        return cast_rays(o, d, walls)
    wa = walls[:, 0, :]
    e = walls[:, 1, :] - wa
    # angular extent of every wall seen from the origin: the shorter arc between its end points
    rel_a, rel_b = wa - o, walls[:, 1, :] - o
    th_a = np.arctan2(rel_a[:, 1], rel_a[:, 0])
    width = np.arctan2(rel_b[:, 1], rel_b[:, 0]) - th_a
    width = (width + np.pi) % (2.0 * np.pi) - np.pi
    start = np.where(width < 0.0, th_a + width, th_a)
    width = np.abs(width)
    # ray index k (in full-turn units from angles[0], in the direction of the step) of the arc
    if step > 0:
        k0 = ((start - a[0]) % (2.0 * np.pi)) / step
    else:
        k0 = ((a[0] - (start + width)) % (2.0 * np.pi)) / -step
    lo = np.floor(k0).astype(np.int64) - 1  # one ray of margin on each side against round-off
    cnt = np.ceil(width / abs(step)).astype(np.int64) + 4
    cnt = np.minimum(cnt, n_turn)
    total = int(cnt.sum())
    wall_of = np.repeat(np.arange(len(walls)), cnt)
    first = np.cumsum(cnt) - cnt
    k = (np.arange(total) - np.repeat(first - lo, cnt)) % n_turn
    sel = k < n
    ray, wall_of = k[sel], wall_of[sel]
    # the same arithmetic as cast_rays, on the candidate (ray, wall) pairs only
    ao = wa - o
    per_wall = np.stack([e[:, 0], e[:, 1], ao[:, 0], ao[:, 1], ao[:, 0] * e[:, 1] - ao[:, 1] * e[:, 0]], axis=1)
    ex, ey, aox, aoy, t_num = per_wall[wall_of].T
    dx, dy = d[ray].T
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = t_num * inv
        s = (aox * dy - aoy * dx) * inv
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (s >= 0.0) & (s <= 1.0)
    ray, wall_of, t, s = ray[ok], wall_of[ok], t[ok], s[ok]
    dist = np.full(n, np.inf)
    np.minimum.at(dist, ray, t)
    best = t == dist[ray]  # ties: the lowest wall index wins, as argmin does
    idx = np.full(n, len(walls), dtype=np.int64)
    np.minimum.at(idx, ray[best], wall_of[best])
    hit = idx < len(walls)
    along = np.full(n, np.nan)
    pick = best & (wall_of == idx[ray])
    along[ray[pick]] = s[pick] * np.linalg.norm(e[wall_of[pick]], axis=1)
    return dist, np.where(hit, idx, -1), np.where(hit, along, np.nan)


def segment_distance(p: ArrayLike, walls: np.ndarray) -> np.ndarray:
    """Distance from point ``p`` [2] to each segment [W, 2, 2]."""
    a = walls[:, 0, :]
    e = walls[:, 1, :] - a
    t = np.clip(np.einsum("wi,wi->w", np.asarray(p) - a, e) / np.einsum("wi,wi->w", e, e), 0.0, 1.0)
    closest = a + t[:, None] * e
    return np.linalg.norm(closest - np.asarray(p), axis=1)


def line_of_sight(p: ArrayLike, q: ArrayLike, walls: np.ndarray, tolerance: float = 0.02) -> bool:
    """True when the segment p->q crosses no wall (ending within ``tolerance`` of a wall is allowed)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    dist = float(np.linalg.norm(q - p))
    if dist < 1e-9:
        return True
    hit, _, _ = cast_rays(p, ((q - p) / dist)[None, :], walls)
    return bool(hit[0] >= dist - tolerance)


def route_cumlen(route: np.ndarray) -> np.ndarray:
    closed = np.vstack([route, route[:1]])
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])


def route_point(route: np.ndarray, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    cum = route_cumlen(route)
    closed = np.vstack([route, route[:1]])
    s = np.mod(np.asarray(s, dtype=float), cum[-1])
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(route) - 1)
    seg = closed[i + 1] - closed[i]
    seglen = np.linalg.norm(seg, axis=-1)
    w = (s - cum[i]) / seglen
    p = closed[i] + w[..., None] * seg
    heading = np.arctan2(seg[..., 1], seg[..., 0])
    return p, heading


def route_project(route: np.ndarray, p: ArrayLike) -> float:
    cum = route_cumlen(route)
    closed = np.vstack([route, route[:1]])
    a, b = closed[:-1], closed[1:]
    e = b - a
    t = np.clip(np.einsum("ri,ri->r", np.asarray(p) - a, e) / np.einsum("ri,ri->r", e, e), 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * e - np.asarray(p), axis=1)
    i = int(np.argmin(d))
    return float(cum[i] + t[i] * np.linalg.norm(e[i]))


def _tag_transform(hit_xy: np.ndarray, normal_xy: np.ndarray) -> np.ndarray:
    z = np.array([normal_xy[0], normal_xy[1], 0.0])
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    r = np.stack([x, y, z], axis=1)
    pos = np.array([hit_xy[0] + 0.002 * normal_xy[0], hit_xy[1] + 0.002 * normal_xy[1], TAG_HEIGHT])
    return se3_from_pose(pos, matrix_to_quat(r))


def default_world(tag_family: str = DEFAULT_TAG_FAMILY) -> World:
    """The fixed synthetic building (identical in every episode) with tags of family ``tag_family``.

    The family's name is canonicalised (``tag36h11`` is ``apriltag_36h11``); an unknown family, or one
    without the world's tag ids, is a :class:`~huron_data.processors.tags.families.TagFamilyError`.
    """
    return _default_world(family_name(tag_family))


@lru_cache(maxsize=4)
def _default_world(tag_family: str) -> World:
    segs = _polygon_walls(_OUTER) + _polygon_walls(_INNER)
    for cx, cy in _PILLARS:
        h = _PILLAR_HALF
        segs += _polygon_walls([(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)])
    walls = np.asarray(segs, dtype=np.float64)
    rng = np.random.default_rng(7)
    palette = np.array(
        [
            [0.80, 0.82, 0.84],
            [0.62, 0.72, 0.80],
            [0.55, 0.66, 0.58],
            [0.78, 0.74, 0.60],
            [0.70, 0.70, 0.70],
            [0.50, 0.58, 0.72],
            [0.84, 0.80, 0.72],
        ]
    )
    colors = palette[rng.integers(0, len(palette), len(walls))] * rng.uniform(0.85, 1.05, (len(walls), 1))
    route = np.asarray(_ROUTE, dtype=np.float64)
    length = float(route_cumlen(route)[-1])
    n_tags = int(round(length / TAG_SPACING))
    tags = []
    for k in range(n_tags):
        s = (k + 0.5) * length / n_tags
        p, heading = route_point(route, s)
        left = np.array([-np.sin(heading), np.cos(heading)])
        sides = [left, -left] if k % 2 == 0 else [-left, left]
        for side in sides:
            dist, widx, _ = cast_rays(p, side[None, :], walls)
            if dist[0] < 2.5:
                hit = p + side * dist[0]
                tag_id = check_tag_id(tag_family, k)
                tags.append(
                    Tag(tag_id=tag_id, T_world_tag=_tag_transform(hit, -side), wall=int(widx[0]), family=tag_family)
                )
                break
    return World(walls=walls, wall_colors=np.clip(colors, 0, 1), tags=tuple(tags), route=route)
