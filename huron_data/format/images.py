"""Per-episode image files: MCAP with ``sensor_msgs/CompressedImage`` in ROS 1 encoding.

Chunks are uncompressed (JPEG does not compress further), so the encoded image
bytes of every frame lie contiguous in the file: the frames table records their
absolute offset and length, and reading one frame costs one seek and one read,
with no decompression of neighbours. The files carry a summary with chunk and
message indexes, so the official ``mcap`` tools and Foxglove open them as usual.
"""

from __future__ import annotations

import contextlib
import os
import queue
import struct
import threading
from pathlib import Path
from typing import Any, BinaryIO

import xxhash
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, DataEnd, Footer, Header, Schema, Statistics, SummaryOffset
from mcap.writer import MCAP0_MAGIC

from huron_data import __version__
from huron_data.errors import DatasetError
from huron_data.format.io import is_durable
from huron_data.format.ros1_image import DEFINITION, SCHEMA_NAME, Ros1CompressedImage

_CHUNK_RECORDS_FIXED = 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8  # opcode, length, start, end, size, crc, str len, records len
_MESSAGE_PREFIX = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log time, publish time
_OP_MESSAGE_INDEX = 0x07
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log time, publish time
# opcode, length, start, end, uncompressed size, crc (0: not computed), compression "" (length 0), records length
_CHUNK_HEAD = struct.Struct("<BQQQQIIQ")
_PAIR = struct.Struct("<QQ")
_SYNC_EVERY = 64 * 1024 * 1024


