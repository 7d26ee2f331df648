"""Tag detections from aruco_detect (fiducial_msgs) and apriltag_ros fill ar_detections as AlvarMarkers do."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.convert import ConvertOptions, run_convert
from huron_data.format.reader import Dataset
from tests.bagfactory import write_ros1, write_ros2

ODOM = "nav_msgs/msg/Odometry"
FIDUCIALS = "fiducial_msgs/msg/FiducialTransformArray"
APRILTAGS = "apriltag_ros/msg/AprilTagDetectionArray"


def _convert(tmp_path, bag, **kw):
    report = run_convert(tmp_path / "ds", ConvertOptions(inputs=(str(bag),), **kw), progress=False)
    assert report.ok, [r.reason for r in report.results]
    ds = Dataset(tmp_path / "ds")
    return ds, ds.episode_ids[0]


@pytest.mark.parametrize("fmt", ["ros1", "ros2-embedded", "ros2-no-definitions"])
def test_aruco_detect_fiducials(tmp_path, fmt):
    topics = {"/odom": ODOM, "/fiducial_transforms": FIDUCIALS}
    if fmt == "ros1":
        bag = write_ros1(tmp_path / "f.bag", topics, 3)
    else:  # without definitions in the bag the shipped fiducial_msgs .msg files decode it
        bag = write_ros2(tmp_path / "f2", topics, 3, storage="mcap", embed=fmt == "ros2-embedded")
    ds, ep = _convert(tmp_path, bag)
    role = ds.episode_meta(ep).roles["ar_detections"]
    assert (role.topic, role.msgtype, role.how) == ("/fiducial_transforms", FIDUCIALS, "name")
    t = ds.table("ar_detections", ep).to_pydict()
    assert t["tag_id"] == [20, 21] * 3 and set(t["confidence"]) == {0}
    assert set(t["frame_id"]) == {"fisheye_optical"}
    np.testing.assert_allclose(t["sx"], [0.5, 1.5] * 3)
    np.testing.assert_allclose(t["sz"], [2.0, 2.0, 2.1, 2.1, 2.2, 2.2])
    # through the profile's fisheye extrinsics (optical z forward -> base_link x forward, at x 0.10, z 0.30)
    np.testing.assert_allclose(t["bx"][:2], [2.1, 2.1], atol=1e-9)
    np.testing.assert_allclose(t["by"][:2], [-0.5, -1.5], atol=1e-9)
    np.testing.assert_allclose(t["bz"][:2], [0.4, 0.4], atol=1e-9)


def test_apriltag_ros_detections_and_bundles(tmp_path):
    bag = write_ros1(tmp_path / "a.bag", {"/odom": ODOM, "/tag_detections": APRILTAGS}, 2)
    ds, ep = _convert(tmp_path, bag)
    assert ds.episode_meta(ep).roles["ar_detections"].msgtype == APRILTAGS
    t = ds.table("ar_detections", ep).to_pydict()
    assert t["tag_id"] == [5, 8, 5, 8]  # a bundle (8, 9) is one row under its first id
    np.testing.assert_allclose(t["sx"], [0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(t["sz"], [3.0] * 4)
    np.testing.assert_allclose(t["bx"], [3.1] * 4, atol=1e-9)


def test_a_fiducial_only_bag_converts_when_its_role_is_named(tmp_path):
    bag = write_ros1(tmp_path / "f.bag", {"/my/fiducials": FIDUCIALS}, 2)
    report = run_convert(tmp_path / "refused", ConvertOptions(inputs=(str(bag),)), progress=False)
    (failed,) = report.failed  # none of require_any's roles and nothing named: one line saying what to pass
    assert (
        "has none of the roles odometry, scan, spherical, fisheye" in failed.reason and "/my/fiducials" in failed.reason
    )
    ds, ep = _convert(tmp_path, bag, topics={"ar_detections": "/my/fiducials"})
    assert ds.table("ar_detections", ep).num_rows == 4


@pytest.mark.parametrize("embed", [True, False])
def test_ros2_apriltag_msgs_are_posed_from_their_tf(tmp_path, embed):
    """ROS 2 apriltag_ros publishes ids and corners (apriltag_msgs) and each pose on /tf as <family>:<id>."""
    topics = {"/odom": ODOM, "/detections": "apriltag_msgs/msg/AprilTagDetectionArray", "/tf": "tf2_msgs/msg/TFMessage"}
    bag = write_ros2(tmp_path / "a2", topics, 3, storage="mcap", embed=embed)
    ds, ep = _convert(tmp_path, bag)
    meta = ds.episode_meta(ep)
    assert meta.roles["ar_detections"].msgtype == "apriltag_msgs/msg/AprilTagDetectionArray"
    t = ds.table("ar_detections", ep).to_pydict()
    assert t["tag_id"] == [5, 7, 5, 7, 5]  # tag 7 of the third image has no transform
    np.testing.assert_allclose(t["sx"], [-0.4, 0.6, -0.4, 0.6, -0.4])
    np.testing.assert_allclose(t["sz"], [2.0, 2.0, 2.1, 2.1, 2.2])
    assert set(t["frame_id"]) == {"fisheye_optical"} and set(t["confidence"]) == {55}
    np.testing.assert_allclose(t["bx"][:1], [2.1], atol=1e-9)
    (w,) = [w for w in meta.warnings if "apriltag_msgs detections have no pose" in w]
    assert "1 of 6" in w and "/tf" in w and "huron-data tags" in w
