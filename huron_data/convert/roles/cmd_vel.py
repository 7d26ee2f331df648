"""``cmd_vel``: velocity commands (geometry_msgs/Twist or TwistStamped) into the ``cmd_vel`` table."""

from __future__ import annotations

from huron_data.convert.roles.base import RoleWriter, stamp_ns
from huron_data.readers.recording import Message


class CmdVelWriter(RoleWriter):
    table = "cmd_vel"

    def add(self, msg: Message) -> int | None:
        cmd = self.decode(msg)
        if hasattr(cmd, "twist"):
            stamp, tw = stamp_ns(cmd.header), cmd.twist
        else:
            stamp, tw = None, cmd
        self.rows.append(
            {
                "t_ns": msg.t_ns,
                "stamp_ns": stamp,
                "linear_x": tw.linear.x,
                "linear_y": tw.linear.y,
                "angular_z": tw.angular.z,
            }
        )
        return None  # command stamps are not checked for order
