"""Odometry from poses when a robot logs no nav_msgs/Odometry: PoseStamped, PoseWithCovarianceStamped, TF."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores

from huron_data.convert import ConvertOptions, run_convert
from huron_data.format.reader import Dataset
from tests.bagfactory import T0, typestore_with_shipped, write_ros1

N = 20  # poses at 10 Hz, the robot driving +x at 0.5 m/s while turning at 0.2 rad/s


def _truth(i: int) -> tuple[float, float, float]:
    return 0.05 * i, 0.01 * i, 0.02 * i


def _bag(path: Path, msgtype: str, topic: str, frames=("odom", "base_link")) -> Path:
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)
    T = ts.types
    with Writer1(path) as w:
        conn = w.add_connection(topic, msgtype, typestore=ts)
        for i in range(N):
            stamp = T0 + i * 100_000_000
            header = T["std_msgs/msg/Header"](
                seq=i,
                stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                frame_id=frames[0],
            )
            x, y, yaw = _truth(i)
            q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
            pose = T["geometry_msgs/msg/Pose"](T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), q)
            if msgtype.endswith("PoseStamped"):
                msg = T[msgtype](header, pose)
            elif msgtype.endswith("PoseWithCovarianceStamped"):
                msg = T[msgtype](header, T["geometry_msgs/msg/PoseWithCovariance"](pose, np.zeros(36)))
            else:
                tf = T["geometry_msgs/msg/TransformStamped"](
                    header,
                    child_frame_id=frames[1],
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=q
                    ),
                )
                other = T["geometry_msgs/msg/TransformStamped"](
                    header,
                    child_frame_id="arm_link",
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=9.0, y=9.0, z=9.0),
                        rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                msg = T[msgtype](transforms=[other, tf])
            w.write(conn, stamp + 1_000_000, ts.serialize_ros1(msg, msgtype))
    return path


def _odometry(tmp_path, bag, **kw):
    report = run_convert(tmp_path / "ds", ConvertOptions(inputs=(str(bag),), **kw), progress=False)
    assert report.ok, [r.reason for r in report.results]
    ds = Dataset(tmp_path / "ds")
    ep = ds.episode_ids[0]
    return ds.table("odometry", ep).to_pydict(), ds.episode_meta(ep)


@pytest.mark.parametrize(
    ("msgtype", "topic"),
    [
        ("geometry_msgs/msg/PoseStamped", "/ground_truth/pose"),
        ("geometry_msgs/msg/PoseWithCovarianceStamped", "/amcl_pose"),
    ],
)
def test_pose_topics_are_the_odometry(tmp_path, msgtype, topic):
    odo, meta = _odometry(tmp_path, _bag(tmp_path / "p.bag", msgtype, topic))
    assert (meta.roles["odometry"].topic, meta.roles["odometry"].msgtype, meta.roles["odometry"].how) == (
        topic,
        msgtype,
        "name",
    )
    truth = np.array([_truth(i) for i in range(N)])
    np.testing.assert_allclose(odo["x"], truth[:, 0])
    np.testing.assert_allclose(odo["y"], truth[:, 1])
    np.testing.assert_allclose(odo["yaw"], truth[:, 2], atol=1e-12)
    assert all(math.isnan(v) for v in odo["twist_vx"])  # not measured: labels derive velocities from the poses
    assert meta.distance_m == pytest.approx(float(np.hypot(*np.diff(truth[:, :2], axis=0).T).sum()), rel=1e-6)


def test_a_goal_pose_is_not_taken_for_odometry_by_type(tmp_path):
    """A PoseStamped under another name (a goal) is not bound by type: only nav_msgs/Odometry is."""
    bag = _bag(tmp_path / "g.bag", "geometry_msgs/msg/PoseStamped", "/move_base_simple/goal")
    report = run_convert(tmp_path / "ds", ConvertOptions(inputs=(str(bag),)), progress=False)
    (failed,) = report.failed
    assert "none of the roles" in failed.reason and "/move_base_simple/goal" in failed.reason
    odo, _ = _odometry(tmp_path / "named", bag, topics={"odometry": "/move_base_simple/goal"})
    assert len(odo["x"]) == N


def test_tf_is_the_odometry_when_named(tmp_path):
    bag = _bag(tmp_path / "t.bag", "tf2_msgs/msg/TFMessage", "/tf")
    odo, meta = _odometry(tmp_path, bag, topics={"odometry": "/tf"})
    assert meta.roles["odometry"].msgtype == "tf2_msgs/msg/TFMessage" and meta.roles["odometry"].how == "override"
    np.testing.assert_allclose(odo["x"], [_truth(i)[0] for i in range(N)])  # the arm's transforms are not poses
    np.testing.assert_allclose(odo["yaw"], [_truth(i)[2] for i in range(N)], atol=1e-12)


def test_tf_without_the_frames_names_what_it_has(tmp_path):
    bag = _bag(tmp_path / "t.bag", "tf2_msgs/msg/TFMessage", "/tf", frames=("map", "robot"))
    report = run_convert(
        tmp_path / "ds", ConvertOptions(inputs=(str(bag),), topics={"odometry": "/tf"}), progress=False
    )
    (failed,) = report.failed
    assert "/tf: no transform odom -> base_link" in failed.reason and "map -> robot" in failed.reason
    assert "tf_frames" in failed.reason and "\n" not in failed.reason


def test_odometry_messages_keep_their_twist(tmp_path):
    bag = write_ros1(tmp_path / "o.bag", {"/odom": "nav_msgs/msg/Odometry"}, 3)
    odo, meta = _odometry(tmp_path, bag)
    assert meta.roles["odometry"].msgtype == "nav_msgs/msg/Odometry"
    np.testing.assert_allclose(odo["twist_vx"], 0.3)
