"""Small recordings written with rosbags' own writers, for the reader tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from huron_data.resources import msg_dir

T0 = 1_700_000_000_000_000_000
NO_HASH = "RIHS01_" + "0" * 64


def store_with_shipped(store: Stores):
    """A rosbags type store with the shipped ca_msgs / ar_track_alvar_msgs definitions registered."""
    ts = get_typestore(store)
    typs = {}
    for path in sorted(msg_dir().rglob("*.msg")):
        typs.update(get_types_from_msg(path.read_text(), f"{path.parent.name}/msg/{path.stem}"))
    ts.register(typs)
    return ts


def make_bumper(ts, i: int, ros1: bool):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    kw = {"seq": i} if ros1 else {}
    header = Header(stamp=Time(sec=1_700_000_000 + i, nanosec=7), frame_id="base_link", **kw)
    Bumper = ts.types["ca_msgs/msg/Bumper"]
    flags = [bool((i >> b) & 1) for b in range(8)]
    return Bumper(header, *flags, *[i * 10 + k for k in range(6)])


def make_markers(ts, i: int, ros1: bool):
    t = ts.types
    kw = {"seq": i} if ros1 else {}
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical", **kw)
    pose = t["geometry_msgs/msg/PoseStamped"](
        header,
        t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](x=1.0 + i, y=-0.5, z=2.0), t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
    )
    marker = t["ar_track_alvar_msgs/msg/AlvarMarker"](header, id=7 + i, confidence=3, pose=pose)
    return t["ar_track_alvar_msgs/msg/AlvarMarkers"](header, markers=[marker])


def make_odom(ts, i: int, ros1: bool):
    t = ts.types
    kw = {"seq": i} if ros1 else {}
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="odom", **kw)
    pose = t["geometry_msgs/msg/PoseWithCovariance"](
        t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](x=0.1 * i, y=0.0, z=0.0), t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        np.zeros(36),
    )
    vec = t["geometry_msgs/msg/Vector3"]
    twist = t["geometry_msgs/msg/TwistWithCovariance"](t["geometry_msgs/msg/Twist"](vec(x=0.3, y=0.0, z=0.0), vec(x=0.0, y=0.0, z=0.1)), np.zeros(36))
    return t["nav_msgs/msg/Odometry"](header, child_frame_id="base_link", pose=pose, twist=twist)


MAKERS = {
    "ca_msgs/msg/Bumper": make_bumper,
    "ar_track_alvar_msgs/msg/AlvarMarkers": make_markers,
    "nav_msgs/msg/Odometry": make_odom,
}


def write_ros1(path: Path, topics: dict[str, str], n: int, *, times=None, compression=None, chunk_threshold=None) -> Path:
    """A ROS 1 bag with ``n`` messages per topic at ``times`` (default T0 + 10 ms steps), in the given order."""
    ts = store_with_shipped(Stores.ROS1_NOETIC)
    writer = Writer1(path)
    if compression:
        writer.set_compression(compression)
    if chunk_threshold is not None:
        writer.chunk_threshold = chunk_threshold
    with writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=ts) for topic, msgtype in topics.items()}
        steps = times if times is not None else [T0 + i * 10_000_000 for i in range(n)]
        for i, t_ns in enumerate(steps):
            for topic, msgtype in topics.items():
                writer.write(conns[topic], t_ns, ts.serialize_ros1(MAKERS[msgtype](ts, i, True), msgtype))
    return path


def write_ros2(path: Path, topics: dict[str, str], n: int, *, storage: str, embed: bool) -> Path:
    """A ROS 2 bag directory; with ``embed=False`` custom types get no definition in the bag."""
    ts = store_with_shipped(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for topic, msgtype in topics.items():
            if embed or msgtype.startswith(("nav_msgs", "std_msgs", "geometry_msgs")):
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            else:
                conns[topic] = writer.add_connection(topic, msgtype, msgdef="", rihs01=NO_HASH)
        for i in range(n):
            for topic, msgtype in topics.items():
                writer.write(conns[topic], T0 + i * 10_000_000, ts.serialize_cdr(MAKERS[msgtype](ts, i, False), msgtype))
    return path
