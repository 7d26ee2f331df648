"""The SACSoN objectives as differentiable torch functions, and the predictor's Table III metrics.

Trajectories are ``[..., N, 2]`` positions in the current robot frame (REP-103, metres);
the losses return one value per sample ``[...]`` with ``reduction="none"``, or their
(masked) mean. For tensors of the ``sacson`` layout (flattened x_cam then z_cam) use
:func:`unflatten_xz` first; distances are the same in both frames.

- :func:`integrate_unicycle`: velocity commands (v, omega) to poses, dt = 1/3 s;
- :func:`counterfactual_perturbation`: J_cp = 1/N_s sum_i |h^gw_{t+i} - h_{t+i}|^2;
- :func:`personal_space_loss`: J_ps = min_i |R_h + R_r - clamp(d_i, 0, R_h + R_r)|;
- :func:`interaction_loss`: J_int = min_i |r_{t+i} - h_{t+i}|.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from huron_data.errors import UsageError

R_H = 0.45  # personal space [m]
R_R = 0.25  # robot radius [m]
DT = 1.0 / 3.0  # control period of the released code [s]
INTEGRATORS = ("exact", "sacson")


def _reduce(per_sample: torch.Tensor, mask: torch.Tensor | None, reduction: str) -> torch.Tensor:
    if reduction == "none":
        return per_sample if mask is None else per_sample * mask.to(per_sample.dtype)
    if reduction != "mean":
        raise UsageError(f"unknown reduction {reduction!r}; valid values: 'mean', 'none'")
    if mask is None:
        return per_sample.mean()
    m = mask.to(per_sample.dtype)
    return (per_sample * m).sum() / m.sum().clamp_min(1.0)


def _check_traj(name: str, x: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor) or x.dim() < 2 or x.shape[-1] != 2:
        shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise UsageError(f"{name} must be a tensor [..., N, 2] of positions (x, y), got {shape}")


def unflatten_xz(flat: torch.Tensor) -> torch.Tensor:
    """A ``sacson``-layout trajectory [..., 2N] (N x_cam values, then N z_cam) as REP-103 points [..., N, 2]."""
    n = flat.shape[-1] // 2
    return torch.stack([flat[..., n:], -flat[..., :n]], dim=-1)


def integrate_unicycle(v: torch.Tensor, omega: torch.Tensor, dt: float = DT, method: str = "exact") -> torch.Tensor:
    """Poses [..., N, 3] (x, y, yaw; REP-103, start at the origin) after each of N commands (v, omega) [..., N].

    ``"exact"`` follows each command as an arc for ``dt``: the chord ``v dt sinc(omega dt / 2)``
    along the mid-arc heading (what :class:`~huron_data.torchdata.PolicyDataset` inverts for its velocity
    labels). ``"sacson"`` is the released code's update (its ``sinc_apx`` recursion on the
    accumulated yaw), returned in REP-103 (x = z_cam, y = -x_cam, yaw = -ry).
    """
    if method not in INTEGRATORS:
        raise UsageError(f"unknown method {method!r}; valid values: {', '.join(map(repr, INTEGRATORS))}")
    if v.shape != omega.shape:
        raise UsageError(f"v and omega must have one shape [..., N], got {tuple(v.shape)} and {tuple(omega.shape)}")
    a = omega * dt
    yaw = torch.cumsum(a, dim=-1)
    if method == "exact":
        mid = yaw - a / 2.0
        chord = v * dt * torch.sinc(a / (2.0 * math.pi))
        x = torch.cumsum(chord * torch.cos(mid), dim=-1)
        y = torch.cumsum(chord * torch.sin(mid), dim=-1)
    else:
        step = v * dt
        z_inc = step * torch.sinc(yaw / math.pi)
        x_inc = step * torch.sinc(yaw / (2.0 * math.pi)) * torch.sin(yaw / 2.0)
        x = torch.cumsum(z_inc, dim=-1)
        y = torch.cumsum(x_inc, dim=-1)
    return torch.stack([x, y, yaw], dim=-1)


def counterfactual_perturbation(
    h_pred: torch.Tensor, h_give_way: torch.Tensor, mask: torch.Tensor | None = None, reduction: str = "mean"
) -> torch.Tensor:
    """J_cp: mean over the N_s steps of the squared distance between the two counterfactual predictions.

    ``h_pred`` is f_psi(h_past, r_past, r_future) for the policy's future, ``h_give_way`` the
    prediction with a stopped robot, f_psi(h_past, r_past, 0); both [..., N_s, 2].
    ``mask`` [...] (e.g. ``ped_mask``) leaves out samples without a pedestrian.
    """
    _check_traj("h_pred", h_pred)
    _check_traj("h_give_way", h_give_way)
    per = ((h_give_way - h_pred) ** 2).sum(dim=-1).mean(dim=-1)
    return _reduce(per, mask, reduction)


def personal_space_loss(
    robot_future: torch.Tensor,
    ped_future: torch.Tensor,
    r_h: float = R_H,
    r_r: float = R_R,
    mask: torch.Tensor | None = None,
    reduction: str = "mean",
) -> torch.Tensor:
    """J_ps = min_i |R_h + R_r - clamp(d_i, 0, R_h + R_r)|, d_i = |r_{t+i} - h_{t+i}| (the paper's min form)."""
    _check_traj("robot_future", robot_future)
    _check_traj("ped_future", ped_future)
    radius = r_h + r_r
    d = torch.linalg.vector_norm(robot_future - ped_future, dim=-1)
    per = (radius - d.clamp(0.0, radius)).abs().amin(dim=-1)
    return _reduce(per, mask, reduction)


def interaction_loss(
    robot_future: torch.Tensor, ped_future: torch.Tensor, mask: torch.Tensor | None = None, reduction: str = "mean"
) -> torch.Tensor:
    """J_int = min_i |r_{t+i} - h_{t+i}|: the closest approach, minimised by the data collection policy."""
    _check_traj("robot_future", robot_future)
    _check_traj("ped_future", ped_future)
    per = torch.linalg.vector_norm(robot_future - ped_future, dim=-1).amin(dim=-1)
    return _reduce(per, mask, reduction)


@torch.no_grad()
def predictor_metrics(
    pred_future: torch.Tensor, true_future: torch.Tensor, ped_now: torch.Tensor, norm: float = 10.0
) -> dict[str, float]:
    """Table III metrics of a pedestrian predictor over a batch of [B, N, 2] futures (robot frame, metres).

    ``mse``: mean squared error of the positions (m^2); ``mse_norm``: the same in the released
    code's units (positions / ``norm``); ``cos_sim``: cosine similarity of predicted vs true
    position vectors as in GNM, measured from the pedestrian's current position ``ped_now`` [B, 2]
    (the pedestrian's own waypoints); ``cos_sim_robot``: the same for positions in the robot frame.
    """
    _check_traj("pred_future", pred_future)
    _check_traj("true_future", true_future)
    mse = F.mse_loss(pred_future, true_future)
    now = ped_now.unsqueeze(-2)
    cos = F.cosine_similarity(pred_future - now, true_future - now, dim=-1, eps=1e-8)
    cos_robot = F.cosine_similarity(pred_future, true_future, dim=-1, eps=1e-8)
    return {
        "mse": float(mse),
        "mse_norm": float(mse) / norm**2,
        "cos_sim": float(cos.mean()),
        "cos_sim_robot": float(cos_robot.mean()),
    }
