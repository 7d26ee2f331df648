"""A tag's pose from its four corners, for any camera model huron-data knows.

The corners become rays through the camera's model (:mod:`huron_data.cameras.models`: a pinhole with
``plumb_bob`` or ``rational_polynomial`` distortion, an equidistant fisheye with OpenCV's fisheye
distortion, a dual fisheye, an equirectangular panorama), so distortion and wide angles are handled
once, by the model. The rays are expressed in a virtual pinhole camera looking along their mean, where
a square tag is solved exactly by OpenCV's IPPE (``SOLVEPNP_IPPE_SQUARE``, both of its solutions) and
polished by Levenberg-Marquardt; the pose is turned back into the camera's frame.

The tag's frame is the ``ar_track_alvar`` / OpenCV one: origin at the centre, x to the right and y up as
the tag is printed, z out of the tag towards the viewer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from huron_data.cameras.models import CameraModel


@dataclass(frozen=True)
class TagPose:
    """``T_cam_tag`` (4x4, metres), the RMS reprojection error of the corners in pixels, and the ambiguity:
    the best solution's reprojection error over the other's (near 1: the two flips fit equally well)."""

    T_cam_tag: np.ndarray
    reprojection_px: float
    ambiguity: float

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.T_cam_tag[:3, 3]))


def tag_corners_3d(size: float) -> np.ndarray:
    """The corners ``[4, 3]`` of a tag of edge ``size`` in its frame: top-left, top-right, bottom-right,
    bottom-left as printed (the order :class:`~.detect.TagDetector` gives)."""
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _virtual_frame(rays: np.ndarray) -> np.ndarray:
    """A rotation whose columns are a virtual pinhole's axes (in the camera frame): z along the rays' mean,
    x along the tag's top edge (corner 0 to 1), so the tag appears upright to it (IPPE is unreliable on a
    tag turned half a turn in the image)."""
    z = rays.mean(axis=0)
    z /= np.linalg.norm(z)
    x = (rays[1] - rays[0]) - ((rays[1] - rays[0]) @ z) * z
    if np.linalg.norm(x) < 1e-12:
        x = np.cross(np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0]), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def tag_pose(model: CameraModel, corners: np.ndarray, size: float) -> TagPose | None:
    """The pose of a tag of edge ``size`` (m) whose corners ``[4, 2]`` (the model's pixel convention) were
    found in an image of ``model``; None when a corner is outside what the camera sees."""
    import cv2

    corners = np.asarray(corners, dtype=np.float64)
    rays, ok = model.rays(corners[:, 0], corners[:, 1])
    if not np.all(ok):
        return None
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    R_cv = _virtual_frame(rays)
    local = rays @ R_cv  # rays in the virtual camera
    if np.any(local[:, 2] <= 1e-6):
        return None
    img = (local[:, :2] / local[:, 2:]).reshape(-1, 1, 2)
    obj = tag_corners_3d(size).reshape(-1, 1, 3)
    K = np.eye(3)
    try:
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    except cv2.error:
        return None
    if not n:
        return None
    errs = np.asarray(errs, dtype=np.float64).reshape(-1)
    best = int(np.argmin(errs))
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvecs[best].copy(), tvecs[best].copy())
    R_vt = cv2.Rodrigues(rvec)[0]
    T = np.eye(4)
    T[:3, :3] = R_cv @ R_vt
    T[:3, 3] = R_cv @ tvec.reshape(3)
    if T[:3, 3] @ rays.mean(axis=0) <= 0:
        return None
    other = float(np.min(np.delete(errs, best))) if len(errs) > 1 else float("inf")
    ambiguity = float(errs[best] / other) if other > 0 else 1.0
    return TagPose(T, reprojection_error(model, corners, T, size), min(ambiguity, 1.0))


def reprojection_error(model: CameraModel, corners: np.ndarray, T_cam_tag: np.ndarray, size: float) -> float:
    """RMS distance in pixels between ``corners`` and the tag's corners projected through ``model``."""
    pts = tag_corners_3d(size) @ T_cam_tag[:3, :3].T + T_cam_tag[:3, 3]
    u, v, _ = model.project(pts / np.linalg.norm(pts, axis=1, keepdims=True))
    return float(np.sqrt(np.mean((u - corners[:, 0]) ** 2 + (v - corners[:, 1]) ** 2)))


__all__ = ["TagPose", "reprojection_error", "tag_corners_3d", "tag_pose"]
