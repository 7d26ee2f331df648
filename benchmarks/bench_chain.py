"""Time the trajectory chaining on HuRoN-sized tables (no rendering, no files).

    python benchmarks/bench_chain.py [--envs 5] [--episodes-per-env 24] [--tags-per-env 20] [--minutes 37]
                                     [--samples 1000000]

Builds, in memory with numpy, per episode a ``frames`` table (3 fps camera), an
``odometry`` table (20 Hz) and an ``ar_detections`` table (3 Hz per visible tag, with
noise) in the dataset's declared column layout, for robots driving laps of a
200 m loop with tags every 10 m (5 environments x 20 tags x 24 episodes of 37 min
is about 800 000 frames, like HuRoN). It then calls the core functions directly on
those tables (the same ones ``huron-data chain`` runs per episode after reading
them): ``episode_anchors`` per episode, ``match_anchors``, the ``ChainIndex`` (per
anchor offset tables, per match valid-pair counts) and ``materialize(1)``; and it
times ``ChainIndex.sample_batch``. File I/O (reading the Parquet tables, writing
the three outputs) is not included.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from huron_data.geometry import matrix_to_quat, se2_to_se3, se3_from_pose, se3_inverse  # noqa: E402
from huron_data.processors.chain import ChainIndex, ChainOptions, episode_anchors, match_anchors  # noqa: E402
from huron_data.processors.chain.anchors import ANCHOR_COLUMNS, anchors_table  # noqa: E402

LOOP = 200.0  # m, a 70 x 30 m rectangle
T_BASE_OPTICAL = se3_from_pose([0.10, 0.0, 0.30], [-0.5, 0.5, -0.5, 0.5])


def loop_point(s):
    """Point and heading at arc length s on a 70 x 30 m rectangle (counter-clockwise)."""
    s = np.mod(s, LOOP)
    legs = [
        (0.0, 70.0, (0, 0), 0.0),
        (70.0, 100.0, (70, 0), np.pi / 2),
        (100.0, 170.0, (70, 30), np.pi),
        (170.0, 200.0, (0, 30), -np.pi / 2),
    ]
    x, y, h = np.zeros_like(s), np.zeros_like(s), np.zeros_like(s)
    for a, b, (x0, y0), head in legs:
        m = (s >= a) & (s < b)
        d = s[m] - a
        x[m], y[m], h[m] = x0 + d * np.cos(head), y0 + d * np.sin(head), head
    return x, y, h


def make_tags(n):
    s = (np.arange(n) + 0.5) * LOOP / n
    x, y, h = loop_point(s)
    side = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)  # left / right wall, 1.5 m off the route
    px, py = x - side * 1.5 * np.sin(h), y + side * 1.5 * np.cos(h)
    normal = np.stack([side * np.sin(h), -side * np.cos(h), np.zeros(n)], axis=-1)  # facing the route
    T = np.zeros((n, 4, 4))
    up = np.array([0.0, 0.0, 1.0])
    for i in range(n):
        z = normal[i]
        xa = np.cross(up, z)
        T[i, :3, :3] = np.stack([xa, up, z], axis=1)
        T[i, :3, 3] = (px[i], py[i], 0.4)
        T[i, 3, 3] = 1.0
    return T


def make_episode(rng, tags, minutes):
    t0 = 1_700_000_000_000_000_000 + int(rng.integers(0, 10**12))
    dur = minutes * 60.0
    v = 0.4 + 0.05 * rng.standard_normal()
    s0 = rng.uniform(0, LOOP)
    t_odom = np.arange(0.0, dur, 0.05)
    x, y, h = loop_point(s0 + v * t_odom)
    odom_ns = t0 + np.round(t_odom * 1e9).astype(np.int64)
    drift = np.cumsum(rng.normal(0, 2e-4, len(t_odom)))
    odometry = pa.table(
        {
            "t_ns": odom_ns,
            "stamp_ns": odom_ns,
            "x": x + drift,
            "y": y - drift,
            "z": np.zeros(len(x)),
            "yaw": h + 0.1 * drift,
            "twist_vx": np.full(len(x), v),
            "twist_vy": np.zeros(len(x)),
            "twist_wz": np.zeros(len(x)),
        }
    )
    t_cam = np.arange(0.0, dur, 1.0 / 3.0)
    cx, cy, ch = loop_point(s0 + v * t_cam)
    n_f = len(t_cam)
    cam_ns = t0 + np.round(t_cam * 1e9).astype(np.int64)
    frames = pa.table({"frame_index": np.arange(n_f, dtype=np.int32), "t_ns": cam_ns, "x": cx, "y": cy, "yaw": ch})
    # detections: every tag within 0.5..4 m in front of the camera, at the camera times
    pose = np.stack([cx, cy, ch], axis=-1)
    T_base_world = se3_inverse(se2_to_se3(pose))
    rel = T_base_world[:, None, :3, :3] @ tags[None, :, :3, 3, None] + T_base_world[:, None, :3, 3, None]
    rel = rel[..., 0]
    dist = np.linalg.norm(rel[..., :2], axis=-1)
    fi, ti = np.nonzero((dist > 0.5) & (dist < 4.0) & (rel[..., 0] > 0.3))
    T_bt = T_base_world[fi] @ tags[ti]
    T_bt[:, :3, 3] += rng.normal(0, 0.02, (len(fi), 3))
    T_st = se3_inverse(T_BASE_OPTICAL) @ T_bt
    qb, qs = matrix_to_quat(T_bt[:, :3, :3]), matrix_to_quat(T_st[:, :3, :3])
    n = len(fi)
    ar = pa.table(
        {
            "t_ns": cam_ns[fi],
            "stamp_ns": cam_ns[fi],
            "frame_id": ["fisheye_optical"] * n,
            "tag_id": ti.astype(np.uint32),
            "confidence": np.full(n, 50, dtype=np.uint32),
            "sx": T_st[:, 0, 3],
            "sy": T_st[:, 1, 3],
            "sz": T_st[:, 2, 3],
            "sqx": qs[:, 0],
            "sqy": qs[:, 1],
            "sqz": qs[:, 2],
            "sqw": qs[:, 3],
            "bx": T_bt[:, 0, 3],
            "by": T_bt[:, 1, 3],
            "bz": T_bt[:, 2, 3],
            "bqx": qb[:, 0],
            "bqy": qb[:, 1],
            "bqz": qb[:, 2],
            "bqw": qb[:, 3],
        }
    )
    return odometry, frames, ar


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=5)
    ap.add_argument("--episodes-per-env", type=int, default=24)
    ap.add_argument("--tags-per-env", type=int, default=20)
    ap.add_argument("--minutes", type=float, default=37.0)
    ap.add_argument("--samples", type=int, default=1_000_000, help="pairs drawn per sample_batch call when timing")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    tags = make_tags(args.tags_per_env)
    options = ChainOptions()

    t = time.perf_counter()
    episodes, env_of = {}, {}
    for e in range(args.envs):
        for k in range(args.episodes_per_env):
            eid = f"env{e}_episode_{k:03d}"
            episodes[eid] = make_episode(rng, tags, args.minutes)
            env_of[eid] = f"env{e}"
    n_frames = sum(f.num_rows for _, f, _ in episodes.values())
    n_odom = sum(o.num_rows for o, _, _ in episodes.values())
    n_ar = sum(a.num_rows for _, _, a in episodes.values())
    print(
        f"tables: {len(episodes)} episodes, {n_frames} frames, {n_odom} odometry rows, {n_ar} AR detections "
        f"(built in {time.perf_counter() - t:.1f} s)"
    )
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )

    t0 = time.perf_counter()
    cols = {c: [] for c in ANCHOR_COLUMNS}
    for eid, (odometry, frames, ar) in episodes.items():
        got = episode_anchors(eid, ar, odometry, frames, options)
        for c in ANCHOR_COLUMNS:
            cols[c].extend(got[c])
    anchors = anchors_table(cols)
    t1 = time.perf_counter()
    result = match_anchors(anchors, env_of, options)
    t2 = time.perf_counter()
    from huron_data.processors.chain.anchors import camera_frames

    frames = {eid: camera_frames(f) for eid, (_, f, _) in episodes.items()}
    matches = {"match_id": np.arange(len(result)), **result.columns}
    index = ChainIndex(
        sorted(episodes),
        {
            "anchor_id": anchors["anchor_id"].to_numpy(),
            "episode_id": np.asarray(anchors["episode_id"].to_pylist(), dtype=object),
            "frame_t_ns": anchors["frame_t_ns"].to_numpy(),
        },
        matches,
        frames,
        options,
    )
    t3 = time.perf_counter()
    pairs = index.materialize(1, np.random.default_rng(0))
    t4 = time.perf_counter()
    print(f"anchors: {anchors.num_rows} in {t1 - t0:.2f} s")
    print(f"matches: {len(result)} (dropped {result.dropped}) in {t2 - t1:.2f} s")
    print(
        f"index (offset tables + valid-pair counts): {len(index)} chained pairs over {index.n_matches} matches "
        f"in {t3 - t2:.2f} s"
    )
    print(f"materialize 1 per match: {len(pairs['match_id'])} pairs in {t4 - t3:.2f} s")
    print(f"chain total (anchors + matches + index + 1 pair per match): {t4 - t0:.2f} s")

    srng = np.random.default_rng(1)
    index.sample_batch(1000, srng)
    best = 0.0
    for _ in range(3):
        ts = time.perf_counter()
        b = index.sample_batch(args.samples, srng)
        dt = time.perf_counter() - ts
        best = max(best, args.samples / dt)
    print(
        f"sample_batch({args.samples}): {best:,.0f} pairs/s (best of 3); "
        f"min subgoal x {b['T_gt_xyyaw'][:, 0].min():.2e} m (must be > 0)"
    )
    ts = time.perf_counter()
    for _ in range(200):
        index.sample_batch(256, srng)
    print(f"sample_batch(256) x 200: {200 * 256 / (time.perf_counter() - ts):,.0f} pairs/s")


if __name__ == "__main__":
    main()
