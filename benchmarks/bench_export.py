"""Time ``huron-data export --format gnm`` on a synthetic dataset.

    python benchmarks/bench_export.py [--episodes 4] [--duration 50] [--workers 1 4] [--full-size 640x480]

Builds ROS 1 bags the same way the tests do (tests/exports/test_export_gnm.py:
odometry at 20 Hz, JPEG fisheye frames at ~10 Hz with a frame counter drawn
in, driving forward / stop / reverse / forward), converts them, and exports at
4 Hz twice per worker count: once resizing full-size frames (decode, INTER_AREA,
JPEG 95) and once copying the 160x120 training-size copies made at convert time;
then runs the first of them again into its output, where every episode is
unchanged and skipped (what a resumed or repeated export costs: the plan, the
checks and the files made of all episodes).
Reports camera frames in the dataset, exported images, and exported images/s.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from huron_data.convert import convert  # noqa: E402
from huron_data.exports.gnm import GnmExportOptions, run_export_gnm  # noqa: E402

MODES = (("resized from full size", "128x96"), ("copied 160x120 training copies", "160x120"))


def _bagmaker() -> Any:
    """The test module that writes the drive bags (its constants are set per run)."""
    spec = importlib.util.spec_from_file_location("_gnm_bags", ROOT / "tests" / "exports" / "test_export_gnm.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--duration", type=float, default=50.0, help="seconds per episode (10 fps -> 10 frames/s)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--full-size", default="640x480", help="full-size frame WxH")
    args = ap.parse_args(argv)

    bags = _bagmaker()
    w, h = (int(v) for v in args.full_size.split("x"))
    bags.FULL_W, bags.FULL_H = w, h
    # repeat the forward / stop / reverse / forward pattern over the whole duration
    bags.PHASES = bags.PHASES * int(args.duration // 16 + 1)
    with tempfile.TemporaryDirectory() as where:
        tmp = Path(where)
        (tmp / "bags").mkdir()
        for i in range(args.episodes):
            bags.write_drive_bag(
                tmp / "bags" / f"bench-{chr(97 + i)}.bag", x0=i, yaw0=0.3 * i, duration_s=args.duration, seed=i
            )
        t0 = time.perf_counter()
        convert([tmp / "bags"], tmp / "ds", image_sizes={"fisheye": (160, 120)}, progress=False)
        t_convert = time.perf_counter() - t0
        from huron_data.format.reader import Dataset

        n_frames = sum(int(n) for n in Dataset(tmp / "ds").manifest.counts.frames.values())
        print(
            f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
        )
        print(f"dataset: {args.episodes} episodes, {n_frames} fisheye frames {w}x{h} (convert {t_convert:.1f} s)")
        print("| images | workers | exported images | seconds | images/s | dataset frames/s |")
        print("|---|---|---|---|---|---|")
        runs = [(mode, size, w) for mode, size in MODES for w in args.workers]
        runs.append((f"rerun of the first, every episode unchanged ({runs[0][0]})", runs[0][1], runs[0][2]))
        for mode, size, workers in runs:
            out = tmp / f"out-{size}-{workers}"
            t0 = time.perf_counter()
            options = GnmExportOptions(out=out, image_size=size, workers=workers, min_length=10)
            report = run_export_gnm(tmp / "ds", options, progress=False)
            dt = time.perf_counter() - t0
            rates = f"{report.frames / dt:.0f} | {n_frames / dt:.0f}"
            print(f"| {mode} | {workers} | {report.frames} | {dt:.2f} | {rates} |")


if __name__ == "__main__":
    main()
