"""RLDS read steps/s against TFDS's own reader on the same shards, in one run, the reader's memory, and
convert's steps/s from the same shards into a dataset.

    python benchmarks/bench_rlds.py [--episodes 40] [--steps 80] [--repeat 3]

The peers venv (.venv-peers, made by .ci/setup) writes an RLDS dataset with TFDS's builder (feature spec of
berkeley_gnm_sac_son), then reads every step with ``tfds.builder_from_directory(...).as_dataset`` (images
left encoded: ``SkipDecoding``). huron-data reads the same shards with :func:`huron_data.readers.rlds.iter_episodes`
(both CRCs checked, every feature decoded to arrays). Peak memory is measured in a fresh process per size,
for the dataset and for the dataset written twice over (flat: it does not grow with the data). ``convert``
(profile ``oxe_sac_son``, one worker, no fsync: scratch output) is timed into a fresh dataset ``--repeat``
times; the best run is reported, in steps per second and per CPU second of this process (every thread: what
the run costs, which other work on a shared machine changes less than it changes the wall clock).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PEERS = ROOT / ".venv-peers" / "bin" / "python"

TFDS_READ = """
import json, sys, time, os
os.environ["TF_CPP_MIN_LOG_LEVEL"] = "3"
import tensorflow_datasets as tfds
b = tfds.builder_from_directory(sys.argv[1])
ds = b.as_dataset(split="train", shuffle_files=False,
                  decoders={"steps": {"observation": {"image": tfds.decode.SkipDecoding()}}})
t = time.perf_counter(); n = 0
for ep in tfds.as_numpy(ds):
    for s in ep["steps"]:
        n += len(s["observation"]["image"]) > 0
print(json.dumps({"steps": n, "seconds": time.perf_counter() - t}))
"""


def ours(root: Path) -> tuple[int, float]:
    from huron_data.readers.rlds import iter_episodes

    started = time.perf_counter()
    steps = 0
    for _, features, n in iter_episodes(root):
        images, state = features["observation/image"], features["observation/state"]
        steps += sum(len(images[k]) > 0 for k in range(n))
        assert state.shape == (n, 3)
    return steps, time.perf_counter() - started


def convert_frames_per_s(root: Path, work: Path, repeat: int, profile: str = "oxe_sac_son") -> tuple[int, float, float]:
    """(frames, best frames/s, best frames per CPU second) of ``convert`` from the episode dataset at ``root`` (RLDS
    here, LeRobot in bench_lerobot.py): one frame per step."""
    from huron_data.convert import convert

    best = best_cpu = 0.0
    frames = 0
    for i in range(repeat):
        out = work / f"converted_{i}"
        cpu = time.process_time()  # this process, every thread: what the run cost, whatever else the machine ran
        started = time.perf_counter()
        report = convert([root], out, profile=profile, fsync=False, progress=False)
        seconds = time.perf_counter() - started
        cpu = time.process_time() - cpu
        assert report.ok, [r.reason for r in report.failed]
        frames = int(report.summary["frames"]["fisheye"])
        best, best_cpu = max(best, frames / seconds), max(best_cpu, frames / cpu)
        shutil.rmtree(out)
    return frames, best, best_cpu


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--repeat", type=int, default=3, help="convert runs (the best is reported)")
    parser.add_argument("--memory-of", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_of:  # child: read everything, report the peak RSS
        ours(Path(args.memory_of))
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        return 0
    if not PEERS.exists():
        sys.exit(f"{PEERS} is missing: run bash .ci/setup")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        out = work / "values.json"
        subprocess.run(
            [
                str(PEERS),
                str(ROOT / "tests/peers/write_rlds.py"),
                str(work / "rlds"),
                "--episodes",
                str(args.episodes),
                "--steps",
                str(args.steps),
                "--shards",
                "4",
                "--json",
                str(out),
            ],
            check=True,
            capture_output=True,
        )
        root = work / "rlds" / "berkeley_gnm_sac_son" / "0.1.0"
        size = sum(p.stat().st_size for p in root.iterdir())
        theirs = json.loads(
            subprocess.run([str(PEERS), "-c", TFDS_READ, str(root)], check=True, capture_output=True, text=True)
            .stdout.strip()
            .splitlines()[-1]
        )
        steps, seconds = ours(root)
        assert steps == theirs["steps"]
        converted, convert_rate, convert_cpu = convert_frames_per_s(root, work, args.repeat)
        assert converted == steps
        double = work / "double"
        shutil.copytree(root, double)
        info = json.loads((double / "dataset_info.json").read_text())
        split = info["splits"][0]
        n = len(split["shardLengths"])
        for i in range(n):  # every shard once more under the next shard numbers: twice the data
            src = double / f"berkeley_gnm_sac_son-train.tfrecord-{i:05d}-of-{n:05d}"
            shutil.copy(src, double / f"berkeley_gnm_sac_son-train.tfrecord-{i + n:05d}-of-{2 * n:05d}")
            src.rename(double / f"berkeley_gnm_sac_son-train.tfrecord-{i:05d}-of-{2 * n:05d}")
        split["shardLengths"] = split["shardLengths"] * 2
        (double / "dataset_info.json").write_text(json.dumps(info))
        peaks = []
        for data in (root, double):
            rss = subprocess.run(
                [sys.executable, __file__, "--memory-of", str(data)], check=True, capture_output=True, text=True
            ).stdout.strip()
            peaks.append(int(rss) / 1024)
    print(f"{steps} steps in {args.episodes} episodes, {size / 1e6:.1f} MB of shards")
    print(f"huron-data  {steps / seconds:>9.0f} steps/s")
    print(f"TFDS        {theirs['steps'] / theirs['seconds']:>9.0f} steps/s   ratio {theirs['seconds'] / seconds:.1f}x")
    print(
        f"huron-data convert {convert_rate:>9.0f} steps/s   {convert_cpu:.0f} steps per CPU second "
        f"(RLDS -> dataset, best of {args.repeat})"
    )
    print(f"peak RSS of the huron-data reader: {peaks[0]:.0f} MB for the shards, {peaks[1]:.0f} MB for twice the data")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
