"""Write small real bags with rosbags' own writers: the one bag factory of the tests.

Two families of writers share one type store builder, :func:`typestore_with_shipped`:

* ``write_ros1_bag`` / ``write_ros2_bag`` cover every role of the huron profile. The
  robot drives a known path (a circle arc), so tests can compare what the dataset
  holds with the values that went in.
* ``write_ros1`` / ``write_ros2`` write ``n`` messages per topic of a few message
  types (``MAKERS``), for the reader tests; ``write_ros2(embed=False)`` leaves the
  custom types without a definition in the bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores

from huron_data.readers.typestores import shipped_typestore

T0 = 1_700_000_000_000_000_000
NO_HASH = "RIHS01_" + "0" * 64


def typestore_with_shipped(store: Stores = Stores.ROS1_NOETIC):
    """The library's one type-store builder (shipped ``.msg`` files, plus tf2_msgs where the store lacks it)."""
    return shipped_typestore(store)


# ---------------------------------------------------------------- every huron role, on a known path


def true_pose(t_s: float, speed: float = 0.4, radius: float = 5.0):
    """Pose on a circle arc driven counter-clockwise from the origin, heading +x at t=0."""
    th = speed * t_s / radius
    return radius * np.sin(th), radius * (1 - np.cos(th)), th


@dataclass
class BagSpec:
    duration_s: float = 6.0
    start_ns: int = T0
    odom_hz: float = 20.0
    scan_hz: float = 10.0
    cam_fps: float = 3.0
    beams: int = 90
    image_size: tuple[int, int] = (320, 160)
    fisheye_size: tuple[int, int] = (160, 120)
    roles: tuple[str, ...] = (
        "odometry",
        "scan",
        "spherical",
        "fisheye",
        "bumper",
        "ar_detections",
        "cmd_vel",
        "tf_static",
    )
    nan_scan: bool = False
    duplicate_odometry: int = 0
    stamp_jitter_back: bool = False
    topics: dict = field(default_factory=dict)
    # BGR images for the spherical camera (frame i shows spherical_images[i % n], JPEG quality 95) instead of
    # the numbered grey frames; their size replaces image_size
    spherical_images: tuple = ()
    # sensor_msgs/CameraInfo of the fisheye camera, one per frame on /fisheye_image/camera_info:
    # {"width", "height", "distortion_model", "K" (9), "D"}; None: no CameraInfo topic
    fisheye_info: dict | None = None
    fisheye_info_topic: str = "/fisheye_image/camera_info"


