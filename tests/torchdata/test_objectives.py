"""The SACSoN objectives against hand-computed values, their gradients, and the predictor metrics."""

from __future__ import annotations

import math

import pytest
import torch

from huron_data.errors import UsageError
from huron_data.torchdata import (
    R_H,
    R_R,
    counterfactual_perturbation,
    integrate_unicycle,
    interaction_loss,
    personal_space_loss,
    predictor_metrics,
)
from huron_data.torchdata.objectives import unflatten_xz

DT = 1.0 / 3.0


def test_straight_line_and_turn_in_place():
    p = integrate_unicycle(torch.full((4,), 0.3), torch.zeros(4))
    assert torch.allclose(p[:, 0], torch.tensor([0.1, 0.2, 0.3, 0.4])) and torch.allclose(p[:, 1:], torch.zeros(4, 2))
    q = integrate_unicycle(torch.zeros(3), torch.full((3,), 0.6))
    assert torch.allclose(q[:, :2], torch.zeros(3, 2)) and torch.allclose(q[:, 2], torch.tensor([0.2, 0.4, 0.6]))


def test_constant_arc_lies_on_its_circle():
    v, w = 0.5, 1.0
    p = integrate_unicycle(torch.full((8,), v, dtype=torch.float64), torch.full((8,), w, dtype=torch.float64))
    t = torch.arange(1, 9, dtype=torch.float64) * DT
    radius = v / w
    assert torch.allclose(p[:, 0], radius * torch.sin(w * t), atol=1e-12)
    assert torch.allclose(p[:, 1], radius * (1 - torch.cos(w * t)), atol=1e-12)
    assert torch.allclose(p[:, 2], w * t)


def test_released_integrator_by_hand():
    v = torch.tensor([0.3, 0.3], dtype=torch.float64)
    w = torch.tensor([0.6, 0.6], dtype=torch.float64)
    p = integrate_unicycle(v, w, dt=0.33, method="sacson")
    # the released recursion: ry -= w dt; pz += v dt sin(-ry)/(-ry); px -= v dt sin(-ry/2)^2 / (-ry/2)
    ry, pz, px = 0.0, 0.0, 0.0
    for k in range(2):
        ry -= 0.6 * 0.33
        pz += 0.3 * 0.33 * math.sin(-ry) / (-ry)
        px -= 0.3 * 0.33 * math.sin(-ry / 2) / (-ry / 2) * math.sin(-ry / 2)
        assert p[k, 0].item() == pytest.approx(pz, abs=1e-12)
        assert p[k, 1].item() == pytest.approx(-px, abs=1e-12)
        assert p[k, 2].item() == pytest.approx(-ry, abs=1e-12)
    exact = integrate_unicycle(v, w, dt=0.33)
    assert torch.allclose(exact[0], p[0])  # the first step is the same arc


def test_counterfactual_perturbation_by_hand():
    h = torch.tensor([[[1.0, 0.0], [2.0, 0.0]]])
    g = torch.tensor([[[1.0, 1.0], [2.0, -2.0]]])
    # (1/2) * (1^2 + 2^2) = 2.5
    assert counterfactual_perturbation(h, g).item() == pytest.approx(2.5)
    h2 = torch.cat([h, h])
    g2 = torch.cat([g, h])
    assert counterfactual_perturbation(h2, g2, reduction="none").tolist() == pytest.approx([2.5, 0.0])
    assert counterfactual_perturbation(h2, g2, mask=torch.tensor([True, False])).item() == pytest.approx(2.5)
    assert counterfactual_perturbation(h2, g2).item() == pytest.approx(1.25)


def test_personal_space_by_hand():
    robot = torch.zeros(2, 3, 2)
    ped = torch.tensor(
        [
            [[1.0, 0.0], [0.5, 0.0], [0.3, 0.0]],  # one step outside R_h + R_r = 0.7: min is 0
            [[0.5, 0.0], [0.0, 0.3], [0.6, 0.0]],
        ]
    )  # all inside: min |0.7 - d| = 0.1 at d = 0.6
    assert R_H + R_R == pytest.approx(0.7)
    assert personal_space_loss(robot, ped, reduction="none").tolist() == pytest.approx([0.0, 0.1])
    assert personal_space_loss(robot, ped).item() == pytest.approx(0.05)


def test_interaction_by_hand():
    robot = torch.tensor([[[0.0, 0.0], [1.0, 0.0]]])
    ped = torch.tensor([[[3.0, 4.0], [1.0, 2.0]]])
    assert interaction_loss(robot, ped).item() == pytest.approx(2.0)


def test_gradients_flow_from_velocities():
    v = torch.full((2, 8), 0.3, requires_grad=True)
    w = torch.full((2, 8), 0.2, requires_grad=True)
    robot = integrate_unicycle(v, w)[..., :2]
    ped = torch.stack([torch.linspace(0.9, 1.1, 8), torch.full((8,), 0.2)], dim=-1).expand(2, 8, 2)
    ped_give_way = ped + 0.1
    loss = (
        personal_space_loss(robot, ped)
        + interaction_loss(robot, ped)
        + counterfactual_perturbation(robot, ped_give_way)
    )
    loss.backward()
    assert torch.isfinite(v.grad).all() and torch.isfinite(w.grad).all()
    assert v.grad.abs().sum() > 0 and w.grad.abs().sum() > 0


def test_personal_space_gradient_pushes_away():
    robot = torch.tensor([[[0.0, 0.0]]], requires_grad=True)
    ped = torch.tensor([[[0.4, 0.0]]])
    personal_space_loss(robot, ped).backward()
    assert robot.grad[0, 0, 0].item() == pytest.approx(1.0)  # d loss / d x_robot = +1: moving away (-x) lowers it


def test_unflatten_xz():
    flat = torch.tensor([[-1.0, -2.0, 3.0, 4.0]])  # x_cam = (-1, -2), z_cam = (3, 4)
    assert unflatten_xz(flat).tolist() == [[[3.0, 1.0], [4.0, 2.0]]]


def test_predictor_metrics():
    true = torch.tensor([[[1.0, 0.0], [2.0, 0.0]]])
    now = torch.tensor([[0.0, 0.0]])
    m = predictor_metrics(true.clone(), true, now)
    assert m["mse"] == 0.0 and m["cos_sim"] == pytest.approx(1.0)
    opposite = predictor_metrics(-true, true, now)
    assert opposite["cos_sim"] == pytest.approx(-1.0) and opposite["mse"] == pytest.approx((4 + 16) / 4)
    assert opposite["mse_norm"] == pytest.approx(opposite["mse"] / 100)


def test_bad_inputs():
    with pytest.raises(UsageError, match=r"unknown method 'euler'; valid values: 'exact', 'sacson'"):
        integrate_unicycle(torch.zeros(2), torch.zeros(2), method="euler")
    with pytest.raises(UsageError, match=r"robot_future must be a tensor \[\.\.\., N, 2\]"):
        personal_space_loss(torch.zeros(3), torch.zeros(3, 2))
    with pytest.raises(UsageError, match=r"unknown reduction 'sum'"):
        interaction_loss(torch.zeros(1, 2, 2), torch.zeros(1, 2, 2), reduction="sum")
