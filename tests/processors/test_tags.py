"""The tags stage on real photographs and a real bag of printed tags, and the pose through every camera model.

Real data (tests/data/tags/SOURCES.tsv): the aruco_detect test photographs with that detector's own corners,
fiducial_slam's 403.jpg with the tag position fiducial_slam computes, AprilTag 3's test photographs with its
corners, and fiducials' real bag (one Raspberry Pi camera image with its CameraInfo) with aruco_detect's
published transforms of the same image.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pytest

from huron_data.cameras.models import DualFisheye, Equidistant, Lens, Pinhole, model_from_params
from huron_data.errors import UsageError
from huron_data.format.meta import TagsEpisodeResult, TagsSummary
from huron_data.format.reader import Dataset
from huron_data.processors.tags.detect import TagDetector
from huron_data.processors.tags.families import TagFamilyError, family_name, marker_cells
from huron_data.processors.tags.options import TagsOptions, parse_tag_sizes
from huron_data.processors.tags.pose import tag_corners_3d, tag_pose
from huron_data.processors.tags.table import episode_tag_detections
from huron_data.stage import OptionError

TAGS = Path(__file__).resolve().parents[1] / "data" / "tags"

# aruco_detect's and fiducial_slam's tests: the camera (plumb_bob), the corners they assert, tag 403's position
REFERENCE = json.loads((TAGS / "aruco_detect_reference.json").read_text())
K = REFERENCE["camera"]["K"]
D = REFERENCE["camera"]["D"]
ARUCO_DETECT_CORNERS = {
    name: {int(k): v for k, v in photo["corners"].items()} for name, photo in REFERENCE["photographs"].items()
}
SWARMATHON = ("33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c")


def raspicam() -> Pinhole:
    model = model_from_params(
        {"model": "pinhole", "width": 1280, "height": 960, "fx": K[0], "fy": K[4], "cx": K[2] + 0.5}
        | {"cy": K[5] + 0.5, "distortion": "plumb_bob", "D": D}
    )
    assert isinstance(model, Pinhole)
    return model


def grey(name: str) -> np.ndarray:
    img = cv2.imread(str(TAGS / name), cv2.IMREAD_GRAYSCALE)
    assert img is not None, name
    return img


# ------------------------------------------------------------------------------------------ real photographs


@pytest.mark.parametrize("name", sorted(ARUCO_DETECT_CORNERS))
def test_aruco_detect_photographs_give_its_ids_corners_and_poses(name):
    """Every tag, no other id, corners within 0.05 px of aruco_detect's, distance within 1 mm of solvePnP."""
    found = TagDetector("aruco_5x5_1000").detect(grey(name))
    reference = ARUCO_DETECT_CORNERS[name]
    assert sorted(d.tag_id for d in found) == sorted(reference)
    for det in found:
        ref = np.array(reference[det.tag_id]).reshape(4, 2)
        assert np.abs(det.corners - 0.5 - ref).max() < 0.05  # ours have pixel centres at i + 0.5
        pose = tag_pose(raspicam(), det.corners, 0.14)
        assert pose is not None and pose.reprojection_px < 0.5
        ok, _rvec, tvec = cv2.solvePnP(
            tag_corners_3d(0.14).reshape(-1, 1, 3),
            ref.reshape(-1, 1, 2),
            np.array(K).reshape(3, 3),
            np.array(D),
            flags=cv2.SOLVEPNP_IPPE_SQUARE,
        )
        assert ok and abs(pose.distance - float(np.linalg.norm(tvec))) < 0.001


