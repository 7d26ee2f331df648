"""LeRobot v3.0 export frames/s against LeRobot's own writer on the same frames, in one run; and convert's
frames/s from the LeRobot v3.0 dataset LeRobot wrote (H.264) into a dataset.

    python benchmarks/bench_lerobot.py [--episodes 10] [--steps 100] [--repeat 3]

The peers venv (.venv-peers, made by .ci/setup) writes the frames twice: as an RLDS dataset (TFDS; converted
to a huron-data dataset, untimed) and through LeRobot's writer (``LeRobotDataset.create`` / ``add_frame`` /
``save_episode``, timed, with its default AV1 and with H.264). Then ``run_export_lerobot`` exports the
converted dataset (timed). Both write the same generated 160x120 frames, states and actions. Last, ``convert``
reads the H.264 dataset LeRobot wrote back (profile ``lerobot_sac_son``: every frame decoded from the video and
stored as JPEG; one worker, no fsync), ``--repeat`` times into a fresh dataset; the best run is reported, in
frames per second and per CPU second of this process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_rlds import convert_frames_per_s  # the same convert timing (run as a script: its directory is on the path)

ROOT = Path(__file__).resolve().parents[1]
PEERS = ROOT / ".venv-peers" / "bin" / "python"


def peer(script: str, *args: str, cwd: Path) -> dict:
    out = cwd / f"{script}.{time.time_ns()}.json"
    env = {"PYTHONPATH": str(ROOT / "tests" / "peers"), "PATH": "/usr/bin:/bin"}
    subprocess.run(
        [str(PEERS), str(ROOT / "tests" / "peers" / script), *args, "--json", str(out)],
        cwd=cwd,
        env=env,
        check=True,
        capture_output=True,
    )
    return json.loads(out.read_text())


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3, help="convert runs (the best is reported)")
    args = parser.parse_args()
    if not PEERS.exists():
        sys.exit(f"{PEERS} is missing: run bash .ci/setup")
    from huron_data.convert import convert
    from huron_data.exports.lerobot import LeRobotExportOptions, run_export_lerobot

    n = ["--episodes", str(args.episodes), "--steps", str(args.steps)]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        peer("write_rlds.py", str(work / "rlds"), *n, cwd=work)
        convert([work / "rlds"], work / "ds", profile="oxe_sac_son", progress=False, fsync=False)
        rows = []
        for codec in ("h264", "av1"):
            started = time.perf_counter()
            report = run_export_lerobot(
                work / "ds", LeRobotExportOptions(out=work / f"ours_{codec}", codec=codec), progress=False
            )
            ours = report.frames / (time.perf_counter() - started)
            theirs_run = peer(
                "write_lerobot.py",
                str(work / f"theirs_{codec}"),
                *n,
                "--vcodec",
                "h264" if codec == "h264" else "libsvtav1",
                cwd=work,
            )
            theirs = theirs_run["frames"] / theirs_run["seconds"]
            rows.append((codec, report.frames, ours, theirs))
        converted, convert_rate, convert_cpu = convert_frames_per_s(
            work / "theirs_h264", work, args.repeat, profile="lerobot_sac_son"
        )
    print(f"{'codec':<6} {'frames':>7} {'huron-data f/s':>15} {'LeRobot f/s':>12} {'ratio':>6}")
    for codec, frames, ours, theirs in rows:
        print(f"{codec:<6} {frames:>7} {ours:>15.0f} {theirs:>12.0f} {ours / theirs:>6.1f}x")
    print(f"convert LeRobot v3.0 (H.264, {converted} frames) -> dataset: {convert_rate:.0f} frames/s", end="")
    print(f", {convert_cpu:.0f} frames per CPU second, best of {args.repeat}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
