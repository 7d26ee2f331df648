"""The Foxglove well-known messages the export writes in bulk, encoded column by column (:mod:`.foxglove_wire`).

Each builder takes NumPy columns (one row per message, or per entry of a repeated field) and gives the encoded
rows; a value that is the same for every row (a size, a colour, the identity orientation) is given once and
encoded once. The field numbers are those of the ``foxglove.*`` protobuf schemas that foxglove-sdk ships (the
schema data stored in each file is the SDK's own, :func:`schema`), and the bytes are the ones the SDK's encoder
writes for the same values (``tests/viewers/test_foxglove_messages.py`` checks both against the SDK). Colours
are r, g, b, a in 0..1, orientations x, y, z, w.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from huron_data.exports.foxglove_wire import (
    LENGTH_DELIMITED,
    Packed,
    Part,
    Rows,
    bytes_field,
    cat,
    double_field,
    doubles,
    key,
    message,
    packed_doubles_key,
    rows,
    string,
    varint,
    varint_bytes,
    varint_field,
)

NS = 1_000_000_000
LINE_STRIP = 0  # foxglove.LinePrimitive.Type
LINE_LOOP = 2  # foxglove.PointsAnnotation.Type
IDENTITY = (0.0, 0.0, 0.0, 1.0)
ORIGIN = (0.0, 0.0, 0.0)
_DATA_KEY = key(2, LENGTH_DELIMITED)  # CompressedImage.data


def schema(name: str) -> Any:
    """The SDK's schema of ``foxglove.<name>`` (protobuf, its FileDescriptorSet): what Foxglove recognises."""
    import foxglove.messages

    return getattr(foxglove.messages, name).get_schema()


def _numbers(fields: Sequence[int], values: Any) -> Part:
    """Double fields: per row from ``[n, len(fields)]`` values, or once from one tuple."""
    if np.ndim(values) == 2:
        return doubles(fields, values)
    return b"".join(double_field(f, float(v)) for f, v in zip(fields, values))


