"""``sensor_msgs/CompressedImage`` in the ROS 1 wire format: read and write side by side.

The record, in order (little-endian, strings and arrays length-prefixed with a ``uint32``)::

    uint32 seq | uint32 stamp.sec | uint32 stamp.nsec | string frame_id | string format | uint8[] data

Convert reads it from ROS 1 bags without deserializing (the image bytes are
copied as they are) and the image files of a dataset hold it (MCAP channels in
``ros1`` encoding with the :data:`DEFINITION` below as their schema).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from huron_data.errors import ConvertError

SCHEMA_NAME = "sensor_msgs/CompressedImage"
DEFINITION = (
    "Header header\nstring format\nuint8[] data\n"
    "================================================================================\n"
    "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
)

_HEADER = struct.Struct("<III")  # seq, stamp.sec, stamp.nsec
_LENGTH = struct.Struct("<I")  # the prefix of frame_id, format and data


@dataclass(frozen=True, slots=True)
class Ros1CompressedImage:
    """A serialized CompressedImage, parsed without copying: its header and where its image bytes lie."""

    seq: int
    stamp_ns: int
    frame_id: str
    format: str
    data_offset: int  # the image bytes are raw[data_offset : data_offset + data_length]
    data_length: int

    @classmethod
    def read(cls, raw: bytes | bytearray | memoryview) -> Ros1CompressedImage:
        """Parse a serialized message; a malformed one is a :class:`ConvertError`."""
        mv = memoryview(raw)
        try:
            seq, sec, nsec = _HEADER.unpack_from(mv, 0)
            pos = _HEADER.size
            strings = []
            for _ in range(2):  # frame_id, format
                (n,) = _LENGTH.unpack_from(mv, pos)
                pos += _LENGTH.size
                strings.append(bytes(mv[pos : pos + n]).decode(errors="replace"))
                pos += n
            (n_data,) = _LENGTH.unpack_from(mv, pos)
        except struct.error as err:
            raise ConvertError(f"malformed CompressedImage: a {len(mv)}-byte message is cut off ({err})") from err
        pos += _LENGTH.size
        if pos + n_data != len(mv):
            raise ConvertError(
                f"malformed CompressedImage: payload of {n_data} bytes does not fit a {len(mv)}-byte message"
            )
        return cls(seq, sec * 1_000_000_000 + nsec, strings[0], strings[1], pos, n_data)

    @staticmethod
    def write(stamp_ns: int, frame_id: str, fmt: str, data: bytes | memoryview, seq: int = 0) -> tuple[bytes, int]:
        """Serialize a message; returns the bytes and the offset of the image bytes in them."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        parts = [_HEADER.pack(seq, sec, nsec)]
        for text in (frame_id.encode(), fmt.encode()):
            parts += [_LENGTH.pack(len(text)), text]
        parts.append(_LENGTH.pack(len(data)))
        head = b"".join(parts)
        return head + bytes(data), len(head)


__all__ = ["DEFINITION", "SCHEMA_NAME", "Ros1CompressedImage"]
