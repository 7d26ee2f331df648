"""Per-episode image files: MCAP with ``sensor_msgs/CompressedImage`` in ROS 1 encoding.

Chunks are uncompressed (JPEG does not compress further), so the encoded image
bytes of every frame lie contiguous in the file: the frames table records their
absolute offset and length, and reading one frame costs one seek and one read,
with no decompression of neighbours. The files carry a summary with chunk and
message indexes, so the official ``mcap`` tools and Foxglove open them as usual.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

from mcap.writer import CompressionType, IndexType, Writer

from huron_data import __version__
from huron_data.errors import DatasetError

COMPRESSED_IMAGE_SCHEMA = "sensor_msgs/CompressedImage"
COMPRESSED_IMAGE_DEF = (
    "Header header\nstring format\nuint8[] data\n"
    "================================================================================\n"
    "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
)
_CHUNK_RECORDS_FIXED = 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8  # opcode, length, start, end, size, crc, str len, records len
_MESSAGE_PREFIX = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log time, publish time
_OP_MESSAGE_INDEX = 0x07


def serialize_compressed_image_ros1(stamp_ns: int, frame_id: str, fmt: str, data, seq: int = 0) -> tuple[bytes, int]:
    """ROS 1 serialization of a CompressedImage; returns (bytes, offset of the image payload)."""
    fid = frame_id.encode()
    f = fmt.encode()
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    head = struct.pack(f"<IIII{len(fid)}sI{len(f)}sI", seq, sec, nsec, len(fid), fid, len(f), f, len(data))
    return head + bytes(data), len(head)


class ImageFileWriter:
    """Writes one camera stream of one episode; use as a context manager.

    ``add`` returns nothing; ``locations()`` after close gives, per frame in
    write order, (absolute payload offset, payload length).
    """

    def __init__(self, path: Path, topic: str, frame_id: str, chunk_size: int = 8 * 1024 * 1024):
        self.path = Path(path)
        self.topic = topic
        self.frame_id = frame_id
        self._file = open(self.path, "wb")
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=CompressionType.NONE, index_types=IndexType.ALL
        )
        self._writer.start(profile="ros1", library=f"huron-data/{__version__}")
        schema_id = self._writer.register_schema(COMPRESSED_IMAGE_SCHEMA, "ros1msg", COMPRESSED_IMAGE_DEF.encode())
        self._channel = self._writer.register_channel(topic, "ros1", schema_id)
        self._payload_offsets: list[int] = []
        self._payload_lengths: list[int] = []
        self._count = 0
        self._closed = False

    def add(self, t_ns: int, stamp_ns: int, fmt: str, data) -> None:
        raw, payload_offset = serialize_compressed_image_ros1(stamp_ns, self.frame_id, fmt, data, seq=self._count)
        self._writer.add_message(self._channel, log_time=int(t_ns), data=raw, publish_time=int(stamp_ns), sequence=self._count)
        self._payload_offsets.append(payload_offset)
        self._payload_lengths.append(len(data))
        self._count += 1

    def add_raw_ros1(self, t_ns: int, stamp_ns: int, raw: bytes, payload_offset: int, payload_length: int) -> None:
        """Add an already ROS 1-serialized CompressedImage (copied from a ROS 1 bag as is)."""
        self._writer.add_message(self._channel, log_time=int(t_ns), data=raw, publish_time=int(stamp_ns), sequence=self._count)
        self._payload_offsets.append(payload_offset)
        self._payload_lengths.append(payload_length)
        self._count += 1

    @property
    def count(self) -> int:
        return self._count

    def close(self) -> list[tuple[int, int]]:
        if not self._closed:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._closed = True
        return self.locations()

    def abort(self) -> None:
        if not self._closed:
            self._file.close()
            self._closed = True

    def locations(self) -> list[tuple[int, int]]:
        starts = message_data_offsets(self.path, self._channel)
        if len(starts) != self._count:
            raise DatasetError(f"{self.path}: indexed {len(starts)} messages, wrote {self._count}")
        return [(s + o, n) for s, o, n in zip(starts, self._payload_offsets, self._payload_lengths)]

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()


def message_data_offsets(path: Path, channel_id: int) -> list[int]:
    """Absolute file offsets of the message data of ``channel_id``, in log-time-then-file order.

    Read from the summary's chunk indexes and the message index records; valid for
    uncompressed chunks only (the layout this module writes).
    """
    from mcap.reader import make_reader

    offsets: list[int] = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        if summary is None:
            raise DatasetError(f"{path} has no MCAP summary; the file is incomplete, re-run the conversion")
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            if ci.compression not in ("", None):
                raise DatasetError(f"{path}: chunk at {ci.chunk_start_offset} is {ci.compression}-compressed")
            if channel_id not in ci.message_index_offsets:
                continue
            records_start = ci.chunk_start_offset + _CHUNK_RECORDS_FIXED + len(ci.compression or "")
            f.seek(ci.message_index_offsets[channel_id])
            head = f.read(1 + 8 + 2 + 4)
            opcode, _length, chan, nbytes = struct.unpack("<BQHI", head)
            if opcode != _OP_MESSAGE_INDEX or chan != channel_id:
                raise DatasetError(f"{path}: no message index for channel {channel_id} at {ci.message_index_offsets[channel_id]}")
            pairs = struct.unpack(f"<{nbytes // 8}Q", f.read(nbytes))
            for off in sorted(pairs[1::2]):
                offsets.append(records_start + off + _MESSAGE_PREFIX)
    return offsets


def read_bytes(path: Path, offset: int, length: int) -> bytes:
    with open(path, "rb") as f:
        f.seek(offset)
        data = f.read(length)
    if len(data) != length:
        raise DatasetError(f"{path}: expected {length} bytes at offset {offset}, got {len(data)}; run `huron-data validate`")
    return data
