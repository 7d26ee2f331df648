"""Train a small navigation policy on the sacson layout (48 x 128 x 128 images), optionally with J_cp and J_ps.

    python examples/train_policy.py --dataset DATASET --steps 200 [--predictor pred.pt]

A small CNN maps the current image, 6 past images and the subgoal image (front/back halves
of the spherical camera, 48 channels) to 8 velocity commands, limited by scaled tanh to
v in [0, 0.5] m/s and omega in [-1, 1] rad/s. The commands are integrated (unicycle,
dt = 1/3 s) into future poses and trained against the recorded future trajectory and
velocities; half of every batch has a subgoal chained from another trajectory. With
``--predictor`` (weights from train_predictor.py) the frozen predictor adds the paper's
w_cp J_cp + w_ps J_ps on samples with a pedestrian (``ped_mask``).
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn

from huron_data import TorchDataset
from huron_data.torchdata import counterfactual_perturbation, integrate_unicycle, personal_space_loss
from huron_data.torchdata.objectives import unflatten_xz

V_MAX, W_MAX = 0.5, 1.0
W_CP, W_PS = 10.0, 100.0


class SmallPolicy(nn.Module):
    def __init__(self, in_channels: int = 48, steps: int = 8) -> None:
        super().__init__()
        layers = [nn.Conv2d(in_channels, 32, 4, stride=4, bias=False), nn.BatchNorm2d(32), nn.ReLU()]  # 128 -> 32
        c = 32
        for out in (48, 64, 96, 128):
            layers += [nn.Conv2d(c, out, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(out), nn.ReLU()]
            c = out
        self.cnn = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())
        self.head = nn.Sequential(nn.Linear(c, 128), nn.ReLU(), nn.Linear(128, 2 * steps))
        self.steps = steps

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = torch.tanh(self.head(self.cnn(image))).reshape(-1, self.steps, 2)
        v = (out[..., 0] + 1.0) * (V_MAX / 2.0)  # [0, V_MAX]
        w = out[..., 1] * W_MAX
        return v, w


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--split", default="all", choices=["train", "val", "test", "all"])
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--predictor", help="weights of examples/train_predictor.py to add J_cp and J_ps")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    t0 = time.time()
    data = TorchDataset(args.dataset, task="policy", split=args.split, layout="sacson", seed=args.seed)
    print(data)
    # the fast way: float32 batches, uint8 images through reused shared memory, scaled once per batch
    loader = data.loader(
        args.batch_size, num_batches=args.steps, num_workers=args.workers, persistent_workers=args.workers > 0
    )
    model = SmallPolicy(in_channels=data[0]["image"].shape[0])
    predictor = None
    if args.predictor:
        import sys
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from train_predictor import PedestrianPredictor

        predictor = PedestrianPredictor()
        predictor.load_state_dict(torch.load(args.predictor))
        predictor.eval().requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    every = max(1, args.steps // 10)
    logs: dict[str, list] = {}
    for step, b in enumerate(loader, 1):
        v, w = model(b["image"])
        poses = integrate_unicycle(v, w)  # REP-103, [B, 8, 3]
        target = unflatten_xz(b["future_traj"])  # sacson layout -> REP-103 points
        vw = b["vw"].reshape(-1, 8, 2)
        parts = {
            "pose": nn.functional.mse_loss(poses[..., :2], target),
            "vel": nn.functional.mse_loss(
                torch.stack([v, w], -1), vw.clamp(torch.tensor([0.0, -W_MAX]), torch.tensor([V_MAX, W_MAX]))
            ),
        }
        if predictor is not None and b["ped_mask"].any():
            m = b["ped_mask"]
            ped_past, robot_past = unflatten_xz(b["ped_past"]).flip(1), unflatten_xz(b["robot_past"]).flip(1)
            h = predictor(ped_past, robot_past, poses[..., :2])
            h_gw = predictor(ped_past, robot_past, torch.zeros_like(poses[..., :2]))
            parts["cp"] = W_CP * counterfactual_perturbation(h, h_gw, mask=m)
            parts["ps"] = W_PS * personal_space_loss(poses[..., :2], h, mask=m)
        loss = sum(parts.values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        for k, val in parts.items():
            logs.setdefault(k, []).append(val.item())
        if step % every == 0 or step == args.steps:
            text = "  ".join(f"{k} {sum(x) / len(x):.4f}" for k, x in logs.items())
            print(
                f"step {step:5d}  {text}  chained {int(b['goal_chained'].sum())}/{len(b['goal_chained'])}  "
                f"{time.time() - t0:.1f} s"
            )
            logs = {}
    print(f"total {time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
