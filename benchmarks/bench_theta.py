"""The RICOH THETA S dual-fisheye camera on real data: mask, lens fit, the real frame's person, recall, speed.

    python benchmarks/bench_theta.py [--sizes 1280 1920] [--repeat 5]

1. the declared lens model's mask against the authors' released one (utils/mask_360view.csv): IoU;
   the lens circles measured from the released frames (``huron-data calibrate``'s fit) against the declared;
2. the authors' real frame (tests/data/theta, upsampled to 1280x640): SSDLite on the twelve horizon views
   and on the one LiDAR-gated view of the released ``ped_traj`` position, bearing against the truth; the same
   for the six past frames; SSDLite run directly on the raw dual-fisheye image for comparison;
3. the camera's mount height from the sample: the detected person's feet and head rays, with the released
   distance (1.44 m) and with a 1.70 m person;
4. recall on the real photographs (tests/data/images, people.json) placed at seven bearings of a dual-fisheye
   image (lens centres, the seam, near the rims) against SSDLite on the undistorted photographs;
5. milliseconds per frame of the camera-only views and of a gated view (one thread), next to SSDLite on
   the raw image (two 640x640 tiles) of the same frame.
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import json
import math
import statistics
import time

import cv2
import numpy as np

THETA = _Path(__file__).resolve().parent.parent / "tests" / "data" / "theta"
FRAMES = ["sample_cur.png"] + [f"sample_past{k}.png" for k in range(1, 7)]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1280, 1920], help="dual-fisheye widths for the recall")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--png", type=_Path, default=None, help="also draw the real frame, its panorama and views")
    a = ap.parse_args(argv)

    cv2.setNumThreads(1)
    from huron_data.cameras.calibrate import fit_dual_fisheye, mask_iou
    from huron_data.processors.pedestrians.detectors import make_detector
    from huron_data.processors.pedestrians.views import detect_in_views, gated_views, min_view_fov_deg, sphere_views
    from huron_data.readers.profile import load_profile
    from tests.processors.test_pedestrians_theta import lens_recall

    decl = load_profile("huron").cameras["spherical"]
    mask = np.loadtxt(THETA / "mask_360view.csv", delimiter=",")
    print("## 1. mask and lens circles")
    print(f"declared model vs released mask (256x128): IoU {mask_iou(decl.geometry(), mask):.4f}")
    fitted, rep = fit_dual_fisheye([cv2.imread(str(THETA / f)) for f in [*FRAMES, "sample_goal.png"]])
    for lens in fitted.lenses:
        print(f"fitted {lens.name}: cx {lens.cx:.4f} cy {lens.cy:.4f} rx {lens.rx:.4f} ry {lens.ry:.4f}")
    print(f"fitted model vs released mask: IoU {mask_iou(fitted, mask):.4f}; fit rms {json.dumps(rep['lenses'])}")

    det = make_detector("ssdlite", threads=1)
    model = decl.geometry(1280, 640)
    d = json.loads((THETA / "sample.json").read_text())
    px, pz = d["ped_traj"][:8], d["ped_traj"][8:]
    print("\n## 2. the real frame's person (truth: the released ped_traj, REP-103 bearing atan2(-x_cam, z_cam))")
    print("frame         truth    views (bearing, score)         gated view        raw image")
    feet_head = None
    for k, name in enumerate(FRAMES):
        img = cv2.cvtColor(cv2.imread(str(THETA / name)), cv2.COLOR_BGR2RGB)
        big = np.ascontiguousarray(cv2.resize(img, (1280, 640), interpolation=cv2.INTER_CUBIC))
        truth = math.atan2(-px[k], pz[k])
        views = detect_in_views(det, big, model, sphere_views())
        gated = detect_in_views(
            det, big, model, gated_views(np.array([[pz[k], -px[k]]]), 0.35, min_fov_deg=min_view_fov_deg(model))
        )
        raw = det.detect(big, panorama=False)

        def fmt(found):
            return ", ".join(
                f"{math.degrees(math.atan2(c.centre[1], c.centre[0])):.1f} ({c.box.score:.2f})" for c in found
            )

        print(
            f"{name:<17} {math.degrees(truth):7.1f}  {fmt(views) or '-':<30} {fmt(gated) or '-':<17} {len(raw)} box(es)"
        )
        if k == 0 and gated:
            feet_head = gated[0]
    if a.png is not None:
        draw_figure(a.png, det, model)
        print(f"wrote {a.png}")
    print("\n## 3. mount height from the real frame")
    if feet_head is not None:
        e_feet = -math.asin(float(feet_head.foot[2]))
        # the head ray: the top edge of the box, from its source-pixel box through the model
        b = feet_head.box
        ray_top, _ = model.rays(np.array([0.5 * (b.u0 + b.u1)]), np.array([b.v0]))
        e_head = math.asin(float(ray_top[0, 2]))
        d_rel = math.hypot(px[0], pz[0])
        print(f"feet {math.degrees(e_feet):.1f} deg below, head {math.degrees(e_head):.1f} deg above the horizon")
        print(f"with the released distance {d_rel:.2f} m: h = {d_rel * math.tan(e_feet):.2f} m")
        for height in (1.6, 1.7, 1.8):
            h = height * math.tan(e_feet) / (math.tan(e_head) + math.tan(e_feet))
            print(f"with a {height:.2f} m person: h = {h:.2f} m at {h / math.tan(e_feet):.2f} m from the camera")
    print("\n## 4. recall on real photographs through the lens model (found / found on the photographs)")
    for w in a.sizes:
        per = lens_recall(w, w // 2)
        tot = {k: sum(t[k] for t in per.values()) for k in ("photo", "found", "fp_photo", "fp_lens")}
        worst = max(t["max_bearing_error_deg"] for t in per.values())
        line = ", ".join(f"{b:+.0f}: {t['found']}/{t['photo']}" for b, t in per.items())
        print(
            f"{w}x{w // 2}: recall {tot['found'] / tot['photo']:.3f} ({tot['found']}/{tot['photo']}); "
            f"false detections {tot['fp_lens']} (photographs: {tot['fp_photo']}); "
            f"max bearing error {worst:.1f} deg; per bearing {line}"
        )
    print("\n## 5. speed (one thread, ms per frame, median of --repeat)")
    big = np.ascontiguousarray(
        cv2.resize(cv2.cvtColor(cv2.imread(str(THETA / FRAMES[0])), cv2.COLOR_BGR2RGB), (1280, 640))
    )
    plans = {
        "12 horizon views (camera-only)": sphere_views(),
        "1 gated view (fused, one person)": gated_views(
            np.array([[-1.44, -0.06]]), 0.35, min_fov_deg=min_view_fov_deg(model)
        ),
    }
    raw_t = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        det.detect(big, panorama=False)
        raw_t.append(time.perf_counter() - t)
    raw_ms = 1000 * statistics.median(raw_t)
    for name, plan in plans.items():
        ts = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            detect_in_views(det, big, model, plan)
            ts.append(time.perf_counter() - t)
        ms = 1000 * statistics.median(ts)
        print(f"{name}: {ms:.1f} ms ({len(plan)} passes), x{ms / raw_ms:.2f} of the raw image's {raw_ms:.1f} ms")


def draw_figure(path: _Path, det, model) -> None:
    """The real frame (1280x640) with the lens model's mask outline and the person's box, its equirectangular
    panorama, and the twelve horizon views the detector sees (the person's box drawn where it was found)."""
    from huron_data.cameras.reproject import reproject, to_equirectangular
    from huron_data.processors.pedestrians.views import detect_in_views, sphere_views

    rgb = cv2.cvtColor(cv2.imread(str(THETA / FRAMES[0])), cv2.COLOR_BGR2RGB)
    big = np.ascontiguousarray(cv2.resize(rgb, (1280, 640), interpolation=cv2.INTER_CUBIC))
    plan = sphere_views()
    found = detect_in_views(det, big, model, plan)
    frame = big.copy()
    contours, _ = cv2.findContours(model.valid_mask().astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(frame, contours, -1, (255, 220, 0), 2)
    for c in found:
        b = c.box
        cv2.rectangle(frame, (int(b.u0), int(b.v0)), (int(b.u1), int(b.v1)), (255, 40, 40), 3)
        bearing = math.degrees(math.atan2(c.centre[1], c.centre[0]))
        cv2.putText(
            frame,
            f"person {b.score:.2f}, bearing {bearing:.0f} deg",
            (int(b.u0) - 60, int(b.v0) - 10),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.8,
            (255, 40, 40),
            2,
        )
    pano = to_equirectangular(big, model, 1280, 640)
    tiles = []
    for i, (view, crop) in enumerate(zip(plan.views, (reproject(big, model, v, fill=114) for v in plan.views))):
        crop = np.ascontiguousarray(crop)
        for c in found:
            if c.view == i:
                u, v, ok = view.project(np.stack([c.left, c.right, c.foot]))
                if ok.all():
                    cv2.line(crop, (int(u[0]), int(v[2])), (int(u[1]), int(v[2])), (255, 40, 40), 3)
        cv2.putText(crop, f"{math.degrees(view.yaw):.0f} deg", (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 0), 2)
        tiles.append(cv2.resize(crop, (213, 213), interpolation=cv2.INTER_AREA))
    rows = [np.concatenate(tiles[k : k + 6], axis=1) for k in (0, 6)]
    views = np.concatenate(rows, axis=0)
    views = cv2.resize(views, (1280, round(views.shape[0] * 1280 / views.shape[1])))

    def label(img, text):
        bar = np.full((44, img.shape[1], 3), 32, np.uint8)
        cv2.putText(bar, text, (12, 31), cv2.FONT_HERSHEY_SIMPLEX, 0.85, (255, 255, 255), 2)
        return np.concatenate([bar, img], axis=0)

    sheet = np.concatenate(
        [
            label(
                frame, "RICOH THETA S raw dual fisheye (the authors' sample, 5x upsampled): lens model mask, detection"
            ),
            label(pano, "huron_data.cameras.to_equirectangular: forward at the centre, behind at both edges"),
            label(views, "the 12 perspective views SSDLite sees in camera-only mode (yaw; red: the person's feet)"),
        ],
        axis=0,
    )
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))


if __name__ == "__main__":
    main()
