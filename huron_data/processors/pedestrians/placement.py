"""Placing camera boxes on the ground plane of base_link.

A box's bearing comes from the camera model (equirectangular column, or the
equidistant fisheye model) and the camera's extrinsics; its range from, in order:

1. ``lidar_cluster``: the nearest LiDAR person candidate whose bearing (seen from the
   camera) lies inside the box's bearing span;
2. ``lidar_beams``: the LiDAR returns inside the span: the median of those within
   0.3 m of their 10th percentile (the person is the foreground);
3. ``ground``: the box's bottom edge (the feet) intersected with the floor, from the
   camera's height (0.35 m for the spherical camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from huron_data.errors import ProcessingError
from huron_data.format.reader import Dataset
from huron_data.geometry import wrap_angle
from huron_data.processors.pedestrians.detectors import Box


@dataclass
class CameraGeometry:
    """Pixel -> ray in base_link for one camera of one episode."""

    name: str
    model: str
    width: int
    height: int
    T_base_cam: np.ndarray
    fx: float = 0.0
    cx: float = 0.0
    cy: float = 0.0

    @classmethod
    def from_dataset(cls, ds: Dataset, episode: str, camera: str) -> CameraGeometry:
        m = ds.camera_model(episode, camera)
        if not m.frame_id:
            raise ProcessingError(
                f"episode {episode!r}: camera {camera!r} has no frame_id; re-convert with a profile that names it"
            )
        T = ds.transform(episode, "base_link", m.frame_id)
        if m.model == "equirectangular":
            return cls(camera, m.model, m.width, m.height, T)
        if m.model == "equidistant":
            fx = m.fx if m.fx is not None else float(m.extra.get("f", 0.0))
            if m.cx is None or m.cy is None:
                raise ProcessingError(f"episode {episode!r}: fisheye camera {camera!r} has no cx/cy in its model")
            return cls(camera, m.model, m.width, m.height, T, float(fx), float(m.cx), float(m.cy))
        raise ProcessingError(
            f"episode {episode!r}: camera {camera!r} has model {m.model!r}; "
            "pedestrians supports equirectangular and equidistant cameras"
        )

    @property
    def origin(self) -> np.ndarray:
        return self.T_base_cam[:3, 3]

    def rays(self, u: ArrayLike, v: ArrayLike) -> np.ndarray:
        """Unit rays [N, 3] in base_link through pixels (u, v)."""
        u, v = np.atleast_1d(np.asarray(u, float)), np.atleast_1d(np.asarray(v, float))
        if self.model == "equirectangular":
            phi = (self.width / 2.0 - u) * 2.0 * np.pi / self.width
            el = (self.height / 2.0 - v) * np.pi / self.height
            d = np.stack([np.cos(el) * np.cos(phi), np.cos(el) * np.sin(phi), np.sin(el)], axis=-1)
        else:
            dx, dy = u - self.cx, v - self.cy
            theta = np.hypot(dx, dy) / self.fx
            psi = np.arctan2(dy, dx)
            d = np.stack([np.sin(theta) * np.cos(psi), np.sin(theta) * np.sin(psi), np.cos(theta)], axis=-1)
        return d @ self.T_base_cam[:3, :3].T

    def bearing(self, u: ArrayLike, v: ArrayLike | None = None) -> np.ndarray:
        """Bearing in base_link (from the camera origin) of pixel column(s) ``u`` (at row ``v``, default the centre)."""
        v = self.height / 2.0 if v is None else v
        r = self.rays(u, np.broadcast_to(v, np.shape(u)) if np.ndim(u) else v)
        return np.arctan2(r[:, 1], r[:, 0])

    def column_bearings(self) -> np.ndarray:
        """Bearing in base_link of every pixel column's centre at the middle row (cached)."""
        cached = self.__dict__.get("_column_bearings")
        if cached is None:
            cached = self.bearing(np.arange(self.width) + 0.5)
            self.__dict__["_column_bearings"] = cached
        return cached

    def ground_point(self, u: float, v: float) -> np.ndarray | None:
        """Where the ray through (u, v) meets the floor z = 0 (base_link xy), or None above the horizon."""
        r = self.rays(u, v)[0]
        if r[2] > -1e-3:
            return None
        s = -self.origin[2] / r[2]
        p = self.origin + s * r
        return p[:2]


