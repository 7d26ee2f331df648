"""Samples per second of the huron_data.torchdata datasets through a DataLoader, against GNM-style JPEG files.

    python benchmarks/bench_torch.py --dataset DATASET [--sim SIM_DIR] [--batches 12] [--workers 2]

For each task and layout: a DataLoader with ``--workers`` workers and batches of
``--batch-size`` (80, the paper's) drawn by the dataset's mixing batch sampler; the
first batch (worker start-up) is not timed. The baseline reads the very same policy
samples (same context and goal frames) the way GNM-style training code does: every
frame exported once as its own JPEG file (the full-size recorded image), then
``PIL.Image.open`` + ``resize`` to 256x128 per image per sample, converted to the same
tensors. Both run in the same process, interleaved, so machine load affects both alike.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import os
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from torch.utils.data import DataLoader
from torch.utils.data import Dataset as TorchMapDataset

from huron_data.format.reader import Dataset
from huron_data.torchdata import PolicyDataset, PredictorDataset


class GnmStyleFiles(TorchMapDataset):
    """The policy samples of ``tds``, images read from one JPEG file per frame with PIL (open + resize each)."""

    def __init__(self, tds: PolicyDataset, folder: Path, layout: str) -> None:
        self.tds, self.folder, self.layout = tds, folder, layout

    def __len__(self) -> int:
        return len(self.tds)

    def _load(self, episode: str, row: int) -> np.ndarray:
        with Image.open(self.folder / episode / f"{row:06d}.jpg") as im:
            return np.asarray(im.convert("RGB").resize((256, 128), Image.BILINEAR))

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        lab = self.tds.policy.labels(i)
        ids = self.tds.policy.episode_ids
        imgs = [self._load(ids[lab["episode"]], int(r)) for r in lab["context_rows"]]
        imgs.append(self._load(ids[lab["goal_episode"]], lab["goal_row"]))
        x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float()  # [n, 3, 128, 256] RGB
        if self.layout == "sacson":
            x = torch.roll(x, shifts=-64, dims=3).reshape(len(imgs), 3, 128, 2, 128).permute(0, 3, 1, 2, 4)
            image = (x.reshape(-1, 128, 128) - 127.5) / 127.5
        else:
            image = x / 255.0
        return {
            "image": image,
            "goal_pose": torch.from_numpy(lab["goal_pose"]),
            "future_poses": torch.from_numpy(lab["future_poses"]),
            "velocities": torch.from_numpy(lab["velocities"]),
        }


def export_frames(tds: PolicyDataset, folder: Path) -> int:
    """Every frame the samples use, as ``folder/<episode>/<row>.jpg`` (the recorded full-size JPEG bytes)."""
    ds, cam, n = tds.ds, tds.options.camera, 0
    for eid in tds.policy.episode_ids:
        (folder / eid).mkdir(parents=True, exist_ok=True)
        for row in range(len(ds.frames(eid, cam))):
            (folder / eid / f"{row:06d}.jpg").write_bytes(ds.image(eid, cam, row, size="full"))
            n += 1
    return n


def rate(
    dataset: TorchMapDataset, batch_sampler: Iterable[list[int]], workers: int, collate_fn: Callable | None = None
) -> float:
    kw = {"collate_fn": collate_fn} if collate_fn is not None else {}
    loader = DataLoader(dataset, batch_sampler=batch_sampler, num_workers=workers, **kw)
    it = iter(loader)
    next(it)
    t0, n = time.perf_counter(), 0
    for batch in it:
        n += len(next(iter(batch.values())))
    return n / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--sim", help="social force simulation for the predictor's mixed batches")
    ap.add_argument("--batches", type=int, default=12, help="timed batches per configuration (+1 warm-up)")
    ap.add_argument("--batch-size", type=int, default=80)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    print(
        f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}, torch {torch.__version__}, "
        f"workers {args.workers}, batch {args.batch_size}, {args.batches} timed batches"
    )
    rows = []
    n = args.batches + 1
    if Dataset(args.dataset).has_table("pedestrians", Dataset(args.dataset).episode_ids[0]):
        for layout in ("default", "sacson"):
            p = PredictorDataset(args.dataset, split="all", layout=layout, sim_root=args.sim)
            rows.append(
                (f"predictor {layout}", rate(p, p.batch_sampler(args.batch_size, num_batches=n), args.workers), None)
            )
    with tempfile.TemporaryDirectory() as tmp:
        for layout in ("sacson", "default"):
            tds = PolicyDataset(args.dataset, split="all", layout=layout)
            u8 = PolicyDataset(args.dataset, split="all", layout=layout, image_dtype="uint8")
            folder = Path(tmp) / "frames"
            if not folder.exists():
                print(f"exported {export_frames(tds, folder)} frames as JPEG files to {folder}")
            sampler = list(tds.batch_sampler(args.batch_size, num_batches=n))
            ours = rate(tds, sampler, args.workers)
            ours_u8 = rate(u8, sampler, args.workers, collate_fn=u8.collate)
            # uint8 batches, scaled on the accelerator (scale_images) as a training loop would
            ours_u8_raw = rate(u8, sampler, args.workers)
            gnm = rate(GnmStyleFiles(tds, folder, layout), sampler, args.workers)
            rows.append((f"policy {layout} (float32 samples)", ours, gnm))
            rows.append((f"policy {layout} (uint8 samples, float32 batches via collate)", ours_u8, gnm))
            rows.append((f"policy {layout} (uint8 batches, scaled on the device)", ours_u8_raw, gnm))
            rows.append((f"policy {layout}: GNM-style JPEG files (PIL open + resize)", gnm, None))
    print(f"\n{'configuration':64s} {'samples/s':>10s} {'vs GNM-style':>13s}")
    for name, r, base in rows:
        print(f"{name:64s} {r:10.1f} {('x%.1f' % (r / base)) if base else '':>13s}")


if __name__ == "__main__":
    main()