class ImageFileWriter:
    """Writes one camera stream of one episode as MCAP; use as a context manager.

    A small streaming writer of our own (the records are the MCAP spec's): each
    chunk's records are collected as references and written once, behind their
    chunk header, so image bytes are copied once and their absolute offsets are
    known as they are added. The checksum (xxh3-128) of the whole file is computed alongside,
    in a background thread (hashing releases the GIL), so ``validate`` has a
    checksum without re-reading the file. Summary records (schema, channel,
    statistics, chunk indexes, summary offsets, footer) come from the ``mcap``
    package's record classes, and the official reader opens the result.
    """

    def __init__(self, path: Path, topic: str, frame_id: str, chunk_size: int = 8 * 1024 * 1024):
        self.path = Path(path)
        self.topic = topic
        self.frame_id = frame_id
        self.chunk_size = chunk_size
        self._file = open(self.path, "wb", buffering=0)
        self._pos = 0
        self._hasher = _BackgroundWriter(self._file)
        self._durable = is_durable()
        self._syncer = _BackgroundSync(self._file.fileno()) if self._durable else None
        self._unsynced = 0
        self._chunk: list[bytes | memoryview] = []
        self._chunk_len = 0
        self._chunk_index_records: list[tuple[int, int]] = []  # (log_time, offset in chunk records)
        self._chunk_start_t: int | None = None
        self._chunk_end_t: int | None = None
        self._chunk_indexes: list[ChunkIndex] = []
        self._locations: list[tuple[int, int]] = []
        self._count = 0
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._closed = False
        self.checksum: str | None = None
        self._schema = Schema(id=1, name=SCHEMA_NAME, encoding="ros1msg", data=DEFINITION.encode())
        self._channel = Channel(id=1, schema_id=1, topic=topic, message_encoding="ros1", metadata={})
        rb = RecordBuilder()
        rb.write(MCAP0_MAGIC)
        Header(profile="ros1", library=f"huron-data/{__version__}").write(rb)
        self._schema.write(rb)
        self._channel.write(rb)
        self._emit(rb.end())

    def _emit(self, data: bytes) -> None:
        self._emit_parts([data])

    def _emit_parts(self, parts: list) -> None:
        self._hasher.write(parts)
        n = sum(len(p) for p in parts)
        self._pos += n
        self._unsynced += n
        if self._syncer is not None and self._unsynced >= _SYNC_EVERY:
            self._syncer.request()
            self._unsynced = 0

    def add(self, t_ns: int, stamp_ns: int, fmt: str, data: bytes | memoryview) -> None:
        """Add one image (encoded bytes), serialized here."""
        raw, payload_offset = Ros1CompressedImage.write(stamp_ns, self.frame_id, fmt, data, seq=self._count)
        self.add_raw_ros1(t_ns, stamp_ns, raw, payload_offset, len(data))

    def add_raw_ros1(
        self, t_ns: int, stamp_ns: int, raw: bytes | memoryview, payload_offset: int, payload_length: int
    ) -> None:
        """Add a ROS 1-serialized CompressedImage (copied from a ROS 1 bag as is)."""
        t_ns, stamp_ns = int(t_ns), int(stamp_ns)
        if self._chunk_start_t is None:
            self._chunk_start_t = t_ns
        self._chunk_start_t = min(self._chunk_start_t, t_ns)
        self._chunk_end_t = t_ns if self._chunk_end_t is None else max(self._chunk_end_t, t_ns)
        n = len(raw)
        prefix = _MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + n, 1, self._count, t_ns, stamp_ns)
        # absolute offset: current file position + chunk header + records so far + message prefix
        offset_in_records = self._chunk_len
        start = self._pos + _CHUNK_HEAD.size + offset_in_records + _MESSAGE_PREFIX + payload_offset
        self._locations.append((start, payload_length))
        self._chunk_index_records.append((t_ns, offset_in_records))
        self._chunk.append(prefix)
        self._chunk.append(raw)
        self._chunk_len += len(prefix) + n
        self._count += 1
        self._t_min = t_ns if self._t_min is None else min(self._t_min, t_ns)
        self._t_max = t_ns if self._t_max is None else max(self._t_max, t_ns)
        if self._chunk_len >= self.chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._chunk:
            return
        start = self._pos
        head = _CHUNK_HEAD.pack(
            _OP_CHUNK,
            _CHUNK_HEAD.size - 9 + self._chunk_len,
            self._chunk_start_t,
            self._chunk_end_t,
            self._chunk_len,
            0,
            0,
            self._chunk_len,
        )
        self._emit_parts([head, *self._chunk])
        chunk_length = self._pos - start
        index_start = self._pos
        pairs = b"".join(_PAIR.pack(t, o) for t, o in self._chunk_index_records)
        self._emit(struct.pack("<BQHI", _OP_MESSAGE_INDEX, 2 + 4 + len(pairs), 1, len(pairs)) + pairs)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._chunk_start_t or 0,
                message_end_time=self._chunk_end_t or 0,
                chunk_start_offset=start,
                chunk_length=chunk_length,
                message_index_offsets={1: index_start},
                message_index_length=self._pos - index_start,
                compression="",
                compressed_size=self._chunk_len,
                uncompressed_size=self._chunk_len,
            )
        )
        self._chunk = []
        self._chunk_len = 0
        self._chunk_index_records = []
        self._chunk_start_t = self._chunk_end_t = None

    def close(self) -> list[tuple[int, int]]:
        """Finish the file (summary, footer), fsync it; returns the payload locations."""
        if self._closed:
            return self._locations
        self._finish_chunk()
        rb = RecordBuilder()
        DataEnd(data_section_crc=0).write(rb)
        self._emit(rb.end())
        summary_start = self._pos
        rb = RecordBuilder()
        groups = []
        for opcode, records in (
            (Opcode.SCHEMA, [self._schema]),
            (Opcode.CHANNEL, [self._channel]),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
        ):
            group_start = rb.count
            for r in records:
                r.write(rb)
            groups.append(
                SummaryOffset(
                    group_opcode=opcode, group_start=summary_start + group_start, group_length=rb.count - group_start
                )
            )
        summary_offset_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=0).write(rb)
        rb.write(MCAP0_MAGIC)
        self._emit(rb.end())
        self.checksum = self._hasher.finish()
        if self._syncer is not None:
            self._syncer.stop()
            os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True
        return self._locations

    def _statistics(self) -> Statistics:
        return Statistics(
            message_count=self._count,
            schema_count=1,
            channel_count=1,
            attachment_count=0,
            metadata_count=0,
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._t_min or 0,
            message_end_time=self._t_max or 0,
            channel_message_counts={1: self._count},
        )

    def abort(self) -> None:
        """Stop writing (after an error); the file is left incomplete for the caller to remove."""
        if not self._closed:
            self._closed = True
            try:
                with contextlib.suppress(OSError):  # the write error that led here is being raised already
                    self._hasher.finish()
                if self._syncer is not None:
                    self._syncer.stop()
            finally:
                self._file.close()  # a deleted file keeps its space while it is open

    def __enter__(self) -> ImageFileWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class _BackgroundSync:
    """Flushes written data to disk in a worker thread while writing goes on, so the
    final fsync that makes an episode durable has little left to do."""

    def __init__(self, fd: int):
        self._fd = fd
        self._wanted = threading.Event()
        self._done = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while True:
            self._wanted.wait()
            self._wanted.clear()
            if self._done:
                return
            try:
                os.fdatasync(self._fd)
            except OSError:
                return  # the final fsync on close reports real errors

    def request(self) -> None:
        self._wanted.set()

    def stop(self) -> None:
        self._done = True
        self._wanted.set()
        self._t.join()


