"""Benchmark of ``huron-data pedestrians``: detector speed, recall on real photographs, real-time factor, accuracy.

    python benchmarks/bench_pedestrians.py [--episodes 2] [--minutes 2] [--seed 4] [--workers 2] [--repeat 3]
                                           [--out DIR] [--no-before] [--ungated] [--gate-check] [--skip-fused]
                                           [--ssdlite-precision float [int8]]

The world is the crowded synthetic one of issue 15 (``huron-data synth --episodes 2 --minutes 2 --seed 4``,
960x480 spherical camera at 3 fps, 10 Hz scan), converted without resizing.

1. frames per second of each camera detector on the 960x480 panorama (one thread): ssdlite on ONNX Runtime
   and on OpenCV's DNN (three grid tiles each), hog; scans per second of the LiDAR detector;
2. recall on the real photographs (tests/data/images, every person labelled in people.json): the photographs
   as they are, panoramas made of them (the photograph twice, at 0.625 scale, where people at 1-10 m appear),
   and each person looked for alone where the LiDAR gate would send the detector (one tile);
3. the whole extraction with ``--workers`` processes (one thread each): recorded seconds / wall seconds, for
   --detector lidar, fused (the defaults) and, in the same run and alternating with it, ``fused_before``: the
   path before issue 15 (grid tiles on OpenCV's DNN: ``camera_tiling="grid"``, ``ssdlite_runtime="opencv"``);
   ``--repeat`` rounds, medians reported with the load averages seen; which detector actually ran is printed;
   ``--ssdlite-precision float int8`` adds ``fused_int8`` (the defaults with ``ssdlite_precision="int8"``) to
   the timed modes, alternating with the others, and the int8 model to steps 1 and 2;
4. accuracy against the synthetic truth (``evaluate.py``; in the robot frame within 5 m): position RMSE,
   recall, precision, identity switches per 100 matched track-seconds, for every mode;
5. with ``--gate-check``: the fused hog run with and without the LiDAR gate on every ``--gate-check-step``-th
   frame (where the camera does fire on the synthetic people).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

IMAGES = Path(__file__).resolve().parent.parent / "tests" / "data" / "images"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3, help="rounds of the timed runs (medians reported)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--skip-fused", action="store_true", help="only the LiDAR extraction (fast)")
    ap.add_argument("--no-before", action="store_true", help="do not time the path before issue 15")
    ap.add_argument("--camera-gate", type=float, default=8.0, help="fused LiDAR gating range in m (0 = off)")
    ap.add_argument("--ungated", action="store_true", help="also time the fused run with the gate off")
    ap.add_argument("--gate-check", action="store_true", help="measure the gating's cost with the hog detector")
    ap.add_argument("--gate-check-step", type=int, default=3, help="frame step of the --gate-check runs")
    ap.add_argument(
        "--ssdlite-precision",
        nargs="+",
        choices=("float", "int8"),
        default=["float"],
        help="the fused modes to time: fused (float) and/or fused_int8 (ssdlite_precision='int8')",
    )
    a = ap.parse_args(argv)
    int8 = "int8" in a.ssdlite_precision

    from huron_data.convert import convert
    from huron_data.format.reader import Dataset
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from huron_data.processors.pedestrians.evaluate import combine, evaluate_episode
    from huron_data.sim.synth import synthesize

    work = a.out or Path(tempfile.mkdtemp(prefix="bench_ped_"))
    synth_dir = work / "synth"
    if not synth_dir.is_dir():
        synthesize(synth_dir, episodes=a.episodes, minutes=a.minutes, seed=a.seed, workers=a.workers, progress=False)
    bags = sorted(synth_dir.glob("episode_*.bag"))
    results: dict = {"episodes": len(bags), "minutes": a.minutes, "seed": a.seed, "workers": a.workers}
    base = work / "ds"
    if not base.is_dir():
        convert(bags, base, progress=False)
    ds = Dataset(base)
    print(f"cpus {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; {len(bags)} episodes in {work}", flush=True)

    cv2.setNumThreads(1)
    results["fps_one_thread"] = detector_speed(ds, int8)
    print("detector speed, one thread:", json.dumps(results["fps_one_thread"]), flush=True)
    if not a.skip_fused:
        results["photographs"] = photograph_recall(int8=int8)

    recorded_s = sum(ds.episode_meta(e).duration_s for e in ds.episode_ids)
    run = {"workers": a.workers, "force": True, "threads": 1}
    timed = [("lidar", PedestriansOptions(detector="lidar", **run))]
    if not a.skip_fused:
        for precision in dict.fromkeys(a.ssdlite_precision):
            name = "fused" if precision == "float" else f"fused_{precision}"
            opts = PedestriansOptions(detector="fused", camera_gate_m=a.camera_gate, ssdlite_precision=precision, **run)
            timed.append((name, opts))
        if not a.no_before:
            before = {"camera_tiling": "grid", "ssdlite_runtime": "opencv"}
            timed.append(("fused_before", PedestriansOptions(camera_gate_m=a.camera_gate, **before, **run)))
    once = []
    if a.ungated and not a.skip_fused:
        once.append(("fused_ungated", PedestriansOptions(detector="fused", camera_gate_m=0.0, **run)))
    if a.gate_check:
        for gate in (0.0, a.camera_gate or 8.0):
            opts = PedestriansOptions(
                detector="fused", camera_detector="hog", frame_step=a.gate_check_step, camera_gate_m=gate, **run
            )
            once.append((f"gate_check_hog_{gate:g}m", opts))

    walls: dict[str, list[float]] = {}
    cpus: dict[str, list[float]] = {}
    loads: dict[str, list[float]] = {}
    for rnd in range(a.repeat):
        for name, opts in timed + (once if rnd == 0 else []):
            load0 = os.getloadavg()[0]
            cpu0 = cpu_seconds()
            t = time.perf_counter()
            res = run_pedestrians(base, opts, progress=False)
            res.raise_for_failures()
            wall = time.perf_counter() - t
            cpu = cpu_seconds() - cpu0  # this process and its (finished) workers: less sensitive to the load
            walls.setdefault(name, []).append(wall)
            cpus.setdefault(name, []).append(cpu)
            loads.setdefault(name, []).append(load0)
            print(
                f"round {rnd + 1} {name}: {wall:.1f} s, {recorded_s / wall:.1f}x real time; {cpu:.1f} CPU s "
                f"({recorded_s / (cpu / a.workers):.1f}x real time on {a.workers} free cores); load {load0:.2f}",
                flush=True,
            )
            if rnd == 0:  # accuracy: the results are the same every round
                ds = Dataset(base)
                scores = [evaluate_episode(ds, e, synth_dir / f"{e}.truth") for e in ds.episode_ids]
                results[name] = {
                    "ran": res.summary.tracks_from,
                    **combine(scores),
                    "camera": _camera_counts(ds, res.episodes),
                    "summary": res.summary.to_json(),
                }
    for name, w in walls.items():
        results[name].update(
            {
                "wall_s": statistics.median(w),
                "walls_s": w,
                "recorded_s": recorded_s,
                "x_real_time": recorded_s / statistics.median(w),
                "cpu_s": statistics.median(cpus[name]),
                "x_real_time_cpu": recorded_s / (statistics.median(cpus[name]) / a.workers),
                "load_average": loads[name],
            }
        )
    print(json.dumps(results, indent=1, default=float))
    _table(results, [name for name, _ in timed + once])
    return results


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and of its children that have finished (the pool's workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def detector_speed(ds, int8: bool = False) -> dict[str, float]:
    """Frames per second of each camera detector on the first episode's panoramas; LiDAR scans per second."""
    from huron_data.processors.pedestrians.detectors import Detector, HogDetector, SsdLiteDetector
    from huron_data.processors.pedestrians.lidar import detect_people

    e0 = ds.episode_ids[0]
    imgs = [ds.image(e0, "spherical", i, decode=True) for i in range(0, 30, 3)]
    speed = {}
    detectors: list[tuple[str, Detector]] = [
        ("ssdlite_onnxruntime", SsdLiteDetector(threads=1, runtime="onnxruntime")),
        ("ssdlite_opencv", SsdLiteDetector(threads=1, runtime="opencv")),
        ("hog", HogDetector()),
    ]
    if int8:
        detectors.insert(1, ("ssdlite_onnxruntime_int8", SsdLiteDetector(threads=1, precision="int8")))
    for key, det in detectors:
        det.detect(imgs[0])
        t = time.perf_counter()
        for img in imgs:
            det.detect(img)
        speed[key] = len(imgs) / (time.perf_counter() - t)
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
    return speed


