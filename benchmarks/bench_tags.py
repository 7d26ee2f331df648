"""Fiducial tags found in images (``huron-data tags``): accuracy on real photographs, speed, chaining from images.

    python benchmarks/bench_tags.py [--episodes 3] [--minutes 1.5] [--speed-frames 300] [--skip-chain]

1. **Real photographs** (tests/data/tags, SOURCES.tsv), each against its own reference detector:
   aruco_detect's test photographs (its corners), fiducial_slam's 403.jpg (the tag position its test asserts),
   AprilTag 3's test photographs (its corners; ``--upsample 1`` and ``2``) and fiducials' real bag image
   against aruco_detect's published transforms of it. Corner errors in pixels, camera-to-tag distance against
   ``cv2.solvePnP`` on the reference corners, ids found / reference / extra.
2. **Speed** on 640x480 fisheye frames of the synthetic world (tags on its walls): frames per second of
   :class:`TagDetector` + pose on one thread (``cv2.setNumThreads(1)``), next to OpenCV's own
   ``ArucoDetector.detectMarkers`` (sub-pixel corners) on the same decoded frames, as a ratio.
3. **Chaining from image-found tags**: synth + convert + ``tags`` (fisheye) + ``chain``, T_gt of the
   materialized pairs against the synthetic truth, next to the chaining from the published detections of the
   same recordings (``--detections recorded``).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import json
import math
import platform
import re
import tempfile
import time

import cv2
import numpy as np

ROOT = _Path(__file__).resolve().parent.parent
TAGS = ROOT / "tests" / "data" / "tags"
REALBAGS = ROOT / "tests" / "data" / "realbags"
REFERENCE = json.loads((TAGS / "aruco_detect_reference.json").read_text())  # aruco_detect's, fiducial_slam's tests
K, D = REFERENCE["camera"]["K"], REFERENCE["camera"]["D"]
ARUCO_DETECT = {n: {int(k): v for k, v in p["corners"].items()} for n, p in REFERENCE["photographs"].items()}
SWARMATHON = ("33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c")


def photographs() -> None:
    from huron_data.cameras.models import _rot, model_from_params
    from huron_data.processors.tags.detect import TagDetector
    from huron_data.processors.tags.pose import tag_corners_3d, tag_pose

    cam = model_from_params(
        {"model": "pinhole", "width": 1280, "height": 960, "fx": K[0], "fy": K[4], "cx": K[2] + 0.5}
        | {"cy": K[5] + 0.5, "distortion": "plumb_bob", "D": D}
    )
    print("\n1. real photographs")
    print("   aruco_detect's test photographs (aruco_5x5_1000, 14 cm), against its corners and solvePnP on them:")
    for name, refs in ARUCO_DETECT.items():
        found = TagDetector("aruco_5x5_1000").detect(cv2.imread(str(TAGS / name), cv2.IMREAD_GRAYSCALE))
        ids = sorted(d.tag_id for d in found)
        for d in found:
            ref = np.array(refs[d.tag_id]).reshape(4, 2)
            err = np.linalg.norm(d.corners - 0.5 - ref, axis=1).max()
            pose = tag_pose(cam, d.corners, 0.14)
            _, _, tvec = cv2.solvePnP(
                tag_corners_3d(0.14).reshape(-1, 1, 3),
                ref.reshape(-1, 1, 2),
                np.array(K).reshape(3, 3),
                np.array(D),
                flags=cv2.SOLVEPNP_IPPE_SQUARE,
            )
            print(
                f"     {name:26s} ids {ids} (reference {sorted(refs)})  tag {d.tag_id}: corners max {err:.3f} px, "
                f"distance {pose.distance:.4f} m vs solvePnP {np.linalg.norm(tvec):.4f} m "
                f"({abs(pose.distance - np.linalg.norm(tvec)) * 1000:.2f} mm)"
            )
    t403 = REFERENCE["tag_403"]
    (d,) = TagDetector("aruco_5x5_1000").detect(cv2.imread(str(TAGS / t403["photograph"]), cv2.IMREAD_GRAYSCALE))
    pose = tag_pose(cam, d.corners, t403["tag_size_m"])
    x, y, z, yaw, pitch, roll = t403["T_base_link_camera_xyz_ypr"]
    T = np.eye(4)
    T[:3, :3] = _rot(math.degrees(yaw), math.degrees(pitch), math.degrees(roll))
    T[:3, 3] = (x, y, z)
    p = (T @ pose.T_cam_tag)[:3, 3]
    err = np.linalg.norm(p - np.array(t403["position_in_base_link"]))
    print(
        f"     403.jpg tag {d.tag_id} in base_link {np.round(p, 4)} vs fiducial_slam (0.7611 0.2505 0.4028): "
        f"{err * 1000:.2f} mm"
    )

    print("   AprilTag 3's test photographs (apriltag_36h11, tags 10-45 px), against its corners:")
    for upsample in (1, 2):
        det = TagDetector("apriltag_36h11", upsample=upsample)
        hit = total = extra = 0
        errs: list[float] = []
        ids: set[int] = set()
        ms = []
        for stem in SWARMATHON:
            g = cv2.imread(str(TAGS / f"{stem}.jpg"), cv2.IMREAD_GRAYSCALE)
            t0 = time.perf_counter()
            found = det.detect(g)
            ms.append((time.perf_counter() - t0) * 1000)
            ids |= {f.tag_id for f in found}
            refs = [
                np.array([float(x) for x in re.findall(r"[-\d.]+", line)][1:]).reshape(4, 2)
                for line in (TAGS / f"{stem}.txt").read_text().splitlines()
            ]
            centres = np.array([f.corners.mean(axis=0) for f in found])
            used = set()
            for ref in refs:
                total += 1
                dist = np.linalg.norm(centres - ref.mean(axis=0), axis=1)
                j = int(np.argmin(dist))
                if dist[j] > 5:
                    continue
                hit += 1
                used.add(j)
                errs.extend(np.linalg.norm(np.roll(found[j].corners[::-1], 2, axis=0) - ref, axis=1).tolist())
            extra += len(found) - len(used)
        e = np.array(errs)
        print(
            f"     --upsample {upsample}: found {hit} of {total}, {extra} more (every id {sorted(ids)}); corners "
            f"median {np.median(e):.2f} px, {np.mean(e <= 1.0) * 100:.0f} % within 1 px, max {e.max():.2f}; "
            f"{np.mean(ms):.0f} ms per 799x533 photograph"
        )
    _real_bag()


def _real_bag() -> None:
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.format.reader import Dataset
    from huron_data.processors.tags import TagsOptions, run_tags

    with tempfile.TemporaryDirectory() as tmp:
        root = _Path(tmp) / "ds"
        run_convert(
            root,
            ConvertOptions(
                inputs=(str(REALBAGS / "aruco_images.bag"),),
                topics={"fisheye": "/raspicam_node/image/compressed", "fisheye_info": "/raspicam_node/camera_info"},
            ),
            progress=False,
        ).raise_for_failures()
        run_convert(
            root,
            ConvertOptions(
                inputs=(str(REALBAGS / "aruco_transforms.bag"),), topics={"ar_detections": "/fiducial_transforms"}
            ),
            progress=False,
        ).raise_for_failures()
        run_tags(root, TagsOptions(family="aruco_5x5_1000", tag_size=0.14), progress=False).raise_for_failures()
        ds = Dataset(root)
        ours = {r["tag_id"]: r for r in ds.table("tag_detections", "aruco_images").to_pylist()}
        pos, ang = [], []
        for r in ds.table("ar_detections", "aruco_transforms").to_pylist():
            m = ours[r["tag_id"]]
            pos.append(math.dist([m["sx"], m["sy"], m["sz"]], [r["sx"], r["sy"], r["sz"]]))
            q1 = np.array([m[k] for k in ("sqx", "sqy", "sqz", "sqw")])
            q2 = np.array([r[k] for k in ("sqx", "sqy", "sqz", "sqw")])
            ang.append(math.degrees(2 * math.acos(min(1.0, abs(float(q1 @ q2))))))
        print(
            f"   fiducials' real bag (convert + tags, CameraInfo plumb_bob): {len(ours)} tags, against aruco_detect's "
            f"published transforms: position max {max(pos) * 1000:.2f} mm, rotation max {max(ang):.2f} deg"
        )


def _synth_dataset(work: _Path, episodes: int, minutes: float) -> tuple[_Path, _Path]:
    from huron_data.convert import convert
    from huron_data.sim.synth import synthesize

    syn = work / "synth"
    t0 = time.perf_counter()
    bags = synthesize(syn, episodes=episodes, minutes=minutes, seed=0, workers=2, progress=False)
    ds = work / "ds"
    convert(bags, ds, progress=False).raise_for_failures()
    print(
        f"   synthetic world: {episodes} episode(s) x {minutes} min synthesized and converted in "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return syn, ds


def speed(ds_root: _Path, frames: int) -> None:
    from huron_data.format.reader import Dataset
    from huron_data.processors.tags.detect import TagDetector
    from huron_data.processors.tags.families import dictionary
    from huron_data.processors.tags.pose import tag_pose

    cv2.setNumThreads(1)
    ds = Dataset(ds_root)
    ep = ds.episode_ids[0]
    n = min(frames, ds.frames(ep, "fisheye").num_rows)
    imgs = [cv2.imdecode(np.frombuffer(ds.image(ep, "fisheye", i), np.uint8), cv2.IMREAD_GRAYSCALE) for i in range(n)]
    model = ds.camera_model(ep, "fisheye").geometry()
    det = TagDetector("apriltag_36h11")
    t0 = time.perf_counter()
    found = 0
    for g in imgs:
        for d in det.detect(g):
            found += tag_pose(model, d.corners, 0.2) is not None
    ours = time.perf_counter() - t0
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    peer = cv2.aruco.ArucoDetector(dictionary("apriltag_36h11"), params)
    t0 = time.perf_counter()
    peer_found = 0
    for g in imgs:
        c, ids, _ = peer.detectMarkers(g)
        peer_found += 0 if ids is None else len(ids)
    theirs = time.perf_counter() - t0
    print(f"\n2. speed, {n} fisheye frames {imgs[0].shape[1]}x{imgs[0].shape[0]}, one thread")
    print(f"   huron-data TagDetector + pose : {n / ours:7.1f} frames/s  ({found} tags posed)")
    print(f"   OpenCV ArucoDetector (subpix) : {n / theirs:7.1f} frames/s  ({peer_found} tags)")
    print(f"   ratio huron-data / OpenCV     : {theirs / ours:.2f} of OpenCV's rate")


def chaining(syn: _Path, ds_root: _Path) -> None:
    from huron_data.format.reader import Dataset
    from huron_data.geometry import interpolate_poses, se2_relative, wrap_angle
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.processors.tags import TagsOptions, run_tags
    from huron_data.sim.synth import load_truth

    t0 = time.perf_counter()
    report = run_tags(ds_root, TagsOptions(camera="fisheye", tag_size=0.2, workers=2), progress=False)
    report.raise_for_failures()
    s = report.summary
    print(
        f"\n3. chaining, tags stage on the fisheye: {s.frames} frames, {s.detections} tags posed "
        f"in {time.perf_counter() - t0:.0f} s (2 workers)"
    )
    ds = Dataset(ds_root)
    found = ds.table("tag_detections")
    published = ds.table("ar_detections")
    print(f"   detections: {published.num_rows} published, {found.num_rows} found in the images")

    def truth_pose(ep, t):
        robot = load_truth(syn / f"{ep}.truth")["robot"]
        x, y, yaw, ok = interpolate_poses(
            np.asarray(t, dtype=np.int64),
            robot["t_ns"].to_numpy(),
            robot["x"].to_numpy(),
            robot["y"].to_numpy(),
            robot["yaw"].to_numpy(),
        )
        return np.stack([x, y, yaw], axis=-1)

    rows = {}
    for source in ("recorded", "image"):
        run_chain(ds_root, ChainOptions(materialize=20, seed=1, detections=source), progress=False)
        p = Dataset(ds_root).derived_table("chain_pairs")
        est = np.stack([p[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1)
        cur, goal = p["current_episode_id"].to_pylist(), p["goal_episode_id"].to_pylist()
        ct, gt = p["current_t_ns"].to_numpy(), p["goal_t_ns"].to_numpy()
        true = np.zeros_like(est)
        for i in range(len(est)):
            true[i] = se2_relative(truth_pose(cur[i], [ct[i]])[0], truth_pose(goal[i], [gt[i]])[0])
        pe = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
        ye = np.degrees(np.abs(wrap_angle(est[:, 2] - true[:, 2])))
        anchors = Dataset(ds_root).derived_table("chain_anchors").num_rows
        rows[source] = (len(est), anchors, np.median(pe), np.percentile(pe, 90), np.median(ye), np.percentile(ye, 90))
    print("   T_gt against the truth       pairs  anchors  position median / p90    yaw median / p90")
    for source, (n, a, pm, p9, ym, y9) in rows.items():
        what = "published detections" if source == "recorded" else "tags found in the images"
        print(f"   {what:28s} {n:5d}  {a:7d}  {pm:.3f} / {p9:.3f} m        {ym:.2f} / {y9:.2f} deg")
    r, i = rows["recorded"], rows["image"]
    print(f"   ratio image / published: position {i[2] / r[2]:.2f}x, yaw {i[4] / r[4]:.2f}x (target <= 1.5x)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=1.5)
    ap.add_argument("--speed-frames", type=int, default=300)
    ap.add_argument("--skip-chain", action="store_true", help="only the photographs and the speed")
    args = ap.parse_args(argv)
    print(f"bench_tags: Python {platform.python_version()}, OpenCV {cv2.__version__}, {platform.machine()}")
    photographs()
    with tempfile.TemporaryDirectory() as tmp:
        syn, ds = _synth_dataset(_Path(tmp), args.episodes, args.minutes)
        speed(ds, args.speed_frames)
        if not args.skip_chain:
            chaining(syn, ds)


if __name__ == "__main__":
    main()
