"""Train a small pedestrian predictor f_psi (SACSoN's FC1/FC2 MLP) on real + social force samples.

    python examples/train_predictor.py --dataset DATASET --sim SIM_DIR --steps 300

Every batch is half real (the dataset's pedestrians tables) and half simulated (the
social force scenarios). The model predicts the pedestrian's 8 future positions in the
current robot frame from its past, the robot's past and the robot's future: each 1/3 s
step is the pedestrian's last step (constant velocity) plus a learned correction, a tanh
scaled to 1.5 m/s whose last layer starts at zero, so the untrained model is the
constant-velocity baseline and training can only start from there. Held-out metrics
(Table III: MSE and cosine similarity, on the real samples of the episodes of the val and
test splits) are compared with that baseline. ``--out`` saves the weights for train_policy.py.
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn
from torch.utils.data import ConcatDataset, DataLoader

from huron_data import TorchDataset
from huron_data.torchdata import predictor_metrics

NORM = 10.0  # the released code clamps positions to +-10 m and divides by 10
SPEED_LIMIT = 1.5  # m/s
DT = 1.0 / 3.0


class PedestrianPredictor(nn.Module):
    """FC1 encodes (pedestrian past, robot past); FC2 adds the robot future and outputs per-step corrections
    to the constant-velocity steps (its last layer zero at first: the untrained model predicts constant velocity)."""

    def __init__(self, n_past: int = 8, n_future: int = 8, width: int = 64) -> None:
        super().__init__()
        self.n_future = n_future

        def block(i: int, o: int) -> list[nn.Module]:
            return [nn.Linear(i, o), nn.BatchNorm1d(o), nn.ReLU()]

        self.fc1 = nn.Sequential(*block(4 * n_past, width), *block(width, width), *block(width, 32))
        last = nn.Linear(32, 2 * n_future)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
        self.fc2 = nn.Sequential(*block(32 + 2 * n_future, width), *block(width, 32), last, nn.Tanh())

    def forward(self, ped_past: torch.Tensor, robot_past: torch.Tensor, robot_future: torch.Tensor) -> torch.Tensor:
        """Positions [B, 8, 2] in metres from inputs in metres (robot frame)."""
        b = ped_past.shape[0]
        p = (ped_past.clamp(-NORM, NORM) / NORM).reshape(b, -1)
        r = (robot_past.clamp(-NORM, NORM) / NORM).reshape(b, -1)
        f = (robot_future.clamp(-NORM, NORM) / NORM).reshape(b, -1)
        z = self.fc1(torch.cat([p, r], dim=1))
        correction = self.fc2(torch.cat([z, f], dim=1)).reshape(b, self.n_future, 2) * (SPEED_LIMIT * DT)
        last_step = (ped_past[:, -1] - ped_past[:, -2])[:, None, :]
        return ped_past[:, -1:, :] + torch.cumsum(last_step + correction, dim=1)


def constant_velocity(ped_past: torch.Tensor, n_future: int = 8) -> torch.Tensor:
    v = ped_past[:, -1] - ped_past[:, -2]
    k = torch.arange(1, n_future + 1, dtype=ped_past.dtype)[None, :, None]
    return ped_past[:, -1:, :] + k * v[:, None, :]


@torch.no_grad()
def evaluate(model: nn.Module, loader: DataLoader) -> tuple[dict[str, float], dict[str, float], int]:
    model.eval()
    pred, cv, true, now = [], [], [], []
    for b in loader:
        pred.append(model(b["ped_past"], b["robot_past"], b["robot_future"]))
        cv.append(constant_velocity(b["ped_past"]))
        true.append(b["ped_future"])
        now.append(b["ped_past"][:, -1])
    model.train()
    true, now = torch.cat(true), torch.cat(now)
    return predictor_metrics(torch.cat(pred), true, now), predictor_metrics(torch.cat(cv), true, now), len(true)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True, help="converted dataset with pedestrians tables")
    ap.add_argument("--sim", help="social force simulation directory (huron-data simulate -o); omit for real data only")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--batch-size", type=int, default=80)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--eval-split", default="val+test", choices=["val", "test", "val+test"], help="held-out episodes to score"
    )
    ap.add_argument("--out", help="save the trained weights here (state_dict)")
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)

    t0 = time.time()
    train = TorchDataset(args.dataset, task="predictor", split="train", sim_root=args.sim, seed=args.seed)
    held_parts = [
        TorchDataset(args.dataset, task="predictor", split=split, seed=args.seed)
        for split in args.eval_split.split("+")
    ]
    held = ConcatDataset(held_parts)
    print(train, *held_parts, sep="\n")
    loader = train.loader(args.batch_size, num_batches=args.steps, num_workers=args.workers)
    eval_loader = DataLoader(held, batch_size=256, shuffle=False)

    model = PedestrianPredictor(train.options.n_past + 1, train.options.n_future)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps, pct_start=0.1)
    before, baseline, n_eval = evaluate(model, eval_loader)
    print(f"held-out {args.eval_split}: {n_eval} real samples; untrained mse {before['mse']:.4f} m^2")
    every = max(1, args.steps // 10)
    running = []
    for step, b in enumerate(loader, 1):
        pred = model(b["ped_past"], b["robot_past"], b["robot_future"])
        loss = nn.functional.mse_loss(pred / NORM, b["ped_future"] / NORM)  # the released code's units
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        running.append(loss.item())
        if step % every == 0 or step == args.steps:
            real = b["source"] == 0
            print(
                f"step {step:5d}  loss {sum(running) / len(running):.5f}  (batch: {int(real.sum())} real, "
                f"{int((~real).sum())} sim)  {time.time() - t0:.1f} s"
            )
            running = []
    after, baseline, _ = evaluate(model, eval_loader)
    print(f"\nTable III metrics on the held-out {args.eval_split} split ({n_eval} real samples, 8 steps of 1/3 s):")
    print(f"  {'':22s} {'MSE [m^2]':>10s} {'MSE (/10 m)':>12s} {'cos sim':>8s} {'cos sim (robot frame)':>22s}")
    for name, m in (("constant velocity", baseline), ("predictor (ours)", after)):
        print(f"  {name:22s} {m['mse']:10.4f} {m['mse_norm']:12.5f} {m['cos_sim']:8.3f} {m['cos_sim_robot']:22.3f}")
    if args.out:
        torch.save(model.state_dict(), args.out)
        print(f"weights saved to {args.out}")
    print(f"total {time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