def _iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _panorama(img: np.ndarray, scale: float = 0.625, top: int = 60):
    """The photograph twice side by side in a grey 960x480 panorama, and the map of its labels into it."""
    small = cv2.resize(img, (round(img.shape[1] * scale), round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    pano = np.full((480, 960, 3), 128, np.uint8)
    h, w = small.shape[:2]
    pano[top : top + h, :w] = small
    pano[top : top + h, w:] = small[:, : 960 - w]

    def to_pano(b):
        return [
            (b[0] * scale + du, b[1] * scale + top, b[2] * scale + du, b[3] * scale + top)
            for du in (0, w)
            if b[2] * scale + du <= 960
        ]

    return pano, to_pano


def photograph_recall(iou: float = 0.4, int8: bool = False) -> dict:
    """Recall (labelled people found, IoU >= ``iou``) and boxes matching nobody, per ssdlite configuration."""
    from huron_data.processors.pedestrians.detectors import SsdLiteDetector

    labels = {k: v for k, v in json.loads((IMAGES / "people.json").read_text()).items() if k.endswith(".jpg")}
    configs = {
        "before: grid tiles, opencv": SsdLiteDetector(threads=1, runtime="opencv", tiling="grid"),
        "grid tiles, onnxruntime": SsdLiteDetector(threads=1, runtime="onnxruntime", tiling="grid"),
        "now: centred tiles, onnxruntime": SsdLiteDetector(threads=1, runtime="onnxruntime", tiling="centred"),
    }
    if int8:
        configs["centred tiles, onnxruntime int8"] = SsdLiteDetector(threads=1, tiling="centred", precision="int8")
    out: dict = {}
    for cname, det in configs.items():
        row = {"photo": [0, 0, 0], "panorama": [0, 0, 0], "panorama_gated_each": [0, 0, 0]}
        for name, people in labels.items():
            img = np.ascontiguousarray(cv2.imread(str(IMAGES / name))[:, :, ::-1])
            pano, to_pano = _panorama(img)
            truth_p = [b for p in people for b in to_pano(p)]
            for key, image, truth in (("photo", img, people), ("panorama", pano, truth_p)):
                boxes = [(b.u0, b.v0, b.u1, b.v1) for b in det.detect(image)]
                row[key][0] += sum(any(_iou(t, b) >= iou for b in boxes) for t in truth)
                row[key][1] += len(truth)
                row[key][2] += sum(not any(_iou(t, b) >= 0.2 for t in truth) for b in boxes)
            for t in truth_p:  # alone, where a LiDAR candidate would gate (its centre +- its width + 8 px)
                c, half = 0.5 * (t[0] + t[2]), 0.8 * (t[2] - t[0]) + 8
                boxes = [(b.u0, b.v0, b.u1, b.v1) for b in det.detect(pano, regions=[(c - half, c + half)])]
                row["panorama_gated_each"][0] += any(_iou(t, b) >= iou for b in boxes)
                row["panorama_gated_each"][1] += 1
        out[cname] = {
            k: {"found": v[0], "people": v[1], "recall": v[0] / v[1], "unmatched_boxes": v[2]} for k, v in row.items()
        }
        print(
            f"recall on real photographs, ssdlite {cname}: "
            + ", ".join(
                f"{k} {v[0]}/{v[1]}" + (f" (+{v[2]} unmatched)" if k != "panorama_gated_each" else "")
                for k, v in row.items()
            ),
            flush=True,
        )
    return out


def _camera_counts(ds, episodes: dict) -> dict:
    """Camera frames run / gated out, network passes, and camera boxes (all, within 5 m of the robot)."""
    out = {"frames": 0, "detected": 0, "gated_out": 0, "passes": 0, "boxes": 0, "boxes_within_5m": 0}
    for e, ep in episodes.items():
        for k in ("frames", "detected", "gated_out", "passes"):
            out[k] += getattr(ep.camera_frames, k)
        det = ds.table("detections", e, columns=["sensor", "x_base", "y_base"]).to_pydict()
        for s, x, y in zip(det["sensor"], det["x_base"], det["y_base"]):
            if s != "scan":
                out["boxes"] += 1
                out["boxes_within_5m"] += int(x is not None and np.hypot(x, y) <= 5.0)
    return out


def _table(results: dict, names: list[str]) -> None:
    def f(v, spec):
        return "n/a" if v is None else format(v, spec)

    print(
        f"\n{'mode':24s} {'x real time':>11s} {'x (CPU)':>8s} {'RMSE m':>7s} {'recall':>7s} {'prec.':>6s} "
        f"{'sw/100s':>8s} {'passes':>7s} {'boxes':>6s}  ran"
    )
    for name in names:
        r = results[name]
        print(
            f"{name:24s} {f(r.get('x_real_time'), '11.1f')} {f(r.get('x_real_time_cpu'), '8.1f')} "
            f"{f(r['rmse_m'], '7.3f')} {f(r['recall'], '7.3f')} {f(r['precision'], '6.3f')} "
            f"{f(r['switches_per_100_track_s'], '8.2f')} {r['camera']['passes']:7d} {r['camera']['boxes']:6d}  "
            f"{'; '.join(r['ran'] or {})}"
        )
    for slower, faster in (("fused_before", "fused"), ("fused", "fused_int8")):
        if slower in results and faster in results:
            b, n = results[slower], results[faster]
            ratio_wall, ratio_cpu = b["wall_s"] / n["wall_s"], b["cpu_s"] / n["cpu_s"]
            print(f"{faster} vs {slower}: x{ratio_wall:.2f} wall, x{ratio_cpu:.2f} CPU (medians)")


if __name__ == "__main__":
    main()
