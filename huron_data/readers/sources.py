"""One source per storage file: ROS 1 bag (indexed or scanned), ROS 2 sqlite3, MCAP.

Each source lists its connections (with counts from indexes or metadata where the format
has them) and yields ``(t_ns, conn_key, rawdata)`` in non-decreasing time. The recording
merges sources of a split recording into one stream.
"""

from __future__ import annotations

import heapq
import os
import struct
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import Any, BinaryIO

import apsw
import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import CRCValidationError, StreamReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Rosbag1Reader
from rosbags.rosbag1 import ReaderError as Rosbag1ReaderError

from huron_data.errors import Hint, Message, ReaderError
from huron_data.readers import ros1scan

RECOVER = Hint("recover", True)  # the option that reads a damaged recording by scanning it

# What the libraries raise on damaged input besides their own error classes.
LIBRARY_ERRORS = (AssertionError, KeyError, IndexError, ValueError, struct.error, EOFError, OSError, RuntimeError)
# a zeroed or overwritten record length can exceed what a read accepts: mcap's stream_reader raises OverflowError
_MCAP_ERRORS = (McapError, CRCValidationError, OverflowError, *LIBRARY_ERRORS)

_FORMATS = {
    MessageDefinitionFormat.MSG: "msg",
    MessageDefinitionFormat.IDL: "idl",
    MessageDefinitionFormat.NONE: "none",
}
_MCAP_SCHEMA_FORMATS = {"ros1msg": "msg", "ros2msg": "msg", "ros2idl": "idl", "omgidl": "idl", "": "none"}
MCAP_ENCODINGS = {"ros1": "ros1", "cdr": "cdr"}


@dataclass(slots=True)
class Conn:
    """A connection (ROS 1) / topic row (sqlite3) / channel (MCAP) of one storage file."""

    key: int  # unique within the recording
    topic: str
    msgtype: str
    count: int
    definition_format: str  # "msg" | "idl" | "none"
    definition: str
    encoding: str  # "ros1" | "cdr"
    native: Any  # the library's connection object or channel id


class Source(ABC):
    """One storage file of a recording: its connections and a time-ordered raw message stream."""

    path: Path
    conns: list[Conn]
    start_ns: int | None
    end_ns: int | None
    message_count: int
    warnings: list[str]

    @abstractmethod
    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        """(t_ns, connection key, raw bytes) of ``conns``, in non-decreasing t_ns."""

    @abstractmethod
    def close(self) -> None:
        """Release the file."""


class _KeyCounter:
    def __init__(self) -> None:
        self.next = 0

    def take(self) -> int:
        self.next += 1
        return self.next - 1


# --------------------------------------------------------------------------- ROS 1


