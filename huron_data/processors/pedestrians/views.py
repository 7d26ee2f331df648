"""Detection on a dual-fisheye (or any non-rectilinear) camera through perspective views.

A person detector is trained on upright, undistorted photographs; the raw image of a THETA S
bends people round the lens circle, cuts them at the seam between the lenses and shrinks them
towards the rim. So the detector never sees that image: it sees :class:`PerspectiveView` crops
reprojected from it (one ``cv2.remap`` each, maps cached per view), and every box it finds maps
back through the view's rays:

* its **rays** (centre, left and right edge at mid-height, feet) give the bearing, the bearing
  span and the ground point in the camera frame: one person, one bearing, whichever lens (or both)
  saw them;
* its **outline** projected into the source image gives the box stored in the ``detections`` table,
  in the recorded image's pixels (through the lens that sees the box centre best).

Which views: :func:`sphere_views` covers the whole horizon band (camera-only mode), and
:func:`gated_views` puts one view on each LiDAR person candidate, sized so a standing person at
that range fills about half of it (fused mode). A person seen by two overlapping views is kept
once (:func:`merge_view_boxes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from huron_data.cameras.models import CameraModel, DualFisheye
from huron_data.cameras.reproject import PerspectiveView, reproject
from huron_data.processors.pedestrians.detectors import Box, Detector

VIEW_SIZE = 300  # SSDLite's input: a view is one network pass with no resize
PERSON_HEIGHT_M = 1.8  # what a view must hold above the floor (with the margin below)
MIN_VIEW_FOV_DEG = 36.0  # a far person still gets some context
PERSON_HALF_WIDTH_M = 0.4  # half the width of a walking person (arms, stride), with room for 50 ms of motion
MAX_VIEW_FOV_DEG = 110.0  # a rectilinear view wider than this stretches its corners too much


@dataclass(frozen=True)
class ViewPlan:
    """The views a frame is searched in; a box of view ``i`` counts only when it is at least
    ``min_height_deg[i]`` tall (the wide views of the near ring are there for the people too tall for the
    fine ones: small boxes there are the fine ring's, seen at a third of its resolution)."""

    views: tuple[PerspectiveView, ...]
    min_height_deg: tuple[float, ...]

    def __len__(self) -> int:
        return len(self.views)


@dataclass(frozen=True)
class CameraBox:
    """A person box of one camera image with the rays it came from (camera frame, unit vectors).

    ``box`` is in the image's pixels; ``centre`` the ray through the box centre, ``left`` / ``right``
    through its side edges at mid-height (left = the robot's left of the centre), ``foot`` through the
    middle of its bottom edge; ``truncated`` when the box touches the border of the view it was found in.
    """

    box: Box
    centre: np.ndarray
    left: np.ndarray
    right: np.ndarray
    foot: np.ndarray
    truncated: bool = False
    view: int = -1


@lru_cache(maxsize=16)
def sphere_views(hfov_deg: float = 80.0, n: int = 12, pitch_deg: float = 4.0, size: int = VIEW_SIZE) -> ViewPlan:
    """Views that cover every bearing of the horizon band, for camera-only detection: ``n`` square views
    ``hfov_deg`` wide every 360/n degrees (yaw 0 = forward), tilted up ``pitch_deg``.

    The defaults were chosen by recall on real photographs rendered through the THETA lens model
    (benchmarks/bench_theta.py): twelve 80 degree views (every bearing in two or three views: a person cut by
    one view's edge is whole in the next) found 82.1 % (1920x960) and 79.8 % (1280x640) of the people SSDLite
    finds on the undistorted photographs, with no false detection; ten of them 79-81 %, sixteen of 70-90 degrees
    76-83 % (no better, more passes), six 80 degree, eight 90 degree or eight 105 degree views 69-77 %; views
    with SSD's 4:3 squeeze did no better.
    """
    views = tuple(
        PerspectiveView.looking_at(2.0 * math.pi * k / n, math.radians(pitch_deg), hfov_deg, size, size)
        for k in range(n)
    )
    return ViewPlan(views, (0.0,) * n)


# a view never enlarges the source image more than this (beyond, it only blurs). Measured on the crowded synthetic
# world (sharp 1280x640 frames): 1.5 (views at least 59 degrees) found 102 camera boxes and a fused recall of 0.923,
# 2.5 (at least 36: the fov floor) 243 boxes and 0.999; on the authors' sample, upsampled from 128 pixels a lens,
# 1.5 finds the far person in 6 of 7 frames, 2.5 in 4 (its pixels are a fifth of the frame's): sharp frames win
MAX_MAGNIFICATION = 2.5


def min_view_fov_deg(model: CameraModel, size: int = VIEW_SIZE) -> float:
    """The narrowest view of ``size`` pixels that magnifies ``model``'s lens centre at most
    :data:`MAX_MAGNIFICATION` times (36 degrees for a 1280x640 THETA frame, 71 for a 640x320 stream), and at
    least :data:`MIN_VIEW_FOV_DEG`."""
    if isinstance(model, DualFisheye):
        lens = model.lenses[0]
        deg_per_px = lens.fov_deg / (2.0 * lens.rx * model.width)
        return min(max(size * deg_per_px / MAX_MAGNIFICATION, MIN_VIEW_FOV_DEG), MAX_VIEW_FOV_DEG)
    return MIN_VIEW_FOV_DEG


def _person_fov(
    distance: float, camera_height: float, margin: float = 1.5, min_fov_deg: float = MIN_VIEW_FOV_DEG
) -> tuple[float, float]:
    """(fov, pitch) in radians of a square view holding a person standing ``distance`` m away: ``margin``
    times their angular height, clamped to the fov limits, centred on them (feet kept in view)."""
    d = max(float(distance), 0.3)
    e_feet = -math.atan2(camera_height, d)
    e_head = math.atan2(PERSON_HEIGHT_M - camera_height, d)
    fov = math.radians(min(max(math.degrees(e_head - e_feet) * margin, min_fov_deg), MAX_VIEW_FOV_DEG))
    pitch = min(0.5 * (e_feet + e_head), e_feet + 0.45 * fov)
    return fov, pitch


def gated_views(
    candidates_cam: np.ndarray,
    camera_height: float,
    size: int = VIEW_SIZE,
    max_fov_deg: float = 90.0,
    min_fov_deg: float = MIN_VIEW_FOV_DEG,
) -> ViewPlan:
    """The fewest views holding every LiDAR person candidate ([N, 2] x, y in the camera frame) whole.

    Candidates are taken in bearing order from the widest gap between them; consecutive ones share a
    view while their bearing span (plus each one's half-width, 0.4 m and 3 degrees) fits in the view the
    nearest of them needs, widened up to ``max_fov_deg``. A view's elevation is that of its nearest person;
    no view is narrower than ``min_fov_deg`` (:func:`min_view_fov_deg` of the camera: a far person is not
    magnified beyond the pixels the lens has for them).
    """
    if candidates_cam is None or not len(candidates_cam):
        return ViewPlan((), ())
    c = np.asarray(candidates_cam, dtype=float)
    yaw = np.arctan2(c[:, 1], c[:, 0])
    dist = np.maximum(np.hypot(c[:, 0], c[:, 1]), 0.3)
    half = np.arctan2(PERSON_HALF_WIDTH_M, dist) + math.radians(3.0)
    order = np.argsort(yaw)
    ys = yaw[order]
    gaps = np.diff(np.concatenate([ys, ys[:1] + 2.0 * math.pi]))
    start = (int(np.argmax(gaps)) + 1) % len(ys)
    order = np.roll(order, -start)
    unwrapped = np.unwrap(yaw[order])
    max_fov = math.radians(max_fov_deg)
    views: list[PerspectiveView] = []
    group: list[int] = []

    def close(members: list[int]) -> None:
        idx = order[members]
        lo = float(np.min(unwrapped[members] - half[idx]))
        hi = float(np.max(unwrapped[members] + half[idx]))
        nearest = int(idx[np.argmin(dist[idx])])
        fov, pitch = _person_fov(float(dist[nearest]), camera_height, min_fov_deg=min_fov_deg)
        fov = max(fov, hi - lo)
        # quantised (yaw and pitch to 1 degree, fov to 2): people move little between frames, so the
        # reprojection maps of a view are found again in the cache (reproject.remap_maps)
        yaw_q = math.radians(round(math.degrees(_wrap(0.5 * (lo + hi)))))
        pitch_q = math.radians(round(math.degrees(pitch)))
        fov_q = 2.0 * math.ceil(math.degrees(fov) / 2.0)
        views.append(PerspectiveView.looking_at(yaw_q, pitch_q, fov_q, size, size))

    for k in range(len(order)):
        trial = group + [k]
        idx = order[trial]
        span = float(np.max(unwrapped[trial] + half[idx]) - np.min(unwrapped[trial] - half[idx]))
        need, _ = _person_fov(float(np.min(dist[idx])), camera_height, min_fov_deg=min_fov_deg)
        if group and span > max(need, min(max_fov, need * 1.6)):
            close(group)
            group = [k]
        else:
            group = trial
    close(group)
    return ViewPlan(tuple(views), (0.0,) * len(views))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def render_views(image: np.ndarray, model: CameraModel, views: list[PerspectiveView]) -> list[np.ndarray]:
    """The views of ``image`` (taken by ``model``), unseen pixels mid-grey (114, as letterboxing)."""
    return [reproject(image, model, v, fill=114) for v in views]


def _edge_points(b: Box, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)
    u = np.concatenate([b.u0 + t * (b.u1 - b.u0), np.full(n, b.u1), b.u1 - t * (b.u1 - b.u0), np.full(n, b.u0)])
    v = np.concatenate([np.full(n, b.v0), b.v0 + t * (b.v1 - b.v0), np.full(n, b.v1), b.v1 - t * (b.v1 - b.v0)])
    return u, v


def box_in_source(model: CameraModel, outline_rays: np.ndarray, centre_ray: np.ndarray) -> tuple[float, ...] | None:
    """The bounding box in ``model``'s pixels of a box outline given as rays, through the lens that sees
    its centre best (a box is never split across the two halves of a dual-fisheye image)."""
    if isinstance(model, DualFisheye):
        _, _, ok, lens = model.project_with_lens(centre_ray[None])
        if not ok[0]:
            return None
        u, v, _ = model.project_lens(outline_rays, int(lens[0]))
        half = model.lenses[int(lens[0])]
        # clip to the lens' circle bounds (a box can reach beyond the rim in the view)
        u = np.clip(u, (half.cx - half.rx) * model.width, (half.cx + half.rx) * model.width)
        v = np.clip(v, (half.cy - half.ry) * model.height, (half.cy + half.ry) * model.height)
    else:
        u, v, ok = model.project(outline_rays)
        if not ok.any():
            return None
        u, v = u[ok], v[ok]
    u = np.clip(u, 0.0, model.width)
    v = np.clip(v, 0.0, model.height)
    return float(u.min()), float(v.min()), float(u.max()), float(v.max())


def view_boxes(
    model: CameraModel, view: PerspectiveView, boxes: list[Box], index: int = -1, min_height_deg: float = 0.0
) -> list[CameraBox]:
    """Boxes found in ``view`` as :class:`CameraBox` of the source camera (rays, source-pixel boxes)."""
    out = []
    edge = 2.0
    for b in boxes:
        um, vm = 0.5 * (b.u0 + b.u1), 0.5 * (b.v0 + b.v1)
        rays, _ = view.rays(np.array([um, b.u0, b.u1, um, um]), np.array([vm, vm, vm, b.v1, b.v0]))
        if min_height_deg > 0 and math.degrees(math.acos(float(np.clip(rays[3] @ rays[4], -1, 1)))) < min_height_deg:
            continue
        seen = model.project(rays[:1])[2]
        if not seen[0]:
            continue  # the box centre is outside the lens circles or on the robot's body: not a person
        ou, ov = _edge_points(b)
        outline, _ = view.rays(ou, ov)
        src = box_in_source(model, outline, rays[0])
        if src is None:
            continue
        truncated = b.u0 <= edge or b.v0 <= edge or b.u1 >= view.width - edge or b.v1 >= view.height - edge
        # in a view, image left is the camera's left (+y): the box's left edge is the left ray
        out.append(
            CameraBox(
                Box(src[0], src[1], src[2], src[3], b.score), rays[0], rays[1], rays[2], rays[3], truncated, index
            )
        )
    return out


def angular_width(cb: CameraBox) -> float:
    return float(np.arccos(np.clip(np.dot(cb.left, cb.right), -1.0, 1.0)))


def merge_view_boxes(boxes: list[CameraBox]) -> list[CameraBox]:
    """One box per person: boxes from different views whose centre rays lie within half the wider box's
    angular width of each other are one person; an untruncated box wins over a truncated one, then the score."""
    order = sorted(boxes, key=lambda cb: (cb.truncated, -cb.box.score))
    kept: list[CameraBox] = []
    for cb in order:
        w = angular_width(cb)
        dup = False
        for k in kept:
            if k.view == cb.view:
                continue  # NMS inside a view already ran
            sep = float(np.arccos(np.clip(np.dot(cb.centre, k.centre), -1.0, 1.0)))
            if sep < 0.5 * max(w, angular_width(k)):
                dup = True
                break
        if not dup:
            kept.append(cb)
    return kept


def detect_in_views(detector: Detector, image_rgb: np.ndarray, model: CameraModel, plan: ViewPlan) -> list[CameraBox]:
    """Run ``detector`` on each view of ``plan`` over ``image_rgb`` and map what it finds back to the camera."""
    if image_rgb.shape[:2] != (model.height, model.width):
        model = model.resized(image_rgb.shape[1], image_rgb.shape[0])
    found: list[CameraBox] = []
    crops = render_views(image_rgb, model, list(plan.views))
    for i, (view, crop, min_h) in enumerate(zip(plan.views, crops, plan.min_height_deg)):
        found.extend(view_boxes(model, view, detector.detect(crop, panorama=False), i, min_h))
    return merge_view_boxes(found)
