"""Placing camera boxes on the ground plane of base_link.

A box's bearing comes from the camera model (:mod:`huron_data.cameras`: the dual-fisheye lenses,
an equirectangular column or the equidistant fisheye) through the rays of a :class:`CameraBox`
(for a dual-fisheye camera the rays of the perspective view the box was found in, so a person at
the seam between the lenses has one bearing) and the camera's extrinsics; its range from, in order:

1. ``lidar_cluster``: the nearest LiDAR person candidate whose bearing (seen from the
   camera) lies inside the box's bearing span;
2. ``lidar_beams``: the LiDAR returns inside the span: the median of those within
   0.3 m of their 10th percentile (the person is the foreground);
3. ``ground``: the ray through the box's bottom edge (the feet) intersected with the floor,
   from the camera's height in the extrinsics (0.35 m for the THETA S of the huron profile).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from huron_data.cameras.models import CameraModel, CameraModelError, DualFisheye, Equirectangular
from huron_data.errors import ProcessingError
from huron_data.format.reader import Dataset
from huron_data.geometry import wrap_angle
from huron_data.processors.pedestrians.detectors import Box
from huron_data.processors.pedestrians.views import (
    PERSON_HALF_WIDTH_M,
    CameraBox,
    ViewPlan,
    gated_views,
    min_view_fov_deg,
)


@dataclass
class CameraGeometry:
    """Pixel -> ray in base_link for one camera of one episode (its model at the stored image size)."""

    name: str
    model: CameraModel
    T_base_cam: np.ndarray

    @classmethod
    def from_dataset(cls, ds: Dataset, episode: str, camera: str) -> CameraGeometry:
        m = ds.camera_model(episode, camera)
        if not m.frame_id:
            raise ProcessingError(
                f"episode {episode!r}: camera {camera!r} has no frame_id; re-convert with a profile that names it"
            )
        try:
            model = m.geometry()
        except CameraModelError as err:
            raise ProcessingError(
                f"episode {episode!r}: camera {camera!r} (model {m.model!r}) cannot be used: {err}; "
                "re-convert with a profile that declares it (docs/CAMERAS.md)"
            ) from err
        T = ds.transform(episode, "base_link", m.frame_id)
        return cls(camera, model, T)

    @property
    def kind(self) -> str:
        return self.model.name

    @property
    def width(self) -> int:
        return self.model.width

    @property
    def height(self) -> int:
        return self.model.height

    @property
    def uses_views(self) -> bool:
        """Whether the detector runs on perspective views of this camera (a dual-fisheye image)."""
        return isinstance(self.model, DualFisheye)

    @property
    def origin(self) -> np.ndarray:
        return self.T_base_cam[:3, 3]

    @property
    def height_above_floor(self) -> float:
        return float(self.origin[2])

    def to_base(self, rays_cam: ArrayLike) -> np.ndarray:
        """Directions in the camera frame as directions in base_link."""
        return np.asarray(rays_cam, dtype=float) @ self.T_base_cam[:3, :3].T

    def to_camera_xy(self, xy_base: np.ndarray) -> np.ndarray:
        """Floor points [N, 2] of base_link in the camera frame's horizontal axes (for a level camera)."""
        R = self.T_base_cam[:3, :3]
        rel = np.zeros((len(xy_base), 3))
        rel[:, :2] = np.asarray(xy_base, float) - self.origin[:2]
        return (rel @ R)[:, :2]

    def rays(self, u: ArrayLike, v: ArrayLike) -> np.ndarray:
        """Unit rays [N, 3] in base_link through pixels (u, v)."""
        u, v = np.atleast_1d(np.asarray(u, float)), np.atleast_1d(np.asarray(v, float))
        d, _ = self.model.rays(u, v)
        return self.to_base(d)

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

    def ray_ground(self, ray_base: np.ndarray) -> np.ndarray | None:
        """Where a base_link ray from the camera meets the floor z = 0 (base_link xy), or None above the horizon."""
        if ray_base[2] > -1e-3:
            return None
        s = -self.origin[2] / ray_base[2]
        return (self.origin + s * ray_base)[:2]

    def ground_point(self, u: float, v: float) -> np.ndarray | None:
        """Where the ray through (u, v) meets the floor z = 0 (base_link xy), or None above the horizon."""
        return self.ray_ground(self.rays(u, v)[0])

    def camera_box(self, box: Box) -> CameraBox:
        """A box found in the camera's own image, with its rays (centre, sides at mid-height, feet)."""
        um, vm = 0.5 * (box.u0 + box.u1), 0.5 * (box.v0 + box.v1)
        d, _ = self.model.rays(np.array([um, box.u0, box.u1, um]), np.array([vm, vm, vm, box.v1]))
        return CameraBox(box, d[0], d[1], d[2], d[3])


