"""``actions``: the per-step actions of an episode dataset (RLDS, LeRobot) into the ``actions`` table.

The reader sends every action feature of a step as one ``std_msgs/Float64MultiArray`` whose layout has one
dimension per feature (label = feature name, size = its length); each becomes one row.
"""

from __future__ import annotations

import numpy as np

from huron_data.convert.roles.base import RoleWriter
from huron_data.errors import ConvertError
from huron_data.readers.recording import Message


class ActionsWriter(RoleWriter):
    table = "actions"

    def add(self, msg: Message) -> int | None:
        array = self.decode(msg)
        data = np.asarray(array.data, dtype=np.float64)
        start = 0
        for dim in array.layout.dim:
            stop = start + int(dim.size)
            if stop > len(data):
                raise ConvertError(f"{msg.topic}: action {dim.label!r} runs past the {len(data)} values of its step")
            self.rows.append({"t_ns": msg.t_ns, "name": str(dim.label), "values": data[start:stop].tolist()})
            start = stop
        return None
