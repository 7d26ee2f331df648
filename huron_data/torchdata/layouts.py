"""Output layouts: REP-103 (``default``) and the tensors of the authors' released code (``sacson``).

The sacson conventions (docs/TORCH.md):

- camera axes: x right, y down, z forward; a REP-103 point (x, y) is (x_cam, z_cam) = (-y, x);
- a trajectory is flattened as its n x_cam values then its n z_cam values; past trajectories
  run newest first (index 0 = now), future ones t+1 first;
- a pose is a 4x4 in camera axes: ``C @ T_rep @ C.T`` with C mapping REP-103 to camera axes;
- a spherical image (equirectangular, the robot's forward direction at column W/2), its
  stored 256x128 training-size copy, is split into the *front* half, columns [64, 192) (centred on forward), and the
  *back* half, columns [192, 256) followed by [0, 64) (centred on backward, wrapped); each half
  is 128x128 RGB, stacked front then back (6 channels: front R, G, B, back R, G, B), scaled to
  [-1, 1] as (p - 127.5) / 127.5.
"""

from __future__ import annotations

import cv2
import numpy as np

from huron_data.errors import UsageError
from huron_data.geometry import se2_to_se3

SACSON_SIZE = (256, 128)  # W, H of the spherical image before the split

# rows: camera axes (x right, y down, z forward) in terms of REP-103 (x forward, y left, z up)
C_CAM_REP = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def flatten_xz(points: np.ndarray) -> np.ndarray:
    """REP-103 points [..., N, 2] as [..., 2N]: N camera x (= -y) values, then N camera z (= x) values."""
    points = np.asarray(points)
    return np.concatenate([-points[..., 1], points[..., 0]], axis=-1).astype(np.float32)


def unflatten_xz(flat: np.ndarray) -> np.ndarray:
    """Inverse of :func:`flatten_xz`: [..., 2N] camera x/z values to REP-103 points [..., N, 2]."""
    flat = np.asarray(flat)
    n = flat.shape[-1] // 2
    return np.stack([flat[..., n:], -flat[..., :n]], axis=-1)


def pose_to_camera_4x4(pose: np.ndarray) -> np.ndarray:
    """A planar REP-103 pose (x, y, yaw) as a 4x4 transform in camera axes."""
    return (C_CAM_REP @ se2_to_se3(pose) @ C_CAM_REP.T).astype(np.float32)


def sacson_columns(width: int) -> np.ndarray:
    """Column order that puts the front half (centred on column W/2) first and the wrapped back half after it."""
    q = width // 4
    return (np.arange(width) + q) % width


def _planes_rgb(img_bgr: np.ndarray):
    """R, G, B planes. cv2.split is a plain SIMD loop (no OpenCV thread pool), safe in forked workers."""
    b, g, r = cv2.split(img_bgr)
    return r, g, b


def sacson_images(images_bgr: list[np.ndarray], dtype: str = "float32") -> np.ndarray:
    """Decoded BGR images [H, W, 3] (256 x 128) as float32 [6 * len, 128, 128] in [-1, 1], front then back half each.

    ``dtype="uint8"`` returns the same layout unscaled (0..255); :func:`scale_images` scales it later.
    """
    w, h = SACSON_SIZE
    q = w // 4
    u = np.empty((len(images_bgr), 2, 3, h, w // 2), dtype=np.uint8)
    for i, img in enumerate(images_bgr):
        if img.shape[:2] != (h, w):
            raise UsageError(f"the sacson layout splits {w}x{h} spherical images, got {img.shape[1]}x{img.shape[0]}")
        for c, plane in enumerate(_planes_rgb(img)):
            u[i, 0, c] = plane[:, q : 3 * q]  # front: columns [W/4, 3W/4), forward at W/2
            u[i, 1, c, :, :q] = plane[:, 3 * q :]  # back: [3W/4, W) then [0, W/4)
            u[i, 1, c, :, q:] = plane[:, :q]
    u = u.reshape(len(images_bgr) * 6, h, w // 2)
    if dtype == "uint8":
        return u
    out = u.astype(np.float32)
    out *= np.float32(1.0 / 127.5)
    out -= np.float32(1.0)
    return out


def default_images(images_bgr: list[np.ndarray], dtype: str = "float32") -> np.ndarray:
    """Decoded BGR images [H, W, 3] of one size as float32 RGB [n, 3, H, W] in [0, 1].

    ``dtype="uint8"`` returns them unscaled (0..255).
    """
    h, w = images_bgr[0].shape[:2]
    u = np.empty((len(images_bgr), 3, h, w), dtype=np.uint8)
    for i, img in enumerate(images_bgr):
        if img.shape[:2] != (h, w):
            raise UsageError(f"images of one sample differ in size: {img.shape[1]}x{img.shape[0]} and {w}x{h}")
        for c, plane in enumerate(_planes_rgb(img)):
            u[i, c] = plane
    if dtype == "uint8":
        return u
    out = u.astype(np.float32)
    out *= np.float32(1.0 / 255.0)
    return out


# layout -> (scale, offset) taking uint8 pixels p to the float values p * scale + offset
IMAGE_SCALING = {"sacson": (1.0 / 127.5, -1.0), "default": (1.0 / 255.0, 0.0)}