TOPICS = {
    "odometry": "/odometry",
    "scan": "/scan",
    "spherical": "/theta/image/compressed",
    "fisheye": "/fisheye_image/compressed",
    "bumper": "/bumper",
    "ar_detections": "/ar_pose_marker",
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
            msg = T["nav_msgs/msg/Odometry"](
                header=_header(ts, stamp, "odom", ros1), child_frame_id="base_link", pose=pose, twist=twist
            )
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
                header=_header(ts, t_ns, "laser", ros1),
                angle_min=-np.pi,
                angle_max=np.pi,
                angle_increment=2 * np.pi / spec.beams,
                time_increment=0.0,
                scan_time=0.1,
                range_min=0.1,
                range_max=12.0,
                ranges=ranges,
                intensities=np.zeros(0, dtype=np.float32),
            )
            out.append((topics["scan"], "sensor_msgs/msg/LaserScan", t_ns, msg))
    n_cam = int(spec.duration_s * spec.cam_fps)
    for i in range(n_cam):
        t_ns = spec.start_ns + int(i / spec.cam_fps * 1e9) + 2_000_000
        for role, size in (("spherical", spec.image_size), ("fisheye", spec.fisheye_size)):
            if role not in spec.roles:
                continue
            if role == "spherical" and spec.spherical_images:
                img = spec.spherical_images[i % len(spec.spherical_images)]
                ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
            else:
                img = np.full((size[1], size[0], 3), (40 + 5 * i) % 255, dtype=np.uint8)
                cv2.putText(img, str(i), (5, size[1] // 2), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
                ok, jpg = cv2.imencode(".jpg", img)
            msg = T["sensor_msgs/msg/CompressedImage"](
                header=_header(ts, t_ns - 1_000_000, "theta_link" if role == "spherical" else "fisheye_optical", ros1),
                format="jpeg",
                data=jpg.reshape(-1),
            )
            out.append((topics[role], "sensor_msgs/msg/CompressedImage", t_ns, msg))
        if spec.fisheye_info is not None:
            fi = spec.fisheye_info
            info = T["sensor_msgs/msg/CameraInfo"](
                header=_header(ts, t_ns - 1_000_000, "fisheye_optical", ros1),
                height=fi["height"],
                width=fi["width"],
                distortion_model=fi["distortion_model"],
                **{("D" if ros1 else "d"): np.asarray(fi["D"], dtype=np.float64)},
                **{("K" if ros1 else "k"): np.asarray(fi["K"], dtype=np.float64)},
                **{("R" if ros1 else "r"): np.eye(3).reshape(-1)},
                **{("P" if ros1 else "p"): np.zeros(12)},
                binning_x=0,
                binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
            )
            out.append((spec.fisheye_info_topic, "sensor_msgs/msg/CameraInfo", t_ns, info))
        if "ar_detections" in spec.roles:
            Marker, Markers = T["ar_track_alvar_msgs/msg/AlvarMarker"], T["ar_track_alvar_msgs/msg/AlvarMarkers"]
            ps = T["geometry_msgs/msg/PoseStamped"](
                header=_header(ts, t_ns, "fisheye_optical", ros1),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.1, y=-0.05, z=2.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            markers = [Marker(header=_header(ts, t_ns, "fisheye_optical", ros1), id=7, confidence=90, pose=ps)]
            out.append(
                (
                    topics["ar_detections"],
                    "ar_track_alvar_msgs/msg/AlvarMarkers",
                    t_ns + 500_000,
                    Markers(header=_header(ts, t_ns, "fisheye_optical", ros1), markers=markers),
                )
            )
    for i in range(int(spec.duration_s * 10)):
        t_ns = spec.start_ns + int(i / 10 * 1e9) + 3_000_000
        if "bumper" in spec.roles:
            kw = {
                f: False
                for f in (
                    "is_light_left",
                    "is_light_front_left",
                    "is_light_center_left",
                    "is_light_center_right",
                    "is_light_front_right",
                    "is_light_right",
                )
            }
            kw.update(
                {
                    f: 0
                    for f in (
                        "light_signal_left",
                        "light_signal_front_left",
                        "light_signal_center_left",
                        "light_signal_center_right",
                        "light_signal_front_right",
                        "light_signal_right",
                    )
                }
            )
            pressed = 20 <= i < 25
            msg = T["ca_msgs/msg/Bumper"](
                header=_header(ts, t_ns, "base_link", ros1), is_left_pressed=pressed, is_right_pressed=False, **kw
            )
            out.append((topics["bumper"], "ca_msgs/msg/Bumper", t_ns, msg))
        if "cmd_vel" in spec.roles:
            msg = T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=0.4, y=0.0, z=0.0),
                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.08),
            )
            out.append((topics["cmd_vel"], "geometry_msgs/msg/Twist", t_ns, msg))
    if "tf_static" in spec.roles:
        TS = T["geometry_msgs/msg/TransformStamped"]

        def tf(parent, child, xyz, quat):
            return TS(
                header=_header(ts, spec.start_ns, parent, ros1),
                child_frame_id=child,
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
        out.append(
            (
                topics["tf_static"],
                "tf2_msgs/msg/TFMessage",
                spec.start_ns,
                T["tf2_msgs/msg/TFMessage"](transforms=transforms),
            )
        )
    out.sort(key=lambda m: m[2])
    return out


def write_ros1_bag(path: Path, spec: BagSpec | None = None, compression: str | None = "lz4") -> Path:
    spec = spec or BagSpec()
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)
    path = Path(path)
    w = Writer1(path)
    if compression:
        w.set_compression(getattr(Writer1.CompressionFormat, compression.upper()))
    with w:
        conns = {}
        for topic, msgtype, t_ns, msg in _messages(ts, spec, ros1=True):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_ros1(msg, msgtype))
    return path


def write_ros2_bag(path: Path, spec: BagSpec | None = None, storage: str = "mcap") -> Path:
    spec = spec or BagSpec()
    ts = typestore_with_shipped(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(Path(path), version=8, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t_ns, msg in _messages(ts, spec, ros1=False):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_cdr(msg, msgtype))
    return Path(path)


# ---------------------------------------------------------------- a few message types, n per topic (reader tests)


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
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical", **kw
    )
    pose = t["geometry_msgs/msg/PoseStamped"](
        header,
        t["geometry_msgs/msg/Pose"](
            t["geometry_msgs/msg/Point"](x=1.0 + i, y=-0.5, z=2.0),
            t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    marker = t["ar_track_alvar_msgs/msg/AlvarMarker"](header, id=7 + i, confidence=3, pose=pose)
    return t["ar_track_alvar_msgs/msg/AlvarMarkers"](header, markers=[marker])


def make_odom(ts, i: int, ros1: bool):
    t = ts.types
    kw = {"seq": i} if ros1 else {}
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="odom", **kw)
    pose = t["geometry_msgs/msg/PoseWithCovariance"](
        t["geometry_msgs/msg/Pose"](
            t["geometry_msgs/msg/Point"](x=0.1 * i, y=0.0, z=0.0),
            t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
        np.zeros(36),
    )
    vec = t["geometry_msgs/msg/Vector3"]
    twist = t["geometry_msgs/msg/TwistWithCovariance"](
        t["geometry_msgs/msg/Twist"](vec(x=0.3, y=0.0, z=0.0), vec(x=0.0, y=0.0, z=0.1)), np.zeros(36)
    )
    return t["nav_msgs/msg/Odometry"](header, child_frame_id="base_link", pose=pose, twist=twist)


def make_fiducials(ts, i: int, ros1: bool):
    """aruco_detect's FiducialTransformArray: two tags, the second 1 m to the right of the first."""
    t = ts.types
    kw = {"seq": i} if ros1 else {}
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical", **kw
    )
    tfs = [
        t["fiducial_msgs/msg/FiducialTransform"](
            fiducial_id=20 + k,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=0.5 + k, y=-0.1, z=2.0 + 0.1 * i),
                rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            image_error=0.3,
            object_error=0.01,
            fiducial_area=900.0,
        )
        for k in range(2)
    ]
    return t["fiducial_msgs/msg/FiducialTransformArray"](header, image_seq=i, transforms=tfs)


