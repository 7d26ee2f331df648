"""``odometry``: the robot's poses into the ``odometry`` table (poses with NaN/inf are dropped and counted).

From ``nav_msgs/Odometry`` (pose and twist), or, for robots that log no odometry, from
``geometry_msgs/PoseStamped`` and ``PoseWithCovarianceStamped`` (ground truth, motion capture, a localiser)
or from TF (``--topic odometry=/tf``: the transforms from the profile's ``odometry.tf_frames``, default
``odom`` -> ``base_link``). Poses carry no twist: its columns are NaN, as for the RLDS and LeRobot copies;
velocity labels are derived from the poses either way. The episode's ``roles.odometry`` says which it was.
"""

from __future__ import annotations

import math
from typing import Any

from huron_data.convert.roles.base import EpisodeContext, EpisodeParts, RoleWriter, stamp_ns
from huron_data.errors import ConvertError
from huron_data.readers.profile import RoleBinding
from huron_data.readers.recording import Message
from huron_data.readers.values import NO_TWIST as _NO_TWIST
from huron_data.readers.values import Pose, Value


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """:func:`huron_data.geometry.quat_to_yaw` of one quaternion, with ``math``: NumPy spends microseconds per call
    on scalars, once per odometry message. Equal to it within one ulp."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


class OdometryWriter(RoleWriter):
    table = "odometry"

    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        super().__init__(ctx, binding)
        self.nonfinite = 0
        self.poses = 0
        frames = ctx.profile.odometry.get("tf_frames") or ["odom", "base_link"]
        self.tf_frames: tuple[str, str] = (str(frames[0]).lstrip("/"), str(frames[1]).lstrip("/"))
        self.tf_seen: set[tuple[str, str]] = set()

    def add(self, msg: Message) -> int | None:
        d = self.decode(msg)
        kind = msg.msgtype.rsplit("/", 1)[-1]
        if kind == "Odometry":
            tw = d.twist.twist
            return self._pose(msg.t_ns, stamp_ns(d.header), d.pose.pose, (tw.linear.x, tw.linear.y, tw.angular.z))
        if kind == "PoseStamped":
            return self._pose(msg.t_ns, stamp_ns(d.header), d.pose, _NO_TWIST)
        if kind == "PoseWithCovarianceStamped":
            return self._pose(msg.t_ns, stamp_ns(d.header), d.pose.pose, _NO_TWIST)
        # TF: the transforms parent -> child of the profile's odometry.tf_frames
        parent, child = self.tf_frames
        stamp = None
        for tf in d.transforms:
            self.tf_seen.add((tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")))
            if tf.header.frame_id.lstrip("/") == parent and tf.child_frame_id.lstrip("/") == child:
                t, r = tf.transform.translation, tf.transform.rotation
                stamp = self._xyzq(msg.t_ns, stamp_ns(tf.header), (t.x, t.y, t.z), (r.x, r.y, r.z, r.w), _NO_TWIST)
        return stamp

    def add_value(self, t_ns: int, value: Value) -> int | None:
        if not isinstance(value, Pose):
            return super().add_value(t_ns, value)
        return self._xyzq(t_ns, value.stamp_ns, value.position, value.orientation, value.twist)

    def _pose(self, t_ns: int, stamp: int, pose: Any, twist: tuple[float, float, float]) -> int | None:
        p, q = pose.position, pose.orientation
        return self._xyzq(t_ns, stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), twist)

    def _xyzq(
        self,
        t_ns: int,
        stamp: int,
        xyz: tuple[float, float, float],
        quat: tuple[float, float, float, float],
        twist: tuple[float, float, float],
    ) -> int | None:
        if not all(math.isfinite(v) for v in (*xyz[:2], *quat)):
            self.nonfinite += 1
            return None
        self.rows.append(
            {
                "t_ns": t_ns,
                "stamp_ns": stamp,
                "x": xyz[0],
                "y": xyz[1],
                "z": xyz[2],
                "yaw": _yaw(*quat),
                "twist_vx": twist[0],
                "twist_vy": twist[1],
                "twist_wz": twist[2],
            }
        )
        self.poses += 1
        return stamp

    def finish(self, parts: EpisodeParts) -> None:
        super().finish(parts)
        if self.nonfinite:
            parts.warnings.append(f"{self.role}: dropped {self.nonfinite} messages with NaN/inf pose")
        if self.binding.msgtype.endswith(("TFMessage", "tfMessage")) and not self.poses:
            seen = ", ".join(f"{a} -> {b}" for a, b in sorted(self.tf_seen)) or "none"
            parent, child = self.tf_frames
            raise ConvertError(
                f"{self.binding.topic}: no transform {parent} -> {child} to take the odometry from (it has: {seen}); "
                "name the frames in the profile (odometry: {tf_frames: [PARENT, CHILD]}) or bind another topic"
            )