def test_fiducial_slam_photograph_puts_tag_403_where_fiducial_slam_does():
    """fiducial_slam's auto_init_403 test: tag 403 (14.5 cm) at (0.7611, 0.2505, 0.4028) m in base_link."""
    ref = REFERENCE["tag_403"]
    (det,) = TagDetector("aruco_5x5_1000").detect(grey(ref["photograph"]))
    assert det.tag_id == 403
    pose = tag_pose(raspicam(), det.corners, ref["tag_size_m"])
    assert pose is not None
    # static_transform_publisher base_link camera: x y z yaw pitch roll
    x, y, z, yaw, pitch, roll = ref["T_base_link_camera_xyz_ypr"]
    from huron_data.cameras.models import _rot

    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = _rot(math.degrees(yaw), math.degrees(pitch), math.degrees(roll))
    T_base_cam[:3, 3] = (x, y, z)
    position = (T_base_cam @ pose.T_cam_tag)[:3, 3]
    np.testing.assert_allclose(position, ref["position_in_base_link"], atol=0.001)


def _apriltag_reference(stem: str) -> list[np.ndarray]:
    rows = []
    for line in (TAGS / f"{stem}.txt").read_text().splitlines():
        nums = [float(x) for x in re.findall(r"[-\d.]+", line)]
        rows.append(np.array(nums[1:]).reshape(4, 2))
    return rows


def test_apriltag_photographs_against_apriltag_3():
    """AprilTag 3's test photographs (tags 10 to 45 px wide on cubes, JPEG): its 47 tags against ours.

    AprilTag writes its corners counter-clockwise from the bottom-left, pixel centres at i + 0.5 (as ours).
    """
    matched, within_1px, total = 0, 0, 0
    per_image = {}
    for stem in SWARMATHON:
        found = TagDetector("apriltag_36h11", upsample=2).detect(grey(f"{stem}.jpg"))
        assert {d.tag_id for d in found} == {0}, "a false id"
        centres = np.array([d.corners.mean(axis=0) for d in found])
        hits = 0
        for ref in _apriltag_reference(stem):
            total += 1
            dist = np.linalg.norm(centres - ref.mean(axis=0), axis=1)
            j = int(np.argmin(dist))
            if dist[j] > 5:
                continue
            hits += 1
            ours = np.roll(found[j].corners[::-1], 2, axis=0)  # into AprilTag's order
            err = np.linalg.norm(ours - ref, axis=1)
            within_1px += int(np.sum(err <= 1.0))
        matched += hits
        per_image[stem] = (hits, len(_apriltag_reference(stem)))
    assert per_image[SWARMATHON[0]] == (12, 12) and per_image[SWARMATHON[2]] == (10, 10)
    assert matched >= 41 and total == 47  # 6 tags of 10-19 px in the second photograph are missed
    assert within_1px / (4 * matched) >= 0.9


def test_second_pass_reads_rejected_quads_in_every_rotation():
    cells = marker_cells("aruco_5x5_1000", 7)
    img = np.full((300, 300), 255, np.uint8)
    img[80:220, 80:220] = cv2.resize(cells * 255, (140, 140), interpolation=cv2.INTER_NEAREST)
    det = TagDetector("aruco_5x5_1000")
    for k in range(4):
        rotated = np.ascontiguousarray(np.rot90(img, k))
        (found,) = det.detect(rotated)
        quad = found.corners - 0.5
        for shift in range(4):  # the same quad handed over from any corner decodes to the tag's own order
            hit = det._decode(rotated.astype(np.float32), np.roll(quad, shift, axis=0))
            assert hit is not None and hit[0] == 7
            np.testing.assert_allclose(hit[1], quad, atol=1e-9)


# ------------------------------------------------------------------------------------------ pose per model


def _square_seen(model, T_cam_tag: np.ndarray, size: float) -> np.ndarray:
    pts = tag_corners_3d(size) @ T_cam_tag[:3, :3].T + T_cam_tag[:3, 3]
    u, v, ok = model.project(pts / np.linalg.norm(pts, axis=1, keepdims=True))
    assert ok.all()
    return np.stack([u, v], axis=1)


def _T(yaw_deg: float, pitch_deg: float, t) -> np.ndarray:
    from huron_data.cameras.models import _rot

    T = np.eye(4)
    T[:3, :3] = _rot(yaw_deg, pitch_deg, 0.0)
    T[:3, 3] = t
    return T


