"""``actions``: the per-step actions of an episode dataset (RLDS, LeRobot) into the ``actions`` table.

The reader hands over every action feature of a step as one :class:`~huron_data.readers.values.Actions`
(feature name, values), each of which becomes one row; a recorded ``std_msgs/Float64MultiArray`` whose layout
has one dimension per feature (label = feature name, size = its length) becomes the same rows.
"""

from __future__ import annotations

import numpy as np

from huron_data.convert.roles.base import RoleWriter
from huron_data.errors import ConvertError
from huron_data.readers.recording import Message
from huron_data.readers.values import Actions, Value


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

    def add_value(self, t_ns: int, value: Value) -> int | None:
        if not isinstance(value, Actions):
            return super().add_value(t_ns, value)
        for name, values in value.parts:
            self.rows.append({"t_ns": t_ns, "name": name, "values": np.asarray(values, dtype=np.float64).tolist()})
        return None
