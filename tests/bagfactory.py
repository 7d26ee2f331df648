"""Write small real bags with rosbags' own writers, covering every role of the huron profile.

The robot drives a known path (a circle arc), so tests can compare what the
dataset holds with the values that went in.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SHARED_MSGS = Path(__file__).resolve().parent.parent / "schemas" / "msg"


def typestore_with_custom(store=Stores.ROS1_NOETIC):
    ts = get_typestore(store)
    types = {}
    for pkg, name in (("ca_msgs", "Bumper"), ("ar_track_alvar_msgs", "AlvarMarker"), ("ar_track_alvar_msgs", "AlvarMarkers")):
        types.update(get_types_from_msg((SHARED_MSGS / pkg / f"{name}.msg").read_text(), f"{pkg}/msg/{name}"))
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    ts.register(types)
    return ts


def true_pose(t_s: float, speed: float = 0.4, radius: float = 5.0):
    """Pose on a circle arc driven counter-clockwise from the origin, heading +x at t=0."""
    th = speed * t_s / radius
    return radius * np.sin(th), radius * (1 - np.cos(th)), th


@dataclass
class BagSpec:
    duration_s: float = 6.0
    start_ns: int = 1_700_000_000_000_000_000
    odom_hz: float = 20.0
    scan_hz: float = 10.0
    cam_fps: float = 3.0
    beams: int = 90
    image_size: tuple[int, int] = (320, 160)
    fisheye_size: tuple[int, int] = (160, 120)
    roles: tuple[str, ...] = ("odometry", "scan", "spherical", "fisheye", "bumper", "ar_tags", "cmd_vel", "tf_static")
    nan_scan: bool = False
    duplicate_odometry: int = 0
    stamp_jitter_back: bool = False
    topics: dict = field(default_factory=dict)


TOPICS = {
    "odometry": "/odometry",
    "scan": "/scan",
    "spherical": "/theta/image/compressed",
    "fisheye": "/fisheye_image/compressed",
    "bumper": "/bumper",
    "ar_tags": "/ar_pose_marker",
    "cmd_vel": "/cmd_vel",
    "tf_static": "/tf_static",
}


def _header(ts, stamp_ns, frame_id, ros1=True):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    t = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    if ros1:
        return Header(seq=0, stamp=t, frame_id=frame_id)
    return Header(stamp=t, frame_id=frame_id)


def _messages(ts, spec: BagSpec, ros1: bool):
    """(topic, msgtype, t_ns, message) in time order."""
    T = ts.types
    out = []
    topics = {**TOPICS, **spec.topics}
    n_odom = int(spec.duration_s * spec.odom_hz)
    for i in range(n_odom):
        t_s = i / spec.odom_hz
        t_ns = spec.start_ns + int(t_s * 1e9)
        x, y, yaw = true_pose(t_s)
        if "odometry" in spec.roles:
            pose = T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)),
                ),
                covariance=np.zeros(36),
            )
            twist = T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.4, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.08),
                ),
                covariance=np.zeros(36),
            )
            stamp = t_ns - (80_000_000 if (spec.stamp_jitter_back and i % 7 == 3) else 0)
            msg = T["nav_msgs/msg/Odometry"](header=_header(ts, stamp, "odom", ros1), child_frame_id="base_link", pose=pose, twist=twist)
            out.append((topics["odometry"], "nav_msgs/msg/Odometry", t_ns, msg))
            if i < spec.duplicate_odometry:
                out.append((topics["odometry"], "nav_msgs/msg/Odometry", t_ns, msg))
    n_scan = int(spec.duration_s * spec.scan_hz)
    for i in range(n_scan):
        t_ns = spec.start_ns + int(i / spec.scan_hz * 1e9) + 1_000_000
        ranges = np.full(spec.beams, 2.0 + 0.01 * i, dtype=np.float32)
        if spec.nan_scan:
            ranges[::10] = np.nan
            ranges[5::10] = np.inf
        if "scan" in spec.roles:
            msg = T["sensor_msgs/msg/LaserScan"](
                header=_header(ts, t_ns, "laser", ros1), angle_min=-np.pi, angle_max=np.pi,
                angle_increment=2 * np.pi / spec.beams, time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=12.0,
                ranges=ranges, intensities=np.zeros(0, dtype=np.float32),
            )
            out.append((topics["scan"], "sensor_msgs/msg/LaserScan", t_ns, msg))
    n_cam = int(spec.duration_s * spec.cam_fps)
    for i in range(n_cam):
        t_ns = spec.start_ns + int(i / spec.cam_fps * 1e9) + 2_000_000
        for role, size in (("spherical", spec.image_size), ("fisheye", spec.fisheye_size)):
            if role not in spec.roles:
                continue
            img = np.full((size[1], size[0], 3), (40 + 5 * i) % 255, dtype=np.uint8)
            cv2.putText(img, str(i), (5, size[1] // 2), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
            ok, jpg = cv2.imencode(".jpg", img)
            msg = T["sensor_msgs/msg/CompressedImage"](
                header=_header(ts, t_ns - 1_000_000, "theta_link" if role == "spherical" else "fisheye_optical", ros1),
                format="jpeg", data=jpg.reshape(-1),
            )
            out.append((topics[role], "sensor_msgs/msg/CompressedImage", t_ns, msg))
        if "ar_tags" in spec.roles:
            Marker, Markers = T["ar_track_alvar_msgs/msg/AlvarMarker"], T["ar_track_alvar_msgs/msg/AlvarMarkers"]
            ps = T["geometry_msgs/msg/PoseStamped"](
                header=_header(ts, t_ns, "fisheye_optical", ros1),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.1, y=-0.05, z=2.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            markers = [Marker(header=_header(ts, t_ns, "fisheye_optical", ros1), id=7, confidence=90, pose=ps)]
            out.append((topics["ar_tags"], "ar_track_alvar_msgs/msg/AlvarMarkers", t_ns + 500_000,
                        Markers(header=_header(ts, t_ns, "fisheye_optical", ros1), markers=markers)))
    for i in range(int(spec.duration_s * 10)):
        t_ns = spec.start_ns + int(i / 10 * 1e9) + 3_000_000
        if "bumper" in spec.roles:
            kw = {f: False for f in ("is_light_left", "is_light_front_left", "is_light_center_left", "is_light_center_right", "is_light_front_right", "is_light_right")}
            kw.update({f: 0 for f in ("light_signal_left", "light_signal_front_left", "light_signal_center_left", "light_signal_center_right", "light_signal_front_right", "light_signal_right")})
            pressed = 20 <= i < 25
            msg = T["ca_msgs/msg/Bumper"](header=_header(ts, t_ns, "base_link", ros1), is_left_pressed=pressed, is_right_pressed=False, **kw)
            out.append((topics["bumper"], "ca_msgs/msg/Bumper", t_ns, msg))
        if "cmd_vel" in spec.roles:
            msg = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.4, y=0.0, z=0.0), angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.08))
            out.append((topics["cmd_vel"], "geometry_msgs/msg/Twist", t_ns, msg))
    if "tf_static" in spec.roles:
        TS = T["geometry_msgs/msg/TransformStamped"]

        def tf(parent, child, xyz, quat):
            return TS(
                header=_header(ts, spec.start_ns, parent, ros1), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
                ),
            )

        transforms = [
            tf("base_link", "fisheye_link", (0.1, 0.0, 0.3), (0, 0, 0, 1)),
            tf("fisheye_link", "fisheye_optical", (0, 0, 0), (-0.5, 0.5, -0.5, 0.5)),
            tf("base_link", "laser", (0, 0, 0.2), (0, 0, 0, 1)),
        ]
        out.append((topics["tf_static"], "tf2_msgs/msg/TFMessage", spec.start_ns, T["tf2_msgs/msg/TFMessage"](transforms=transforms)))
    out.sort(key=lambda m: m[2])
    return out


def write_ros1_bag(path: Path, spec: BagSpec | None = None, compression: str | None = "lz4") -> Path:
    from rosbags.rosbag1 import Writer

    spec = spec or BagSpec()
    ts = typestore_with_custom(Stores.ROS1_NOETIC)
    path = Path(path)
    w = Writer(path)
    if compression:
        w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    with w:
        conns = {}
        for topic, msgtype, t_ns, msg in _messages(ts, spec, ros1=True):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_ros1(msg, msgtype))
    return path


def write_ros2_bag(path: Path, spec: BagSpec | None = None, storage: str = "mcap") -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    spec = spec or BagSpec()
    ts = typestore_with_custom(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(Path(path), version=8, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t_ns, msg in _messages(ts, spec, ros1=False):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_cdr(msg, msgtype))
    return Path(path)
