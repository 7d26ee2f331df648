"""Episode dynamics of the synthetic world: robot controller and base, pedestrians, odometry drift.

Everything is simulated first at 20 Hz (the odometry rate) and kept as arrays; the
sensors (``synth.py``) then sample these arrays at their own stamps. Pedestrians are
moved by the social force model with the robot as a ``fixed`` agent.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from huron_data.geometry import wrap_angle
from huron_data.sim.social_force import SocialForceParams, social_force_step
from huron_data.sim.world import World, route_point, segment_distance

MODES = ("follow", "pressed", "backup", "rotate")
KINDS = ("oncoming", "same_direction", "crossing", "standing")

_SHIRTS = [
    (0.20, 0.20, 0.75),
    (0.70, 0.35, 0.15),
    (0.25, 0.60, 0.25),
    (0.85, 0.85, 0.85),
    (0.15, 0.15, 0.15),
    (0.20, 0.65, 0.85),
    (0.55, 0.25, 0.55),
    (0.30, 0.45, 0.65),
    (0.60, 0.60, 0.20),
    (0.35, 0.20, 0.10),
]
_TROUSERS = [(0.45, 0.30, 0.15), (0.12, 0.12, 0.14), (0.40, 0.50, 0.55), (0.30, 0.30, 0.32), (0.55, 0.40, 0.25)]
_SKIN = [(0.62, 0.72, 0.88), (0.48, 0.60, 0.78), (0.35, 0.45, 0.62), (0.22, 0.30, 0.45)]
_HAIR = [(0.05, 0.05, 0.06), (0.10, 0.18, 0.30), (0.45, 0.60, 0.75), (0.35, 0.35, 0.38)]


@dataclass(frozen=True)
class SynthParams:
    """Every tunable of a synthetic episode (written to ``truth.json``)."""

    dt: float = 0.05  # simulation step = odometry period [s]
    v_max: float = 0.5
    omega_max: float = 1.0
    accel: float = 1.0  # [m/s^2]
    alpha_max: float = 3.0  # [rad/s^2]
    lookahead: float = 1.0  # pure pursuit [m]
    robot_radius: float = 0.17
    slow_range: float = 2.5  # pedestrians closer than this in front slow the robot [m]
    stop_range: float = 0.7
    corridor_half_width: float = 0.6
    lateral_sigma: float = 0.15  # slowly varying deviation from the route centre line [m]
    lateral_tau: float = 20.0
    pressed_s: float = 0.3  # bumper held before the rescue manoeuvre starts
    backup_speed: float = 0.2
    backup_distance: float = 0.5
    rotate_angle_deg: float = 45.0
    rotate_speed: float = 0.8
    avoid_offset: float = 0.45
    avoid_length: float = 4.0
    obstacles_per_lap: float = 2.0
    obstacle_radius: tuple = (0.10, 0.16)
    obstacle_height: float = 0.12  # below the LiDAR plane, so only the bumper finds them
    busy_rate: float = 0.22  # pedestrian arrivals per second in busy episodes
    quiet_rate: float = 0.04
    busy_max: int = 14
    quiet_max: int = 4
    ped_speed: tuple = (1.15, 0.15, 0.7, 1.35)  # mean, sigma, min, max of the desired speed [m/s]
    ped_height: tuple = (1.55, 1.90)
    stride: float = 1.4  # gait cycle length [m]
    stand_time: tuple = (8.0, 40.0)
    ped_max_age: float = 150.0
    odom_scale_v: tuple = (0.01, 0.02)  # |scale error| range of v and omega
    odom_bias_sigma: float = 0.0008  # stationary sigma of the yaw-rate bias [rad/s]
    odom_bias_tau: float = 60.0
    social_force: dict = field(default_factory=lambda: asdict(SocialForceParams()))

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class EpisodeSim:
    """Arrays of one simulated episode on the 20 Hz grid ``t_s`` (seconds from the start)."""

    t_s: np.ndarray  # [K]
    pose: np.ndarray  # [K, 3] true world pose
    v: np.ndarray  # [K] true forward speed
    omega: np.ndarray  # [K]
    bumper: np.ndarray  # [K, 2] bool (left, right)
    mode: np.ndarray  # [K] index into MODES
    cmd: np.ndarray  # [K, 2] controller command in force at each step (updated at 10 Hz)
    odom_pose: np.ndarray  # [K, 3] pose in the odom frame (drifting)
    odom_twist: np.ndarray  # [K, 2] measured v, omega
    ped_pos: np.ndarray  # [K, N, 2] NaN = empty slot
    ped_vel: np.ndarray  # [K, N, 2]
    ped_id: np.ndarray  # [K, N] int, -1 = empty
    ped_phase: np.ndarray  # [K, N]
    ped_heading: np.ndarray  # [K, N]
    ped_standing: np.ndarray  # [K, N] bool
    peds: dict  # ped_id -> attributes (kind, height, colours)
    obstacles: np.ndarray  # [M, 3] (x, y, radius) low objects
    busy: bool
    T_world_odom: np.ndarray  # (x, y, yaw) = true start pose
    odom_drift: dict


class _Ped:
    __slots__ = ("pid", "kind", "waypoints", "wp", "speed", "stand_until", "age", "after_stand")

    def __init__(
        self,
        pid: int,
        kind: str,
        waypoints: np.ndarray,
        speed: float,
        stand_until: float | None = None,
        after_stand: np.ndarray | None = None,
    ) -> None:
        self.pid, self.kind, self.waypoints, self.wp, self.speed = pid, kind, waypoints, 0, speed
        self.stand_until, self.age, self.after_stand = stand_until, 0.0, after_stand


def _route_waypoints(world: World, s0: float, s1: float, lateral: float, step: float = 2.0) -> np.ndarray:
    n = max(2, int(np.ceil(abs(s1 - s0) / step)) + 1)
    s = np.linspace(s0, s1, n)
    p, h = route_point(world.route, s)
    normal = np.stack([-np.sin(h), np.cos(h)], axis=-1)
    return p + lateral * normal


def _clear_of_walls(world: World, pts: ArrayLike, margin: float = 0.35) -> bool:
    return all(segment_distance(p, world.walls).min() > margin for p in np.atleast_2d(pts))


def simulate_episode(
    world: World,
    minutes: float,
    rng_sim: np.random.Generator,
    rng_ped: np.random.Generator,
    rng_odom: np.random.Generator,
    params: SynthParams,
    busy: bool,
) -> EpisodeSim:
    """Run the robot and the pedestrians for ``minutes`` (plus one second of margin)."""
    P = params
    dt = P.dt
    n_steps = int(np.ceil((minutes * 60.0 + 1.0) / dt)) + 1
    L = world.route_length
    sf = SocialForceParams(**P.social_force)

    s_start = rng_sim.uniform(0, L)
    p0, h0 = route_point(world.route, s_start)
    pose = np.array([p0[0], p0[1], h0])
    n_obs = max(1, int(round(P.obstacles_per_lap * max(1.0, minutes * 60 * P.v_max / L))))
    obs: list[list[float]] = []
    while len(obs) < n_obs:
        s_o = s_start + rng_sim.uniform(8.0, max(10.0, min(L, minutes * 60 * P.v_max)))
        po, ho = route_point(world.route, s_o)
        lat = rng_sim.uniform(-0.15, 0.15)
        c = po + lat * np.array([-np.sin(ho), np.cos(ho)])
        if _clear_of_walls(world, c, 0.6):
            obs.append([c[0], c[1], rng_sim.uniform(*P.obstacle_radius)])
    obstacles = np.asarray(obs, dtype=float)

    n_slots = P.busy_max if busy else P.quiet_max
    rate = P.busy_rate if busy else P.quiet_rate
    K = n_steps
    out_pose = np.empty((K, 3))
    out_v, out_w = np.zeros(K), np.zeros(K)
    out_bump = np.zeros((K, 2), dtype=bool)
    out_mode = np.zeros(K, dtype=np.int8)
    out_cmd = np.zeros((K, 2))
    ped_pos = np.full((K, n_slots, 2), np.nan)
    ped_vel = np.zeros((K, n_slots, 2))
    ped_ids = np.full((K, n_slots), -1, dtype=np.int64)
    ped_phase = np.zeros((K, n_slots))
    ped_head = np.zeros((K, n_slots))
    ped_stand = np.zeros((K, n_slots), dtype=bool)

    slots: list[_Ped | None] = [None] * n_slots
    pos = np.full((n_slots, 2), np.nan)
    vel = np.zeros((n_slots, 2))
    phase = np.zeros(n_slots)
    heading = np.zeros(n_slots)
    peds: dict[int, dict] = {}
    next_id = [0]

    def spawn(kind: str | None = None) -> None:
        free = [i for i, p in enumerate(slots) if p is None]
        if not free:
            return
        kind = kind or KINDS[int(rng_ped.choice(4, p=[0.35, 0.25, 0.2, 0.2]))]
        s_r = world.route_project(pose[:2])
        m, sd, lo, hi = P.ped_speed
        speed = float(np.clip(rng_ped.normal(m, sd), lo, hi))
        lat = rng_ped.uniform(-0.9, 0.9)
        stand_until, after = None, None
        if kind == "oncoming":
            s0 = s_r + rng_ped.uniform(7.0, 16.0)
            wps = _route_waypoints(world, s0, s_r - rng_ped.uniform(6.0, 14.0), lat)
        elif kind == "same_direction":
            s0 = s_r + (rng_ped.uniform(-10.0, -4.0) if rng_ped.random() < 0.6 else rng_ped.uniform(5.0, 12.0))
            wps = _route_waypoints(world, s0, s0 + rng_ped.uniform(15.0, 30.0), lat)
        elif kind == "crossing":
            x0, y0, x1, y1 = world.hall
            a = np.array([rng_ped.uniform(x0 + 1, x1 - 1), y0 + 0.8])
            b = np.array([rng_ped.uniform(x0 + 1, x1 - 1), rng_ped.uniform(0.8, 2.2)])
            s_b = world.route_project(b)
            ahead = _route_waypoints(world, s_b, s_b + rng_ped.choice([-1.0, 1.0]) * rng_ped.uniform(6, 12), lat)
            wps = np.vstack([a, b, ahead[1:]])
            if rng_ped.random() < 0.5:
                wps = wps[::-1].copy()
        else:
            s0 = s_r + rng_ped.uniform(4.0, 15.0) * rng_ped.choice([-1.0, 1.0])
            side = rng_ped.choice([-1.0, 1.0])
            wps = _route_waypoints(world, s0, s0, side * rng_ped.uniform(0.6, 1.1))[:1]
            stand_until = rng_ped.uniform(*P.stand_time)
            direction = rng_ped.choice([-1.0, 1.0])
            after = _route_waypoints(world, s0, s0 + direction * rng_ped.uniform(10.0, 20.0), lat)
        start = wps[0]
        if not _clear_of_walls(world, start):
            return
        others = pos[~np.isnan(pos[:, 0])]
        if np.hypot(*(start - pose[:2])) < 3.0 or (len(others) and np.min(np.hypot(*(others - start).T)) < 1.0):
            return
        i = free[0]
        pid = next_id[0]
        next_id[0] += 1
        ped = _Ped(pid, kind, wps, speed, stand_until, after)
        if kind == "standing":
            ped.wp = 0
        slots[i] = ped
        pos[i] = start
        d = (wps[1] - wps[0]) if len(wps) > 1 else (pose[:2] - start)
        heading[i] = np.arctan2(d[1], d[0])
        vel[i] = 0.0 if kind == "standing" else speed * 0.8 * np.array([np.cos(heading[i]), np.sin(heading[i])])
        phase[i] = rng_ped.uniform(0, 2 * np.pi)
        peds[pid] = {
            "kind": kind,
            "height": float(rng_ped.uniform(*P.ped_height)),
            "desired_speed": speed,
            "shirt": tuple(
                np.clip(np.asarray(_SHIRTS[rng_ped.integers(len(_SHIRTS))]) * rng_ped.uniform(0.8, 1.15), 0, 1)
            ),
            "trousers": _TROUSERS[rng_ped.integers(len(_TROUSERS))],
            "skin": _SKIN[rng_ped.integers(len(_SKIN))],
            "hair": _HAIR[rng_ped.integers(len(_HAIR))],
        }

    for _ in range(n_slots // 2 if busy else 1):
        for _try in range(5):
            before = next_id[0]
            spawn()
            if next_id[0] > before:
                break

    # robot state
    v = w = 0.0
    cmd_v = cmd_w = 0.0
    mode = 0
    mode_t = 0.0
    mode_ref = pose.copy()  # the pose a rescue manoeuvre started from
    contact_side = 0.0
    bump_hold = (False, False)
    lateral = 0.0
    avoid = 0.0
    avoid_until = -1.0
    travelled = 0.0
    # odometry drift
    e_v = rng_odom.choice([-1, 1]) * rng_odom.uniform(*P.odom_scale_v)
    e_w = rng_odom.choice([-1, 1]) * rng_odom.uniform(*P.odom_scale_v)
    bias = rng_odom.normal(0, P.odom_bias_sigma)
    odom = np.zeros(3)
    out_odom = np.empty((K, 3))
    out_twist = np.zeros((K, 2))
    robot_desired = np.array([P.v_max])

    for k in range(K):
        t = k * dt
        # controller at 10 Hz
        if k % 2 == 0:
            lateral += (-lateral / P.lateral_tau) * 0.1 + P.lateral_sigma * np.sqrt(
                2 * 0.1 / P.lateral_tau
            ) * rng_sim.normal()
            if MODES[mode] == "follow":
                s_r = world.route_project(pose[:2])
                off = lateral + (avoid if travelled < avoid_until else 0.0)
                tp, th = route_point(world.route, s_r + P.lookahead)
                tp = tp + off * np.array([-np.sin(th), np.cos(th)])
                alpha = wrap_angle(np.arctan2(tp[1] - pose[1], tp[0] - pose[0]) - pose[2])
                v_des = P.v_max
                present = ~np.isnan(pos[:, 0])
                if present.any():
                    c, s = np.cos(pose[2]), np.sin(pose[2])
                    rel = pos[present] - pose[:2]
                    fx = c * rel[:, 0] + s * rel[:, 1]
                    fy = -s * rel[:, 0] + c * rel[:, 1]
                    front = (fx > 0) & (fx < P.slow_range) & (np.abs(fy) < P.corridor_half_width)
                    if front.any():
                        dmin = fx[front].min()
                        v_des = min(
                            v_des, P.v_max * np.clip((dmin - P.stop_range) / (P.slow_range - P.stop_range), 0, 1)
                        )
                    if np.min(np.hypot(fx, fy)) < 0.5:
                        v_des = 0.0
                if abs(alpha) > 1.0:
                    cmd_v, cmd_w = 0.0, float(np.sign(alpha) * 0.6)
                else:
                    kappa = 2.0 * np.sin(alpha) / P.lookahead
                    cmd_v = float(v_des)
                    cmd_w = float(np.clip(max(v_des, 0.15) * kappa, -P.omega_max, P.omega_max))
            elif MODES[mode] == "pressed":
                cmd_v, cmd_w = 0.0, 0.0
                if t - mode_t >= P.pressed_s:
                    mode, mode_t, mode_ref = 2, t, pose.copy()
            if MODES[mode] == "backup":
                cmd_v, cmd_w = -P.backup_speed, 0.0
                timeout = t - mode_t > P.backup_distance / P.backup_speed + 2.0
                if np.hypot(*(pose[:2] - mode_ref[:2])) >= P.backup_distance or timeout:
                    mode, mode_t, mode_ref = 3, t, pose.copy()
            if MODES[mode] == "rotate":
                away = -np.sign(contact_side) if contact_side != 0 else 1.0
                cmd_v, cmd_w = 0.0, float(away * P.rotate_speed)
                if abs(wrap_angle(pose[2] - mode_ref[2])) >= np.radians(P.rotate_angle_deg):
                    mode, mode_t = 0, t
                    avoid = away * P.avoid_offset
                    avoid_until = travelled + P.avoid_length
                    cmd_v, cmd_w = 0.0, 0.0
        # base: acceleration-limited tracking of the command, then collision check
        v += np.clip(cmd_v - v, -P.accel * dt, P.accel * dt)
        w += np.clip(cmd_w - w, -P.alpha_max * dt, P.alpha_max * dt)
        yaw_mid = pose[2] + 0.5 * w * dt
        new = np.array(
            [pose[0] + v * dt * np.cos(yaw_mid), pose[1] + v * dt * np.sin(yaw_mid), wrap_angle(pose[2] + w * dt)]
        )
        hit, side = _contact(world, obstacles, new, P.robot_radius)
        front = hit and abs(_bearing_of_contact(world, obstacles, new, P.robot_radius)) <= np.pi / 2
        if hit:
            new = np.array([pose[0], pose[1], new[2]])
            v = 0.0
            if front and MODES[mode] == "follow":
                mode, mode_t, contact_side = 1, t, side
                bump_hold = (side >= 0, side <= 0)
                cmd_v = cmd_w = 0.0
        if MODES[mode] == "pressed":
            bump = bump_hold
        else:
            bump = (side >= 0, side <= 0) if front else (False, False)
        travelled += abs(v) * dt
        pose = new
        out_pose[k], out_v[k], out_w[k] = pose, v, w
        out_bump[k] = bump
        out_mode[k] = mode
        out_cmd[k] = (cmd_v, cmd_w)
        # odometry with scale errors and a slowly varying yaw-rate bias
        bias += (-bias / P.odom_bias_tau) * dt + P.odom_bias_sigma * np.sqrt(
            2 * dt / P.odom_bias_tau
        ) * rng_odom.normal()
        vm, wm = v * (1 + e_v), w * (1 + e_w) + (bias if (abs(v) > 1e-6 or abs(w) > 1e-6) else 0.0)
        if k > 0:
            ym = odom[2] + 0.5 * wm * dt
            odom = np.array(
                [odom[0] + vm * dt * np.cos(ym), odom[1] + vm * dt * np.sin(ym), wrap_angle(odom[2] + wm * dt)]
            )
        out_odom[k], out_twist[k] = odom, (vm, wm)

        # pedestrians
        if rng_ped.random() < rate * dt:
            spawn()
        out_slots = _step_pedestrians(world, slots, pos, vel, phase, heading, pose, v, dt, sf, P, robot_desired)
        ped_pos[k], ped_vel[k], ped_phase[k], ped_head[k] = pos, vel, phase, heading
        for i, p in enumerate(slots):
            if p is not None:
                ped_ids[k, i] = p.pid
                ped_stand[k, i] = p.stand_until is not None
        for i in out_slots:
            slots[i] = None
            pos[i] = np.nan
            vel[i] = 0.0

    return EpisodeSim(
        t_s=np.arange(K) * dt,
        pose=out_pose,
        v=out_v,
        omega=out_w,
        bumper=out_bump,
        mode=out_mode,
        cmd=out_cmd,
        odom_pose=out_odom,
        odom_twist=out_twist,
        ped_pos=ped_pos,
        ped_vel=ped_vel,
        ped_id=ped_ids,
        ped_phase=ped_phase,
        ped_heading=ped_head,
        ped_standing=ped_stand,
        peds=peds,
        obstacles=obstacles,
        busy=busy,
        T_world_odom=out_pose[0].copy(),
        odom_drift={
            "scale_error_v": float(e_v),
            "scale_error_omega": float(e_w),
            "yaw_rate_bias_sigma": P.odom_bias_sigma,
            "yaw_rate_bias_tau_s": P.odom_bias_tau,
        },
    )


def _contact_points(world: World, obstacles: np.ndarray, pose: np.ndarray, radius: float) -> list[np.ndarray]:
    """The contact points of walls and low obstacles within ``radius`` of the robot centre."""
    out: list[np.ndarray] = []
    a = world.walls[:, 0]
    e = world.walls[:, 1] - a
    t = np.clip(np.einsum("wi,wi->w", pose[:2] - a, e) / np.einsum("wi,wi->w", e, e), 0, 1)
    cp = a + t[:, None] * e
    d = np.hypot(*(cp - pose[:2]).T)
    for i in np.nonzero(d < radius)[0]:
        out.append(cp[i])
    if len(obstacles):
        d = np.hypot(*(obstacles[:, :2] - pose[:2]).T)
        for i in np.nonzero(d < radius + obstacles[:, 2])[0]:
            out.append(obstacles[i, :2])
    return out


def _bearing_of_contact(world: World, obstacles: np.ndarray, pose: np.ndarray, radius: float) -> float:
    pts = _contact_points(world, obstacles, pose, radius + 0.005)
    if not pts:
        return np.pi
    b = [wrap_angle(np.arctan2(p[1] - pose[1], p[0] - pose[0]) - pose[2]) for p in pts]
    return float(b[int(np.argmin(np.abs(b)))])


def _contact(world: World, obstacles: np.ndarray, pose: np.ndarray, radius: float) -> tuple[bool, float]:
    """(in contact, side) with side > 0 left, < 0 right, 0 centre (front bumper split at +-0.25 rad)."""
    pts = _contact_points(world, obstacles, pose, radius)
    if not pts:
        return False, 0.0
    b = _bearing_of_contact(world, obstacles, pose, radius)
    return True, (0.0 if abs(b) < 0.25 else float(np.sign(b)))


def _step_pedestrians(
    world: World,
    slots: list[_Ped | None],
    pos: np.ndarray,
    vel: np.ndarray,
    phase: np.ndarray,
    heading: np.ndarray,
    robot_pose: np.ndarray,
    robot_v: float,
    dt: float,
    sf: SocialForceParams,
    P: SynthParams,
    robot_desired: np.ndarray,
) -> list[int]:
    """Advance all pedestrians one step in place; returns the slots that left the scene."""
    n = len(slots)
    goal = np.where(np.isnan(pos), 0.0, pos).copy()
    speed = np.zeros(n)
    done = []
    for i, p in enumerate(slots):
        if p is None:
            continue
        p.age += dt
        if p.stand_until is not None and p.after_stand is not None:  # a standing pedestrian, until it walks on
            if p.age >= p.stand_until:
                p.stand_until, p.waypoints, p.wp = None, np.vstack([pos[i], p.after_stand]), 1
            else:
                goal[i] = p.waypoints[0]
                continue
        wp = p.waypoints[p.wp]
        last = p.wp == len(p.waypoints) - 1
        if np.hypot(*(wp - pos[i])) < (0.5 if last else 1.0):
            if last or p.age > P.ped_max_age:
                done.append(i)
                continue
            p.wp += 1
            wp = p.waypoints[p.wp]
        if p.age > P.ped_max_age:
            done.append(i)
            continue
        goal[i] = wp
        speed[i] = p.speed
    c = np.array([np.cos(robot_pose[2]), np.sin(robot_pose[2])])
    all_pos = np.vstack([robot_pose[:2][None], pos])[None]
    all_vel = np.vstack([(robot_v * c)[None], vel])[None]
    all_goal = np.vstack([robot_pose[:2][None] + c, goal])[None]
    all_speed = np.concatenate([robot_desired, speed])[None]
    fixed = np.zeros((1, n + 1), dtype=bool)
    fixed[0, 0] = True
    new_pos, new_vel = social_force_step(all_pos, all_vel, all_goal, all_speed, dt, sf, world.walls, fixed)
    moving = ~np.isnan(pos[:, 0])
    pos[moving] = new_pos[0, 1:][moving]
    vel[moving] = new_vel[0, 1:][moving]
    spd = np.hypot(vel[:, 0], vel[:, 1])
    fast = moving & (spd > 0.15)
    if fast.any():
        target = np.arctan2(vel[fast, 1], vel[fast, 0])
        heading[fast] = wrap_angle(heading[fast] + 0.3 * wrap_angle(target - heading[fast]))
    phase[moving] = (phase[moving] + 2 * np.pi * spd[moving] * dt / P.stride) % (2 * np.pi)
    return done
