"""Samples per second of the huron_data.torchdata datasets through a DataLoader, against GNM-style JPEG files.

    python benchmarks/bench_torch.py --dataset DATASET [--sim SIM_DIR] [--batches 40] [--workers 2] [--repeat 3]

For each task and layout: ``--workers`` workers and batches of ``--batch-size`` (80, the
paper's) drawn by the dataset's mixing batch sampler; the first batch (worker start-up) is
not timed, and is printed apart (seconds to the first batch). Policy configurations, all
with the default options unless named:

- ``tds.loader(80, num_workers=2)``, the default loader (float32 batches; the workers write
  uint8 images and labels into reused shared-memory slots, the main process scales the images
  once per batch into reused buffers);
- ``DataLoader(tds, batch_sampler=...)`` with ``default_collate``: float32 samples made in the
  workers (the default way before issue 15);
- ``image_dtype="uint8"`` with ``collate_fn=tds.collate`` (float32 batches made in the workers),
  and without (uint8 batches, to scale on the device);
- GNM style: the very same samples (same context and goal frames) read the way GNM-style
  training code does: every frame exported once as its own JPEG file (the full-size recorded
  image), then ``PIL.Image.open`` + ``resize`` to 256x128 per image per sample (split as the
  sacson layout splits the camera's model: a dual fisheye cut at W/2 and masked, an
  equirectangular panorama centred on forward).

All run in the same process, interleaved, ``--repeat`` rounds (medians), so machine load
affects them alike; the load average is printed with each round.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import os
import statistics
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
            # as the layout does: an equirectangular image centred on forward (rolled), a dual fisheye cut at W/2
            # and masked to -1 outside the lenses and on the robot's body
            split = self.tds.camera_prepared[lab["episode"]]
            if split.model == "equirectangular":
                x = torch.roll(x, shifts=-64, dims=3)
            else:
                x = x * torch.from_numpy(split.mask).float()
            x = x.reshape(len(imgs), 3, 128, 2, 128).permute(0, 3, 1, 2, 4)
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
) -> tuple[float, float]:
    kw = {"collate_fn": collate_fn} if collate_fn is not None else {}
    return rate_of(DataLoader(dataset, batch_sampler=batch_sampler, num_workers=workers, **kw))


def rate_of(loader: Iterable[dict[str, torch.Tensor]]) -> tuple[float, float]:
    """Samples per second of ``loader`` after its first batch, and the seconds to that first batch (start-up)."""
    t_start = time.perf_counter()
    it = iter(loader)
    next(it)
    t0, n = time.perf_counter(), 0
    for batch in it:
        n += len(next(iter(batch.values())))
    return n / (time.perf_counter() - t0), t0 - t_start


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--sim", help="social force simulation for the predictor's mixed batches")
    ap.add_argument(
        "--batches",
        type=int,
        default=40,
        help="timed batches per configuration (+1 warm-up); enough that the batches the workers prefetched during "
        "the warm-up do not flatter the rate",
    )
    ap.add_argument("--batch-size", type=int, default=80)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="rounds of every configuration (medians reported)")
    ap.add_argument("--layouts", nargs="+", default=["sacson", "default"], choices=["sacson", "default"])
    ap.add_argument("--no-gnm", action="store_true", help="leave out the GNM-style baseline")
    args = ap.parse_args(argv)
    print(
        f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}, torch {torch.__version__}, "
        f"workers {args.workers}, batch {args.batch_size}, {args.batches} timed batches, {args.repeat} rounds"
    )
    n = args.batches + 1
    runs: dict[str, Callable[[], tuple[float, float]]] = {}
    if Dataset(args.dataset).has_table("pedestrians", Dataset(args.dataset).episode_ids[0]):
        for layout in ("default", "sacson"):
            p = PredictorDataset(args.dataset, split="all", layout=layout, sim_root=args.sim)
            runs[f"predictor {layout}: DataLoader(tds)"] = lambda p=p: rate(
                p, p.batch_sampler(args.batch_size, num_batches=n), args.workers
            )
            runs[f"predictor {layout}: tds.loader()"] = lambda p=p: rate_of(
                p.loader(args.batch_size, num_batches=n, num_workers=args.workers)
            )
    baseline: dict[str, str] = {}
    w = args.workers
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "frames"
        for layout in args.layouts:
            tds = PolicyDataset(args.dataset, split="all", layout=layout)
            u8 = PolicyDataset(args.dataset, split="all", layout=layout, image_dtype="uint8")
            if not folder.exists() and not args.no_gnm:
                print(f"exported {export_frames(tds, folder)} frames as JPEG files to {folder}")
            sampler = list(tds.batch_sampler(args.batch_size, num_batches=n))
            runs[f"policy {layout}: tds.loader() (default options)"] = lambda tds=tds: rate_of(
                tds.loader(args.batch_size, num_batches=n, num_workers=w)
            )
            runs[f"policy {layout}: DataLoader(tds), float32 samples (before)"] = lambda tds=tds, s=sampler: rate(
                tds, s, w
            )
            runs[f"policy {layout}: uint8 samples + collate_fn=tds.collate"] = lambda u8=u8, s=sampler: rate(
                u8, s, w, collate_fn=u8.collate
            )
            # uint8 batches, scaled on the accelerator (scale_images) as a training loop would
            runs[f"policy {layout}: uint8 batches (scaled on the device)"] = lambda u8=u8, s=sampler: rate(u8, s, w)
            runs[f"policy {layout}: uint8 batches through u8.loader()"] = lambda u8=u8: rate_of(
                u8.loader(args.batch_size, num_batches=n, num_workers=w)
            )
            if not args.no_gnm:
                gnm = f"policy {layout}: GNM-style JPEG files (PIL open + resize)"
                runs[gnm] = lambda tds=tds, s=sampler, layout=layout: rate(GnmStyleFiles(tds, folder, layout), s, w)
                for name in list(runs):
                    if name.startswith(f"policy {layout}:") and name != gnm:
                        baseline[name] = gnm
        got: dict[str, list[float]] = {name: [] for name in runs}
        startup: dict[str, list[float]] = {name: [] for name in runs}
        for rnd in range(args.repeat):
            for name, run in runs.items():
                load = os.getloadavg()[0]
                r, first = run()
                got[name].append(r)
                startup[name].append(first)
                print(
                    f"round {rnd + 1}  {name:64s} {r:8.1f} samples/s, first batch {first:5.2f} s  (load {load:.2f})",
                    flush=True,
                )
    med = {name: statistics.median(v) for name, v in got.items()}
    print(
        f"\n{'configuration':64s} {'samples/s':>10s} {'vs GNM-style':>13s} {'first batch s':>14s}"
        f"   (median of {args.repeat})"
    )
    for name, r in med.items():
        base = med.get(baseline.get(name, ""))
        first = statistics.median(startup[name])
        print(f"{name:64s} {r:10.1f} {('x%.1f' % (r / base)) if base else '':>13s} {first:14.2f}")
    for layout in args.layouts:
        new, old = (
            med.get(f"policy {layout}: {k}")
            for k in ("tds.loader() (default options)", "DataLoader(tds), float32 samples (before)")
        )
        if new and old:
            print(f"policy {layout}: default loader / DataLoader(tds) before: x{new / old:.2f}")


if __name__ == "__main__":
    main()