MODELS = {
    "plumb_bob": Pinhole(1280, 960, K[0], K[4], K[2] + 0.5, K[5] + 0.5, D=tuple(D)),
    "rational_polynomial": Pinhole(
        640, 480, 400.0, 400.0, 320.0, 240.0, D=(0.3, -0.1, 0.001, -0.002, 0.01, 0.25, -0.05, 0.005)
    ),
    "equidistant": Equidistant(640, 480, 155.0, 155.0, 320.0, 240.0, 170.0, D=(0.05, -0.01, 0.002, 0.0)),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_pose_through_distorted_models_is_exact(name):
    model = MODELS[name]
    # a tag 1.2 m away, 25 degrees off axis and turned 30 degrees (optical frame: z forward)
    R = _T(30.0, 0.0, (0, 0, 0))[:3, :3]
    T = np.eye(4)
    T[:3, :3] = R @ np.diag([1.0, -1.0, -1.0])  # facing the camera
    T[:3, 3] = (1.2 * math.sin(math.radians(25)), 0.1, 1.2 * math.cos(math.radians(25)))
    corners = _square_seen(model, T, 0.2)
    pose = tag_pose(model, corners, 0.2)
    assert pose is not None and pose.reprojection_px < 1e-6
    np.testing.assert_allclose(pose.T_cam_tag, T, atol=1e-7)


def test_distorted_pinhole_projects_as_opencv():
    for name in ("plumb_bob", "rational_polynomial"):
        model = MODELS[name]
        pts = np.array([[0.3, -0.2, 1.0], [-0.5, 0.4, 1.0], [0.0, 0.0, 1.0]])
        cv_uv = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), model.camera_matrix(), np.array(model.D))[0]
        u, v, _ = model.project(pts / np.linalg.norm(pts, axis=1, keepdims=True))
        np.testing.assert_allclose(np.stack([u, v], 1) - 0.5, cv_uv.reshape(-1, 2), atol=1e-6)
        rays, ok = model.rays(u, v)
        np.testing.assert_allclose(rays, pts / np.linalg.norm(pts, axis=1, keepdims=True), atol=1e-7)


def test_pose_through_the_dual_fisheye_in_either_lens():
    front = Lens("front", 0.25, 0.5, 0.25, 0.5, 190.0)
    back = Lens("back", 0.75, 0.5, 0.25, 0.5, 190.0, yaw_deg=180.0)
    model = DualFisheye(1280, 640, (front, back))
    for bearing in (10.0, 100.0, 200.0):  # REP-103 camera frame: x forward, z up
        b = math.radians(bearing)
        T = np.eye(4)
        # tag frame: z towards the camera, y up (+z of the camera), x to the right seen from the camera
        z_axis = -np.array([math.cos(b), math.sin(b), 0.0])
        y_axis = np.array([0.0, 0.0, 1.0])
        T[:3, :3] = np.stack([np.cross(y_axis, z_axis), y_axis, z_axis], axis=1)
        T[:3, 3] = 1.5 * np.array([math.cos(b), math.sin(b), 0.1])
        corners = _square_seen(model, T, 0.2)
        pose = tag_pose(model, corners, 0.2)
        assert pose is not None
        np.testing.assert_allclose(pose.T_cam_tag, T, atol=1e-6)


# ------------------------------------------------------------------------------------------ options, errors


def test_families_and_sizes_are_checked_with_one_line():
    assert family_name("tag36h11") == "apriltag_36h11" and family_name("ARUCO_5X5_1000") == "aruco_5x5_1000"
    with pytest.raises(TagFamilyError, match="unknown tag family 'apriltag_99h1'; known families: apriltag_16h5"):
        family_name("apriltag_99h1")
    with pytest.raises(OptionError, match="tag_size: must be an edge length > 0 m, got 0"):
        TagsOptions(tag_size=0.0)
    with pytest.raises(OptionError, match="tag_size: give the tags' edge length"):
        TagsOptions()
    with pytest.raises(OptionError, match="tag 600: family apriltag_36h11 has ids 0..586"):
        TagsOptions(tag_sizes=((600, 0.1),))
    with pytest.raises(OptionError, match="tag 3: the edge must be > 0 m, got -1"):
        TagsOptions(tag_sizes=((3, -1.0),))
    options = TagsOptions(family="tag25h9", tag_size=0.2, tag_sizes=((7, 0.1),))
    assert options.family == "apriltag_25h9" and options.size_of(7) == 0.1 and options.size_of(8) == 0.2
    assert parse_tag_sizes(["0.2", "7=0.1", "9=0.05"]) == (0.2, ((7, 0.1), (9, 0.05)))
    with pytest.raises(UsageError, match=r"--tag-size 'big': give METRES \(e.g. 0.2\) or ID=METRES"):
        parse_tag_sizes(["big"])


