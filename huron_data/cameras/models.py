"""Camera models: pixel <-> ray for every camera a profile can declare, at any image size.

Pixel coordinates are continuous, ``u`` right and ``v`` down, with the pixel of index ``i``
spanning ``[i, i + 1)`` (its centre at ``i + 0.5``); OpenCV's maps use the centre-at-integer
convention, so :mod:`.reproject` subtracts one half when it builds them.

Rays are unit vectors in the camera's frame (``frame_id``):

* :class:`Equirectangular` and :class:`DualFisheye` use the axes of REP-103 (x forward, y left,
  z up), as ``theta_link`` of the huron profile;
* :class:`Equidistant` (the 170 degree fisheye, ``r = f * theta``) and :class:`Pinhole` use the
  optical axes (z forward, x right, y down), as ``fisheye_optical``.

:class:`DualFisheye` is the raw image of a two-lens 360 degree camera such as the RICOH THETA S:
two circular lens images side by side. Each :class:`Lens` is declared in fractions of the image
(centre, radius across and down) so one declaration serves the recorded image and every
training-size copy of it; its rotation says where it looks (``yaw_deg`` 0: along +x, 180:
along -x), image up is +z of the camera frame. A ray is seen by every lens whose field of
view holds it; :meth:`DualFisheye.project` picks the lens that sees it nearest its axis, so a
person standing across the seam between the lenses gets one pixel, one bearing. Occlusion
polygons (the robot's body in the back lens) are part of the validity mask.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

PROJECTIONS = ("equidistant", "equisolid", "stereographic")
MODELS = ("dual_fisheye", "equirectangular", "equidistant", "pinhole")


def _rot(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (degrees), as REP-103 rpy."""
    y, p, r = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    cz, sz, cy, sy, cx, sx = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ ry @ rx


