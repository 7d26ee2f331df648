"""Every real recording in tests/data/realbags opens and reads like rosbags reads it."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from huron_data.errors import ReaderError
from huron_data.readers import open_recording

READABLE = [
    ("aruco_images.bag", "ros1"),
    ("husky_gps_data.bag", "ros1"),
    ("tilt_laser.bag", "ros1"),
    ("turtlesim_bz2.bag", "ros1"),
    ("turtlesim_lz4.bag", "ros1"),
    ("tilt_laser_ros2_mcap", "ros2-mcap"),
    ("tilt_laser_ros2_sqlite", "ros2-sqlite3"),
    ("rosbag2_sqlite_imu", "ros2-sqlite3"),
]


def _anyreader(path):
    store = get_typestore(Stores.ROS2_FOXY) if path.name == "rosbag2_sqlite_imu" else None
    return AnyReader([path], default_typestore=store)


@pytest.mark.parametrize(("name", "kind"), READABLE)
def test_topics_and_counts_match_rosbags(realbags, name, kind):
    path = realbags / name
    with _anyreader(path) as ref:
        expected = {t: (info.msgtype, info.msgcount) for t, info in ref.topics.items()}
        expected_total = ref.message_count
    with open_recording(path) as rec:
        assert rec.kind == kind
        assert {t: (i.msgtype, i.count) for t, i in rec.topics.items()} == expected
        assert rec.message_count == expected_total
        times = [m.t_ns for m in rec.iter_messages()]
    assert len(times) == expected_total
    assert times == sorted(times)
    assert times[0] == rec.start_ns and times[-1] == rec.end_ns


def test_husky_encoder_odometry_equals_rosbags(realbags):
    path = realbags / "husky_gps_data.bag"
    with AnyReader([path]) as ref:
        conns = [c for c in ref.connections if c.topic == "/encoder"]
        want = [(t, ref.deserialize(raw, c.msgtype)) for c, t, raw in ref.messages(connections=conns)][:20]
    with open_recording(path) as rec:
        got = [(m.t_ns, rec.deserialize(m)) for _, m in zip(range(20), rec.iter_messages(["/encoder"]))]
        assert rec.topics["/encoder"].definition_source == "embedded"
    for (t0, a), (t1, b) in zip(want, got):
        assert t0 == t1
        assert (a.pose.pose.position.x, a.pose.pose.position.y) == (b.pose.pose.position.x, b.pose.pose.position.y)
        assert a.pose.pose.orientation.z == b.pose.pose.orientation.z
        np.testing.assert_array_equal(a.pose.covariance, b.pose.covariance)


def _scans(rec, n=200):
    return [(m.t_ns, rec.deserialize(m)) for _, m in zip(range(n), rec.iter_messages(["/scan"]))]


def test_tilt_laser_scan_ranges_untouched(realbags):
    path = realbags / "tilt_laser.bag"
    with AnyReader([path]) as ref:
        conns = [c for c in ref.connections if c.topic == "/scan"]
        want = [ref.deserialize(raw, c.msgtype).ranges for c, _, raw in ref.messages(connections=conns)]
    with open_recording(path) as rec:
        got = [s.ranges for _, s in _scans(rec)]
    assert len(got) == len(want) == 178
    assert got[0].dtype == np.float32 and got[0].shape == (1078,)
    for a, b in zip(want, got):
        assert a.tobytes() == b.tobytes()  # bit for bit: no clipping, NaN/inf/out-of-range values kept


@pytest.mark.parametrize("name", ["tilt_laser_ros2_mcap", "tilt_laser_ros2_sqlite"])
def test_ros2_conversions_give_the_same_messages(realbags, name):
    with open_recording(realbags / "tilt_laser.bag") as ros1, open_recording(realbags / name) as ros2:
        assert [(m.topic, m.t_ns) for m in ros1.iter_messages()] == [(m.topic, m.t_ns) for m in ros2.iter_messages()]
        for (t1, a), (t2, b) in zip(_scans(ros1, 30), _scans(ros2, 30)):
            assert t1 == t2
            assert a.ranges.tobytes() == b.ranges.tobytes()
            assert a.header.frame_id == b.header.frame_id and a.angle_increment == b.angle_increment


def test_imu_without_definitions_decoded_via_typestore(realbags):
    path = realbags / "rosbag2_sqlite_imu"
    with _anyreader(path) as ref:
        conns = [c for c in ref.connections if c.topic == "/imu"]
        want = [ref.deserialize(raw, c.msgtype) for (c, _, raw), _ in zip(ref.messages(connections=conns), range(10))]
    with open_recording(path) as rec:
        assert rec.topics["/imu"].definition_source == "typestore"
        got = [rec.deserialize(m) for m, _ in zip(rec.iter_messages(["/imu"]), range(10))]
    for a, b in zip(want, got):
        assert a.linear_acceleration.z == b.linear_acceleration.z
        assert a.orientation.w == b.orientation.w
        np.testing.assert_array_equal(a.angular_velocity_covariance, b.angular_velocity_covariance)


def test_broken_index_gives_clear_error(realbags):
    path = realbags / "broken_index_demo.bag"
    with pytest.raises(
        ReaderError, match=r"broken_index_demo\.bag has a non-standard index.*pass recover=True to read it"
    ):
        open_recording(path)


def test_broken_index_recovered_by_scanning(realbags):
    with open_recording(realbags / "broken_index_demo.bag", recover=True) as rec:
        assert rec.message_count == 360  # 278 + 82, as its chunk-info records say
        assert rec.topics["/scan"].count == 360
        assert any("non-standard index" in w and "kept 2 of 2 chunks" in w for w in rec.warnings)
        times = [m.t_ns for m in rec.iter_messages()]
        assert times == sorted(times) and len(times) == 360
        scan = rec.deserialize(next(rec.iter_messages(["/scan"])))
        assert scan.ranges.shape[0] > 0


def test_iterate_topic_subset_and_close(realbags):
    rec = open_recording(realbags / "turtlesim_lz4.bag")
    msgs = list(rec.iter_messages(["/turtle1/cmd_vel", "/tf_static"]))
    assert {m.topic for m in msgs} == {"/turtle1/cmd_vel", "/tf_static"}
    assert len(msgs) == 358
    assert msgs[0].encoding == "ros1"
    rec.close()
    rec.close()
    from huron_data.errors import UsageError

    with pytest.raises(UsageError, match="is closed"):
        rec.iter_messages()
