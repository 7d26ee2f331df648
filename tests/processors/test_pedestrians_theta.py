"""Pedestrians on the RICOH THETA S dual-fisheye camera: the authors' real frame, real photographs through the lens.

The real frame (tests/data/theta, the released SACSoN sample) shows a person standing behind the robot;
the released ``ped_traj`` puts them at x_cam 0.06 m, z_cam -1.44 m, bearing -177.6 degrees in REP-103.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from huron_data.cameras.models import DualFisheye
from huron_data.cameras.reproject import PerspectiveView, reproject
from huron_data.convert import ConvertOptions, run_convert
from huron_data.format.reader import Dataset
from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
from huron_data.processors.pedestrians.detectors import make_detector
from huron_data.processors.pedestrians.views import (
    detect_in_views,
    gated_views,
    merge_view_boxes,
    min_view_fov_deg,
    sphere_views,
)
from huron_data.readers.profile import load_profile
from tests.bagfactory import BagSpec, write_ros1_bag

THETA = Path(__file__).resolve().parents[1] / "data" / "theta"
IMAGES = Path(__file__).resolve().parents[1] / "data" / "images"


def _truth_bearing() -> float:
    d = json.loads((THETA / "sample.json").read_text())
    x_cam, z_cam = d["ped_traj"][0], d["ped_traj"][8]
    return math.atan2(-x_cam, z_cam)  # REP-103: x = z_cam, y = -x_cam


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _theta_model(width: int, height: int) -> DualFisheye:
    model = load_profile("huron").cameras["spherical"].geometry(width, height)
    assert isinstance(model, DualFisheye)
    return model


@pytest.fixture(scope="module")
def real_frame_ds(tmp_path_factory):
    """The real frame, upsampled to 1280x640, as the spherical stream of a 10 s bag, converted."""
    tmp = tmp_path_factory.mktemp("theta_real")
    frame = cv2.resize(cv2.imread(str(THETA / "sample_cur.png")), (1280, 640), interpolation=cv2.INTER_CUBIC)
    bag = write_ros1_bag(tmp / "theta.bag", BagSpec(duration_s=10.0, spherical_images=(frame,)))
    run_convert(tmp / "ds", ConvertOptions(inputs=(str(bag),), image_sizes={"spherical": (256, 128)}), progress=False)
    return tmp / "ds"


def test_real_frame_person_found_behind_the_robot(real_frame_ds):
    ds = Dataset(real_frame_ds)
    ep = ds.episode_ids[0]
    cam = ds.camera_model(ep, "spherical")
    assert cam.model == "dual_fisheye" and (cam.width, cam.height) == (1280, 640)
    report = run_pedestrians(real_frame_ds, PedestriansOptions(detector="ssdlite", camera="spherical"), progress=False)
    assert report.ok, report
    det = ds.table("detections", ep).to_pydict()
    frames = ds.frames(ep, "spherical").num_rows
    truth = math.degrees(_truth_bearing())
    hits = set()
    for fi, b, u0, u1 in zip(det["frame_index"], det["bearing"], det["box_u0"], det["box_u1"]):
        if abs(_wrap_deg(math.degrees(b) - truth)) <= 10.0:
            hits.add(fi)
            assert 640.0 <= 0.5 * (u0 + u1) < 1280.0  # the box lies in the back lens (right half)
    assert len(hits) >= 0.9 * frames
    # one person, one detection per frame: nothing else is found in the frame
    assert len(det["frame_index"]) <= 1.1 * frames


def test_lidar_gated_view_finds_the_real_person():
    img = cv2.cvtColor(cv2.imread(str(THETA / "sample_cur.png")), cv2.COLOR_BGR2RGB)
    img = cv2.resize(img, (1280, 640), interpolation=cv2.INTER_CUBIC)
    model = _theta_model(1280, 640)
    b = _truth_bearing()
    plan = gated_views(np.array([[1.44 * math.cos(b), 1.44 * math.sin(b)]]), 0.35, min_fov_deg=min_view_fov_deg(model))
    assert len(plan) == 1
    found = detect_in_views(make_detector("ssdlite"), img, model, plan)
    assert len(found) == 1
    bearing = math.degrees(math.atan2(found[0].centre[1], found[0].centre[0]))
    assert abs(_wrap_deg(bearing - math.degrees(b))) <= 10.0


def _iou(a, b) -> float:
    x0, y0, x1, y1 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(np.dot(a, b), -1.0, 1.0))))


BEARINGS_DEG = (0.0, 180.0, 90.0, -90.0, 60.0, -120.0, 135.0)  # lens centres, the seam both sides, near the rims


def lens_recall(width: int, height: int, bearings=BEARINGS_DEG) -> dict[float, dict[str, int]]:
    """Per bearing: people SSDLite finds on the photographs (``photo``), those found again through the lens
    model within 5 degrees (``found``), false detections on the photographs and through the lens."""
    labels = json.loads((IMAGES / "people.json").read_text())
    det = make_detector("ssdlite")
    model = _theta_model(width, height)
    plan = sphere_views()
    out = {}
    for yaw_deg in bearings:
        tally = {"photo": 0, "found": 0, "fp_photo": 0, "fp_lens": 0, "max_bearing_error_deg": 0.0}
        for name in ("vtest_0000.jpg", "vtest_0150.jpg", "vtest_0300.jpg"):
            photo = cv2.cvtColor(cv2.imread(str(IMAGES / name)), cv2.COLOR_BGR2RGB)
            h, w = photo.shape[:2]
            truth = labels[name]
            boxes = det.detect(photo, panorama=False)
            real = [b for b in boxes if max(_iou((b.u0, b.v0, b.u1, b.v1), t) for t in truth) >= 0.3]
            src = PerspectiveView.looking_at(math.radians(yaw_deg), math.radians(-5.0), 90.0, w, h)
            src = PerspectiveView(w, h, src.yaw, src.pitch, src.fx, src.fx)  # square pixels, 90 degrees across
            lens_img = reproject(photo, src, model, fill=114)

            def ray(b, src=src):
                return src.rays(np.array([0.5 * (b[0] + b[2])]), np.array([0.5 * (b[1] + b[3])]))[0][0]

            seen = detect_in_views(det, lens_img, model, plan)
            assert len(merge_view_boxes(seen)) == len(seen)  # merged already: one box per person
            label_rays = [ray(t) for t in truth]
            used: set[int] = set()
            for b in real:
                r = ray((b.u0, b.v0, b.u1, b.v1))
                near = [(_angle_deg(r, c.centre), k) for k, c in enumerate(seen) if k not in used]
                near = [x for x in near if x[0] < 5.0]
                if near:
                    _, k = min(near)
                    used.add(k)
                    tally["found"] += 1
                    az_true = math.degrees(math.atan2(r[1], r[0]))
                    az_seen = math.degrees(math.atan2(seen[k].centre[1], seen[k].centre[0]))
                    err = abs(_wrap_deg(az_seen - az_true))
                    tally["max_bearing_error_deg"] = max(tally["max_bearing_error_deg"], err)
            tally["photo"] += len(real)
            tally["fp_photo"] += len(boxes) - len(real)
            tally["fp_lens"] += sum(1 for c in seen if min(_angle_deg(c.centre, lr) for lr in label_rays) >= 5.0)
        out[yaw_deg] = tally
    return out


def test_real_people_through_the_lens_model():
    """Photographs of people placed at known bearings of a 1920x960 THETA image (front and back lens centres,
    across the seam, near the rims): the views find >= 80 % of what SSDLite finds on the photographs, at
    bearings within 5 degrees, with no more false detections than on the photographs."""
    per = lens_recall(1920, 960)
    total = {k: sum(t[k] for t in per.values()) for k in ("photo", "found", "fp_photo", "fp_lens")}
    assert total["found"] >= 0.8 * total["photo"], per
    assert all(t["found"] >= 0.6 * t["photo"] for t in per.values()), per  # no bearing is blind (seam, rims)
    assert all(t["max_bearing_error_deg"] <= 5.0 for t in per.values())
    assert total["fp_lens"] <= total["fp_photo"], per
