"""Reprojection between camera models: dual fisheye <-> equirectangular, perspective views for detectors.

Every reprojection is one ``cv2.remap`` through maps built once per (source, target) pair of
models (models are frozen dataclasses, so the pair is the cache key):

    pano = to_equirectangular(img, model)                  # dual fisheye -> 2:1 panorama
    back = from_equirectangular(pano, model)               # and back
    view = PerspectiveView.looking_at(yaw=np.pi, pitch=-0.2, hfov_deg=70, width=320, height=320)
    crop = reproject(img, model, view)                     # upright, undistorted: what a detector expects

:class:`PerspectiveView` is a pinhole camera turned towards (yaw, pitch) in the source camera's
frame (REP-103 axes), so boxes found in a view map back to rays, bearings and source pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import cv2
import numpy as np
from numpy.typing import ArrayLike

from huron_data.cameras.models import CameraModel, DualFisheye, Equirectangular, _rot, lens_rank

# optical axes (z forward, x right, y down) in REP-103 axes (x forward, y left, z up)
R_REP_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class PerspectiveView(CameraModel):
    """A virtual pinhole camera looking along (``yaw``, ``pitch``) of a camera frame with REP-103 axes.

    ``yaw`` is counter-clockwise from +x, ``pitch`` up from the horizon (radians); ``fx``, ``fy`` are its
    focal lengths in pixels (unequal for a view whose pixels are not square, as a landscape photograph
    resized to a square network input); its rays are in that camera frame, so :meth:`project` /
    :meth:`rays` compose with any model in the same frame.
    """

    width: int
    height: int
    yaw: float
    pitch: float
    fx: float
    fy: float
    name: ClassVar[str] = "perspective"

    @classmethod
    def looking_at(
        cls, yaw: float, pitch: float, hfov_deg: float, width: int, height: int, vfov_deg: float | None = None
    ) -> PerspectiveView:
        """A view ``hfov_deg`` wide; ``vfov_deg`` high (default: square pixels)."""
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        fy = fx if vfov_deg is None else (height / 2.0) / math.tan(math.radians(vfov_deg) / 2.0)
        return cls(int(width), int(height), float(yaw), float(pitch), float(fx), float(fy))

    @property
    def R(self) -> np.ndarray:
        """Optical axes of the view in the camera frame (yaw about z, then pitch up: a negative rotation about y)."""
        return _rot(math.degrees(self.yaw), -math.degrees(self.pitch), 0.0) @ R_REP_OPTICAL

    @property
    def hfov(self) -> float:
        return 2.0 * math.atan(self.width / 2.0 / self.fx)

    @property
    def vfov(self) -> float:
        return 2.0 * math.atan(self.height / 2.0 / self.fy)

    def rays(self, u: ArrayLike, v: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        ua, va = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
        d = np.stack([(ua - self.width / 2.0) / self.fx, (va - self.height / 2.0) / self.fy, np.ones_like(ua)], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        ok = (ua >= 0) & (ua <= self.width) & (va >= 0) & (va <= self.height)
        return d @ self.R.T, ok

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(rays, dtype=np.float64) @ self.R
        z = d[..., 2]
        zs = np.where(z > 1e-9, z, 1e-9)
        u, v = self.width / 2.0 + self.fx * d[..., 0] / zs, self.height / 2.0 + self.fy * d[..., 1] / zs
        ok = (z > 1e-9) & (u >= 0) & (u <= self.width) & (v >= 0) & (v <= self.height)
        return u, v, ok

    def resized(self, width: int, height: int) -> PerspectiveView:
        return PerspectiveView(
            int(width), int(height), self.yaw, self.pitch, self.fx * width / self.width, self.fy * height / self.height
        )


@lru_cache(maxsize=96)  # a 300x300 view's maps take 0.6 MB: 60 MB at most
def remap_maps(source: CameraModel, target: CameraModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV maps (fixed-point, for ``cv2.remap``) that draw ``source`` pixels into ``target``'s image,
    and the bool mask of target pixels that the source sees. Both models' rays must share a frame."""
    u, v = np.meshgrid(np.arange(target.width) + 0.5, np.arange(target.height) + 0.5)
    d, ok_t = target.rays(u, v)
    if isinstance(source, DualFisheye) and isinstance(target, PerspectiveView):
        su, sv, ok_s = _dual_fisheye_coords(source, d, target.width, target.height)
    else:
        su, sv, ok_s = source.project(d)
    ok = ok_t & ok_s
    mx = np.where(ok, su - 0.5, -1.0).astype(np.float32)
    my = np.where(ok, sv - 0.5, -1.0).astype(np.float32)
    m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    for a in (m1, m2, ok):
        a.setflags(write=False)
    return m1, m2, ok