# ------------------------------------------------------------------------------------------ a real bag, end to end


def _cli(*args: str, capsys) -> tuple[int, str, str]:
    from cli.main import main

    try:
        code = main([str(a) for a in args])
    except SystemExit as e:
        code = int(e.code or 0)
    out = capsys.readouterr()
    return code or 0, out.out, out.err


@pytest.fixture
def aruco_dataset(tmp_path, realbags, capsys) -> Path:
    """fiducials' real bag (a Raspberry Pi camera image and its plumb_bob CameraInfo) and aruco_detect's published
    transforms of that image (a FiducialTransformArray bag), converted."""
    root = tmp_path / "ds"
    code, _, err = _cli(
        "convert",
        realbags / "aruco_images.bag",
        "-o",
        root,
        "-q",
        "--topic",
        "fisheye=/raspicam_node/image/compressed",
        "--topic",
        "fisheye_info=/raspicam_node/camera_info",
        capsys=capsys,
    )
    assert code == 0, err
    code, _, err = _cli(
        "convert",
        realbags / "aruco_transforms.bag",
        "-o",
        root,
        "-q",
        "--topic",
        "ar_detections=/fiducial_transforms",
        capsys=capsys,
    )
    assert code == 0, err
    return root


def test_tags_from_a_real_bag_match_aruco_detects_published_poses(aruco_dataset, capsys):
    code, out, err = _cli(
        "tags", aruco_dataset, "--family", "aruco_5x5_1000", "--tag-size", "0.14", "--no-progress", capsys=capsys
    )
    assert code == 0, err
    assert "detections 7" in out and "tags 100, 103, 106, 107, 110, 111, 112" in out
    ds = Dataset(aruco_dataset)
    cam = ds.camera_model("aruco_images", "fisheye")
    assert cam.model == "pinhole" and cam.extra["distortion"] == "plumb_bob"
    found = ds.table("tag_detections", "aruco_images")
    published = ds.table("ar_detections", "aruco_transforms")
    assert found.num_rows == published.num_rows == 7
    ours = {r["tag_id"]: r for r in found.to_pylist()}
    for r in published.to_pylist():
        mine = ours[r["tag_id"]]
        np.testing.assert_allclose([mine["sx"], mine["sy"], mine["sz"]], [r["sx"], r["sy"], r["sz"]], atol=0.001)
        q1 = np.array([mine[k] for k in ("sqx", "sqy", "sqz", "sqw")])
        q2 = np.array([r[k] for k in ("sqx", "sqy", "sqz", "sqw")])
        assert math.degrees(2 * math.acos(min(1.0, abs(float(q1 @ q2))))) < 1.0
    row = ours[110]
    assert row["family"] == "aruco_5x5_1000" and row["size_m"] == 0.14 and row["camera"] == "fisheye"
    assert len(row["corners"]) == 8 and row["frame_index"] == 0 and row["reprojection_px"] < 1.0
    assert row["bx"] is not None  # the profile's fisheye extrinsics put it in base_link
    # what chaining reads: auto = the image-found tags of the episode the stage processed
    auto = episode_tag_detections(ds, "aruco_images")
    assert auto.num_rows == 7 and set(auto["source"].to_pylist()) == {"image:fisheye:aruco_5x5_1000"}
    assert episode_tag_detections(ds, "aruco_images", "recorded").num_rows == 0
    assert set(episode_tag_detections(ds, "aruco_transforms", "auto")["source"].to_pylist()) == {"topic"}
    # a second run is skipped, --force redoes it
    code, _, err = _cli("tags", aruco_dataset, "--family", "aruco_5x5_1000", "--tag-size", "0.14", capsys=capsys)
    assert code == 0 and "already processed with these options" in err
    entry = Dataset(aruco_dataset).manifest.derived["tags"]
    assert entry.summary_as(TagsSummary).detections == 7 and entry.options["family"] == "aruco_5x5_1000"
    recorded = entry.result("aruco_images", TagsEpisodeResult)
    assert recorded is not None and recorded.detections == 7 and recorded.tags == (100, 103, 106, 107, 110, 111, 112)
    assert recorded.table_rows() == {"tag_detections": 7} and recorded.base_frame is True
    code, out, err = _cli("info", aruco_dataset, capsys=capsys)
    assert code == 0, err
    assert "pinhole 1280x960" in out and "distortion plumb_bob 0.157 -0.2863" in out
    assert "detections 7" in out
    code, out, err = _cli("validate", aruco_dataset, capsys=capsys)
    assert code == 0 and "ok" in out, err


