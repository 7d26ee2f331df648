"""``odometry``: nav_msgs/Odometry into the ``odometry`` table (poses with NaN/inf are dropped and counted)."""

from __future__ import annotations

import math

from huron_data.convert.roles.base import EpisodeContext, EpisodeParts, RoleWriter, stamp_ns
from huron_data.geometry import quat_to_yaw
from huron_data.readers.profile import RoleBinding
from huron_data.readers.recording import Message


class OdometryWriter(RoleWriter):
    table = "odometry"

    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        super().__init__(ctx, binding)
        self.nonfinite = 0

    def add(self, msg: Message) -> int | None:
        odom = self.decode(msg)
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        tw = odom.twist.twist
        if not all(math.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)):
            self.nonfinite += 1
            return None
        stamp = stamp_ns(odom.header)
        self.rows.append(
            {
                "t_ns": msg.t_ns,
                "stamp_ns": stamp,
                "x": p.x,
                "y": p.y,
                "z": p.z,
                "yaw": float(quat_to_yaw(q.x, q.y, q.z, q.w)),
                "twist_vx": tw.linear.x,
                "twist_vy": tw.linear.y,
                "twist_wz": tw.angular.z,
            }
        )
        return stamp

    def finish(self, parts: EpisodeParts) -> None:
        super().finish(parts)
        if self.nonfinite:
            parts.warnings.append(f"{self.role}: dropped {self.nonfinite} messages with NaN/inf pose")
