"""Multi-person tracking in the ground plane (odometry frame).

Constant-velocity Kalman filter per track (state x, y, vx, vy; white-acceleration
process noise), Mahalanobis gating, Hungarian assignment
(``scipy.optimize.linear_sum_assignment``), tentative tracks confirmed after
``birth_hits`` hits, deletion after ``death_s`` seconds unseen (so ids survive short
occlusions), and Rauch-Tung-Striebel smoothing of every finished track.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
from scipy.optimize import linear_sum_assignment

CHI2_2DOF_99 = 9.21

HistoryEntry: TypeAlias = tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str, int]
"""One step of a track: (t_ns, x_pred, P_pred, x_filt, P_filt, F, source, ref)."""


@dataclass(frozen=True)
class TrackerOptions:
    """The tracker's parameters (nested in the pedestrians options as ``tracker``)."""

    accel_sigma: float = 1.2  # [m/s^2] white-acceleration process noise
    init_speed_sigma: float = 0.8  # [m/s]
    gate_chi2: float = CHI2_2DOF_99
    gate_distance: float = 1.0  # [m] hard Euclidean gate as well
    birth_hits: int = 3
    birth_window_s: float = 1.0  # tentative tracks need their hits within this time
    death_s: float = 1.5
    max_speed: float = 2.5  # [m/s] a faster track is clamped (pedestrians walk)


@dataclass
class Measurement:
    """A person position in the odom frame with its 2x2 covariance and what produced it."""

    xy: np.ndarray
    R: np.ndarray
    source: str  # lidar | camera | fused
    ref: int = -1  # index of the detection row
    camera: bool = False


@dataclass
class Track:
    track_id: int
    x: np.ndarray
    P: np.ndarray
    t_ns: int
    hits: int = 1
    confirmed: bool = False
    first_ns: int = 0
    last_hit_ns: int = 0
    camera_hits: int = 0
    history: list[HistoryEntry] = field(default_factory=list)  # (t_ns, x_pred, P_pred, x_filt, P_filt, F, source, ref)


def _F_Q(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    g = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]]) * q * q
    Q = np.zeros((4, 4))
    Q[np.ix_([0, 2], [0, 2])] = g
    Q[np.ix_([1, 3], [1, 3])] = g
    return F, Q


H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])


class MultiTracker:
    """Feed time-ordered measurement sets with :meth:`step`; :meth:`finish` returns all tracks."""

    def __init__(self, params: TrackerOptions = TrackerOptions()) -> None:
        self.p = params
        self.active: list[Track] = []
        self.done: list[Track] = []
        self._next_tentative = -1
        self._next_id = 0

    def _predict(self, tr: Track, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dt = max((t_ns - tr.t_ns) * 1e-9, 0.0)
        F, Q = _F_Q(dt, self.p.accel_sigma)
        return F, F @ tr.x, F @ tr.P @ F.T + Q

    def step(self, t_ns: int, meas: list[Measurement]) -> dict[int, Track]:
        """Advance every track to ``t_ns`` and update with ``meas``.

        Returns {measurement index: the track it updated or started}. A track's ``track_id`` is negative
        until it is confirmed.
        """
        preds = [self._predict(tr, t_ns) for tr in self.active]
        n, m = len(self.active), len(meas)
        assign: dict[int, int] = {}
        if n and m:
            cost = np.full((n, m), 1e6)
            for i, (_, x, P) in enumerate(preds):
                S_base = P[:2, :2]
                for j, z in enumerate(meas):
                    d = z.xy - x[:2]
                    if np.hypot(*d) > self.p.gate_distance:
                        continue
                    S = S_base + z.R
                    d2 = float(d @ np.linalg.solve(S, d))
                    if d2 <= self.p.gate_chi2:
                        # confirmed tracks first, then the closer one; log-det keeps big covariances from winning
                        cost[i, j] = d2 + np.log(np.linalg.det(S)) + (0.0 if self.active[i].confirmed else 3.0)
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols):
                if cost[i, j] < 1e5:
                    assign[j] = i
        out: dict[int, Track] = {}
        for i, tr in enumerate(self.active):
            F, x, P = preds[i]
            x_pred, P_pred = x.copy(), P.copy()
            src, ref = "predicted", -1
            jm = next((jj for jj, ii in assign.items() if ii == i), None)
            if jm is not None:
                z = meas[jm]
                S = P[:2, :2] + z.R
                K = P[:, :2] @ np.linalg.inv(S)
                x = x + K @ (z.xy - x[:2])
                P = (np.eye(4) - K @ H) @ P
                P = 0.5 * (P + P.T)
                tr.hits += 1
                tr.last_hit_ns = t_ns
                tr.camera_hits += int(z.camera)
                src, ref = z.source, z.ref
                out[jm] = tr
            speed = np.hypot(x[2], x[3])
            if speed > self.p.max_speed:
                x[2:] *= self.p.max_speed / speed
            tr.x, tr.P, tr.t_ns = x, P, t_ns
            tr.history.append((t_ns, x_pred, P_pred, x.copy(), P.copy(), F, src, ref))
            if not tr.confirmed and tr.hits >= self.p.birth_hits:
                tr.confirmed = True
                tr.track_id = self._next_id
                self._next_id += 1
        for j, z in enumerate(meas):
            if j in assign:
                continue
            P0 = np.diag([z.R[0, 0], z.R[1, 1], self.p.init_speed_sigma**2, self.p.init_speed_sigma**2])
            P0[:2, :2] = z.R
            x0 = np.array([z.xy[0], z.xy[1], 0.0, 0.0])
            tr = Track(self._next_tentative, x0, P0, t_ns, first_ns=t_ns, last_hit_ns=t_ns, camera_hits=int(z.camera))
            self._next_tentative -= 1
            tr.history.append((t_ns, x0.copy(), P0.copy(), x0.copy(), P0.copy(), np.eye(4), z.source, z.ref))
            self.active.append(tr)
            out[j] = tr
        keep = []
        for tr in self.active:
            unseen = (t_ns - tr.last_hit_ns) * 1e-9
            if tr.confirmed and unseen > self.p.death_s:
                self.done.append(tr)
            elif not tr.confirmed and (
                unseen > 0.5 * self.p.death_s or (t_ns - tr.first_ns) * 1e-9 > self.p.birth_window_s
            ):
                continue
            else:
                keep.append(tr)
        self.active = keep
        return out

    def finish(self) -> list[Track]:
        """Confirmed tracks, history cut after the last hit."""
        self.done.extend(tr for tr in self.active if tr.confirmed)
        self.active = []
        for tr in self.done:
            while tr.history and tr.history[-1][6] == "predicted":
                tr.history.pop()
        return sorted(self.done, key=lambda t: t.track_id)


def rts_smooth(history: Sequence[HistoryEntry]) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel smoothed states [K, 4] and covariances [K, 4, 4] of one track's history."""
    k = len(history)
    xs = np.array([h[3] for h in history])
    Ps = np.array([h[4] for h in history])
    for i in range(k - 2, -1, -1):
        F = history[i + 1][5]
        x_pred, P_pred = history[i + 1][1], history[i + 1][2]
        C = Ps[i] @ F.T @ np.linalg.pinv(P_pred)
        xs[i] = xs[i] + C @ (xs[i + 1] - x_pred)
        Ps[i] = Ps[i] + C @ (Ps[i + 1] - P_pred) @ C.T
    return xs, Ps