def timestamp(field: int, t_ns: np.ndarray | int) -> Part:
    """A ``google.protobuf.Timestamp`` (or ``Duration``) field from integer nanoseconds (per row, or one)."""
    if np.ndim(t_ns) == 0:
        one = int(t_ns)
        return message(field, varint_field(1, one // NS) + varint_field(2, one % NS))
    t = np.asarray(t_ns, np.int64)
    return message(field, cat(varint(1, t // NS), varint(2, t % NS)))


def vector3(field: int, xyz: Any) -> Part:
    """A ``foxglove.Vector3`` (or ``Point3``) field."""
    return message(field, _numbers((1, 2, 3), xyz))


def color(field: int, rgba: Any) -> Part:
    """A ``foxglove.Color`` field."""
    return message(field, _numbers((1, 2, 3, 4), rgba))


def pose(field: int, xyz: Any, quat: Any = IDENTITY) -> Part:
    """A ``foxglove.Pose`` field: position and orientation."""
    return message(field, cat(vector3(1, xyz), message(2, _numbers((1, 2, 3, 4), quat))))


def planar_quat(yaw: np.ndarray) -> np.ndarray:
    """(0, 0, sin(yaw / 2), cos(yaw / 2)) per yaw, with the C library's sin and cos, as Python's ``math`` (NumPy's
    own may differ in the last bit)."""
    half = (np.asarray(yaw, np.float64) / 2.0).tolist()
    q = np.zeros((len(half), 4))
    q[:, 2] = list(map(math.sin, half))
    q[:, 3] = list(map(math.cos, half))
    return q


def _messages(part: Part, n: int) -> list[bytes]:
    return rows(part, n).pack().tolist()


def frame_transforms(t_ns: np.ndarray, parent: str, child: str, xyz: np.ndarray, quat: np.ndarray) -> list[bytes]:
    """``foxglove.FrameTransforms``, one transform each: T_parent_child at ``t_ns``."""
    transform = cat(
        timestamp(1, t_ns),
        bytes_field(2, parent.encode()),
        bytes_field(3, child.encode()),
        vector3(4, xyz),
        message(5, _numbers((1, 2, 3, 4), quat)),
    )
    return _messages(message(1, transform), len(t_ns))


def laser_scans(
    t_ns: np.ndarray, frame_id: str, start_angle: np.ndarray, increment: np.ndarray, ranges: np.ndarray
) -> list[bytes]:
    """``foxglove.LaserScan`` in ``frame_id`` (identity pose): ``ranges`` ``[n, beams]`` as doubles, the end angle
    ``start + increment * (beams - 1)`` in double precision."""
    n, beams = ranges.shape
    a0 = np.asarray(start_angle, np.float64).reshape(n, 1)
    a1 = a0 + np.asarray(increment, np.float64).reshape(n, 1) * (beams - 1)
    head = cat(
        timestamp(1, t_ns), bytes_field(2, frame_id.encode()), pose(3, ORIGIN), doubles((4, 5), np.hstack([a0, a1]))
    )
    prefix = packed_doubles_key(6, beams)
    values = np.ascontiguousarray(ranges, "<f8").view(np.uint8).reshape(-1).data  # the doubles' bytes, no copy
    row = 8 * beams
    return [b"".join((h, prefix, values[i * row : (i + 1) * row])) for i, h in enumerate(_messages(head, n))]


def poses_in_frame_heads(t_ns: np.ndarray, frame_id: str) -> list[bytes]:
    """The timestamp and frame of ``foxglove.PosesInFrame`` messages; their poses follow (:func:`pose_entries`)."""
    return _messages(cat(timestamp(1, t_ns), bytes_field(2, frame_id.encode())), len(t_ns))


def pose_entries(field: int, xyz: np.ndarray, quat: np.ndarray) -> Packed:
    """Poses as entries of repeated field ``field`` (``PosesInFrame.poses``), one after the other."""
    return rows(pose(field, xyz, quat), len(xyz)).pack()


class CompressedImages:
    """``foxglove.CompressedImage`` messages at ``t_ns`` around encoded images (stored bytes, not re-encoded),
    made one at a time as they are logged: a small head (the timestamp, the data field's key and length), the
    image, the format and frame; a message copies its image once."""

    def __init__(self, t_ns: np.ndarray, frame_id: str, image_format: str):
        self.heads = _messages(timestamp(1, t_ns), len(t_ns))
        self.tail = bytes_field(3, image_format.encode()) + bytes_field(4, frame_id.encode())

    def message(self, j: int, data: bytes) -> bytes:
        """Message ``j`` with image ``data``."""
        if not data:
            return self.heads[j] + self.tail
        return b"".join((self.heads[j], _DATA_KEY, varint_bytes(len(data)), data, self.tail))


def image_annotations(
    t_ns: np.ndarray,
    frame_of_box: np.ndarray,
    xyxy: np.ndarray,
    labels: Sequence[str],
    rgb: np.ndarray,
) -> list[bytes]:
    """``foxglove.ImageAnnotations`` per frame ``t_ns``: each box (``xyxy`` pixels, of frame ``frame_of_box``,
    frames in order) a closed outline in ``rgb`` (0..255) and its ``labels`` text at its top-left corner."""
    n, m = len(t_ns), len(xyxy)
    heads = _messages(timestamp(5, t_ns), n)
    if not m:
        return heads
    stamp = timestamp(1, np.asarray(t_ns, np.int64)[frame_of_box])
    rgba = np.hstack([np.asarray(rgb, np.float64) / 255.0, np.ones((m, 1))])
    u0, v0, u1, v1 = (xyxy[:, i : i + 1] for i in range(4))
    corners = (u0, v0), (u1, v0), (u1, v1), (u0, v1)
    outline = cat(
        stamp,
        varint_field(2, LINE_LOOP),
        *(message(3, doubles((1, 2), np.hstack(c))) for c in corners),
        color(4, rgba),
        double_field(7, 2.0),
    )
    text = cat(
        stamp,
        message(2, doubles((1, 2), np.hstack([u0, v0 - 2.0]))),
        string(3, labels),
        double_field(4, 14.0),
        color(5, rgba),
        color(6, (0.0, 0.0, 0.0, 0.6)),
    )
    points, texts = rows(message(2, outline), m).pack(), rows(message(3, text), m).pack()
    frames = np.arange(n)
    first = np.searchsorted(frame_of_box, frames, side="left")
    last = np.searchsorted(frame_of_box, frames, side="right")
    return [b"".join(parts) for parts in zip(points.spans(first, last), texts.spans(first, last), heads)]


# --------------------------------------------------------------------------- scene entities


def text_primitive(field: int, xyz: Any, labels: Sequence[str], rgba: Any, size: float = 14.0) -> Part:
    """A billboard, scale-invariant ``foxglove.TextPrimitive`` field at ``xyz``."""
    return message(
        field,
        cat(
            pose(1, xyz),
            varint_field(2, True),
            double_field(3, size),
            varint_field(4, True),
            color(5, rgba),
            string(6, labels),
        ),
    )


def cylinder_primitive(field: int, xyz: Any, size: Any, rgba: Any) -> Part:
    """An upright ``foxglove.CylinderPrimitive`` field (bottom and top scale 1) centred at ``xyz``."""
    return message(
        field,
        cat(pose(1, xyz), vector3(2, size), double_field(3, 1.0), double_field(4, 1.0), color(5, rgba)),
    )


def cube_primitive(field: int, xyz: Any, quat: Any, size: Any, rgba: Any) -> Part:
    """A ``foxglove.CubePrimitive`` field."""
    return message(field, cat(pose(1, xyz, quat), vector3(2, size), color(3, rgba)))


def line_primitive(field: int, points: Rows, rgba: Any, thickness: float = 0.04) -> Part:
    """A ``foxglove.LinePrimitive`` line strip at the origin: ``points`` are its ``Point3`` entries
    (:func:`point_entries`, taken as runs with :meth:`Packed.runs`)."""
    return message(
        field,
        cat(
            varint_field(1, LINE_STRIP),
            pose(2, ORIGIN),
            double_field(3, thickness),
            points,
            color(6, rgba),
        ),
    )


def point_entries(xyz: np.ndarray) -> Rows:
    """``LinePrimitive.points`` entries (field 5), one row per point."""
    return rows(vector3(5, xyz), len(xyz))


def key_values(field: int, key_text: str, values: Sequence[str]) -> Part:
    """``KeyValuePair`` entries ``key_text: value``, one per row."""
    return message(field, cat(bytes_field(1, key_text.encode()), string(2, values)))


def scene_entities(
    t_ns: np.ndarray,
    frame_id: str,
    ids: Part,
    lifetime_ns: int,
    *fields: Part,
) -> Packed:
    """``SceneUpdate.entities`` entries, one per row: ``ids`` (field 3, :func:`string`) and the entity's further
    ``fields`` in field-number order (metadata 6, cubes 8, cylinders 10, lines 11, texts 13). An update is its
    entities' entries one after the other (:meth:`Packed.spans`)."""
    n = len(t_ns)
    entity = cat(timestamp(1, t_ns), bytes_field(2, frame_id.encode()), ids, timestamp(4, lifetime_ns), *fields)
    return rows(message(2, entity), n).pack()


__all__ = [
    "IDENTITY",
    "ORIGIN",
    "CompressedImages",
    "color",
    "cube_primitive",
    "cylinder_primitive",
    "frame_transforms",
    "image_annotations",
    "key_values",
    "laser_scans",
    "line_primitive",
    "planar_quat",
    "point_entries",
    "pose",
    "pose_entries",
    "poses_in_frame_heads",
    "scene_entities",
    "schema",
    "text_primitive",
    "timestamp",
    "vector3",
]