def box_span(geom: CameraGeometry, cb: CameraBox) -> tuple[float, float]:
    """(bearing of the centre, half-width of the bearing span) in base_link of a camera box."""
    c, left, right = geom.to_base(np.stack([cb.centre, cb.left, cb.right]))
    b = np.arctan2([c[1], left[1], right[1]], [c[0], left[0], right[0]])
    half = 0.5 * abs(float(wrap_angle(b[1] - b[2])))
    return float(b[0]), half


def place_box(
    geom: CameraGeometry,
    cb: CameraBox,
    lidar_xy: np.ndarray | None,
    beams_xy: np.ndarray | None,
    margin: float = np.radians(2.0),
) -> tuple[np.ndarray | None, str, float, float | None, int]:
    """(x, y) in base_link, range source, bearing, horizontal range from the camera, and the lidar candidate used."""
    bc, half = box_span(geom, cb)
    o = geom.origin[:2]
    foot = geom.ray_ground(geom.to_base(cb.foot))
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
            g_rng = float(np.hypot(*(foot - o))) if foot is not None else None
            if g_rng is None or rng < 2.0 * g_rng + 1.0:
                return o + rng * np.array([np.cos(bc), np.sin(bc)]), "lidar_beams", bc, rng, -1
    if foot is None:
        return None, "none", bc, None, -1
    rng = float(np.hypot(*(foot - o)))
    return o + rng * np.array([np.cos(bc), np.sin(bc)]), "ground", bc, rng, -1


def gate_regions(
    geom: CameraGeometry, lidar_xy: np.ndarray | None, max_range: float, margin: float = np.radians(3.0)
) -> list[tuple[float, float]]:
    """Image column intervals where the LiDAR person candidates within ``max_range`` of the camera appear.

    ``[]`` when there is none (the camera detector need not run); for a camera that is not an
    equirectangular panorama, the whole width as soon as one candidate is in range.
    """
    near = _near_candidates(geom, lidar_xy, max_range)
    if near is None:
        return []
    rel, d = near
    if not isinstance(geom.model, Equirectangular):
        return [(0.0, float(geom.width))]
    cols = geom.column_bearings()
    px_per_rad = geom.width / (2.0 * np.pi)
    out = []
    for b, dist in zip(np.arctan2(rel[:, 1], rel[:, 0]), d):
        u = float(np.argmin(np.abs(wrap_angle(cols - b)))) + 0.5
        half = (np.arctan2(PERSON_HALF_WIDTH_M, max(dist, 1e-3)) + margin) * px_per_rad
        out.append((u - half, u + half))
    return out


def _near_candidates(
    geom: CameraGeometry, lidar_xy: np.ndarray | None, max_range: float
) -> tuple[np.ndarray, np.ndarray] | None:
    if lidar_xy is None or not len(lidar_xy):
        return None
    rel = np.asarray(lidar_xy, float) - geom.origin[:2]
    d = np.hypot(rel[:, 0], rel[:, 1])
    near = d <= max_range
    if not near.any():
        return None
    return rel[near], d[near]


def gate_views(geom: CameraGeometry, lidar_xy: np.ndarray | None, max_range: float) -> ViewPlan:
    """Perspective views (camera frame) on the LiDAR person candidates within ``max_range`` of the camera
    (a dual-fisheye camera's LiDAR gate); ``[]`` when there is none."""
    if lidar_xy is None or not len(lidar_xy):
        return ViewPlan((), ())
    pts = np.asarray(lidar_xy, float)
    d = np.hypot(*(pts - geom.origin[:2]).T)
    near = d <= max_range
    if not near.any():
        return ViewPlan((), ())
    return gated_views(geom.to_camera_xy(pts[near]), geom.height_above_floor, min_fov_deg=min_view_fov_deg(geom.model))