class Ros1IndexedSource(Source):
    """A complete ROS 1 bag, read through its index with rosbags.

    :attr:`index_problem` says how the index disagrees with the chunks it points at (two
    chunk-info records naming one chunk, or a chunk whose index data holds other counts
    or times than its chunk-info record), or is None; the caller decides what to do.
    """

    def __init__(self, path: Path, keys: _KeyCounter, recover: bool = False) -> None:
        self.path = path
        self.warnings = []
        self._recover = recover
        self._reader = Rosbag1Reader(path)
        self._reader.open()  # callers translate the library's errors
        self.conns = []
        for conn in self._reader.connections:
            self.conns.append(
                Conn(
                    keys.take(),
                    conn.topic,
                    conn.msgtype,
                    conn.msgcount,
                    _FORMATS.get(conn.msgdef.format, "none"),
                    conn.msgdef.data,
                    "ros1",
                    conn,
                )
            )
        self.message_count = sum(c.count for c in self.conns)
        if self.message_count:
            self.start_ns = self._reader.start_time
            self.end_ns = self._reader.end_time - 1
        else:
            self.start_ns = self.end_ns = None
        topics = {c.native.id: c.topic for c in self.conns}
        self.index_problem = ros1_index_problem(self._reader.chunk_infos, self._reader.indexes, topics)

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        if not conns:
            return
        last_t = None
        try:
            for t_ns, key, data in self._indexed_messages(conns):
                last_t = t_ns
                yield t_ns, key, data
        except (Rosbag1ReaderError, ros1scan.BagDamaged, *LIBRARY_ERRORS) as err:
            after = f" after t={last_t}" if last_t is not None else ""
            if self._recover:
                remedy = Message(
                    "the bag is damaged inside a chunk its index points at, which ",
                    RECOVER,
                    " cannot repair (it rebuilds a missing or damaged index only); cut the bag before that chunk "
                    "or leave it out",
                )
            else:
                remedy = Message("the bag is corrupt, try ", RECOVER)
            raise ReaderError(
                Message(f"{self.path}: a chunk could not be read{after} ({type(err).__name__}: {err}); ", remedy)
            ) from err

    def _indexed_messages(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, memoryview]]:
        """The messages of ``conns`` in the order of rosbags' ``Reader.messages`` (its index entries merged by
        time), read here: one ``pread`` per chunk, and each message a view into the chunk's bytes instead of a
        copy. The views stay valid for as long as they are held (the bytes are immutable), so the image writer
        queues them as they are; rosbags copies every message out of its chunk, which was most of convert's
        reading time on image bags."""
        reader = self._reader
        assert reader.bio is not None
        fd = reader.bio.fileno()
        key_of = {c.native.id: c.key for c in conns}
        chunk_pos: int | None = None
        view = memoryview(b"")
        where = str(self.path)
        for entry in heapq.merge(*(reader.indexes[c.native.id] for c in conns)):
            if entry.chunk_pos != chunk_pos:
                chunk = reader.chunks[entry.chunk_pos]
                where = f"{self.path}: chunk at byte {entry.chunk_pos}"
                data = os.pread(fd, chunk.datasize, chunk.datapos)
                if len(data) != chunk.datasize:
                    raise ros1scan.BagDamaged(f"{where}: expected {chunk.datasize} bytes, the file has {len(data)}")
                view = memoryview(chunk.decompressor(data))
                chunk_pos = entry.chunk_pos
            pos = entry.offset
            while True:  # a connection record may precede the message the index points at
                fields, payload, pos = ros1scan.record_at(view, pos, where)
                op = ros1scan.field_op(fields, where)
                if op != ros1scan.OP_CONNECTION:
                    break
            if op != ros1scan.OP_MSG_DATA:
                raise ros1scan.BagDamaged(f"{where}: the index points at a record that is not message data")
            conn_id = ros1scan.field_u32(fields, "conn", where)
            key = key_of.get(conn_id)
            if key is None or ros1scan.field_time(fields, "time", where) != entry.time:
                raise ros1scan.BagDamaged(
                    f"{where}: the index entry of t={entry.time} points at a message of connection {conn_id} "
                    "at another time or of another connection"
                )
            yield entry.time, key, payload

    def close(self) -> None:
        if self._reader.bio is not None:
            self._reader.close()


def ros1_index_problem(
    chunk_infos: Sequence[Any], indexes: Mapping[int, Sequence[Any]], topics: Mapping[int, str]
) -> str | None:
    """How a ROS 1 bag's chunk-info records disagree with the index data read behind each chunk, or None.

    rosbags reads the index data that follows the chunk at each chunk-info record's
    ``chunk_pos``; a ``chunk_pos`` that points at another chunk makes that chunk's messages
    appear twice and the real chunk's vanish. Every chunk must be named once, and hold the
    messages per connection, and the time span, that its chunk-info record says.
    """
    positions = [ci.pos for ci in chunk_infos]
    if len(set(positions)) != len(positions):
        twice = sorted({p for p in positions if positions.count(p) > 1})
        return f"several chunk-info records point at the chunk at byte {twice[0]}"
    counts: dict[tuple[int, int], int] = {}
    first: dict[tuple[int, int], int] = {}
    last: dict[tuple[int, int], int] = {}
    for conn_id, entries in indexes.items():
        pos_of = list(map(itemgetter(1), entries))
        times = list(map(itemgetter(0), entries))
        for pos, n in Counter(pos_of).items():
            counts[(pos, conn_id)] = n
        last.update(zip(((p, conn_id) for p in pos_of), times))
        first.update(zip(((p, conn_id) for p in reversed(pos_of)), reversed(times)))
    conns_at: dict[int, set[int]] = {}
    for pos, conn_id in counts:
        conns_at.setdefault(pos, set()).add(conn_id)
    for i, ci in enumerate(chunk_infos):
        for conn_id in sorted(set(ci.connection_counts) | conns_at.get(ci.pos, set())):
            want = ci.connection_counts.get(conn_id, 0)
            have = counts.get((ci.pos, conn_id), 0)
            topic = topics.get(conn_id, f"connection {conn_id}")
            if want != have:
                return (
                    f"chunk-info record {i} says the chunk at byte {ci.pos} holds {want} messages of {topic}, "
                    f"the index data behind that chunk lists {have}"
                )
            t_first, t_last = first.get((ci.pos, conn_id), 0), last.get((ci.pos, conn_id), 0)
            if have and not ci.start_time <= t_first <= t_last < ci.end_time:
                return (
                    f"chunk-info record {i} says the chunk at byte {ci.pos} spans "
                    f"t={ci.start_time}..{ci.end_time - 1}, but the index data behind it lists messages of {topic} "
                    f"at t={t_first}..{t_last}"
                )
    return None


