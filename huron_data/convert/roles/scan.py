"""``scan``: sensor_msgs/LaserScan into the ``scan`` table (ranges kept as recorded, NaN and inf included)."""

from __future__ import annotations

import numpy as np

from huron_data.convert.roles.base import RoleWriter, stamp_ns
from huron_data.readers.recording import Message


class ScanWriter(RoleWriter):
    table = "scan"

    def add(self, msg: Message) -> int | None:
        scan = self.decode(msg)
        stamp = stamp_ns(scan.header)
        self.rows.append(
            {
                "t_ns": msg.t_ns,
                "stamp_ns": stamp,
                "angle_min": scan.angle_min,
                "angle_increment": scan.angle_increment,
                "time_increment": scan.time_increment,
                "range_min": scan.range_min,
                "range_max": scan.range_max,
                "ranges": np.asarray(scan.ranges, dtype=np.float32),
            }
        )
        return stamp