def test_tags_cli_errors_are_one_line(aruco_dataset, capsys):
    cases = [
        (["--family", "apriltag_99h1", "--tag-size", "0.1"], "--family: unknown tag family 'apriltag_99h1'"),
        (["--tag-size", "-0.1"], "--tag-size: must be an edge length > 0 m, got -0.1"),
        (["--tag-size", "5=0"], "--tag-size: tag 5: the edge must be > 0 m, got 0.0"),
        (["--tag-size", "0.1", "--camera", "spherical"], "no episode of"),
    ]
    for args, message in cases:
        code, _, err = _cli("tags", aruco_dataset, *args, capsys=capsys)
        assert code != 0 and message in err, (args, err)
        assert "Traceback" not in err


def test_tags_without_a_size_are_counted_not_written(aruco_dataset, capsys):
    from huron_data.processors.tags import run_tags

    report = run_tags(aruco_dataset, TagsOptions(family="aruco_5x5_1000", tag_sizes=((110, 0.14),)), progress=False)
    assert report.ok
    t = Dataset(aruco_dataset).table("tag_detections", "aruco_images")
    assert t["tag_id"].to_pylist() == [110]
    assert report.summary.unsized == {str(i): 1 for i in (100, 103, 106, 107, 111, 112)}
    assert report.episodes["aruco_images"].unsized == report.summary.unsized and report.summary.detections == 1
    assert any("tags without a size" in w and "--tag-size" in w for w in report.warnings)
    assert isinstance(t.schema.field("corners").type, pa.FixedSizeListType)


def test_a_camera_without_intrinsics_is_one_line(tmp_path, capsys):
    """A camera the profile has no model for and the recording no CameraInfo: nothing to pose tags with."""
    import yaml

    from tests.bagfactory import BagSpec, write_ros1_bag

    doc = yaml.safe_load((Path(__file__).resolve().parents[2] / "schemas" / "profiles" / "huron.yaml").read_text())
    del doc["cameras"]["fisheye"]
    profile = tmp_path / "no_fisheye_model.yaml"
    profile.write_text(yaml.safe_dump(doc))
    bag = write_ros1_bag(tmp_path / "r.bag", BagSpec(duration_s=2.0))
    code, _, err = _cli("convert", bag, "-o", tmp_path / "ds", "-q", "--profile", profile, capsys=capsys)
    assert code == 0, err
    code, _, err = _cli("tags", tmp_path / "ds", "--tag-size", "0.2", "--no-progress", capsys=capsys)
    assert code != 0 and "Traceback" not in err
    assert "camera 'fisheye' (unknown) has no usable intrinsics" in err
    assert "--topic fisheye_info=/its/camera_info" in err and "fx, fy, cx, cy" in err
    assert not (tmp_path / "ds" / "episodes" / "r" / "tag_detections.parquet").exists()
