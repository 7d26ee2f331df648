"""Convert throughput and memory, side by side with rosbags-convert and the disk's durable-write limit, and
random image reads.

    python benchmarks/bench_convert.py                 # 1 GB recording
    python benchmarks/bench_convert.py --size-gb 4     # memory on a 4 GB recording
    python benchmarks/bench_convert.py --sizes 1 4     # both, one table

The input is an image-heavy ROS 1 bag written here with rosbags' writer: a
1920x960 spherical JPEG stream and a 640x480 fisheye stream at 15 fps, odometry
at 20 Hz and a 720-beam scan at 10 Hz (frames are real-looking JPEGs made from
the OpenCV sample photographs in tests/data/images, upscaled). Every tool runs
in its own process; peak RSS is that process's ru_maxrss.

The limit is ``dd bs=8M conv=fsync`` of the bag into the same directory: the same bytes
written once and made durable, with nothing parsed, hashed or indexed. ``x dd`` is
dd's seconds over the tool's (1.0 would be convert at the disk's limit). The tools
take turns, round by round, so drift in the disk's speed over the run touches them
alike; each row is the median of its rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
IMAGES = REPO / "tests" / "data" / "images"
# the peer, from this interpreter's environment (the venv need not be activated)
_BESIDE = Path(sys.executable).parent / "rosbags-convert"
ROSBAGS_CONVERT = str(_BESIDE) if _BESIDE.exists() else "rosbags-convert"


def _jpeg_variants(size, n, quality=90):
    photos = sorted(IMAGES.glob("*.jpg"))
    base = (
        [cv2.imread(str(p)) for p in photos]
        if photos
        else [np.random.default_rng(0).integers(0, 255, (576, 768, 3), dtype=np.uint8)]
    )
    out = []
    for i in range(n):
        img = cv2.resize(base[i % len(base)], size, interpolation=cv2.INTER_CUBIC)
        img = np.roll(img, i * 37, axis=1)
        cv2.putText(img, f"frame {i}", (40, 80), cv2.FONT_HERSHEY_SIMPLEX, 2.0, (255, 255, 255), 4)
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
        out.append(jpg.reshape(-1))
    return out


def make_big_bag(path: Path, size_gb: float) -> Path:
    """An image-heavy ROS 1 bag of about ``size_gb`` GB (cached by name)."""
    if path.exists() and path.stat().st_size >= size_gb * 1e9:
        return path
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores

    from huron_data.readers import shipped_typestore

    ts = shipped_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    sph = _jpeg_variants((1920, 960), 24)
    fis = _jpeg_variants((640, 480), 24)
    per_second = 15 * (np.mean([len(j) for j in sph]) + np.mean([len(j) for j in fis]))
    seconds = int(size_gb * 1.06e9 / per_second) + 1
    tmp = path.with_suffix(".part")
    tmp.unlink(missing_ok=True)
    start = 1_700_000_000_000_000_000

    def header(t_ns, frame):
        return T["std_msgs/msg/Header"](
            seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=frame
        )

    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    with Writer(tmp) as w:
        c_sph = w.add_connection("/theta/image/compressed", "sensor_msgs/msg/CompressedImage", typestore=ts)
        c_fis = w.add_connection("/fisheye_image/compressed", "sensor_msgs/msg/CompressedImage", typestore=ts)
        c_odo = w.add_connection("/odometry", "nav_msgs/msg/Odometry", typestore=ts)
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        for ms in range(0, seconds * 1000, 10):
            t_ns = start + ms * 1_000_000
            if ms % 50 == 0:
                s = ms / 1000
                yaw = 0.02 * s
                odo = T["nav_msgs/msg/Odometry"](
                    header=header(t_ns, "odom"),
                    child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=T["geometry_msgs/msg/Pose"](
                            position=T["geometry_msgs/msg/Point"](x=0.4 * s, y=0.0, z=0.0),
                            orientation=Q(x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)),
                        ),
                        covariance=np.zeros(36),
                    ),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](
                            linear=V3(x=0.4, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.02)
                        ),
                        covariance=np.zeros(36),
                    ),
                )
                w.write(c_odo, t_ns, ts.serialize_ros1(odo, "nav_msgs/msg/Odometry"))
            if ms % 100 == 0:
                scan = T["sensor_msgs/msg/LaserScan"](
                    header=header(t_ns, "laser"),
                    angle_min=-np.pi,
                    angle_max=np.pi,
                    angle_increment=2 * np.pi / 720,
                    time_increment=0.0,
                    scan_time=0.1,
                    range_min=0.1,
                    range_max=12.0,
                    ranges=np.full(720, 3.0, np.float32),
                    intensities=np.zeros(0, np.float32),
                )
                w.write(c_scan, t_ns, ts.serialize_ros1(scan, "sensor_msgs/msg/LaserScan"))
            if ms % 70 == 0:  # ~15 fps
                k = ms // 70
                for conn, frames, frame in ((c_sph, sph, "theta_link"), (c_fis, fis, "fisheye_optical")):
                    img = T["sensor_msgs/msg/CompressedImage"](
                        header=header(t_ns, frame), format="jpeg", data=frames[k % len(frames)]
                    )
                    w.write(conn, t_ns, ts.serialize_ros1(img, "sensor_msgs/msg/CompressedImage"))
    os.replace(tmp, path)
    return path


def _measure(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of ``cmd`` run in a fresh process."""
    wrapper = (
        "import resource, subprocess, sys, time, json\n"
        "t = time.perf_counter()\n"
        "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)\n"
        "dt = time.perf_counter() - t\n"
        "if r.returncode: sys.stderr.write(r.stderr); sys.exit(r.returncode)\n"
        "print(json.dumps([dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024]))\n"
    )
    out = subprocess.run([sys.executable, "-c", wrapper, *cmd], capture_output=True, text=True, check=True)
    dt, rss = json.loads(out.stdout.strip().splitlines()[-1])
    return dt, rss


