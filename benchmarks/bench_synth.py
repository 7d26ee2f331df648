"""Synthetic recording speed: seconds per recorded minute, by stage; or a >= N GB image-heavy bag.

    python benchmarks/bench_synth.py --minutes 2                  # timing table (one episode, 3 fps cameras)
    python benchmarks/bench_synth.py --minutes 2 --clock wall     # the same in wall-clock seconds
    python benchmarks/bench_synth.py --big-gb 1 -o /tmp/big       # >= 1 GB recording for the converter benchmark

The stages are timed in CPU seconds of the process by default (``--clock cpu``): on a machine
shared with other jobs the wall clock mostly measures the others. The last lines give the
episode's total wall and CPU time and the load average while it ran.

``--big-gb`` renders both cameras at ``--big-fps`` (default 15) with JPEG quality 95 and keeps
recording until the bag exceeds the size (estimated from a short probe episode).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from huron_data.sim.synth import SensorConfig, Timings, synthesize_episode  # noqa: E402
from huron_data.sim.synth_bag import FORMATS  # noqa: E402


def _size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def run_timing(minutes: float, fmt: str, out: Path, clock: str = "cpu") -> None:
    tm = Timings(clock=clock)
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    bag = synthesize_episode(out, 0, minutes, seed=0, fmt=fmt, timings=tm)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    load1 = os.getloadavg()[0]
    d = tm.as_dict()
    s = SensorConfig()
    cams = (
        f"{s.spherical_model} {s.spherical_width}x{s.spherical_height} + fisheye {s.fisheye_width}x{s.fisheye_height}"
    )
    print(f"episode: {minutes:g} min, format {fmt}, cameras 3 fps ({cams}), bag {_size(bag) / 1e6:.1f} MB")
    print(f"{'stage (' + clock + ')':<14}{'seconds':>10}{'s / rec. min':>14}")
    for k in ("sim", "render", "jpeg", "scan", "bag", "other"):
        print(f"{k:<14}{d[k]:>10.2f}{d[k] / minutes:>14.2f}")
    print(f"{'total cpu':<14}{cpu:>10.2f}{cpu / minutes:>14.2f}")
    print(f"{'total wall':<14}{wall:>10.2f}{wall / minutes:>14.2f}")
    print(f"load average {load0:.1f} -> {load1:.1f} on {os.cpu_count()} cores")


def run_big(gb: float, fps: float, fmt: str, out: Path) -> None:
    sensors = replace(SensorConfig(), camera_fps=fps, jpeg_quality=95)
    probe_dir = Path(tempfile.mkdtemp(prefix="bench_synth_probe_"))
    try:
        probe = synthesize_episode(probe_dir, 0, 0.25, seed=0, fmt=fmt, sensors=sensors)
        per_min = _size(probe) / 0.25
    finally:
        shutil.rmtree(probe_dir)
    minutes = 1.1 * gb * 1e9 / per_min
    print(f"probe: {per_min / 1e6:.0f} MB per recorded minute at {fps:g} fps -> recording {minutes:.1f} min")
    t0 = time.perf_counter()
    bag = synthesize_episode(out, 0, minutes, seed=0, fmt=fmt, sensors=sensors)
    print(f"wrote {bag} ({_size(bag) / 1e9:.2f} GB) in {time.perf_counter() - t0:.0f} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=2.0, help="recorded minutes of the timed episode (>= 2)")
    ap.add_argument("--format", dest="fmt", default="ros1", choices=list(FORMATS))
    ap.add_argument("--clock", default="cpu", choices=["cpu", "wall"], help="how the stages are timed (default cpu)")
    ap.add_argument("-o", "--out", type=Path, default=None, help="output directory (default: a temporary one)")
    ap.add_argument("--big-gb", type=float, default=None, help="write an image-heavy recording of at least this size")
    ap.add_argument("--big-fps", type=float, default=15.0, help="camera rate for --big-gb")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_synth_"))
    out.mkdir(parents=True, exist_ok=True)
    if args.big_gb:
        run_big(args.big_gb, args.big_fps, args.fmt, out)
    else:
        run_timing(args.minutes, args.fmt, out, args.clock)
        if args.out is None:
            shutil.rmtree(out)


if __name__ == "__main__":
    main()