class Ros1ScannedSource(Source):
    """A ROS 1 bag read record by record with :mod:`ros1scan` (no usable index)."""

    def __init__(self, path: Path, keys: _KeyCounter, reason: str) -> None:
        self.path = path
        self.warnings = []
        self._file: BinaryIO = path.open("rb")
        try:
            self._scan = ros1scan.scan_bag(self._file, path)
        except BaseException:
            self._file.close()
            raise
        scan = self._scan
        self.conns = []
        self._key_of: dict[int, int] = {}
        for conn_id, sc in scan.connections.items():
            key = keys.take()
            self._key_of[conn_id] = key
            fmt = "msg" if sc.message_definition else "none"
            self.conns.append(
                Conn(
                    key, sc.topic, sc.msgtype, scan.counts.get(conn_id, 0), fmt, sc.message_definition, "ros1", conn_id
                )
            )
        self.message_count = scan.message_count
        self.start_ns = scan.start_ns if scan.message_count else None
        self.end_ns = scan.end_ns if scan.message_count else None
        self.warnings.append(self._describe(reason))
        if scan.index_fixes:
            self.warnings.append(
                f"{path}: {len(scan.index_fixes)} index data records declare a data length that does not match their "
                f"entry count (first at byte {scan.index_fixes[0]}); their length was taken from the entry count"
            )
        if scan.orphan_messages:
            self.warnings.append(
                f"{path}: {scan.orphan_messages} messages refer to connections that the bag never defines; "
                "they were skipped"
            )

    def _describe(self, reason: str) -> str:
        scan = self._scan
        total = len(scan.chunks) + (1 if scan.partial_chunk else 0)
        pct = 100.0 * scan.kept_bytes / scan.file_size if scan.file_size else 0.0
        if scan.message_count:
            span = f"from t={scan.start_ns} to t={scan.end_ns} ({(scan.end_ns - scan.start_ns) / 1e9:.3f} s)"
        else:
            span = "no time span"
        text = (
            f"recording {self.path} {reason}: kept {len(scan.chunks)} of {total} chunks "
            f"({pct:.1f}% of bytes, {scan.message_count} messages) {span}"
        )
        if scan.damaged_at is not None:
            text += f"; reading stopped at byte {scan.damaged_at} of {scan.file_size}: {scan.damage}"
        return text

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        if not conns:
            return
        wanted = [c.native for c in conns]
        try:
            for t_ns, conn_id, data in ros1scan.iter_scanned_messages(self._file, self._scan, wanted):
                yield t_ns, self._key_of[conn_id], data
        except ros1scan.BagDamaged as err:
            raise ReaderError(f"{self.path} changed or became unreadable while it was read: {err}") from err

    def close(self) -> None:
        self._file.close()


# --------------------------------------------------------------------------- ROS 2 sqlite3


def _rosbag2_error() -> type[Exception]:
    from rosbags.rosbag2 import ReaderError as Rosbag2ReaderError

    return Rosbag2ReaderError