def _uv(u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    ua, va = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    return ua, va


class CameraModel(ABC):
    """Pixel <-> unit ray of one camera at one image size (``width`` x ``height``)."""

    name: ClassVar[str]
    width: int
    height: int

    @abstractmethod
    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Unit rays ``[..., 3]`` in the camera frame through pixels (u, v), and whether each pixel sees."""

    @abstractmethod
    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (u, v) of directions ``[..., 3]`` (any length) in the camera frame, and whether each is seen."""

    @abstractmethod
    def resized(self, width: int, height: int) -> CameraModel:
        """The same camera for an image of ``width`` x ``height`` (a training-size copy)."""

    def valid_mask(self) -> np.ndarray:
        """Bool ``[height, width]``: the pixels that see the scene (pixel centres)."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        return self.rays(u, v)[1]

    @property
    def forward_axis(self) -> np.ndarray:
        """The camera frame's forward direction (x of REP-103 axes, z of optical axes)."""
        return np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class Equirectangular(CameraModel):
    """A stitched panorama: column ``u`` looks at bearing ``(W/2 - u) * 2*pi/W`` (CCW from +x), row ``v``
    at elevation ``(H/2 - v) * pi/H``."""

    width: int
    height: int
    name: ClassVar[str] = "equirectangular"

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        ua, va = _uv(u, v)
        phi = (self.width / 2.0 - ua) * 2.0 * np.pi / self.width
        el = (self.height / 2.0 - va) * np.pi / self.height
        d = np.stack([np.cos(el) * np.cos(phi), np.cos(el) * np.sin(phi), np.sin(el)], axis=-1)
        return d, (va >= 0) & (va <= self.height)

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(rays, dtype=np.float64)
        phi = np.arctan2(d[..., 1], d[..., 0])
        el = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
        u = (self.width / 2.0 - phi * self.width / (2.0 * np.pi)) % self.width
        v = self.height / 2.0 - el * self.height / np.pi
        return u, v, np.ones(u.shape, dtype=bool)

    def resized(self, width: int, height: int) -> Equirectangular:
        return Equirectangular(int(width), int(height))


@dataclass(frozen=True)
class _Intrinsic(CameraModel):
    """Shared fields of the models with intrinsics in pixels (scaled with the image).

    ``cx``/``cy`` are in this module's convention (pixel ``i`` spans ``[i, i + 1)``): a ROS or OpenCV
    camera matrix has them half a pixel less. ``D`` are the distortion coefficients of ``distortion``
    (the ROS ``CameraInfo`` names): ``plumb_bob`` (k1 k2 p1 p2 k3) or ``rational_polynomial`` (k1 k2 p1
    p2 k3 k4 k5 k6) on a :class:`Pinhole`, ``equidistant`` (k1 k2 k3 k4, OpenCV's fisheye model) on an
    :class:`Equidistant`; none when ``D`` is empty or all zero.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    D: tuple[float, ...] = field(default=(), kw_only=True)

    def resized(self, width: int, height: int) -> CameraModel:
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=self.cx * sx,
            cy=self.cy * sy,
        )

    @property
    def forward_axis(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0])

    @property
    def distorted(self) -> bool:
        return any(abs(float(x)) > 0.0 for x in self.D)

    def camera_matrix(self) -> np.ndarray:
        """K in OpenCV's convention (pixel centres at integers), as ``cv2`` functions take it."""
        return np.array([[self.fx, 0.0, self.cx - 0.5], [0.0, self.fy, self.cy - 0.5], [0.0, 0.0, 1.0]])

    def _cv_points(self, ua: np.ndarray, va: np.ndarray) -> np.ndarray:
        return np.stack([ua.reshape(-1) - 0.5, va.reshape(-1) - 0.5], axis=-1).reshape(-1, 1, 2)


@dataclass(frozen=True)
class Equidistant(_Intrinsic):
    """A fisheye, ``r = f * theta_d`` (optical axes; ``theta`` from +z), seeing up to ``fov_deg / 2`` off axis.

    With ``D = (k1, k2, k3, k4)`` the angle is distorted as in OpenCV's fisheye model,
    ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``; without, ``theta_d = theta``.
    """

    fov_deg: float = 180.0
    name: ClassVar[str] = "equidistant"

    def _theta_d(self, theta: np.ndarray) -> np.ndarray:
        if not self.distorted:
            return theta
        k = [float(x) for x in (*self.D, 0.0, 0.0, 0.0, 0.0)[:4]]
        t2 = theta * theta
        return theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))

    def _theta(self, theta_d: np.ndarray) -> np.ndarray:
        """The undistorted angle of ``theta_d`` (Newton's method on :meth:`_theta_d`)."""
        if not self.distorted:
            return theta_d
        k = [float(x) for x in (*self.D, 0.0, 0.0, 0.0, 0.0)[:4]]
        theta = np.array(theta_d, dtype=np.float64, copy=True)
        for _ in range(20):
            t2 = theta * theta
            f = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - theta_d
            df = 1.0 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
            step = f / np.where(np.abs(df) > 1e-12, df, 1e-12)
            theta -= step
            if np.all(np.abs(step) < 1e-12):
                break
        return theta

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        ua, va = _uv(u, v)
        x, y = (ua - self.cx) / self.fx, (va - self.cy) / self.fy
        theta = self._theta(np.hypot(x, y))
        psi = np.arctan2(y, x)
        d = np.stack([np.sin(theta) * np.cos(psi), np.sin(theta) * np.sin(psi), np.cos(theta)], axis=-1)
        return d, theta <= math.radians(self.fov_deg) / 2.0

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(rays, dtype=np.float64)
        theta = np.arctan2(np.hypot(d[..., 0], d[..., 1]), d[..., 2])
        psi = np.arctan2(d[..., 1], d[..., 0])
        r = self._theta_d(theta)
        u, v = self.cx + self.fx * r * np.cos(psi), self.cy + self.fy * r * np.sin(psi)
        ok = (theta <= math.radians(self.fov_deg) / 2.0) & (u >= 0) & (u <= self.width) & (v >= 0) & (v <= self.height)
        return u, v, ok


