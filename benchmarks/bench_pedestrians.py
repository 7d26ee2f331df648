"""Benchmark of ``huron-data pedestrians``: detector speed, real-time factor, accuracy against synthetic truth.

    python benchmarks/bench_pedestrians.py [--episodes 4] [--minutes 2] [--workers 2] [--out DIR]
                                           [--camera-gate M] [--gate-check]

1. frames per second of each camera detector on a 960x480 synthetic panorama (one thread)
   and of the LiDAR detector per scan;
2. the whole fused extraction (ssdlite + LiDAR, 3 fps camera, 10 Hz scan) with ``--workers``
   processes: recorded seconds / wall seconds (target >= 3x on 2 cores);
3. against the ground truth, in the robot frame at each truth instant (docs/PEDESTRIANS.md):
   position RMSE (target <= 0.25 m within 5 m), recall within 5 m (>= 0.9),
   identity switches per 100 matched track-seconds (<= 1), for --detector lidar and fused
   (fused with LiDAR gating at ``--camera-gate`` metres, the default of ``huron-data pedestrians``);
4. with ``--gate-check``: what the LiDAR gating costs where the camera does find the synthetic people
   (hog, which fires on them, unlike ssdlite): the fused hog run with and without the gate on every
   ``--gate-check-step``-th frame: camera boxes within 5 m of the robot kept/lost, network passes, recall.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--skip-fused", action="store_true", help="only the LiDAR extraction (fast)")
    ap.add_argument("--camera-gate", type=float, default=8.0, help="fused LiDAR gating range in m (0 = off)")
    ap.add_argument("--ungated", action="store_true", help="also time the fused run with the gate off")
    ap.add_argument("--gate-check", action="store_true", help="measure the gating's cost with the hog detector")
    ap.add_argument("--gate-check-step", type=int, default=3, help="frame step of the --gate-check runs")
    a = ap.parse_args(argv)

    from huron_data.convert import convert
    from huron_data.format.reader import Dataset
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from huron_data.processors.pedestrians.detectors import HogDetector, SsdLiteDetector
    from huron_data.processors.pedestrians.evaluate import combine, evaluate_episode
    from huron_data.processors.pedestrians.lidar import detect_people
    from huron_data.sim.synth import synthesize

    work = a.out or Path(tempfile.mkdtemp(prefix="bench_ped_"))
    synth_dir = work / "synth"
    if not synth_dir.is_dir():
        synthesize(synth_dir, episodes=a.episodes, minutes=a.minutes, seed=a.seed, workers=a.workers, progress=False)
    bags = sorted(synth_dir.glob("episode_*.bag"))
    results = {"episodes": len(bags), "minutes": a.minutes, "workers": a.workers}
    base = work / "ds"
    if not base.is_dir():
        convert(bags, base, progress=False)
    ds = Dataset(base)
    e0 = ds.episode_ids[0]

    # 1. detector speed (one thread)
    cv2.setNumThreads(1)
    imgs = [ds.image(e0, "spherical", i, decode=True) for i in range(0, 30, 3)]
    speed = {}
    for det in (SsdLiteDetector(), HogDetector()):
        det.detect(imgs[0])
        t = time.perf_counter()
        for img in imgs:
            det.detect(img)
        speed[det.name] = len(imgs) / (time.perf_counter() - t)
    scan = ds.table("scan", e0).slice(0, 200).to_pydict()
    t = time.perf_counter()
    for k in range(len(scan["t_ns"])):
        detect_people(
            scan["ranges"][k],
            scan["angle_min"][k],
            scan["angle_increment"][k],
            scan["range_min"][k],
            scan["range_max"][k],
        )
    speed["lidar_scans"] = len(scan["t_ns"]) / (time.perf_counter() - t)
    results["fps_one_thread"] = speed

    recorded_s = sum(ds.episode_meta(e).duration_s for e in ds.episode_ids)
    run = {"workers": a.workers, "force": True, "threads": 1}
    modes = [("lidar", PedestriansOptions(detector="lidar", **run))]
    if not a.skip_fused:
        modes.append(("fused", PedestriansOptions(detector="fused", camera_gate_m=a.camera_gate, **run)))
        if a.ungated and a.camera_gate > 0:
            modes.append(("fused_ungated", PedestriansOptions(detector="fused", camera_gate_m=0.0, **run)))
    if a.gate_check:
        for gate in (0.0, a.camera_gate or 8.0):
            modes.append(
                (
                    f"gate_check_hog_{gate:g}m",
                    PedestriansOptions(
                        detector="fused", camera_detector="hog", frame_step=a.gate_check_step, camera_gate_m=gate, **run
                    ),
                )
            )
    for name, opts in modes:
        t = time.perf_counter()
        res = run_pedestrians(base, opts, progress=False)
        res.raise_for_failures()
        wall = time.perf_counter() - t
        ds = Dataset(base)
        scores = [evaluate_episode(ds, e, synth_dir / f"{e}.truth") for e in ds.episode_ids]
        results[name] = {
            "wall_s": wall,
            "recorded_s": recorded_s,
            "x_real_time": recorded_s / wall,
            **combine(scores),
            "camera": _camera_counts(ds, res.episodes),
            "summary": res.summary,
        }
    print(json.dumps(results, indent=1, default=float))
    return results


def _camera_counts(ds, episodes: dict) -> dict:
    """Camera frames run / gated out, network passes, and camera boxes (all, within 5 m of the robot)."""
    out = {"frames": 0, "detected": 0, "gated_out": 0, "passes": 0, "boxes": 0, "boxes_within_5m": 0}
    for e, ep in episodes.items():
        for k in ("frames", "detected", "gated_out", "passes"):
            out[k] += int(ep.get("camera_frames", {}).get(k, 0))
        det = ds.table("detections", e, columns=["sensor", "x_base", "y_base"]).to_pydict()
        for s, x, y in zip(det["sensor"], det["x_base"], det["y_base"]):
            if s != "scan":
                out["boxes"] += 1
                out["boxes_within_5m"] += int(x is not None and np.hypot(x, y) <= 5.0)
    return out


if __name__ == "__main__":
    main()
