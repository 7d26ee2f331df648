"""A social force model (Helbing & Molnár 1995), vectorised over scenarios and agents.

State arrays are ``[S, N, 2]`` (S scenarios, N agents, planar x/y in metres); every
force is evaluated for all scenarios and agents at once with numpy, so the only
Python loop is the one over time steps in :func:`simulate`.

Forces on agent a (accelerations, m/s^2):

* driving: ``(desired_speed * e_a - v_a) / tau`` with ``e_a`` the unit vector to the
  goal; inside ``goal_tolerance`` of the goal the desired velocity is zero, so the
  agent decelerates to a stop (and is pushed back if it is pushed out).
* agent-agent repulsion, the *elliptical specification* of Helbing & Molnár:
  ``f_ab = -grad_{r_ab} V0 exp(-b / sigma)`` with
  ``2 b = sqrt((|r_ab| + |r_ab - s_b|)^2 - |s_b|^2)``, ``r_ab = r_a - r_b`` and
  ``s_b = v_b * dt`` the other agent's step during one simulation step. The
  gradient is analytic: ``grad b = (|r| + |q|) / (4 b) * (r/|r| + q/|q|)``, ``q = r - s_b``.
  It is weighted by the field of view: 1 if the other agent (the direction
  ``-f_ab``) lies within ``fov_half_angle_deg`` of ``e_a``, ``fov_weight`` otherwise.
* wall repulsion from line segments: ``U0 / R * exp(-d / R)`` away from the nearest
  point of every segment (summed over segments), no field-of-view weight.

Integration is semi-implicit Euler: ``v' = cap(v + dt * F)``, ``x' = x + dt * v'``
with the speed capped at ``max_speed_factor * desired_speed``; a desired speed of 0
therefore pins an agent in place (it still repels the others).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from huron_data.errors import UsageError
from huron_data.options import option
from huron_data.stage import OptionError

_EPS = 1e-12


@dataclass(frozen=True)
class SocialForceParams:
    """Parameters of the model; defaults from Helbing & Molnár (1995), Phys. Rev. E 51, 4282.

    ``tau`` relaxation time [s]; ``v0`` [m^2/s^2] and ``sigma`` [m] of the
    agent-agent potential; ``u0`` [m^2/s^2] and ``r_wall`` [m] of the wall potential;
    ``fov_weight`` (c) for agents outside the field of view of half-angle
    ``fov_half_angle_deg`` (2 phi = 200 deg); speed cap ``max_speed_factor`` times the
    desired speed; ``goal_tolerance`` [m] within which agents decelerate to a stop.
    """

    tau: float = option(0.5, minimum=0.0, min_open=True, help="Relaxation time, s.")
    v0: float = option(2.1, minimum=0.0, help="Agent potential strength, m^2/s^2.")
    sigma: float = option(0.3, minimum=0.0, min_open=True, help="Agent potential range, m.")
    u0: float = 10.0
    r_wall: float = 0.2
    fov_weight: float = 0.5
    fov_half_angle_deg: float = 100.0
    max_speed_factor: float = 1.3
    goal_tolerance: float = 0.2

    def check(self) -> None:
        """Raise :class:`~huron_data.stage.OptionError` naming the first parameter that is out of range."""
        positive = {"tau": self.tau, "sigma": self.sigma, "r_wall": self.r_wall}
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise OptionError(name, f"must be a positive number, got {value!r}", "SocialForceParams")
        non_negative = {
            "v0": self.v0,
            "u0": self.u0,
            "fov_weight": self.fov_weight,
            "max_speed_factor": self.max_speed_factor,
            "goal_tolerance": self.goal_tolerance,
        }
        for name, value in non_negative.items():
            if not (np.isfinite(value) and value >= 0):
                raise OptionError(name, f"must be a non-negative number, got {value!r}", "SocialForceParams")
        if not 0 <= self.fov_half_angle_deg <= 180:
            raise OptionError(
                "fov_half_angle_deg", f"must lie in [0, 180], got {self.fov_half_angle_deg!r}", "SocialForceParams"
            )


_DEFAULT = SocialForceParams()


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(x * x, axis=-1))


def _as_state(name: str, value: ArrayLike, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[-1] != 2:
        raise UsageError(f"{name} must be a float array [S, N, 2], got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise UsageError(f"{name} has shape {arr.shape}; it must match pos {shape}")
    return arr


def _check_inputs(
    pos: ArrayLike,
    vel: ArrayLike,
    goal: ArrayLike,
    desired_speed: ArrayLike,
    dt: float,
    params: SocialForceParams,
    walls: ArrayLike | None,
    fixed: ArrayLike | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The inputs as float arrays (walls and fixed: None when there are none), after checking their shapes and
    values; a :class:`~huron_data.errors.UsageError` names the first that is wrong."""
    pos = _as_state("pos", pos)
    vel = _as_state("vel", vel, pos.shape)
    goal = _as_state("goal", goal, pos.shape)
    speed = np.asarray(desired_speed, dtype=np.float64)
    if speed.shape != pos.shape[:2]:
        raise UsageError(f"desired_speed has shape {speed.shape}; it must be [S, N] = {pos.shape[:2]}")
    if np.any(speed < 0) or not np.all(np.isfinite(speed)):
        raise UsageError("desired_speed must be finite and >= 0 (0 = a standing agent)")
    if not (np.isfinite(dt) and dt > 0):
        raise UsageError(f"dt must be a positive number of seconds, got {dt!r}")
    if not isinstance(params, SocialForceParams):
        raise UsageError(f"params must be a SocialForceParams, got {type(params).__name__}")
    params.check()
    if dt >= 2.0 * params.tau:
        raise UsageError(
            f"dt = {dt} s must be below 2 * tau = {2 * params.tau} s, or the relaxation term diverges; "
            "use a smaller dt or a larger tau"
        )
    if walls is not None:
        walls = np.asarray(walls, dtype=np.float64)
        if walls.ndim != 3 or walls.shape[1:] != (2, 2):
            raise UsageError(f"walls must be segments [W, 2, 2] (start, end) x (x, y), got shape {walls.shape}")
        if not np.all(np.isfinite(walls)):
            raise UsageError("walls must hold finite coordinates")
        if walls.shape[0] == 0:
            walls = None
    if fixed is not None:
        fixed = np.asarray(fixed)
        if fixed.shape != pos.shape[:2] or fixed.dtype != np.bool_:
            raise UsageError(f"fixed must be a bool array [S, N] = {pos.shape[:2]}, got {fixed.dtype} {fixed.shape}")
    return pos, vel, goal, speed, walls, fixed


