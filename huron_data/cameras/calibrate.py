"""Measuring a dual-fisheye camera from its own recording: the lens circles and the occluded pixels.

A THETA-style image is black outside its two image circles, and the robot's body is a dark patch at the
bottom of the back lens that does not change while the scene around it does. Over many frames:

* the **lens circles** are where any frame is ever bright: the per-pixel maximum over the frames, its
  boundary points taken on the upper half of each circle (the body never reaches there) and fitted with an
  axis-aligned ellipse (centre and radii across and down, as fractions: what a profile's ``lenses`` hold);
* the **occlusion** is the part of a circle that stays dark and still: low per-pixel standard deviation
  and a low maximum, its outline simplified to a polygon.

The field of view and the projection cannot be seen in the circles; they come from the lens (the THETA S:
about 190 degrees, equidistant; docs/CAMERAS.md). :func:`fit_dual_fisheye` returns the declaration to put
in a profile, :func:`mask_iou` compares a model's mask with a mask image (for instance the authors').
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from huron_data.cameras.models import CameraModel, DualFisheye, Lens, Occlusion


@dataclass(frozen=True)
class LensFit:
    """A fitted lens circle: centre and radii as fractions of the image, and the rms residual in pixels."""

    cx: float
    cy: float
    rx: float
    ry: float
    rms_px: float
    points: int


def _fit_ellipse(u: np.ndarray, v: np.ndarray) -> tuple[float, float, float, float, float]:
    """Least-squares axis-aligned ellipse a u^2 + b v^2 + c u + d v + e = 0 through boundary points
    (coordinates centred and scaled first, the conic is the design matrix' smallest singular vector)."""
    mu, mv, sc = float(u.mean()), float(v.mean()), float(max(u.std(), v.std(), 1e-9))
    x, y = (u - mu) / sc, (v - mv) / sc
    A = np.stack([x * x, y * y, x, y, np.ones_like(x)], axis=1)
    a, b, c, d, e = np.linalg.svd(A, full_matrices=False)[2][-1]
    if a * b <= 0:
        raise ValueError("the bright region's boundary is not an ellipse; are these dual-fisheye images?")
    cx, cy = -c / (2 * a), -d / (2 * b)
    g = a * cx * cx + b * cy * cy - e
    if g / a <= 0 or g / b <= 0:
        raise ValueError("the bright region's boundary is not an ellipse; are these dual-fisheye images?")
    cu, cv = mu + sc * cx, mv + sc * cy
    ru, rv = sc * np.sqrt(g / a), sc * np.sqrt(g / b)
    res = np.hypot((u - cu) / ru, (v - cv) / rv) - 1.0
    return float(cu), float(cv), float(ru), float(rv), float(np.sqrt(np.mean((res * 0.5 * (ru + rv)) ** 2)))


def frame_statistics(frames: Iterable[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per-pixel maximum, mean and standard deviation of the grey level over ``frames`` (one size)."""
    mx: np.ndarray | None = None
    mean = m2 = np.zeros(0)
    n = 0
    for f in frames:
        g = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(np.float64) if f.ndim == 3 else f.astype(np.float64)
        if mx is None:
            mx, mean, m2 = g.copy(), np.zeros_like(g), np.zeros_like(g)
        elif g.shape != mx.shape:
            raise ValueError(f"frames differ in size: {g.shape[1]}x{g.shape[0]} and {mx.shape[1]}x{mx.shape[0]}")
        n += 1
        np.maximum(mx, g, out=mx)
        delta = g - mean
        mean += delta / n
        m2 += delta * (g - mean)
    if mx is None:
        raise ValueError("no frames to measure")
    return mx, mean, np.sqrt(m2 / max(n - 1, 1)), n


def fit_lens_circles(max_image: np.ndarray, lenses: int = 2, dark: float = 12.0) -> list[LensFit]:
    """The image circles of a dual-fisheye image, from the per-pixel maximum over many frames.

    Each lens is looked for in its own ``1/lenses`` of the width; the boundary is the outermost bright pixel
    of every row (left and right) and column (top) of the circle's upper half.
    """
    h, w = max_image.shape[:2]
    bright = max_image > dark
    k = max(2, min(h, w) // 50)
    corners = [bright[:k, :k], bright[:k, -k:], bright[-k:, :k], bright[-k:, -k:]]
    if any(c.mean() > 0.5 for c in corners):
        raise ValueError(
            "the image corners are not dark in any frame: these are not dual-fisheye images (a lens circle "
            "leaves the corners of its half black)"
        )
    out = []
    part = w // lenses
    for k in range(lenses):
        sub = bright[:, k * part : (k + 1) * part]
        us: list[float] = []
        vs: list[float] = []
        rows = np.flatnonzero(sub.any(axis=1))
        if len(rows) < 8:
            raise ValueError(f"lens {k}: no bright image circle in columns {k * part}..{(k + 1) * part}")
        mid = 0.5 * (rows[0] + rows[-1] + 1)
        for r in rows[rows < mid]:  # the upper half: the robot's body is at the bottom
            cols = np.flatnonzero(sub[r])
            us += [k * part + cols[0], k * part + cols[-1] + 1.0]
            vs += [r + 0.5, r + 0.5]
        for c in np.flatnonzero(sub.any(axis=0)):
            r0 = int(np.argmax(sub[:, c]))
            us.append(k * part + c + 0.5)
            vs.append(float(r0))
        cu, cv, ru, rv, rms = _fit_ellipse(np.asarray(us), np.asarray(vs))
        if rms > 0.02 * min(ru, rv):
            raise ValueError(f"lens {k}: the bright region is not a circle (fit residual {rms:.1f} px)")
        out.append(LensFit(cu / w, cv / h, ru / w, rv / h, rms, len(us)))
    return out


def fit_occlusion(
    max_image: np.ndarray, std_image: np.ndarray, model: DualFisheye, lens: str = "back", still: float = 6.0
) -> Occlusion | None:
    """The still, dark patch inside ``lens``'s circle (the robot's body) as an occlusion polygon, or None."""
    h, w = max_image.shape[:2]
    circles = DualFisheye(w, h, model.lenses)  # the circles alone, no occlusion
    k = circles.lens_index(lens)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    idx, rho = circles.lens_of(u, v)
    inside = (idx == k) & (rho < 0.97)
    patch = inside & (std_image < still) & (max_image < 80.0)
    patch = cv2.morphologyEx(patch.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(patch)
    if n < 2:
        return None
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[big, cv2.CC_STAT_AREA] < 0.01 * inside.sum():
        return None
    blob = (labels == big).astype(np.uint8)
    # extend the patch to the circle's rim below it, so the polygon closes outside the circle
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    c = max(contours, key=cv2.contourArea)
    poly = cv2.approxPolyDP(c, 0.004 * w, True)[:, 0, :].astype(float)
    return Occlusion(lens, tuple((float(x) / w, float(y) / h) for x, y in poly))


def fit_dual_fisheye(
    frames: Iterable[np.ndarray],
    fov_deg: float = 190.0,
    projection: str = "equidistant",
    names: Sequence[str] = ("front", "back"),
    yaws_deg: Sequence[float] = (0.0, 180.0),
) -> tuple[DualFisheye, dict[str, Any]]:
    """A :class:`DualFisheye` measured from ``frames`` (BGR or grey), and a report of the fit.

    The report holds the frame count, each lens' fit residual and whether an occlusion was found; put
    ``model.to_json()`` (lenses, occlusions) into the camera of a profile.
    """
    mx, _, std, n = frame_statistics(frames)
    h, w = mx.shape
    fits = fit_lens_circles(mx, len(names))
    lenses = tuple(
        Lens(name, f.cx, f.cy, f.rx, f.ry, fov_deg, projection, yaw_deg=yaw)
        for name, f, yaw in zip(names, fits, yaws_deg)
    )
    model = DualFisheye(w, h, lenses)
    occ = fit_occlusion(mx, std, model, names[-1]) if n >= 2 else None
    if occ is not None:
        model = DualFisheye(w, h, lenses, (occ,))
    report = {
        "frames": n,
        "size": [w, h],
        "lenses": {name: {"rms_px": round(f.rms_px, 2), "points": f.points} for name, f in zip(names, fits)},
        "occlusion": occ is not None,
    }
    return model, report


def mask_iou(model: CameraModel, mask: np.ndarray) -> float:
    """Intersection over union of ``model``'s validity mask (at the mask's size) and a 0/1 mask image."""
    m = np.asarray(mask).astype(bool)
    ours = model.resized(m.shape[1], m.shape[0]).valid_mask()
    return float((ours & m).sum() / max((ours | m).sum(), 1))