def warm_page_cache(path: Path) -> None:
    """Read the file once so every tool starts from a warm page cache (fair, repeatable)."""
    with open(path, "rb") as f:
        while f.read(64 * 1024 * 1024):
            pass


def random_reads(bag: Path, dataset: Path, n: int = 200, seed: int = 0) -> tuple[float, float]:
    """Random full-size spherical frames per second: from the dataset vs from the source bag."""
    from rosbags.rosbag1 import Reader

    from huron_data import Dataset

    ds = Dataset(dataset)
    eid = ds.episode_ids[0]
    frames = ds.frames(eid, "spherical")
    t_all = frames["t_ns"].to_numpy()
    rng = random.Random(seed)
    picks = [rng.randrange(len(t_all)) for _ in range(n)]
    t0 = time.perf_counter()
    for i in picks:
        ds.image(eid, "spherical", i)
    ds_rate = n / (time.perf_counter() - t0)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/theta/image/compressed"]
        t0 = time.perf_counter()
        for i in picks[: n // 4]:
            t = int(t_all[i])
            for _message in reader.messages(connections=conns, start=t, stop=t + 1):
                break
        bag_rate = (n // 4) / (time.perf_counter() - t0)
    return ds_rate, bag_rate


def _rounds(variants: list[tuple[str, list[str]]], out: Path, repeat: int) -> dict[str, tuple[float, float]]:
    """Median wall time and max peak RSS of each variant over ``repeat`` rounds in which every variant runs once
    (in turn, so that drift in the disk's speed over the run touches them alike), each from a synced, warm page
    cache."""
    times: dict[str, list[float]] = {name: [] for name, _ in variants}
    rss: dict[str, list[float]] = {name: [] for name, _ in variants}
    for _ in range(repeat):
        for name, cmd in variants:
            shutil.rmtree(out, ignore_errors=True)
            if name.startswith("dd"):
                out.mkdir(parents=True)  # dd writes a file into it; the converters make it themselves
            os.sync()  # no writeback of an earlier run may disturb this one
            t, r = _measure(cmd)
            times[name].append(t)
            rss[name].append(r)
    return {name: (sorted(times[name])[len(times[name]) // 2], max(rss[name])) for name in times}


def _rosbags_cmd(bag: Path, out: Path) -> str:
    return shlex.join([ROSBAGS_CONVERT, "--src", str(bag), "--dst", str(out), "--dst-storage", "mcap"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=float, nargs="+", default=None, help="recording sizes in GB (default 1)")
    ap.add_argument("--size-gb", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs per tool; the median is reported")
    ap.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "huron_bench")
    ap.add_argument("--skip-resize", action="store_true", help="leave out the --image-size run")
    args = ap.parse_args()
    sizes = args.sizes or [args.size_gb]
    args.workdir.mkdir(parents=True, exist_ok=True)
    huron = [sys.executable, "-c", "from cli.main import main; main()"]
    rows = []
    reads = []
    for size in sizes:
        bag = make_big_bag(args.workdir / f"big_{size:g}gb.bag", size)
        mb = bag.stat().st_size / 1e6
        warm_page_cache(bag)
        out = args.workdir / "out"
        variants = [
            ("dd bs=8M conv=fsync (the limit)", ["dd", f"if={bag}", f"of={out / 'dd.bin'}", "bs=8M", "conv=fsync"]),
            (
                "rosbags-convert --dst-storage mcap",
                [ROSBAGS_CONVERT, "--src", str(bag), "--dst", str(out), "--dst-storage", "mcap"],
            ),
            ("rosbags-convert --dst-storage mcap + sync", ["sh", "-c", f"{_rosbags_cmd(bag, out)} && sync"]),
            ("huron-data convert", [*huron, "convert", str(bag), "-o", str(out), "-q"]),
            ("huron-data convert --no-sha256", [*huron, "convert", str(bag), "-o", str(out), "-q", "--no-sha256"]),
            (
                "huron-data convert --no-sha256 --no-fsync",
                [*huron, "convert", str(bag), "-o", str(out), "-q", "--no-sha256", "--no-fsync"],
            ),
        ]
        results = _rounds(variants, out, args.repeat)
        if not args.skip_resize:
            resize = [
                *huron,
                "convert",
                str(bag),
                "-o",
                str(out),
                "-q",
                "--image-size",
                "spherical=256x128,fisheye=160x120",
            ]
            results.update(_rounds([("huron-data convert --image-size", resize)], out, 1))
        limit = results[variants[0][0]][0]
        peer = results[variants[2][0]][0]  # durable, as huron-data's default is
        for name, (t, rss) in results.items():
            rows.append((mb, name, t, rss, peer / t, limit / t))
        shutil.rmtree(out, ignore_errors=True)
        _measure([*huron, "convert", str(bag), "-o", str(out), "-q"])
        reads.append((mb, *random_reads(bag, out)))
        shutil.rmtree(out, ignore_errors=True)
    print(
        f"\nconvert benchmark: image-heavy ROS 1 bag, {os.cpu_count()} cores, median of {args.repeat} rounds "
        "(resize: 1 run); x rosbags: against rosbags-convert + sync (durable, as huron-data's default)\n"
    )
    head = (
        f"{'input':>8} | {'tool':<44} | {'s':>6} | {'MB/s':>6} | {'x rosbags':>9} | {'x dd':>5} | {'peak RSS MB':>11}"
    )
    print(head)
    print("-" * len(head))
    for mb, name, t, rss, ratio, of_limit in rows:
        print(f"{mb:7.0f}M | {name:<44} | {t:6.2f} | {mb / t:6.0f} | {ratio:9.2f} | {of_limit:5.2f} | {rss:11.0f}")
    print("\nrandom full-size image reads (spherical, 1920x960 JPEG)\n")
    for mb, ds_rate, bag_rate in reads:
        print(
            f"{mb:7.0f}M | dataset (one pread) {ds_rate:8.0f} frames/s | "
            f"source bag (rosbags Reader, time window) {bag_rate:7.0f} frames/s | ratio {ds_rate / bag_rate:5.1f}x"
        )


if __name__ == "__main__":
    main()
