"""SE(3)/SE(2) helpers the chaining needs on top of :mod:`huron_data.geometry`.

Everything is vectorised over leading dimensions; ``T_a_b`` is the pose of b in a.
"""

from __future__ import annotations

import numpy as np

from huron_data.geometry import se2_to_se3, se3_inverse, se3_to_se2, wrap_angle


def se3_compose(*ts):
    """a . b . c ... for 4x4 transforms [..., 4, 4] (broadcasting)."""
    out = np.asarray(ts[0], dtype=float)
    for t in ts[1:]:
        out = np.matmul(out, np.asarray(t, dtype=float))
    return out


def relative_se3(t_a, t_b):
    """a^-1 . b: transform b expressed in the frame of a."""
    return np.matmul(se3_inverse(t_a), np.asarray(t_b, dtype=float))


def planar_reduction(t):
    """(x, y, yaw) [..., 3], tilt [...] (rad) and z [...] of 4x4 transform(s); see :func:`se3_to_se2`."""
    return se3_to_se2(t)


def se2_compose_many(*poses):
    """a . b . c ... for planar poses [..., 3] (broadcasting), without per-step wrapping costs."""
    out = np.asarray(poses[0], dtype=float)
    x, y, th = out[..., 0], out[..., 1], out[..., 2]
    for p in poses[1:]:
        p = np.asarray(p, dtype=float)
        c, s = np.cos(th), np.sin(th)
        x, y, th = x + c * p[..., 0] - s * p[..., 1], y + s * p[..., 0] + c * p[..., 1], th + p[..., 2]
    return np.stack(np.broadcast_arrays(x, y, wrap_angle(th)), axis=-1)


def rotation_angle(r_a, r_b):
    """Angle (rad) of the rotation between rotation matrices r_a and r_b [..., 3, 3]."""
    r = np.matmul(np.swapaxes(np.asarray(r_a, dtype=float), -1, -2), np.asarray(r_b, dtype=float))
    c = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def average_transforms(ts, weights=None):
    """Weighted mean of rigid transforms [N, 4, 4]: mean translation, chordal-L2 mean rotation.

    The rotation is the orthogonal projection (SVD) of the weighted mean of the rotation
    matrices: exact for identical inputs, the chordal L2 mean otherwise.
    """
    ts = np.asarray(ts, dtype=float)
    w = np.ones(len(ts)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    out = np.eye(4)
    out[:3, 3] = np.einsum("n,ni->i", w, ts[:, :3, 3])
    m = np.einsum("n,nij->ij", w, ts[:, :3, :3])
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    out[:3, :3] = u @ np.diag([1.0, 1.0, d]) @ vt
    return out


def planar_se3(pose):
    """4x4 transforms of planar poses [..., 3] (alias of :func:`se2_to_se3`)."""
    return se2_to_se3(pose)


def flatten_se3(t) -> np.ndarray:
    """4x4 transforms [..., 4, 4] as row-major rows [..., 16] (the tables' layout)."""
    t = np.asarray(t, dtype=float)
    return t.reshape(t.shape[:-2] + (16,))


def unflatten_se3(rows) -> np.ndarray:
    rows = np.asarray(rows, dtype=float)
    return rows.reshape(rows.shape[:-1] + (4, 4))