def make_apriltags(ts, i: int, ros1: bool):
    """apriltag_ros's AprilTagDetectionArray: one standalone tag and one bundle of two."""
    t = ts.types
    kw = {"seq": i} if ros1 else {}
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical", **kw
    )

    def det(ids, sizes, x):
        pose = t["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header,
            t["geometry_msgs/msg/PoseWithCovariance"](
                t["geometry_msgs/msg/Pose"](
                    t["geometry_msgs/msg/Point"](x=x, y=0.2, z=3.0),
                    t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
                np.zeros(36),
            ),
        )
        return t["apriltag_ros/msg/AprilTagDetection"](
            id=np.asarray(ids, dtype=np.int32), size=np.asarray(sizes, dtype=np.float64), pose=pose
        )

    return t["apriltag_ros/msg/AprilTagDetectionArray"](
        header, detections=[det([5], [0.16], 0.0), det([8, 9], [0.1, 0.1], 1.0)]
    )


def make_apriltag_msgs(ts, i: int, ros1: bool):
    """ROS 2 apriltag_ros's apriltag_msgs/AprilTagDetectionArray: tags 5 and 7, ids and corners, no pose."""
    t = ts.types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical"
    )

    def det(tag_id, u):
        corners = np.array([u, 100, u + 40, 100, u + 40, 140, u, 140], dtype=np.float64)
        return t["apriltag_msgs/msg/AprilTagDetection"](
            family="36h11",
            id=tag_id,
            hamming=0,
            goodness=0.0,
            decision_margin=55.4,
            centre=np.array([u + 20.0, 120.0]),
            corners=corners,
            homography=np.eye(3).reshape(-1),
        )

    return t["apriltag_msgs/msg/AprilTagDetectionArray"](header, detections=[det(5, 100.0), det(7, 300.0)])


def make_tag_tf(ts, i: int, ros1: bool):
    """/tf as ROS 2 apriltag_ros publishes it: fisheye_optical -> 36h11:5 always, -> 36h11:7 but for i = 2."""
    t = ts.types
    out = []
    for tag_id, x in ((5, -0.4), (7, 0.6)):
        if tag_id == 7 and i == 2:
            continue
        header = t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="fisheye_optical"
        )
        out.append(
            t["geometry_msgs/msg/TransformStamped"](
                header,
                child_frame_id=f"36h11:{tag_id}",
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=x, y=0.1, z=2.0 + 0.1 * i),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
        )
    return t["tf2_msgs/msg/TFMessage"](transforms=out)


MAKERS = {
    "ca_msgs/msg/Bumper": make_bumper,
    "apriltag_msgs/msg/AprilTagDetectionArray": make_apriltag_msgs,
    "tf2_msgs/msg/TFMessage": make_tag_tf,
    "ar_track_alvar_msgs/msg/AlvarMarkers": make_markers,
    "fiducial_msgs/msg/FiducialTransformArray": make_fiducials,
    "apriltag_ros/msg/AprilTagDetectionArray": make_apriltags,
    "nav_msgs/msg/Odometry": make_odom,
}


def write_ros1(
    path: Path, topics: dict[str, str], n: int, *, times=None, compression=None, chunk_threshold=None
) -> Path:
    """A ROS 1 bag with ``n`` messages per topic at ``times`` (default T0 + 10 ms steps), in the given order."""
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)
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
    ts = typestore_with_shipped(Stores.ROS2_HUMBLE)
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
                writer.write(
                    conns[topic], T0 + i * 10_000_000, ts.serialize_cdr(MAKERS[msgtype](ts, i, False), msgtype)
                )
    return path