def box_span(geom: CameraGeometry, u0: float, v0: float, u1: float, v1: float) -> tuple[float, float, float]:
    """(bearing of the centre, half-width of the span) in base_link, and the row of the box middle."""
    vm = 0.5 * (v0 + v1)
    b = geom.bearing(np.array([u0, 0.5 * (u0 + u1), u1]), vm)
    half = 0.5 * abs(float(wrap_angle(b[0] - b[2])))
    return float(b[1]), half, vm


def place_box(
    geom: CameraGeometry,
    box: Box,
    lidar_xy: np.ndarray | None,
    beams_xy: np.ndarray | None,
    margin: float = np.radians(2.0),
) -> tuple[np.ndarray | None, str, float, float | None, int]:
    """(x, y) in base_link, range source, bearing, horizontal range from the camera, and the lidar candidate used."""
    bc, half, _ = box_span(geom, box.u0, box.v0, box.u1, box.v1)
    o = geom.origin[:2]
    if lidar_xy is not None and len(lidar_xy):
        rel = lidar_xy - o
        bb = np.arctan2(rel[:, 1], rel[:, 0])
        inside = np.abs(wrap_angle(bb - bc)) <= half + margin
        if inside.any():
            d = np.hypot(rel[:, 0], rel[:, 1])
            j = int(np.flatnonzero(inside)[np.argmin(d[inside])])
            return lidar_xy[j], "lidar_cluster", bc, float(d[j]), j
    if beams_xy is not None and len(beams_xy):
        rel = beams_xy - o
        bb = np.arctan2(rel[:, 1], rel[:, 0])
        inside = np.abs(wrap_angle(bb - bc)) <= 0.5 * half
        if inside.sum() >= 2:
            d = np.sort(np.hypot(rel[inside, 0], rel[inside, 1]))
            d10 = d[int(0.1 * (len(d) - 1))]
            rng = float(np.median(d[d <= d10 + 0.3]))
            g = geom.ground_point(0.5 * (box.u0 + box.u1), box.v1)
            g_rng = float(np.hypot(*(g - o))) if g is not None else None
            if g_rng is None or rng < 2.0 * g_rng + 1.0:
                return o + rng * np.array([np.cos(bc), np.sin(bc)]), "lidar_beams", bc, rng, -1
    g = geom.ground_point(0.5 * (box.u0 + box.u1), box.v1)
    if g is None:
        return None, "none", bc, None, -1
    rng = float(np.hypot(*(g - o)))
    return o + rng * np.array([np.cos(bc), np.sin(bc)]), "ground", bc, rng, -1


PERSON_HALF_WIDTH_M = 0.4  # half the width of a walking person (arms, stride), with room for 50 ms of motion


def gate_regions(
    geom: CameraGeometry, lidar_xy: np.ndarray | None, max_range: float, margin: float = np.radians(3.0)
) -> list[tuple[float, float]]:
    """Image column intervals where the LiDAR person candidates within ``max_range`` of the camera appear.

    ``[]`` when there is none (the camera detector need not run); for a camera that is not an
    equirectangular panorama, the whole width as soon as one candidate is in range.
    """
    if lidar_xy is None or not len(lidar_xy):
        return []
    rel = np.asarray(lidar_xy, float) - geom.origin[:2]
    d = np.hypot(rel[:, 0], rel[:, 1])
    near = d <= max_range
    if not near.any():
        return []
    if geom.model != "equirectangular":
        return [(0.0, float(geom.width))]
    cols = geom.column_bearings()
    px_per_rad = geom.width / (2.0 * np.pi)
    out = []
    for b, dist in zip(np.arctan2(rel[near, 1], rel[near, 0]), d[near]):
        u = float(np.argmin(np.abs(wrap_angle(cols - b)))) + 0.5
        half = (np.arctan2(PERSON_HALF_WIDTH_M, max(dist, 1e-3)) + margin) * px_per_rad
        out.append((u - half, u + half))
    return out
