"""Output layouts: REP-103 (``default``) and the tensors of the authors' released code (``sacson``).

The sacson conventions (docs/TORCH.md):

- camera axes: x right, y down, z forward; a REP-103 point (x, y) is (x_cam, z_cam) = (-y, x);
- a trajectory is flattened as its n x_cam values then its n z_cam values; past trajectories
  run newest first (index 0 = now), future ones t+1 first;
- a pose is a 4x4 in camera axes: ``C @ T_rep @ C.T`` with C mapping REP-103 to camera axes;
- a spherical image (equirectangular, the robot's forward direction at column W/2) is resized
  to 256x128 and split into the *front* half, columns [64, 192) (centred on forward), and the
  *back* half, columns [192, 256) followed by [0, 64) (centred on backward, wrapped); each half
  is 128x128 RGB, stacked front then back (6 channels: front R, G, B, back R, G, B), scaled to
  [-1, 1] as (p - 127.5) / 127.5.
"""

from __future__ import annotations

import cv2
import numpy as np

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


_SACSON_COLS = sacson_columns(SACSON_SIZE[0])


def sacson_images(images_bgr: list[np.ndarray]) -> np.ndarray:
    """Decoded BGR images [H, W, 3] (any size) as float32 [6 * len, 128, 128] in [-1, 1], front then back half each."""
    w, h = SACSON_SIZE
    buf = np.empty((len(images_bgr), h, w, 3), dtype=np.uint8)
    for i, img in enumerate(images_bgr):
        if img.shape[0] != h or img.shape[1] != w:
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        buf[i] = img
    # [n, H, W, BGR] -> columns reordered, channels to RGB -> [n, H, 2, W/2, 3] -> [n, 2, 3, H, W/2]
    x = buf[:, :, _SACSON_COLS, ::-1].reshape(len(images_bgr), h, 2, w // 2, 3).transpose(0, 2, 4, 1, 3)
    out = np.empty((len(images_bgr) * 6, h, w // 2), dtype=np.float32)
    np.multiply(x.reshape(out.shape), np.float32(1.0 / 127.5), out=out, casting="unsafe")
    out -= np.float32(1.0)
    return out


def default_images(images_bgr: list[np.ndarray]) -> np.ndarray:
    """Decoded BGR images [H, W, 3] (one size) as float32 RGB [n, 3, H, W] in [0, 1]."""
    x = np.stack(images_bgr)[..., ::-1].transpose(0, 3, 1, 2)
    out = np.empty(x.shape, dtype=np.float32)
    np.multiply(x, np.float32(1.0 / 255.0), out=out, casting="unsafe")
    return out
