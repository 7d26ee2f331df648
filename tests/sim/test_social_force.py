"""Physics of the social force model, checked against what the model must do."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.errors import UsageError
from huron_data.sim.social_force import SocialForceParams, simulate, social_force_step

DT = 1.0 / 3.0


def _one(*agents):
    """Arrays [1, N, ...] from (pos, vel, goal, speed) per agent."""
    pos = np.array([[a[0] for a in agents]], dtype=float)
    vel = np.array([[a[1] for a in agents]], dtype=float)
    goal = np.array([[a[2] for a in agents]], dtype=float)
    speed = np.array([[a[3] for a in agents]], dtype=float)
    return pos, vel, goal, speed


def test_lone_agent_cruises_at_desired_speed_and_arrives():
    pos, vel, goal, speed = _one(((0.0, 0.0), (0.0, 0.0), (6.0, 3.0), 1.1))
    p, v = simulate(pos, vel, goal, speed, 60, DT)
    dist = np.linalg.norm(p[:, 0, 0] - goal[0, 0], axis=-1)
    spd = np.linalg.norm(v[:, 0, 0], axis=-1)
    cruise = (dist > 1.0) & (np.arange(len(dist)) > 6)  # after the start-up transient, before arrival
    assert cruise.sum() >= 8
    np.testing.assert_allclose(spd[cruise], 1.1, rtol=0.02)
    assert dist[-1] <= SocialForceParams().goal_tolerance
    assert spd[-1] < 1e-3  # decelerated to a stop
    # it walked straight toward the goal
    direction = np.array([6.0, 3.0]) / np.hypot(6.0, 3.0)
    xy = p[:, 0, 0]
    lateral = np.abs(xy[:, 0] * direction[1] - xy[:, 1] * direction[0])
    assert lateral.max() < 1e-9


def test_head_on_agents_keep_distance_and_both_arrive():
    pos, vel, goal, speed = _one(
        ((-5.0, 0.05), (0.8, 0.0), (5.0, 0.05), 0.8),
        ((5.0, -0.05), (-0.8, 0.0), (-5.0, -0.05), 0.8),
    )
    p, _ = simulate(pos, vel, goal, speed, 60, DT)
    gap = np.linalg.norm(p[:, 0, 0] - p[:, 0, 1], axis=-1)
    assert gap.min() > 0.3
    np.testing.assert_array_less(np.linalg.norm(p[-1, 0] - goal[0], axis=-1), 0.2 + 1e-9)
    # they passed each other: each ends on the far side
    assert p[-1, 0, 0, 0] > 4.5 and p[-1, 0, 1, 0] < -4.5


def test_without_repulsion_head_on_agents_would_collide():
    pos, vel, goal, speed = _one(
        ((-5.0, 0.05), (0.8, 0.0), (5.0, 0.05), 0.8),
        ((5.0, -0.05), (-0.8, 0.0), (-5.0, -0.05), 0.8),
    )
    p, _ = simulate(pos, vel, goal, speed, 60, DT, SocialForceParams(v0=0.0))
    assert np.linalg.norm(p[:, 0, 0] - p[:, 0, 1], axis=-1).min() < 0.2


def test_mirror_about_x_axis_gives_mirrored_paths():
    rng = np.random.default_rng(5)
    pos = rng.uniform(-4, 4, (3, 4, 2))
    goal = rng.uniform(-4, 4, (3, 4, 2))
    vel = rng.uniform(-0.5, 0.5, (3, 4, 2))
    speed = rng.uniform(0.3, 1.2, (3, 4))
    walls = np.array([[[-6.0, 2.5], [6.0, 3.5]], [[1.0, -5.0], [1.5, -1.0]]])
    flip = np.array([1.0, -1.0])
    p, v = simulate(pos, vel, goal, speed, 40, DT, walls=walls)
    pm, vm = simulate(pos * flip, vel * flip, goal * flip, speed, 40, DT, walls=walls * flip)
    np.testing.assert_allclose(pm, p * flip, atol=1e-9, rtol=0)
    np.testing.assert_allclose(vm, v * flip, atol=1e-9, rtol=0)


def test_agent_walking_along_a_wall_never_crosses_it():
    wall = np.array([[[-10.0, 0.0], [10.0, 0.0]]])
    # starts 0.4 m above the wall; its goal lies 1 m beyond the wall, so it is pressed toward it
    pos, vel, goal, speed = _one(((-6.0, 0.4), (1.0, 0.0), (6.0, -1.0), 1.0))
    p, _ = simulate(pos, vel, goal, speed, 80, DT, walls=wall)
    assert np.all(p[:, 0, 0, 1] > 0.05)
    assert p[-1, 0, 0, 0] > 5.0  # it slid along the wall toward the goal's x


def test_parallel_agent_is_pushed_off_a_nearby_wall():
    wall = np.array([[[-10.0, 0.0], [10.0, 0.0]]])
    pos, vel, goal, speed = _one(((-6.0, 0.3), (1.0, 0.0), (6.0, 0.3), 1.0))
    p, _ = simulate(pos, vel, goal, speed, 30, DT, walls=wall)
    assert np.all(p[:, 0, 0, 1] >= 0.3 - 1e-12)
    assert p[:, 0, 0, 1].max() > 0.4


def test_batch_of_scenarios_equals_each_alone():
    rng = np.random.default_rng(1)
    s, n = 7, 5
    pos = rng.uniform(-5, 5, (s, n, 2))
    goal = rng.uniform(-5, 5, (s, n, 2))
    vel = rng.uniform(-1, 1, (s, n, 2))
    speed = rng.uniform(0.0, 1.3, (s, n))
    pos[2, 3] = np.nan  # an absent agent
    fixed = rng.random((s, n)) < 0.2
    walls = np.array([[[-3.0, -3.0], [3.0, -2.0]]])
    p, v = simulate(pos, vel, goal, speed, 30, DT, walls=walls, fixed=fixed)
    for i in range(s):
        pi, vi = simulate(
            pos[i : i + 1],
            vel[i : i + 1],
            goal[i : i + 1],
            speed[i : i + 1],
            30,
            DT,
            walls=walls,
            fixed=fixed[i : i + 1],
        )
        np.testing.assert_allclose(p[:, i : i + 1], pi, atol=1e-12, rtol=0, equal_nan=True)
        np.testing.assert_allclose(v[:, i : i + 1], vi, atol=1e-12, rtol=0, equal_nan=True)


def test_standing_agent_holds_its_place_and_still_repels():
    # a walker heads straight through a standing agent
    pos, vel, goal, speed = _one(
        ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0),
        ((-4.0, 0.02), (0.8, 0.0), (4.0, 0.02), 0.8),
    )
    p, v = simulate(pos, vel, goal, speed, 40, DT)
    np.testing.assert_array_equal(p[:, 0, 0], 0.0)
    np.testing.assert_array_equal(v[:, 0, 0], 0.0)
    assert np.linalg.norm(p[:, 0, 1], axis=-1).min() > 0.3
    assert p[-1, 0, 1, 0] > 3.7


def test_fixed_agent_is_not_integrated_but_repels():
    pos, vel, goal, speed = _one(
        ((0.0, 0.0), (0.5, 0.0), (5.0, 0.0), 0.5),
        ((-4.0, 0.02), (0.8, 0.0), (4.0, 0.02), 0.8),
    )
    fixed = np.array([[True, False]])
    p, v = simulate(pos, vel, goal, speed, 40, DT, fixed=fixed)
    assert np.all(p[:, 0, 0] == pos[0, 0])
    assert np.all(v[:, 0, 0] == vel[0, 0])
    free, _ = simulate(pos[:, 1:], vel[:, 1:], goal[:, 1:], speed[:, 1:], 40, DT)
    assert np.abs(p[:, 0, 1, 1] - free[:, 0, 0, 1]).max() > 0.2  # it swerved around the fixed agent


def test_absent_agent_exerts_and_feels_nothing():
    pos, vel, goal, speed = _one(
        ((0.5, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0),
        ((-4.0, 0.0), (0.8, 0.0), (4.0, 0.0), 0.8),
    )
    pos[0, 0] = np.nan
    p, _ = simulate(pos, vel, goal, speed, 30, DT)
    alone, _ = simulate(pos[:, 1:], vel[:, 1:], goal[:, 1:], speed[:, 1:], 30, DT)
    np.testing.assert_array_equal(p[:, 0, 1], alone[:, 0, 0])
    assert np.all(np.isnan(p[:, 0, 0]))


def test_speed_never_exceeds_the_cap():
    rng = np.random.default_rng(2)
    pos = rng.uniform(-1, 1, (4, 6, 2))  # crowded: strong repulsion
    goal = -pos
    speed = rng.uniform(0.2, 1.0, (4, 6))
    _, v = simulate(pos, np.zeros_like(pos), goal, speed, 30, DT)
    cap = SocialForceParams().max_speed_factor * speed
    assert np.all(np.linalg.norm(v, axis=-1) <= cap + 1e-12)


def test_field_of_view_weakens_repulsion_from_behind():
    params = SocialForceParams()
    ahead = _one(((0.0, 0.0), (0.0, 0.0), (5.0, 0.0), 1.0), ((0.8, 0.0), (0.0, 0.0), (0.8, 0.0), 0.0))
    behind = _one(((0.0, 0.0), (0.0, 0.0), (5.0, 0.0), 1.0), ((-0.8, 0.0), (0.0, 0.0), (-0.8, 0.0), 0.0))
    _, va = social_force_step(*ahead, DT, params)
    _, vb = social_force_step(*behind, DT, params)
    drive = DT * 1.0 / params.tau
    push_ahead = drive - va[0, 0, 0]  # slowed down by the agent in front
    push_behind = vb[0, 0, 0] - drive  # sped up by the agent behind
    assert push_ahead > 0 and push_behind > 0
    np.testing.assert_allclose(push_behind / push_ahead, params.fov_weight, rtol=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pos": np.zeros((2, 2))}, "pos must be a float array"),
        ({"desired_speed": np.ones((1, 3))}, "desired_speed has shape"),
        ({"dt": 1.5}, "below 2 \\* tau"),
        ({"walls": np.zeros((3, 2))}, "walls must be segments"),
        ({"fixed": np.ones((1, 2))}, "fixed must be a bool array"),
        ({"params": SocialForceParams(sigma=0.0)}, "SocialForceParams.sigma"),
    ],
)
def test_bad_inputs_name_the_argument(kwargs, match):
    args = dict(
        pos=np.zeros((1, 2, 2)), vel=np.zeros((1, 2, 2)), goal=np.ones((1, 2, 2)), desired_speed=np.ones((1, 2)), dt=DT
    )
    args.update(kwargs)
    with pytest.raises(UsageError, match=match):
        social_force_step(**args)