class SqliteSource(Source):
    """A rosbag2 sqlite3 storage file, read with rosbags."""

    def __init__(self, path: Path, keys: _KeyCounter) -> None:
        # imported here: rosbags' rosbag2 package costs 30 ms to import, which a ROS 1 conversion has no use for
        from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

        self.path = path
        self.warnings = []
        reader = Sqlite3Reader(path)
        try:
            reader.open()
        except (_rosbag2_error(), apsw.Error, *LIBRARY_ERRORS) as err:
            raise ReaderError(
                f"{path} is not a readable ROS 2 sqlite3 bag ({err}); the file is truncated or corrupt"
            ) from err
        self._reader = reader
        self.conns = [
            Conn(
                keys.take(),
                c.topic,
                c.msgtype,
                c.msgcount,
                _FORMATS.get(c.msgdef.format, "none"),
                c.msgdef.data,
                getattr(c.ext, "serialization_format", "cdr"),
                c,
            )
            for c in reader.connections
        ]
        self.message_count = reader.metadata.message_count
        if self.message_count:
            self.start_ns = reader.metadata.start_time
            self.end_ns = reader.metadata.end_time - 1
        else:
            self.start_ns = self.end_ns = None

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        if not conns:
            return
        by_id = {c.native.id: c.key for c in conns}
        try:
            for conn, t_ns, data in self._reader.messages([c.native for c in conns]):
                yield t_ns, by_id[conn.id], data
        except (_rosbag2_error(), apsw.Error, *LIBRARY_ERRORS) as err:
            raise ReaderError(f"{self.path}: messages could not be read ({err}); the database is corrupt") from err

    def close(self) -> None:
        if self._reader.dbconn is not None:
            self._reader.close()


# --------------------------------------------------------------------------- MCAP


_MCAP_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_MCAP_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, length of the (log time, offset) pairs


