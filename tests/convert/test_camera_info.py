"""Camera intrinsics from a recorded sensor_msgs/CameraInfo, ROS 1 and ROS 2."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from huron_data.convert import ConvertOptions, run_convert
from huron_data.errors import ProfileError
from huron_data.format.reader import Dataset
from huron_data.readers.profile import load_profile
from tests.bagfactory import BagSpec, write_ros1_bag, write_ros2_bag

INFO = {"width": 160, "height": 120, "distortion_model": "equidistant", "K": [61.0, 0, 79.5, 0, 60.5, 59.5, 0, 0, 1]}


@pytest.mark.parametrize("ros", ["ros1", "ros2"])
def test_fisheye_intrinsics_come_from_its_camera_info(tmp_path, ros):
    spec = BagSpec(duration_s=3.0, fisheye_info={**INFO, "D": [0.02, -0.01, 0.0, 0.0]})
    bag = write_ros1_bag(tmp_path / "r.bag", spec) if ros == "ros1" else write_ros2_bag(tmp_path / "r2", spec)
    report = run_convert(tmp_path / "ds", ConvertOptions(inputs=(str(bag),)), progress=False)
    assert report.ok
    ds = Dataset(tmp_path / "ds")
    ep = ds.episode_ids[0]
    meta = ds.episode_meta(ep)
    assert meta.roles["fisheye_info"].topic == "/fisheye_image/camera_info"
    cam = ds.camera_model(ep, "fisheye")
    # K's centre (79.5, 59.5) is in OpenCV's convention (pixel centres at integers): the model's is +0.5
    assert cam.model == "equidistant" and (cam.fx, cam.fy, cam.cx, cam.cy) == (61.0, 60.5, 80.0, 60.0)
    assert (cam.width, cam.height) == (160, 120)
    assert cam.extra["intrinsics_from"] == "/fisheye_image/camera_info"
    assert cam.extra["camera_info"]["D"] == [0.02, -0.01, 0.0, 0.0]
    assert (cam.extra["distortion"], cam.extra["D"]) == ("equidistant", [0.02, -0.01, 0.0, 0.0])
    g = cam.geometry()
    assert g.D == (0.02, -0.01, 0.0, 0.0)
    # OpenCV's fisheye model: a ray 1 rad off axis lands at r = f * theta (1 + k1 theta^2 + k2 theta^4)
    u, v, ok = g.project([[np.sin(1.0), 0.0, np.cos(1.0)]])
    assert ok[0] and u[0] - 0.5 == pytest.approx(79.5 + 61.0 * (1 + 0.02 - 0.01), abs=1e-9) and v[0] == 60.0
    cv_u = cv2.fisheye.projectPoints(
        np.array([[[np.sin(1.0), 0.0, np.cos(1.0)]]]), np.zeros(3), np.zeros(3), g.camera_matrix(), np.array(g.D)
    )[0]
    assert u[0] - 0.5 == pytest.approx(float(cv_u[0, 0, 0]), abs=1e-6)
    d, ok = g.rays(u, v)  # and back
    assert ok[0] and d[0][0] == pytest.approx(np.sin(1.0), abs=1e-9)
    assert not any("CameraInfo" in w and "distortion" in w for w in meta.warnings)


def test_camera_info_of_another_size_is_named(tmp_path):
    spec = BagSpec(duration_s=2.0, fisheye_info={**INFO, "width": 640, "height": 480, "D": []})
    bag = write_ros1_bag(tmp_path / "r.bag", spec)
    run_convert(tmp_path / "ds", ConvertOptions(inputs=(str(bag),)), progress=False)
    meta = Dataset(tmp_path / "ds").episode_meta(Dataset(tmp_path / "ds").episode_ids[0])
    (w,) = [w for w in meta.warnings if "CameraInfo is 640x480" in w]
    assert "/fisheye_image/camera_info" in w and "160x120" in w and "--topic ROLE_info=/name" in w


def test_a_camera_info_role_must_name_its_camera(tmp_path):
    doc = yaml.safe_load((Path(__file__).resolve().parents[2] / "schemas" / "profiles" / "huron.yaml").read_text())
    doc["roles"]["fisheye_intrinsics"] = doc["roles"].pop("fisheye_info")
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(
        ProfileError, match=r"roles\.fisheye_intrinsics: a camera_info role is named <camera role>_info"
    ):
        load_profile(path)


def test_camera_info_beside_the_image_topic_is_found(tmp_path):
    """/robot/fisheye/image_raw/compressed has its CameraInfo at /robot/fisheye/camera_info: bound "beside"."""
    spec = BagSpec(
        duration_s=2.0,
        topics={"fisheye": "/robot/fisheye/image_raw/compressed"},
        fisheye_info={**INFO, "D": []},
        fisheye_info_topic="/robot/fisheye/camera_info",
    )
    bag = write_ros1_bag(tmp_path / "r.bag", spec)
    run_convert(
        tmp_path / "ds",
        ConvertOptions(inputs=(str(bag),), topics={"fisheye": "/robot/fisheye/image_raw/compressed"}),
        progress=False,
    )
    ds = Dataset(tmp_path / "ds")
    meta = ds.episode_meta(ds.episode_ids[0])
    assert (meta.roles["fisheye_info"].topic, meta.roles["fisheye_info"].how) == (
        "/robot/fisheye/camera_info",
        "beside",
    )
    assert ds.camera_model(ds.episode_ids[0], "fisheye").fx == 61.0
