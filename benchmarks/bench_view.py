"""Time ``huron-data view -o`` and ``export --format foxglove`` against a plain copy of the same image bytes.

    python benchmarks/bench_view.py [--minutes 10] [--dataset DIR] [--keep DIR] [--detector lidar]

Synthesizes one episode of ``--minutes`` (the synthetic world: 960x480 spherical and 640x480 fisheye JPEGs at
3 fps each, odometry at 20 Hz, scans and bumper at 10 Hz, AR tags), converts it, tracks pedestrians (``--detector``,
LiDAR only by default to keep the set-up short) and builds the graph; or takes an existing ``--dataset``. Then, in
one run and on the same warm page cache:

* the peer: a plain copy of every frame's stored JPEG bytes (``Dataset.image``) into one file, fsynced;
* ``view -o``: seconds to write the ``.rrd`` and camera frames logged per second;
* ``export --format foxglove``: image MB/s and file MB/s.

Each is printed beside the copy as a ratio (seconds / copy seconds; the issue's target for the Foxglove export is
within 2x of the copy).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from huron_data.format.reader import Dataset  # noqa: E402


def build(out: Path, minutes: float, detector: str) -> Path:
    from huron_data.convert import convert
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians.options import PedestriansOptions
    from huron_data.processors.pedestrians.pipeline import run_pedestrians
    from huron_data.sim.synth import synthesize

    t0 = time.perf_counter()
    bags = synthesize(out / "recordings", episodes=1, minutes=minutes, seed=3, fmt="ros1", workers=1, progress=False)
    root = out / "dataset"
    convert(bags, str(root), workers=1, progress=False)
    run_pedestrians(root, PedestriansOptions(detector=detector), progress=False).raise_for_failures()
    run_graph(root, GraphOptions(), progress=False).raise_for_failures()
    print(f"# built {root} in {time.perf_counter() - t0:.0f} s (synth, convert, pedestrians {detector}, graph)")
    return root


def copy_images(ds: Dataset, episode: str, dst: Path) -> tuple[float, int]:
    """The peer: every frame's stored bytes, read as the exports read them, written to one file and fsynced."""
    t0 = time.perf_counter()
    n = 0
    with open(dst, "wb") as f:
        for cam in ds.episode_meta(episode).cameras:
            for i in ds.frames(episode, cam)["frame_index"].to_pylist():
                data = ds.image(episode, cam, i)
                n += len(data)
                f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return time.perf_counter() - t0, n


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the synthetic episode")
    ap.add_argument("--dataset", type=Path, default=None, help="use this dataset (its first episode) instead")
    ap.add_argument("--keep", type=Path, default=None, help="build the synthetic dataset here and keep it")
    ap.add_argument("--detector", default="lidar", help="pedestrians detector of the synthetic build")
    args = ap.parse_args(argv)

    from huron_data.exports.foxglove import FoxgloveExportOptions, run_export_foxglove
    from huron_data.viewers.rerun import ViewOptions, run_view

    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        if args.dataset is not None:
            root = args.dataset
        elif args.keep is not None and (args.keep / "dataset" / "manifest.json").is_file():
            root = args.keep / "dataset"
        else:
            root = build(args.keep or tmp, args.minutes, args.detector)
        ds = Dataset(root)
        episode = ds.episode_ids[0]
        meta = ds.episode_meta(episode)
        frames = sum(meta.counts.frames.values())
        print(
            f"# {platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}, "
            f"Python {platform.python_version()}"
        )
        print(
            f"# episode {episode}: {meta.duration_s / 60:.1f} min, {frames} camera frames, "
            f"{meta.counts.rows('odometry')} odometry, {meta.counts.rows('scan')} scans, "
            f"{ds.table('pedestrians', episode).num_rows} pedestrian rows"
        )

        copy_s, image_bytes = copy_images(ds, episode, tmp / "copy.bin")

        t0 = time.perf_counter()
        view = run_view(root, ViewOptions(episodes=(episode,), sink="save", out=tmp / "view.rrd"), progress=False)
        view_s = time.perf_counter() - t0
        view.raise_for_failures()
        rrd_bytes = (tmp / "view.rrd").stat().st_size

        t0 = time.perf_counter()
        fox = run_export_foxglove(
            root, FoxgloveExportOptions(out=tmp / "foxglove", episodes=(episode,)), progress=False
        )
        fox_s = time.perf_counter() - t0
        fox.raise_for_failures()

        copy_again_s, _ = copy_images(ds, episode, tmp / "copy2.bin")
        copy_s = min(copy_s, copy_again_s)
        mb = image_bytes / 1e6
        print("| what | seconds | frames/s | image MB/s | output MB | x plain copy |")
        print("|---|---|---|---|---|---|")
        print(
            f"| plain copy of the image bytes (peer) | {copy_s:.2f} | {frames / copy_s:.0f} | {mb / copy_s:.0f} "
            f"| {mb:.1f} | 1.0 |"
        )
        print(
            f"| view -o (.rrd) | {view_s:.2f} | {frames / view_s:.0f} | {mb / view_s:.0f} | {rrd_bytes / 1e6:.1f} "
            f"| {view_s / copy_s:.1f} |"
        )
        print(
            f"| export --format foxglove (.mcap) | {fox_s:.2f} | {frames / fox_s:.0f} | {mb / fox_s:.0f} "
            f"| {fox.bytes / 1e6:.1f} | {fox_s / copy_s:.1f} |"
        )
        if args.keep is None and args.dataset is None:
            shutil.rmtree(tmp / "recordings", ignore_errors=True)


if __name__ == "__main__":
    main()