def _wall_force(p: np.ndarray, walls: np.ndarray, params: SocialForceParams) -> np.ndarray:
    """Sum over segments of the repulsion from each segment's nearest point, [S, N, 2]."""
    start = walls[:, 0]  # [W, 2]
    seg = walls[:, 1] - start
    seg_len2 = np.sum(seg * seg, axis=-1)
    rel = p[:, :, None, :] - start  # [S, N, W, 2]
    t = np.sum(rel * seg, axis=-1) / np.maximum(seg_len2, _EPS)
    t = np.clip(t, 0.0, 1.0)
    away = rel - t[..., None] * seg  # from the nearest point to the agent
    d = _norm(away)
    mag = params.u0 / params.r_wall * np.exp(-d / params.r_wall) / np.maximum(d, _EPS)
    return np.sum(mag[..., None] * away, axis=2)


def social_forces(
    pos: np.ndarray,
    vel: np.ndarray,
    goal: np.ndarray,
    desired_speed: np.ndarray,
    dt: float,
    params: SocialForceParams,
    walls: np.ndarray | None = None,
    present: np.ndarray | None = None,
) -> np.ndarray:
    """Total acceleration [S, N, 2] on every agent (inputs already checked); absent agents get 0."""
    if present is None:
        present = ~np.any(np.isnan(pos), axis=-1)
    p = np.where(present[..., None], pos, 0.0)
    v = np.where(present[..., None], np.nan_to_num(vel), 0.0)

    to_goal = goal - p
    dist_goal = _norm(to_goal)
    e = to_goal / np.maximum(dist_goal, _EPS)[..., None]
    e = np.where((dist_goal > _EPS)[..., None], e, 0.0)
    cruising = dist_goal > params.goal_tolerance
    v_des = np.where(cruising, desired_speed, 0.0)[..., None] * e
    force = (v_des - v) / params.tau

    n = p.shape[1]
    if n > 1:
        r = p[:, :, None, :] - p[:, None, :, :]  # r_ab = r_a - r_b, [S, a, b, 2]
        s = (v * dt)[:, None, :, :]  # step of b
        q = r - s
        nr = np.maximum(_norm(r), _EPS)
        nq = np.maximum(_norm(q), _EPS)
        ns2 = np.sum(s * s, axis=-1)
        b = 0.5 * np.sqrt(np.maximum((nr + nq) ** 2 - ns2, 0.0))
        grad_b = ((nr + nq) / (4.0 * np.maximum(b, _EPS)))[..., None] * (r / nr[..., None] + q / nq[..., None])
        f_ab = (params.v0 / params.sigma * np.exp(-b / params.sigma))[..., None] * grad_b
        # field of view: is the other agent (direction -f_ab) in front of a?
        cos_phi = np.cos(np.deg2rad(params.fov_half_angle_deg))
        seen = np.sum(e[:, :, None, :] * -f_ab, axis=-1) >= _norm(f_ab) * cos_phi
        w = np.where(seen, 1.0, params.fov_weight)
        pair = present[:, :, None] & present[:, None, :] & ~np.eye(n, dtype=bool)
        force = force + np.sum(np.where(pair, w, 0.0)[..., None] * f_ab, axis=2)

    if walls is not None:
        force = force + _wall_force(p, walls, params)
    return np.where(present[..., None], force, 0.0)