class _BackgroundWriter:
    """Writes and checksums (xxh3-128) a byte stream in a worker thread fed through a
    bounded queue: file writes and hashing release the GIL, so they overlap with
    the reading and parsing of the next messages."""

    def __init__(self, f: BinaryIO, depth: int = 2) -> None:
        self._f = f
        self._h = file_hasher()
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            if self._error is None:
                try:
                    _write_all(self._f.fileno(), item)
                    for part in item:
                        self._h.update(part)
                except OSError as err:
                    self._error = err

    def write(self, parts: list) -> None:
        """Queue a list of buffers, written with one writev (one GIL hand-over per chunk, not per image)."""
        if self._error is not None:
            raise self._error
        self._q.put(parts)

    def finish(self) -> str:
        self._q.put(None)
        self._t.join()
        if self._error is not None:
            raise self._error
        return self._h.hexdigest()


def _write_all(fd: int, parts: list) -> None:
    views = [memoryview(p).cast("B") for p in parts if len(p)]
    while views:
        n = os.writev(fd, views[:512])
        while views and n >= len(views[0]):
            n -= len(views[0])
            views.pop(0)
        if n and views:
            views[0] = views[0][n:]


def file_hasher() -> Any:
    """The checksum of dataset files (xxh3-128: fast enough to compute while writing)."""
    return xxhash.xxh3_128()


def file_checksum(path: Path | str) -> str:
    """The dataset checksum (xxh3-128) of a whole file."""
    h = file_hasher()
    with open(path, "rb") as f:
        while chunk := f.read(8 * 1024 * 1024):
            h.update(chunk)
    return h.hexdigest()


def message_data_offsets(path: Path, channel_id: int) -> list[int]:
    """Absolute file offsets of the message data of ``channel_id``, in log-time-then-file order.

    Read from the summary's chunk indexes and the message index records; valid for
    uncompressed chunks only (the layout this module writes). A damaged file is a
    :class:`DatasetError` naming it.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    offsets: list[int] = []
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, ValueError, struct.error, EOFError) as err:
            raise DatasetError(f"{path} is not a readable MCAP file ({type(err).__name__}: {err})") from err
        if summary is None:
            raise DatasetError(f"{path} has no MCAP summary; the file is incomplete, re-run the conversion")
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            if ci.compression not in ("", None):
                raise DatasetError(f"{path}: chunk at {ci.chunk_start_offset} is {ci.compression}-compressed")
            if channel_id not in ci.message_index_offsets:
                continue
            records_start = ci.chunk_start_offset + _CHUNK_RECORDS_FIXED + len(ci.compression or "")
            at = ci.message_index_offsets[channel_id]
            f.seek(at)
            head = f.read(1 + 8 + 2 + 4)
            if len(head) != 15:
                raise DatasetError(f"{path}: the message index at byte {at} is cut off")
            opcode, _length, chan, nbytes = struct.unpack("<BQHI", head)
            if opcode != _OP_MESSAGE_INDEX or chan != channel_id or nbytes % 16:
                raise DatasetError(f"{path}: no message index for channel {channel_id} at {at}")
            body = f.read(nbytes)
            if len(body) != nbytes:
                raise DatasetError(f"{path}: the message index at byte {at} is cut off")
            pairs = struct.unpack(f"<{nbytes // 8}Q", body)
            for off in sorted(pairs[1::2]):
                offsets.append(records_start + off + _MESSAGE_PREFIX)
    return offsets