_COARSE = 6  # pixels between the exactly projected points of a view's map


def _dual_fisheye_coords(
    model: DualFisheye, rays: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`DualFisheye.project` of a perspective view's rays [H, W, 3], about 5x faster.

    The lens of each pixel and whether it sees (field of view, occlusion) are decided per pixel as
    :meth:`~DualFisheye.project_with_lens` does; the source coordinates through each lens are projected
    exactly every ``_COARSE`` pixels and interpolated bilinearly between them (a lens' projection is
    smooth away from its back pole, which no chosen pixel is near). Over 216 views of a 1280x640 THETA
    image (every 15 degrees of yaw, 3 pitches, 36-110 degrees wide): median 0.05 px, at most 0.31 px from
    the exact coordinates; 0.004 % of the pixels on the rim or the body's edge judged otherwise.
    """
    axes = np.stack([R[:, 0] for R in model._Rs])  # [L, 3]
    cos = rays @ axes.T  # [H, W, L]
    rank = lens_rank(cos)
    gy = np.unique(np.r_[np.arange(0, height, _COARSE), height - 1])
    gx = np.unique(np.r_[np.arange(0, width, _COARSE), width - 1])
    coarse_rays = rays[np.ix_(gy, gx)]
    # positions of every pixel in the coarse grid (fractional indices), for cv2.remap's bilinear interpolation
    fy = np.interp(np.arange(height), gy, np.arange(len(gy))).astype(np.float32)
    fx = np.interp(np.arange(width), gx, np.arange(len(gx))).astype(np.float32)
    map_x, map_y = np.meshgrid(fx, fy)
    u = np.full((height, width), np.nan)
    v = np.full((height, width), np.nan)
    ok = np.zeros((height, width), dtype=bool)
    for j in range(len(model.lenses)):
        for i, lens in enumerate(model.lenses):
            sel = (rank[..., j] == i) & ~ok
            if not sel.any():
                continue
            cu, cv_, _ = model.project_lens(coarse_rays, i)
            ui = cv2.remap(cu.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
            vi = cv2.remap(cv_.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
            seen = sel & (cos[..., i] >= math.cos(lens.half_fov))
            if model.occlusions:
                seen &= ~model._occluded(ui.astype(np.float64), vi.astype(np.float64), np.full(ui.shape, i))
            u[seen], v[seen], ok[seen] = ui[seen], vi[seen], True
    return u, v, ok


def reproject(
    image: np.ndarray,
    source: CameraModel,
    target: CameraModel,
    interpolation: int = cv2.INTER_LINEAR,
    fill: int = 0,
) -> np.ndarray:
    """``image`` (taken by ``source``) as ``target`` would see it; pixels ``source`` does not see get ``fill``."""
    if image.shape[:2] != (source.height, source.width):
        source = source.resized(image.shape[1], image.shape[0])
    m1, m2, ok = remap_maps(source, target)
    out = cv2.remap(image, m1, m2, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=(fill, fill, fill))
    if fill != 0 or interpolation != cv2.INTER_NEAREST:
        out[~ok] = fill  # the remap's border only covers pixels mapped outside the source image
    return out


def to_equirectangular(
    image: np.ndarray, model: CameraModel, width: int | None = None, height: int | None = None
) -> np.ndarray:
    """A 2:1 panorama (bearing 0 at column W/2, as :class:`Equirectangular`) of a dual-fisheye (or any) image.

    The default size keeps the source's angular resolution: width = 2 x the image height for dual fisheye.
    """
    h = int(height or (image.shape[0] if width is None else width // 2))
    w = int(width or 2 * h)
    return reproject(image, model, Equirectangular(w, h))


def from_equirectangular(panorama: np.ndarray, model: CameraModel) -> np.ndarray:
    """The image ``model`` takes of the scene of an equirectangular ``panorama`` (e.g. a dual-fisheye frame);
    pixels the model does not see (outside the lens circles, under the robot's body) are black."""
    h, w = panorama.shape[:2]
    return reproject(panorama, Equirectangular(w, h), model)


def lens_axes(model: CameraModel) -> list[np.ndarray]:
    """Directions (camera frame) of the lens axes of ``model`` (one for a single-lens camera)."""
    if isinstance(model, DualFisheye):
        return [lens.R[:, 0] for lens in model.lenses]
    return [model.forward_axis]
