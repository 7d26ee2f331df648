"""``bumper``: the Create's ca_msgs/Bumper (bumpers, light sensors and their signals) into the ``bumper`` table."""

from __future__ import annotations

from huron_data.convert.roles.base import RoleWriter, stamp_ns
from huron_data.readers.recording import Message

_LIGHTS = ("left", "front_left", "center_left", "center_right", "front_right", "right")


class BumperWriter(RoleWriter):
    table = "bumper"

    def add(self, msg: Message) -> int | None:
        d = self.decode(msg)
        stamp = stamp_ns(d.header)
        row: dict[str, object] = {
            "t_ns": msg.t_ns,
            "stamp_ns": stamp,
            "left": bool(d.is_left_pressed),
            "right": bool(d.is_right_pressed),
        }
        for side in _LIGHTS:
            row[f"light_{side}"] = bool(getattr(d, f"is_light_{side}"))
        for side in _LIGHTS:
            row[f"signal_{side}"] = int(getattr(d, f"light_signal_{side}"))
        self.rows.append(row)
        return stamp