def _step(
    pos: np.ndarray,
    vel: np.ndarray,
    goal: np.ndarray,
    speed: np.ndarray,
    dt: float,
    params: SocialForceParams,
    walls: np.ndarray | None,
    fixed: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    present = ~np.any(np.isnan(pos), axis=-1)
    force = social_forces(pos, vel, goal, speed, dt, params, walls, present)
    new_vel = vel + dt * force
    cap = params.max_speed_factor * speed
    mag = _norm(new_vel)
    scale = np.where(mag > cap, cap / np.maximum(mag, _EPS), 1.0)
    new_vel = new_vel * scale[..., None]
    new_pos = pos + dt * new_vel
    move = present if fixed is None else present & ~fixed
    new_pos = np.where(move[..., None], new_pos, pos)
    new_vel = np.where(move[..., None], new_vel, vel)
    return new_pos, new_vel


def social_force_step(
    pos: ArrayLike,
    vel: ArrayLike,
    goal: ArrayLike,
    desired_speed: ArrayLike,
    dt: float,
    params: SocialForceParams = _DEFAULT,
    walls: ArrayLike | None = None,
    fixed: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One semi-implicit Euler step of the social force model for every scenario and agent.

    pos, vel, goal: float arrays [S, N, 2]; desired_speed [S, N]; walls: [W, 2, 2]
    segments shared by all scenarios or None; fixed: bool [S, N] agents that repel
    others but are not integrated (e.g. a robot driven by its own controller) or
    None. Returns (new_pos, new_vel). Agents with NaN position are absent (exert and
    feel no force). Fixed and absent agents are returned unchanged; the velocity of a
    fixed agent still shapes the ellipse it exerts on the others.
    """
    pos, vel, goal, speed, walls, fixed = _check_inputs(pos, vel, goal, desired_speed, dt, params, walls, fixed)
    return _step(pos, vel, goal, speed, dt, params, walls, fixed)


def simulate(
    pos0: ArrayLike,
    vel0: ArrayLike,
    goal: ArrayLike,
    desired_speed: ArrayLike,
    steps: int,
    dt: float,
    params: SocialForceParams = _DEFAULT,
    walls: ArrayLike | None = None,
    fixed: ArrayLike | None = None,
    *,
    on_step: Callable[[int], object] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``steps`` steps from (pos0, vel0): returns (pos [T+1, S, N, 2], vel [T+1, S, N, 2]).

    Index 0 is the initial state. ``on_step(k)`` (optional) is called after step k,
    e.g. to advance a progress bar.
    """
    pos, vel, goal, speed, walls, fixed = _check_inputs(pos0, vel0, goal, desired_speed, dt, params, walls, fixed)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise UsageError(f"steps must be a non-negative integer, got {steps!r}")
    out_pos = np.empty((steps + 1,) + pos.shape)
    out_vel = np.empty((steps + 1,) + pos.shape)
    out_pos[0], out_vel[0] = pos, vel
    for k in range(steps):
        pos, vel = _step(pos, vel, goal, speed, dt, params, walls, fixed)
        out_pos[k + 1], out_vel[k + 1] = pos, vel
        if on_step is not None:
            on_step(k + 1)
    return out_pos, out_vel