def _iter_by_message_index(
    f: BinaryIO, chunk_indexes: Sequence[ChunkIndex], channels: set[int]
) -> Iterator[tuple[int, int, bytes]]:
    """``(log_time, channel_id, data)`` of ``channels``, each message read on its own at the offset its chunk's
    message index gives, in log-time order (recover=True).

    A message is kept only if its record lies before the next indexed one and carries the channel and log
    time the index says, so a damaged record length or a zeroed block costs the messages it covers, not the
    rest of the chunk as a sequential read would; a chunk or index that cannot be read at all is skipped.
    """
    heap: list[tuple[int, int, int, bytes]] = []
    seq = 0
    for ci in sorted(chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
        while heap and heap[0][0] < ci.message_start_time:  # no later chunk holds anything earlier
            t, _, cid, data = heapq.heappop(heap)
            yield t, cid, data
        if not channels & set(ci.message_index_offsets):
            continue
        records = _chunk_records(f, ci)
        entries = sorted(e for cid, at in ci.message_index_offsets.items() for e in _index_entries(f, cid, at))
        for k, (offset, log_time, cid) in enumerate(entries):
            if cid not in channels or records is None:
                continue
            end = entries[k + 1][0] if k + 1 < len(entries) else len(records)
            if offset + _MCAP_MESSAGE.size > end:
                continue
            op, length, channel, _seq, t, _pub = _MCAP_MESSAGE.unpack_from(records, offset)
            if op == 0x05 and channel == cid and t == log_time and _MCAP_MESSAGE.size - 9 <= length <= end - offset - 9:
                heapq.heappush(heap, (t, seq, cid, bytes(records[offset + _MCAP_MESSAGE.size : offset + 9 + length])))
                seq += 1
    while heap:
        t, _, cid, data = heapq.heappop(heap)
        yield t, cid, data


def _chunk_records(f: BinaryIO, ci: ChunkIndex) -> bytes | None:
    """The (decompressed) records of the chunk at ``ci``, or None when the chunk cannot be read."""
    try:
        f.seek(ci.chunk_start_offset + 1 + 8)
        chunk = Chunk.read(ReadDataStream(f))
        if chunk.compression == "lz4":
            return bytes(lz4.frame.decompress(chunk.data))
        if chunk.compression == "":
            return bytes(chunk.data)
    except _MCAP_ERRORS:
        return None
    return None  # zstd and others: not decompressed here


def _index_entries(f: BinaryIO, channel_id: int, at: int) -> list[tuple[int, int, int]]:
    """``(offset, log_time, channel_id)`` of a message index record; empty when it is damaged."""
    f.seek(at)
    head = f.read(_MCAP_INDEX_HEAD.size)
    if len(head) != _MCAP_INDEX_HEAD.size:
        return []
    op, _length, channel, nbytes = _MCAP_INDEX_HEAD.unpack(head)
    body = f.read(nbytes) if op == 0x07 and channel == channel_id and nbytes % 16 == 0 else b""
    if len(body) != nbytes or not body:
        return []
    pairs = struct.unpack(f"<{nbytes // 8}Q", body)
    return [(offset, log_time, channel_id) for log_time, offset in zip(pairs[0::2], pairs[1::2])]


def mcap_profile(path: Path) -> str:
    """The profile string of an MCAP file's header record (``ros1``, ``ros2`` or other)."""
    with path.open("rb") as f:
        data = f.read(8 + 1 + 8 + 4 + 256)
    if len(data) < 21 or data[8] != 0x01:
        return ""
    (plen,) = struct.unpack_from("<I", data, 17)
    return data[21 : 21 + plen].decode("utf-8", "replace")


class McapSource(Source):
    """An MCAP file (rosbag2 storage or plain) read with the mcap library.

    With a summary section, counts come from its statistics and messages are read in log
    time order through the chunk indexes. Without one (a file cut off while recording),
    the file is streamed once to count, and again to read, ordered by a window as wide
    as the largest time step backwards that the first pass saw.
    """

    def __init__(self, path: Path, keys: _KeyCounter, recover: bool = False) -> None:
        self.path = path
        self.warnings = []
        self._recover = recover
        self._file: BinaryIO = path.open("rb")
        try:
            self._open(keys)
        except BaseException:
            self._file.close()
            raise

    def _open(self, keys: _KeyCounter) -> None:
        summary = None
        try:
            summary = SeekingReader(self._file).get_summary()
        except _MCAP_ERRORS as err:
            self.warnings.append(
                f"{self.path}: the MCAP summary could not be read ({err}); the file was read by streaming instead"
            )
        self._streaming = summary is None or summary.statistics is None
        self._chunk_indexes = list(summary.chunk_indexes) if summary is not None else []
        self._lateness = 0
        self._stream_limit: int | None = None
        schemas: dict[int, Schema]
        channels: dict[int, Channel]
        if summary is None or summary.statistics is None:
            schemas, channels, counts, start, end = self._count_by_streaming()
        else:
            schemas, channels = summary.schemas, summary.channels
            stats = summary.statistics
            counts = dict(stats.channel_message_counts)
            start, end = stats.message_start_time, stats.message_end_time
        self.conns = []
        self._key_of: dict[int, int] = {}
        for cid, channel in sorted(channels.items()):
            conn = self._conn(keys, channel, schemas.get(channel.schema_id), counts.get(cid, 0))
            if conn is not None:
                self._key_of[cid] = conn.key
                self.conns.append(conn)
        self.message_count = sum(c.count for c in self.conns)
        self.start_ns = start if self.message_count else None
        self.end_ns = end if self.message_count else None

    def _conn(self, keys: _KeyCounter, channel: Channel, schema: Schema | None, count: int) -> Conn | None:
        encoding = MCAP_ENCODINGS.get(channel.message_encoding)
        if encoding is None:
            self.warnings.append(
                f"{self.path}: channel {channel.topic} uses message encoding {channel.message_encoding!r}; "
                "only ros1 and cdr are read, so it was skipped"
            )
            return None
        if schema is None:
            self.warnings.append(
                f"{self.path}: channel {channel.topic} has no schema (no message type); it was skipped"
            )
            return None
        fmt = _MCAP_SCHEMA_FORMATS.get(schema.encoding)
        if fmt is None:
            self.warnings.append(
                f"{self.path}: channel {channel.topic} has a schema in {schema.encoding!r}; it was skipped"
            )
            return None
        text = schema.data.decode("utf-8", "replace") if fmt != "none" else ""
        return Conn(
            keys.take(),
            channel.topic,
            ros1scan.normalize_msgtype(schema.name),
            count,
            fmt if text else "none",
            text,
            encoding,
            channel.id,
        )

    @staticmethod
    def _stream(f: BinaryIO) -> Iterator[object]:
        f.seek(0)
        return StreamReader(f, record_size_limit=1 << 31).records

    def _count_by_streaming(
        self,
    ) -> tuple[dict[int, Schema], dict[int, Channel], dict[int, int], int | None, int | None]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        counts: dict[int, int] = {}
        start = end = None
        running_max = -1
        total = 0
        complete = False
        try:
            for record in self._stream(self._file):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, McapMessage):
                    t_ns = record.log_time
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    total += 1
                    start = t_ns if start is None else min(start, t_ns)
                    end = t_ns if end is None else max(end, t_ns)
                    if t_ns < running_max:
                        self._lateness = max(self._lateness, running_max - t_ns)
                    else:
                        running_max = t_ns
            complete = True
        except _MCAP_ERRORS as err:
            self._stream_limit = total
            self.warnings.append(
                f"recording {self.path} was cut off or is corrupt ({type(err).__name__}: {err}): "
                f"read by streaming up to the last complete record, kept {total} messages"
                + (f" from t={start} to t={end}" if total else "")
            )
        if complete:
            self.warnings.append(f"{self.path} has no MCAP summary; it was read by streaming ({total} messages)")
        return schemas, channels, counts, start, end

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        if not conns:
            return
        wanted = {c.native: c.key for c in conns}
        if self._streaming:
            yield from self._iter_streaming(wanted)
            return
        topics = sorted({c.topic for c in conns})
        read = dict.fromkeys(wanted, 0)
        # Each iteration reads through its own handle, so several may run at once.
        with self.path.open("rb") as f:
            if self._recover and self._chunk_indexes:
                for t_ns, channel_id, data in _iter_by_message_index(f, self._chunk_indexes, set(wanted)):
                    read[channel_id] += 1
                    yield t_ns, wanted[channel_id], data
            else:
                try:
                    reader = SeekingReader(f, validate_crcs=True)
                    for _, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                        key = wanted.get(channel.id)
                        if key is not None:
                            read[channel.id] += 1
                            yield message.log_time, key, message.data
                except _MCAP_ERRORS as err:
                    raise ReaderError(
                        Message(
                            f"{self.path}: MCAP messages could not be read ({type(err).__name__}: {err}); "
                            "the file is corrupt",
                            *(() if self._recover else (", try ", RECOVER)),
                        )
                    ) from err
        self._check_counts([c for c in conns if read[c.native] != c.count], read)

    def _check_counts(self, wrong: list[Conn], read: dict[int, int]) -> None:
        """Messages read against the summary's counts: a difference is an error, or with ``recover`` a warning.

        Chunks without a CRC (rosbag2 and many writers leave it 0) let a damaged record length
        or a zeroed block cut a chunk short without the MCAP reader noticing.
        """
        if not wrong:
            return
        per_topic = ", ".join(f"{c.topic} {read[c.native]} of {c.count}" for c in wrong)
        expected = sum(c.count for c in self.conns if c.native in read)
        text = (
            f"{self.path}: the MCAP summary counts {expected} messages of the topics read, {sum(read.values())} "
            f"were read ({per_topic}): the file is damaged inside its chunks"
        )
        if not self._recover:
            raise ReaderError(Message(f"{text}; pass ", RECOVER, " to keep what could be read"))
        self.warnings.append(
            f"{text}; kept the messages whose records are intact (recover); without chunk CRCs, damage inside a "
            "message's data cannot be seen"
        )

    def _iter_streaming(self, wanted: dict[int, int]) -> Iterator[tuple[int, int, bytes]]:
        with self.path.open("rb") as f:
            yield from self._iter_stream_file(f, wanted)

    def _iter_stream_file(self, f: BinaryIO, wanted: dict[int, int]) -> Iterator[tuple[int, int, bytes]]:
        heap: list[tuple[int, int, int, bytes]] = []
        running_max = -1
        seen = 0
        try:
            for record in self._stream(f):
                if not isinstance(record, McapMessage):
                    continue
                if self._stream_limit is not None and seen >= self._stream_limit:
                    break
                seen += 1
                t_ns = record.log_time
                running_max = max(running_max, t_ns)
                key = wanted.get(record.channel_id)
                if key is not None:
                    heapq.heappush(heap, (t_ns, seen, key, record.data))
                while heap and heap[0][0] <= running_max - self._lateness:
                    t, _, k, data = heapq.heappop(heap)
                    yield t, k, data
        except _MCAP_ERRORS as err:
            if self._stream_limit is None:
                raise ReaderError(
                    f"{self.path}: MCAP stream could not be read ({err}); the file changed or is corrupt"
                ) from err
        while heap:
            t, _, k, data = heapq.heappop(heap)
            yield t, k, data

    def close(self) -> None:
        self._file.close()
