"""Camera detectors on real photographs, the LiDAR leg detector and the tracker on constructed input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from huron_data.errors import ProcessingError, UsageError
from huron_data.processors.pedestrians.detectors import (
    HogDetector,
    SsdLiteDetector,
    decode_yolo,
    make_detector,
    resolve_ssdlite_runtime,
)
from huron_data.processors.pedestrians.lidar import detect_people
from huron_data.processors.pedestrians.tracker import Measurement, MultiTracker, rts_smooth

# people in vtest_0000.jpg, boxes read off the image by eye (u0, v0, u1, v1)
PEOPLE_0000 = [(249, 218, 286, 311), (499, 158, 531, 234), (640, 240, 685, 322)]


def _rgb(path):
    return np.ascontiguousarray(cv2.imread(str(path))[:, :, ::-1])


def _iou(a, b):
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _found(boxes, truth, iou=0.4):
    return sum(any(_iou((b.u0, b.v0, b.u1, b.v1), t) >= iou for b in boxes) for t in truth)


@pytest.fixture(scope="module")
def ssd():
    return SsdLiteDetector()


def test_ssdlite_finds_people_in_real_photographs(ssd, real_images):
    total = 0
    for name in ("vtest_0000.jpg", "vtest_0150.jpg", "vtest_0300.jpg"):
        boxes = ssd.detect(_rgb(real_images / name))
        assert len(boxes) >= 2, name
        for b in boxes:  # upright people, a few tens of pixels tall in this scene
            assert 40 <= b.v1 - b.v0 <= 200 and (b.v1 - b.v0) > 1.3 * (b.u1 - b.u0)
            assert 0.0 <= b.score <= 1.0
        total += len(boxes)
    assert total >= 10
    assert _found(ssd.detect(_rgb(real_images / "vtest_0000.jpg")), PEOPLE_0000[:2]) == 2


def test_hog_finds_people_in_real_photographs(real_images):
    hog = HogDetector()
    boxes = hog.detect(_rgb(real_images / "vtest_0000.jpg"))
    assert _found(boxes, PEOPLE_0000, iou=0.3) >= 2
    assert len(hog.detect(_rgb(real_images / "vtest_0150.jpg"))) >= 3


def test_panorama_seam_person_is_whole(ssd, real_images):
    img = _rgb(real_images / "vtest_0000.jpg")
    person = img[200:330, 235:300]
    pano = np.full((480, 960, 3), 128, np.uint8)
    big = cv2.resize(person, (130, 260))
    pano[110:370, 895:960] = big[:, :65]  # right half of the figure at the right edge ...
    pano[110:370, 0:65] = big[:, 65:]  # ... left half wraps to the left edge
    boxes = HogDetector(upscale=1.0).detect(pano)
    seam = [b for b in boxes if b.u0 < 0 or b.u1 > 960]
    assert boxes, "the person across the seam should be found once it is wrap-padded"
    assert seam and all(-130 < b.u0 < 960 for b in seam)


def test_detector_errors_name_the_option():
    with pytest.raises(UsageError, match="needs weights"):
        make_detector("yolo")
    with pytest.raises(UsageError, match="needs onnx"):
        make_detector("onnx")
    with pytest.raises(UsageError, match="one of"):
        make_detector("rcnn")
    with pytest.raises(UsageError, match="RGB uint8"):
        HogDetector().detect(np.zeros((10, 10), np.uint8))


def test_decode_yolo_v8_layout():
    out = np.zeros((1, 6, 8), np.float32)  # 4 box + 2 classes, 8 candidates (real heads have 8400)
    out[0, :, 0] = [100, 100, 20, 60, 0.9, 0.1]
    out[0, :, 1] = [50, 50, 10, 10, 0.1, 0.8]
    boxes = decode_yolo(out, person_class=0, threshold=0.5)
    assert boxes == [(90.0, 70.0, 110.0, 130.0, pytest.approx(0.9))]
    v5 = np.zeros((1, 8, 7), np.float32)  # YOLOv5: [1, N, 5 + C]
    v5[0, 0] = [100, 100, 20, 60, 0.9, 0.9, 0.1]
    assert decode_yolo(v5, 0, 0.5) == [(90.0, 70.0, 110.0, 130.0, pytest.approx(0.81))]


def _scan_with_legs(legs, beams=720):
    a = -np.pi + np.arange(beams) * 2 * np.pi / beams
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    r = np.full(beams, 6.0)  # a round room
    for cx, cy, rad in legs:
        proj = d @ np.array([cx, cy])
        perp2 = cx * cx + cy * cy - proj**2
        hit = (perp2 < rad * rad) & (proj > 0)
        t = np.where(hit, proj - np.sqrt(np.maximum(rad * rad - perp2, 0)), np.inf)
        r = np.minimum(r, t)
    return r.astype(np.float32)


def test_lidar_pairs_legs_into_one_person():
    r = _scan_with_legs([(2.0, 0.09, 0.06), (2.0, -0.09, 0.06), (-1.0, 2.5, 0.06), (-1.2, 2.5, 0.06)])
    dets = detect_people(r, -np.pi, 2 * np.pi / 720, 0.1, 12.0)
    legs = sorted((d for d in dets if d.kind == "legs"), key=lambda d: d.x, reverse=True)
    assert len(legs) == 2
    assert np.hypot(legs[0].x - 2.0, legs[0].y) < 0.06
    assert np.hypot(legs[1].x + 1.1, legs[1].y - 2.5) < 0.06
    assert not [d for d in dets if d.kind == "body"]


def test_lidar_ignores_walls_and_wraps_the_seam():
    r = _scan_with_legs([(-2.0, 0.09, 0.06), (-2.0, -0.09, 0.06)])  # behind the robot: beams 0 and 719
    dets = detect_people(r, -np.pi, 2 * np.pi / 720, 0.1, 12.0)
    assert [d.kind for d in dets] == ["legs"]
    assert abs(dets[0].x + 2.0) < 0.06


def test_tracker_keeps_identity_through_occlusion_and_smooths():
    tr = MultiTracker()
    rng = np.random.default_rng(0)
    for k in range(60):  # 6 s at 10 Hz, two people crossing paths, with a 0.8 s gap
        t = int(k * 1e8)
        meas = []
        if not 25 <= k < 33:
            meas.append(Measurement(np.array([0.1 * k, 0.0]) + rng.normal(0, 0.05, 2), np.eye(2) * 0.0025, "lidar"))
        meas.append(Measurement(np.array([6.0 - 0.1 * k, 1.0]) + rng.normal(0, 0.05, 2), np.eye(2) * 0.0025, "lidar"))
        tr.step(t, meas)
    tracks = tr.finish()
    assert len(tracks) == 2
    xs, _ = rts_smooth(tracks[0].history)
    assert np.allclose(xs[10:-10, 2], 1.0, atol=0.25)  # smoothed speed ~1 m/s
    assert all(len(t.history) >= 55 for t in tracks)


def _pano_with_person(real_images, u_left):
    img = _rgb(real_images / "vtest_0000.jpg")
    pano = np.full((480, 960, 3), 128, np.uint8)
    pano[110:370, u_left : u_left + 130] = cv2.resize(img[200:330, 235:300], (130, 260))
    return pano


def test_ssdlite_regions_run_only_the_tiles_that_hold_them(ssd, real_images):
    pano = _pano_with_person(real_images, 400)
    p0 = ssd.passes
    full = ssd.detect(pano)
    assert ssd.passes - p0 == 3  # wrap-padded 1200x480: three 480x480 tiles
    assert any(380 < 0.5 * (b.u0 + b.u1) < 550 for b in full)
    p0 = ssd.passes
    assert ssd.detect(pano, regions=[]) == [] and ssd.passes == p0  # nothing to look at: no network pass
    gated = ssd.detect(pano, regions=[(380.0, 550.0)])
    assert ssd.passes - p0 == 1
    near = [b for b in full if 380 < 0.5 * (b.u0 + b.u1) < 550]
    assert [(round(b.u0, 3), round(b.v1, 3), round(b.score, 4)) for b in gated] == [
        (round(b.u0, 3), round(b.v1, 3), round(b.score, 4)) for b in near
    ]
    # a region across the seam (its centre at u = -10 wraps to 950) needs the last tile only
    p0 = ssd.passes
    ssd.detect(pano, regions=[(-60.0, 40.0)])
    assert ssd.passes - p0 == 1


def test_tile_selection_prefers_one_tile_that_holds_the_region():
    tiles = [(0, 480), (360, 840), (720, 1200)]
    sel = SsdLiteDetector._select_tiles
    assert sel(tiles, None) == tiles
    assert sel(tiles, []) == []
    assert sel(tiles, [(400, 470)]) == [(360, 840)]  # held by two: the one whose centre is nearer
    assert sel(tiles, [(100, 200), (380, 460)]) == [(0, 480)]  # one tile holds both
    assert sel(tiles, [(300, 900)]) == tiles  # wider than any tile: every tile it overlaps


def test_gate_regions_follow_the_lidar_candidates():
    from huron_data.cameras.models import Equidistant, Equirectangular
    from huron_data.processors.pedestrians.placement import CameraGeometry, gate_regions

    geom = CameraGeometry("spherical", Equirectangular(960, 480), np.eye(4))
    assert gate_regions(geom, None, 8.0) == []
    assert gate_regions(geom, np.array([[9.0, 0.0]]), 8.0) == []  # beyond the camera's useful range
    ((a, b),) = gate_regions(geom, np.array([[3.0, 0.0]]), 8.0)  # straight ahead: the image centre
    assert a < 480 < b and 0.5 * (a + b) == pytest.approx(480, abs=1.0)
    assert b - a == pytest.approx(2 * (np.arctan2(0.4, 3.0) + np.radians(3.0)) * 960 / (2 * np.pi), rel=1e-6)
    ((a, b),) = gate_regions(geom, np.array([[-2.0, 0.01]]), 8.0)  # behind: at the seam
    assert min(abs(0.5 * (a + b)), abs(0.5 * (a + b) - 960)) < 2.0
    fish = CameraGeometry("fisheye", Equidistant(640, 640, 200.0, 200.0, 320.0, 320.0, 170.0), np.eye(4))
    assert gate_regions(fish, np.array([[3.0, 0.0]]), 8.0) == [(0.0, 640.0)]  # not a panorama: whole frame


def _people(real_images):
    doc = json.loads((real_images / "people.json").read_text())
    return {name: [tuple(b) for b in boxes] for name, boxes in doc.items() if name.endswith(".jpg")}


def _panorama_of(img, scale=0.625, top=60):
    """A 960x480 panorama holding the photograph twice side by side (people where 1-10 m would be)."""
    small = cv2.resize(img, (round(img.shape[1] * scale), round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    pano = np.full((480, 960, 3), 128, np.uint8)
    h, w = small.shape[:2]
    pano[top : top + h, :w] = small
    pano[top : top + h, w:] = small[:, : 960 - w]
    return pano, lambda b: [
        (b[0] * scale + du, b[1] * scale + top, b[2] * scale + du, b[3] * scale + top)
        for du in (0, w)
        if b[2] * scale + du <= 960
    ]


@pytest.fixture(scope="module")
def ssd_opencv():
    return SsdLiteDetector(runtime="opencv")


def test_onnxruntime_and_opencv_find_the_same_boxes(ssd, ssd_opencv, real_images):
    assert ssd.runtime == "onnxruntime" and ssd.description.startswith("ssdlite (onnxruntime ")
    assert ssd_opencv.description.startswith("ssdlite (opencv ")
    for name in ("vtest_0000.jpg", "vtest_0150.jpg", "vtest_0300.jpg"):
        img = _rgb(real_images / name)
        pano, _ = _panorama_of(img)
        for image in (img, pano):
            a, b = ssd.detect(image), ssd_opencv.detect(image)
            assert len(a) == len(b) >= 2, name
            for x, y in zip(a, b):
                assert max(abs(x.u0 - y.u0), abs(x.v0 - y.v0), abs(x.u1 - y.u1), abs(x.v1 - y.v1)) < 0.01
                assert x.score == pytest.approx(y.score, abs=1e-4)


def test_centred_tiles_find_at_least_the_people_grid_tiles_find(ssd, real_images):
    """Each labelled person of panoramas made from the real photographs, looked for where the LiDAR would
    gate (its centre +- its width + 8 px): one pass either way, and centred tiles lose nobody the grid finds."""
    centred = SsdLiteDetector(tiling="centred")
    found = {"grid": set(), "centred": set()}
    n = 0
    for name, people in _people(real_images).items():
        pano, to_pano = _panorama_of(_rgb(real_images / name))
        for person in people:
            for truth in to_pano(person):
                c, half = 0.5 * (truth[0] + truth[2]), 0.8 * (truth[2] - truth[0]) + 8
                for tiling, det in (("grid", ssd), ("centred", centred)):
                    p0 = det.passes
                    boxes = det.detect(pano, regions=[(c - half, c + half)])
                    assert det.passes - p0 == 1
                    if any(_iou((b.u0, b.v0, b.u1, b.v1), truth) >= 0.4 for b in boxes):
                        found[tiling].add((name, truth))
                n += 1
    assert n == 34 and len(found["grid"]) >= 10
    assert found["grid"] <= found["centred"]


def test_centred_tiles_are_the_fewest_that_hold_the_regions():
    det = SsdLiteDetector.__new__(SsdLiteDetector)  # tile geometry only, no model
    assert det._centred_tiles(1200, 480, [(500.0, 560.0)]) == [(290, 770)]  # centred on the region
    assert det._centred_tiles(1200, 480, [(100.0, 160.0), (400.0, 460.0)]) == [(40, 520)]  # one tile holds both
    assert det._centred_tiles(1200, 480, [(10.0, 60.0), (1100.0, 1160.0)]) == [(0, 480), (720, 1200)]  # clipped
    assert det._centred_tiles(1200, 480, [(0.0, 700.0)]) == [(0, 480), (360, 840)]  # wider: the grid tiles


def test_ssdlite_runtime_and_tiling_are_checked(monkeypatch):
    with pytest.raises(UsageError, match="runtime must be one of auto, onnxruntime, opencv"):
        resolve_ssdlite_runtime("tensorrt")
    with pytest.raises(UsageError, match="tiling must be one of grid, centred"):
        SsdLiteDetector(tiling="spiral")
    monkeypatch.setattr("huron_data.processors.pedestrians.detectors.onnxruntime_available", lambda: False)
    assert resolve_ssdlite_runtime("auto") == "opencv"
    with pytest.raises(ProcessingError, match="pip install onnxruntime"):
        resolve_ssdlite_runtime("onnxruntime")
