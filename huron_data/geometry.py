"""Rigid-body helpers shared by every part (REP-103 frames, SI units).

``T_a_b`` is the pose of frame b expressed in frame a. Planar poses are arrays
``[..., 3]`` of (x, y, yaw); spatial transforms are ``[..., 4, 4]`` matrices.
All functions are vectorised over leading dimensions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def wrap_angle(a: ArrayLike) -> np.ndarray:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def quat_to_yaw(qx: ArrayLike, qy: ArrayLike, qz: ArrayLike, qw: ArrayLike) -> np.ndarray:
    """Yaw (rotation about z) of quaternion(s) (x, y, z, w)."""
    qx, qy, qz, qw = (np.asarray(q, dtype=float) for q in (qx, qy, qz, qw))
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def yaw_to_quat(yaw: ArrayLike) -> np.ndarray:
    """Quaternion(s) (x, y, z, w) for a rotation of ``yaw`` about z."""
    yaw = np.asarray(yaw, dtype=float)
    z = np.zeros_like(yaw)
    return np.stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrices [..., 3, 3] from quaternions [..., 4] (x, y, z, w); normalises first."""
    qa = np.asarray(q, dtype=float)
    qa = qa / np.linalg.norm(qa, axis=-1, keepdims=True)
    x, y, z, w = qa[..., 0], qa[..., 1], qa[..., 2], qa[..., 3]
    r = np.empty(qa.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(r: ArrayLike) -> np.ndarray:
    """Quaternions [..., 4] (x, y, z, w, with w >= 0) from rotation matrices [..., 3, 3]."""
    r = np.asarray(r, dtype=float)
    m = r.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    for i, a in enumerate(m):
        t = np.trace(a)
        if t > 0:
            s = np.sqrt(t + 1.0) * 2
            out[i] = [(a[2, 1] - a[1, 2]) / s, (a[0, 2] - a[2, 0]) / s, (a[1, 0] - a[0, 1]) / s, 0.25 * s]
        elif a[0, 0] > a[1, 1] and a[0, 0] > a[2, 2]:
            s = np.sqrt(1.0 + a[0, 0] - a[1, 1] - a[2, 2]) * 2
            out[i] = [0.25 * s, (a[0, 1] + a[1, 0]) / s, (a[0, 2] + a[2, 0]) / s, (a[2, 1] - a[1, 2]) / s]
        elif a[1, 1] > a[2, 2]:
            s = np.sqrt(1.0 + a[1, 1] - a[0, 0] - a[2, 2]) * 2
            out[i] = [(a[0, 1] + a[1, 0]) / s, 0.25 * s, (a[1, 2] + a[2, 1]) / s, (a[0, 2] - a[2, 0]) / s]
        else:
            s = np.sqrt(1.0 + a[2, 2] - a[0, 0] - a[1, 1]) * 2
            out[i] = [(a[0, 2] + a[2, 0]) / s, (a[1, 2] + a[2, 1]) / s, 0.25 * s, (a[1, 0] - a[0, 1]) / s]
    out[out[:, 3] < 0] *= -1
    return out.reshape(r.shape[:-2] + (4,))


def se3_from_pose(position: ArrayLike, quat: ArrayLike) -> np.ndarray:
    """4x4 transform(s) from a translation [..., 3] and a quaternion [..., 4] (x, y, z, w)."""
    position = np.asarray(position, dtype=float)
    t = np.zeros(position.shape[:-1] + (4, 4))
    t[..., :3, :3] = quat_to_matrix(quat)
    t[..., :3, 3] = position
    t[..., 3, 3] = 1.0
    return t


def se3_inverse(t: ArrayLike) -> np.ndarray:
    """Inverse of rigid transform(s) [..., 4, 4]."""
    t = np.asarray(t, dtype=float)
    inv = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    inv[..., :3, :3] = rt
    inv[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def se3_compose(*ts: ArrayLike) -> np.ndarray:
    """a . b . c ... for 4x4 transforms [..., 4, 4] (broadcasting)."""
    out = np.asarray(ts[0], dtype=float)
    for t in ts[1:]:
        out = np.matmul(out, np.asarray(t, dtype=float))
    return out


def se3_relative(t_a: ArrayLike, t_b: ArrayLike) -> np.ndarray:
    """a^-1 . b: transform b expressed in the frame of a."""
    return np.matmul(se3_inverse(t_a), np.asarray(t_b, dtype=float))


def rotation_angle(r_a: ArrayLike, r_b: ArrayLike) -> np.ndarray:
    """Angle (rad) of the rotation between rotation matrices r_a and r_b [..., 3, 3]."""
    r = np.matmul(np.swapaxes(np.asarray(r_a, dtype=float), -1, -2), np.asarray(r_b, dtype=float))
    c = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def average_transforms(ts: ArrayLike, weights: ArrayLike | None = None) -> np.ndarray:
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


def flatten_se3(t: ArrayLike) -> np.ndarray:
    """4x4 transforms [..., 4, 4] as row-major rows [..., 16] (the tables' layout)."""
    t = np.asarray(t, dtype=float)
    return t.reshape(t.shape[:-2] + (16,))


def unflatten_se3(rows: ArrayLike) -> np.ndarray:
    """Row-major rows [..., 16] (the tables' layout) as 4x4 transforms [..., 4, 4]."""
    rows = np.asarray(rows, dtype=float)
    return rows.reshape(rows.shape[:-1] + (4, 4))


def se2_to_se3(pose: ArrayLike) -> np.ndarray:
    """Planar pose(s) [..., 3] as 4x4 transforms."""
    pose = np.asarray(pose, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    t = np.zeros(pose.shape[:-1] + (4, 4))
    t[..., 0, 0], t[..., 0, 1], t[..., 1, 0], t[..., 1, 1] = c, -s, s, c
    t[..., 2, 2] = 1.0
    t[..., 0, 3], t[..., 1, 3] = pose[..., 0], pose[..., 1]
    t[..., 3, 3] = 1.0
    return t


def se3_to_se2(t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planar reduction of 4x4 transform(s): (pose [..., 3], tilt [...] in rad, z [...]).

    ``tilt`` is the angle between the transform's z axis and the world z axis: a
    residual that flags estimates that are not planar.
    """
    t = np.asarray(t, dtype=float)
    yaw = np.arctan2(t[..., 1, 0], t[..., 0, 0])
    pose = np.stack([t[..., 0, 3], t[..., 1, 3], yaw], axis=-1)
    tilt = np.arccos(np.clip(t[..., 2, 2], -1.0, 1.0))
    return pose, tilt, t[..., 2, 3]


def se2_compose(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """a . b for planar poses [..., 3]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def se2_compose_many(*poses: ArrayLike) -> np.ndarray:
    """a . b . c ... for planar poses [..., 3] (broadcasting); the yaw is wrapped once, at the end."""
    out = np.asarray(poses[0], dtype=float)
    x, y, th = out[..., 0], out[..., 1], out[..., 2]
    for p in poses[1:]:
        p = np.asarray(p, dtype=float)
        c, s = np.cos(th), np.sin(th)
        x, y, th = x + c * p[..., 0] - s * p[..., 1], y + s * p[..., 0] + c * p[..., 1], th + p[..., 2]
    return np.stack(np.broadcast_arrays(x, y, wrap_angle(th)), axis=-1)


def se2_inverse(a: ArrayLike) -> np.ndarray:
    """Inverse of planar pose(s) [..., 3]."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def se2_relative(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """a^-1 . b: pose b expressed in the frame of pose a."""
    return se2_compose(se2_inverse(a), b)


def transform_points_2d(pose: ArrayLike, points: ArrayLike) -> np.ndarray:
    """Points [..., N, 2] given in the frame of ``pose`` [..., 3], expressed in the parent frame."""
    pose, points = np.asarray(pose, dtype=float), np.asarray(points, dtype=float)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    x = pose[..., 0][..., None] + c * points[..., 0] - s * points[..., 1]
    y = pose[..., 1][..., None] + s * points[..., 0] + c * points[..., 1]
    return np.stack([x, y], axis=-1)


def points_to_frame_2d(pose: ArrayLike, points: ArrayLike) -> np.ndarray:
    """Points [..., N, 2] in the parent frame, expressed in the frame of ``pose`` [..., 3]."""
    pose, points = np.asarray(pose, dtype=float), np.asarray(points, dtype=float)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    dx = points[..., 0] - pose[..., 0][..., None]
    dy = points[..., 1] - pose[..., 1][..., None]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def interpolate_poses(
    t_query: ArrayLike, t: ArrayLike, x: ArrayLike, y: ArrayLike, yaw: ArrayLike, tolerance_ns: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Planar poses at ``t_query`` (int ns) from samples at sorted ``t``.

    Linear in x and y, shortest arc in yaw. Returns (x, y, yaw, valid): a query is
    invalid outside [t[0], t[-1]] or, with ``tolerance_ns``, when the gap between the
    two bracketing samples exceeds it (no interpolation across a dropout).
    """
    t_query = np.asarray(t_query, dtype=np.int64)
    t = np.asarray(t, dtype=np.int64)
    x, y, yaw = (np.asarray(v, dtype=float) for v in (x, y, yaw))
    n = len(t)
    if n == 0:
        nan = np.full(t_query.shape, np.nan)
        return nan, nan.copy(), nan.copy(), np.zeros(t_query.shape, dtype=bool)
    if n == 1:
        valid = t_query == t[0]
        ones = np.ones(t_query.shape)
        return ones * x[0], ones * y[0], ones * yaw[0], valid
    hi = np.clip(np.searchsorted(t, t_query, side="right"), 1, n - 1)
    lo = hi - 1
    span = (t[hi] - t[lo]).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(span > 0, (t_query - t[lo]) / np.where(span > 0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    xi = x[lo] + w * (x[hi] - x[lo])
    yi = y[lo] + w * (y[hi] - y[lo])
    yawi = wrap_angle(yaw[lo] + w * wrap_angle(yaw[hi] - yaw[lo]))
    valid = (t_query >= t[0]) & (t_query <= t[-1])
    if tolerance_ns is not None:
        valid &= span <= tolerance_ns
    return xi, yi, yawi, valid


def velocities_from_poses(t_ns: ArrayLike, x: ArrayLike, y: ArrayLike, yaw: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Forward speed v (m/s, signed) and yaw rate omega (rad/s) by central differences.

    v is the displacement projected on the heading, so reversing gives v < 0.
    Samples with a zero time step reuse the neighbouring estimate.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    n = len(t)
    if n < 2:
        return np.zeros(n), np.zeros(n)
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    ts = (t - t[0]) * 1e-9
    idx_hi = np.minimum(np.arange(n) + 1, n - 1)
    idx_lo = np.maximum(np.arange(n) - 1, 0)
    dt = ts[idx_hi] - ts[idx_lo]
    dx, dy = x[idx_hi] - x[idx_lo], y[idx_hi] - y[idx_lo]
    dyaw = wrap_angle(yaw[idx_hi] - yaw[idx_lo])
    with np.errstate(invalid="ignore", divide="ignore"):
        v = (np.cos(yaw) * dx + np.sin(yaw) * dy) / dt
        omega = dyaw / dt
    bad = ~(dt > 0)
    v[bad] = 0.0
    omega[bad] = 0.0
    return v, omega