@dataclass(frozen=True)
class Pinhole(_Intrinsic):
    """A rectilinear camera (optical axes), with OpenCV's (ROS ``plumb_bob`` / ``rational_polynomial``) lens
    distortion when ``D`` has any non-zero coefficient."""

    name: ClassVar[str] = "pinhole"

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        ua, va = _uv(u, v)
        if self.distorted:
            import cv2

            xy = cv2.undistortPointsIter(
                self._cv_points(ua, va),
                self.camera_matrix(),
                np.asarray(self.D, dtype=np.float64),
                np.eye(3),
                np.eye(3),
                (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10),
            ).reshape(ua.shape + (2,))
            x, y = xy[..., 0], xy[..., 1]
        else:
            x, y = (ua - self.cx) / self.fx, (va - self.cy) / self.fy
        d = np.stack([x, y, np.ones_like(ua)], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d, (ua >= 0) & (ua <= self.width) & (va >= 0) & (va <= self.height)

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(rays, dtype=np.float64)
        z = d[..., 2]
        zs = np.where(z > 1e-9, z, 1e-9)
        x, y = d[..., 0] / zs, d[..., 1] / zs
        if self.distorted:
            k = [float(c) for c in (*self.D, *(0.0,) * 8)[:8]]
            r2 = x * x + y * y
            radial = (1 + r2 * (k[0] + r2 * (k[1] + r2 * k[4]))) / (1 + r2 * (k[5] + r2 * (k[6] + r2 * k[7])))
            x, y = (
                x * radial + 2 * k[2] * x * y + k[3] * (r2 + 2 * x * x),
                y * radial + k[2] * (r2 + 2 * y * y) + 2 * k[3] * x * y,
            )
        u, v = self.cx + self.fx * x, self.cy + self.fy * y
        ok = (z > 1e-9) & (u >= 0) & (u <= self.width) & (v >= 0) & (v <= self.height)
        return u, v, ok


# --------------------------------------------------------------------------- dual fisheye


@dataclass(frozen=True)
class Lens:
    """One lens of a dual-fisheye image, in fractions of the image so it serves any resolution.

    ``cx``, ``cy``: the image circle's centre (fractions of width and height); ``rx``, ``ry``: the
    radius of the circle at ``fov_deg / 2`` off axis, across (fraction of the width) and down
    (fraction of the height); ``projection``: ``equidistant`` (r ~ theta), ``equisolid``
    (r ~ sin(theta / 2)) or ``stereographic`` (r ~ tan(theta / 2)); ``yaw_deg``, ``pitch_deg``,
    ``roll_deg``: the lens frame in the camera frame (its axis is the lens frame's +x, image up its
    +z, image right its -y).
    """

    name: str
    cx: float
    cy: float
    rx: float
    ry: float
    fov_deg: float = 190.0
    projection: str = "equidistant"
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.projection not in PROJECTIONS:
            raise ValueError(
                f"lens {self.name!r}: projection {self.projection!r} is not one of {', '.join(PROJECTIONS)}"
            )
        if not (0.0 < self.fov_deg < 360.0):
            raise ValueError(f"lens {self.name!r}: fov_deg must lie in (0, 360), got {self.fov_deg}")
        if self.rx <= 0 or self.ry <= 0:
            raise ValueError(f"lens {self.name!r}: rx and ry must be positive, got {self.rx}, {self.ry}")

    @property
    def R(self) -> np.ndarray:
        """Rotation of the lens frame in the camera frame."""
        return _rot(self.yaw_deg, self.pitch_deg, self.roll_deg)

    @property
    def half_fov(self) -> float:
        return math.radians(self.fov_deg) / 2.0

    def rho(self, theta: np.ndarray) -> np.ndarray:
        """Radius (1 at the fov circle) of rays ``theta`` off axis."""
        m = self.half_fov
        if self.projection == "equidistant":
            return theta / m
        if self.projection == "equisolid":
            return np.sin(theta / 2.0) / math.sin(m / 2.0)
        return np.tan(np.minimum(theta, np.pi * 0.999) / 2.0) / math.tan(m / 2.0)

    def theta(self, rho: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`rho`."""
        m = self.half_fov
        if self.projection == "equidistant":
            return rho * m
        if self.projection == "equisolid":
            return 2.0 * np.arcsin(np.clip(rho * math.sin(m / 2.0), -1.0, 1.0))
        return 2.0 * np.arctan(rho * math.tan(m / 2.0))

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in LENS_KEYS}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Lens:
        unknown = set(d) - set(LENS_KEYS)
        if unknown:
            raise ValueError(f"lens keys {sorted(unknown)} are not known; a lens has {', '.join(LENS_KEYS)}")
        missing = [k for k in ("name", "cx", "cy", "rx", "ry") if k not in d]
        if missing:
            raise ValueError(f"lens {d.get('name', '?')!r} lacks {', '.join(missing)}")
        return cls(
            name=str(d["name"]),
            **{k: float(d[k]) for k in ("cx", "cy", "rx", "ry")},
            fov_deg=float(d.get("fov_deg", 190.0)),
            projection=str(d.get("projection", "equidistant")),
            **{k: float(d.get(k, 0.0)) for k in ("yaw_deg", "pitch_deg", "roll_deg")},
        )


LENS_KEYS = ("name", "cx", "cy", "rx", "ry", "fov_deg", "projection", "yaw_deg", "pitch_deg", "roll_deg")


@dataclass(frozen=True)
class Occlusion:
    """A polygon (vertices as fractions of width and height) where ``lens`` sees the robot, not the scene."""

    lens: str
    polygon: tuple[tuple[float, float], ...]
    what: str = "robot body"

    def to_json(self) -> dict[str, Any]:
        return {"lens": self.lens, "what": self.what, "polygon": [list(p) for p in self.polygon]}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Occlusion:
        poly = d.get("polygon")
        if not isinstance(poly, Sequence) or len(poly) < 3 or any(len(p) != 2 for p in poly):
            raise ValueError("an occlusion needs a polygon of at least 3 [u, v] vertices (fractions of the image)")
        return cls(
            str(d.get("lens", "")), tuple((float(p[0]), float(p[1])) for p in poly), str(d.get("what", "robot body"))
        )


def _inside_polygon(u: np.ndarray, v: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test (vectorised over points, looped over edges)."""
    inside = np.zeros(u.shape, dtype=bool)
    n = len(poly)
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        crosses = (y0 > v) != (y1 > v)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (v - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (u < xc)
    return inside


@dataclass(frozen=True)
class DualFisheye(CameraModel):
    """Two fisheye lenses in one image (RICOH THETA style); see the module docstring."""

    width: int
    height: int
    lenses: tuple[Lens, ...]
    occlusions: tuple[Occlusion, ...] = ()
    name: ClassVar[str] = "dual_fisheye"
    _Rs: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if not self.lenses:
            raise ValueError("a dual_fisheye camera needs at least one lens")
        names = [lens.name for lens in self.lenses]
        for occ in self.occlusions:
            if occ.lens not in names:
                raise ValueError(f"occlusion of lens {occ.lens!r}: no such lens (lenses: {', '.join(names)})")
        object.__setattr__(self, "_Rs", tuple(lens.R for lens in self.lenses))

    def lens_index(self, name: str) -> int:
        for i, lens in enumerate(self.lenses):
            if lens.name == name:
                return i
        raise KeyError(name)

    def _occluded(self, u: np.ndarray, v: np.ndarray, lens: np.ndarray) -> np.ndarray:
        """Whether pixels (u, v) of ``lens`` fall in one of its occlusion polygons (the test of the pixel's
        centre, looked up in a raster made once per model and size)."""
        out = np.zeros(u.shape, dtype=bool)
        rasters = _occlusion_rasters(self)
        for k, raster in rasters.items():
            sel = lens == k
            if not sel.any():
                continue
            c = np.floor(u[sel]).astype(np.int64)
            r = np.floor(v[sel]).astype(np.int64)
            inside = (c >= 0) & (c < self.width) & (r >= 0) & (r < self.height)
            hit = np.zeros(len(c), dtype=bool)
            hit[inside] = raster[r[inside], c[inside]]
            out[sel] = hit
        return out

    def lens_of(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel: the lens whose circle holds it (-1 for none) and its radius there (1 = the fov circle)."""
        ua, va = _uv(u, v)
        best = np.full(ua.shape, -1, dtype=np.int64)
        best_rho = np.full(ua.shape, np.inf)
        for i, lens in enumerate(self.lenses):
            rho = np.hypot((ua / self.width - lens.cx) / lens.rx, (va / self.height - lens.cy) / lens.ry)
            take = (rho <= 1.0) & (rho < best_rho)
            best[take], best_rho[take] = i, rho[take]
        return best, best_rho

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        ua, va = _uv(u, v)
        lens_idx, _ = self.lens_of(ua, va)
        d = np.zeros(ua.shape + (3,))
        for i, lens in enumerate(self.lenses):
            sel = lens_idx == i
            if not sel.any():
                continue
            a = (ua[sel] / self.width - lens.cx) / lens.rx  # right
            b = (va[sel] / self.height - lens.cy) / lens.ry  # down
            rho = np.hypot(a, b)
            theta = lens.theta(rho)
            s = np.sin(theta) / np.where(rho > 0, rho, 1.0)
            local = np.stack([np.cos(theta), -a * s, -b * s], axis=-1)  # lens frame: x axis, y left, z up
            d[sel] = local @ self._Rs[i].T
        valid = lens_idx >= 0
        if self.occlusions:
            valid &= ~self._occluded(ua, va, lens_idx)
        return d, valid

    def project_lens(self, rays: ArrayLike, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels of directions through lens ``i`` (whether or not another lens sees them better)."""
        d = np.asarray(rays, dtype=np.float64)
        lens = self.lenses[i]
        local = d @ self._Rs[i]
        theta = np.arctan2(np.hypot(local[..., 1], local[..., 2]), local[..., 0])
        rho = lens.rho(theta)
        s = np.hypot(local[..., 1], local[..., 2])
        s = np.where(s > 1e-12, s, 1.0)
        u = (lens.cx + lens.rx * rho * (-local[..., 1]) / s) * self.width
        v = (lens.cy + lens.ry * rho * (-local[..., 2]) / s) * self.height
        seen = theta <= lens.half_fov
        if self.occlusions:
            seen &= ~self._occluded(u, v, np.full(u.shape, i))
        return u, v, seen

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u, v, ok, _ = self.project_with_lens(rays)
        return u, v, ok

    def project_with_lens(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`project` and the index of the lens chosen (the one that sees the ray nearest its axis)."""
        d = np.asarray(rays, dtype=np.float64)
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
        shape = d.shape[:-1]
        flat = d.reshape(-1, 3)
        u, v = np.full(len(flat), np.nan), np.full(len(flat), np.nan)
        best = np.full(len(flat), -1, dtype=np.int64)
        axes = np.stack([R[:, 0] for R in self._Rs])  # [L, 3]
        # lenses in order of how near their axis each ray is: project through the first that sees it
        rank = lens_rank(flat @ axes.T)
        todo = np.arange(len(flat))
        for j in range(len(self.lenses)):
            if not len(todo):
                break
            choice = rank[todo, j]
            still = []
            for i in range(len(self.lenses)):
                sel = todo[choice == i]
                if not len(sel):
                    continue
                ui, vi, si = self.project_lens(flat[sel], i)
                hit = sel[si]
                u[hit], v[hit], best[hit] = ui[si], vi[si], i
                still.append(sel[~si])
            todo = np.concatenate(still) if still else todo[:0]
        ok = best >= 0
        return u.reshape(shape), v.reshape(shape), ok.reshape(shape), best.reshape(shape)

    def resized(self, width: int, height: int) -> DualFisheye:
        return replace(self, width=int(width), height=int(height))

    def to_json(self) -> dict[str, Any]:
        return {
            "lenses": [lens.to_json() for lens in self.lenses],
            "occlusions": [o.to_json() for o in self.occlusions],
        }


def lens_rank(cos_axis: np.ndarray) -> np.ndarray:
    """Per ray, the lens indices from the nearest axis to the farthest (``cos_axis``: [..., L] cosines)."""
    if cos_axis.shape[-1] == 2:  # the dual fisheye: one comparison, not a sort
        first = (cos_axis[..., 1] > cos_axis[..., 0]).astype(np.int64)
        return np.stack([first, 1 - first], axis=-1)
    return np.argsort(-cos_axis, axis=-1)


@lru_cache(maxsize=32)
def _occlusion_rasters(model: DualFisheye) -> dict[int, np.ndarray]:
    """Per lens with occlusions: bool [H, W], True where the pixel's centre lies in one of its polygons."""
    out: dict[int, np.ndarray] = {}
    for occ in model.occlusions:
        k = model.lens_index(occ.lens)
        raster = out.setdefault(k, np.zeros((model.height, model.width), dtype=bool))
        poly = np.asarray(occ.polygon) * (model.width, model.height)
        c0, r0 = (max(int(np.floor(x)) - 1, 0) for x in poly.min(axis=0))
        c1 = min(int(np.ceil(poly[:, 0].max())) + 1, model.width)
        r1 = min(int(np.ceil(poly[:, 1].max())) + 1, model.height)
        if c1 <= c0 or r1 <= r0:
            continue
        uu, vv = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        raster[r0:r1, c0:c1] |= _inside_polygon(uu, vv, poly)
    for raster in out.values():
        raster.setflags(write=False)
    return out


# --------------------------------------------------------------------------- factory


class CameraModelError(ValueError):
    """A camera declaration that cannot be a model (the message names the key)."""


# the ROS distortion models each intrinsic model applies, and their coefficient counts
DISTORTIONS = {"pinhole": {"plumb_bob": (4, 5), "rational_polynomial": (8, 8)}, "equidistant": {"equidistant": (4, 4)}}


def _distortion(kind: str, params: Mapping[str, Any]) -> tuple[float, ...]:
    """The distortion coefficients of an intrinsic camera: ``D`` with ``distortion`` (as recorded in a
    ``CameraInfo``, kept under ``camera_info``), checked against the model; none when not given."""
    recorded = params.get("camera_info")
    info: Mapping[str, Any] = recorded if isinstance(recorded, Mapping) else {}
    coeffs = params.get("D", info.get("D"))
    name = params.get("distortion", info.get("distortion_model")) or ""
    if not coeffs or not any(float(c) != 0.0 for c in coeffs):
        return ()
    allowed = DISTORTIONS[kind]
    if name not in allowed:
        raise CameraModelError(f"distortion {name!r} does not apply to a {kind} camera; it takes {', '.join(allowed)}")
    lo, hi = allowed[name]
    if not lo <= len(coeffs) <= hi:
        raise CameraModelError(f"distortion {name} takes {lo}..{hi} coefficients D, got {len(coeffs)}")
    return tuple(float(c) for c in coeffs)


def model_from_params(params: Mapping[str, Any], width: int | None = None, height: int | None = None) -> CameraModel:
    """The model of a profile's or an episode's camera declaration (``model``, ``width``, ``height``, parameters).

    ``width``/``height`` ask for the model at another image size (a training-size copy): models in
    fractions are the same, intrinsics in pixels are scaled.
    """
    kind = params.get("model")
    try:
        w0, h0 = int(params["width"]), int(params["height"])
    except (KeyError, TypeError, ValueError) as e:
        raise CameraModelError("a camera needs integer width and height") from e
    if w0 <= 0 or h0 <= 0:
        raise CameraModelError(f"a camera needs a positive width and height, got {w0}x{h0}")
    m: CameraModel
    try:
        if kind == "equirectangular":
            m = Equirectangular(w0, h0)
        elif kind == "dual_fisheye":
            lenses = params.get("lenses")
            if not isinstance(lenses, Sequence) or not lenses:
                raise CameraModelError("a dual_fisheye camera needs `lenses` (a list of lens mappings)")
            occ = params.get("occlusions") or []
            m = DualFisheye(
                w0,
                h0,
                tuple(Lens.from_json(x) for x in lenses),
                tuple(Occlusion.from_json(x) for x in occ),
            )
        elif kind in ("equidistant", "pinhole"):
            f = params.get("f")
            fx = params.get("fx", f)
            fy = params.get("fy", fx)
            missing = [k for k, val in (("fx", fx), ("cx", params.get("cx")), ("cy", params.get("cy"))) if val is None]
            if missing:
                raise CameraModelError(f"a {kind} camera needs {', '.join(missing)} (pixels)")
            args = (w0, h0, float(fx), float(fy), float(params["cx"]), float(params["cy"]))
            dist = _distortion(kind, params)
            if kind == "equidistant":
                m = Equidistant(*args, D=dist, fov_deg=float(params.get("fov_deg") or 180.0))
            else:
                m = Pinhole(*args, D=dist)
        else:
            raise CameraModelError(f"camera model {kind!r} is not one of {', '.join(MODELS)}")
    except CameraModelError:
        raise
    except (ValueError, TypeError) as e:
        raise CameraModelError(str(e)) from e
    if (width, height) != (None, None) and (width, height) != (w0, h0):
        m = m.resized(int(width or w0), int(height or h0))
    return m
