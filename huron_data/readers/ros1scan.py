"""A sequential scanner for ROS 1 bag (v2.0) records, used to recover bags whose index is missing or unusable.

A bag is ``#ROSBAG V2.0\\n`` followed by records. A record is ``header_len(u32) header
data_len(u32) data``; the header is a run of ``field_len(u32) name=value`` fields and its
``op`` field gives the record type. Message data and connection records live inside chunk
records (compressed with none, lz4 or bz2); index data, connection and chunk-info records
after the last chunk form the index that ``rosbag`` writes when it closes a bag.

:func:`scan_bag` reads the records from the start up to the last complete chunk, the way
``rosbag reindex`` does, and returns what it found; :func:`iter_scanned_messages` reads
the chunks again and yields their messages in non-decreasing time.
"""

from __future__ import annotations

import bz2
import heapq
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame

from huron_data.errors import ReaderError

ROS1_MAGIC = b"#ROSBAG V2.0\n"

OP_MSG_DATA = 0x02
OP_BAG_HEADER = 0x03
OP_INDEX_DATA = 0x04
OP_CHUNK = 0x05
OP_CHUNK_INFO = 0x06
OP_CONNECTION = 0x07

# Record lengths beyond this are taken as corruption rather than allocated.
MAX_RECORD_BYTES = 1 << 31

_U32 = struct.Struct("<I")


class BagDamaged(ReaderError):
    """A record could not be read: the bag ends here or its bytes are corrupt."""


@dataclass(slots=True, frozen=True)
class BagHeader:
    index_pos: int
    conn_count: int
    chunk_count: int
    end_offset: int  # file offset just after the bag header record


@dataclass(slots=True, frozen=True)
class ScannedConnection:
    conn_id: int
    topic: str
    msgtype: str  # ROS 2 style, ``pkg/msg/Type``
    md5sum: str
    message_definition: str


@dataclass(slots=True, frozen=True)
class ScannedChunk:
    offset: int  # file offset of the chunk record
    data_offset: int
    data_size: int
    compression: str
    uncompressed_size: int
    message_count: int


@dataclass(slots=True)
class ScanResult:
    path: Path
    file_size: int
    header: BagHeader
    connections: dict[int, ScannedConnection] = field(default_factory=dict)
    chunks: list[ScannedChunk] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    kept_bytes: int = 0  # offset just after the last complete chunk (or index record) read
    damaged_at: int | None = None  # offset of the record that could not be read, if any
    damage: str = ""  # why that record could not be read
    partial_chunk: bool = False  # the record that could not be read was a chunk
    has_index: bool = False  # index records (chunk info) were found after the chunks
    max_lateness_ns: int = 0  # how far back in time a message reaches behind an earlier one
    orphan_messages: int = 0  # messages whose connection record was never seen
    index_fixes: list[int] = field(default_factory=list)  # index records whose declared length was wrong


def normalize_msgtype(name: str) -> str:
    """``pkg/Type`` (ROS 1) to ``pkg/msg/Type``; names that already have a middle part are kept."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def parse_header(buf: bytes | memoryview, where: str) -> dict[str, bytes]:
    """The ``name=value`` fields of one record header."""
    fields: dict[str, bytes] = {}
    pos = 0
    size = len(buf)
    while pos < size:
        if pos + 4 > size:
            raise BagDamaged(f"{where}: header field length is cut off")
        (flen,) = _U32.unpack_from(buf, pos)
        pos += 4
        if flen > size - pos:
            raise BagDamaged(f"{where}: header field of {flen} bytes runs past its header")
        raw = bytes(buf[pos : pos + flen])
        pos += flen
        name, sep, value = raw.partition(b"=")
        if not sep:
            raise BagDamaged(f"{where}: header field without '='")
        fields[name.decode("latin-1")] = value
    return fields


def field_u32(fields: dict[str, bytes], name: str, where: str) -> int:
    value = fields.get(name)
    if value is None or len(value) != 4:
        raise BagDamaged(f"{where}: header field {name!r} is missing or not 4 bytes")
    return _U32.unpack(value)[0]


def field_u64(fields: dict[str, bytes], name: str, where: str) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise BagDamaged(f"{where}: header field {name!r} is missing or not 8 bytes")
    return struct.unpack("<Q", value)[0]


def field_time(fields: dict[str, bytes], name: str, where: str) -> int:
    value = fields.get(name)
    if value is None or len(value) != 8:
        raise BagDamaged(f"{where}: header field {name!r} is missing or not 8 bytes")
    sec, nsec = struct.unpack("<II", value)
    return sec * 1_000_000_000 + nsec


def field_op(fields: dict[str, bytes], where: str) -> int:
    value = fields.get("op")
    if value is None or len(value) != 1:
        raise BagDamaged(f"{where}: record has no 1-byte 'op' field")
    return value[0]


def _read_exact(f: BinaryIO, size: int, where: str) -> bytes:
    data = f.read(size)
    if len(data) != size:
        raise BagDamaged(f"{where}: expected {size} bytes, the file has only {len(data)}")
    return data


def _read_record(
    f: BinaryIO, file_size: int, *, read_data: bool = True
) -> tuple[dict[str, bytes], int, int, bytes | None]:
    """One record at the current position: header fields, data offset, data size, data (or None)."""
    start = f.tell()
    where = f"record at byte {start}"
    (hlen,) = _U32.unpack(_read_exact(f, 4, where))
    if hlen > min(MAX_RECORD_BYTES, file_size - start - 4):
        raise BagDamaged(f"{where}: header length {hlen} runs past the end of the file")
    fields = parse_header(_read_exact(f, hlen, where), where)
    (dlen,) = _U32.unpack(_read_exact(f, 4, where))
    data_offset = f.tell()
    if dlen > file_size - data_offset:
        raise BagDamaged(f"{where}: data length {dlen} runs past the end of the file")
    if read_data:
        return fields, data_offset, dlen, _read_exact(f, dlen, where)
    f.seek(dlen, 1)
    return fields, data_offset, dlen, None


def read_bag_header(f: BinaryIO, path: Path, file_size: int) -> BagHeader:
    """The bag header record; raises ReaderError if the file is not a ROS 1 v2.0 bag or ends inside it."""
    f.seek(0)
    magic = f.read(len(ROS1_MAGIC))
    if magic != ROS1_MAGIC:
        raise ReaderError(f"{path} does not start with '#ROSBAG V2.0': only ROS 1 bags of format 2.0 are supported")
    try:
        fields, _, _, _ = _read_record(f, file_size, read_data=False)
        where = f"{path}: bag header"
        if field_op(fields, where) != OP_BAG_HEADER:
            raise BagDamaged(f"{where}: first record is not a bag header")
        header = BagHeader(
            index_pos=field_u64(fields, "index_pos", where),
            conn_count=field_u32(fields, "conn_count", where),
            chunk_count=field_u32(fields, "chunk_count", where),
            end_offset=f.tell(),
        )
    except BagDamaged as err:
        raise ReaderError(
            f"{path} is a ROS 1 bag whose header record is cut off or corrupt ({err}); nothing can be recovered from it"
        ) from err
    if fields.get("encryptor"):
        raise ReaderError(f"{path} is an encrypted ROS 1 bag ({fields['encryptor']!r}); decrypt it with rosbag first")
    return header


def decompress_chunk(compression: str, data: bytes, uncompressed_size: int, where: str) -> bytes:
    try:
        if compression == "none":
            raw = data
        elif compression == "lz4":
            raw = lz4.frame.decompress(data)
        elif compression == "bz2":
            raw = bz2.decompress(data)
        else:
            raise BagDamaged(f"{where}: chunk compression {compression!r} is not one of none, lz4, bz2")
    except (RuntimeError, OSError, ValueError, EOFError) as err:
        raise BagDamaged(f"{where}: {compression} chunk does not decompress ({err})") from err
    if len(raw) != uncompressed_size:
        raise BagDamaged(f"{where}: chunk decompressed to {len(raw)} bytes, its header says {uncompressed_size}")
    return raw


def iter_chunk_records(raw: bytes, where: str) -> Iterator[tuple[dict[str, bytes], memoryview]]:
    """Header fields and data of each record inside a decompressed chunk."""
    view = memoryview(raw)
    pos = 0
    while pos < len(view):
        fields, data, pos = record_at(view, pos, where)
        yield fields, data


def record_at(view: memoryview, pos: int, where: str) -> tuple[dict[str, bytes], memoryview, int]:
    """The record of a decompressed chunk that starts at ``pos``: its header fields, its data (a view, not a
    copy) and where the next record starts."""
    size = len(view)
    if pos + 4 > size:
        raise BagDamaged(f"{where}: record length cut off inside the chunk")
    (hlen,) = _U32.unpack_from(view, pos)
    pos += 4
    if hlen + 4 > size - pos:
        raise BagDamaged(f"{where}: record header runs past the end of the chunk")
    fields = parse_header(view[pos : pos + hlen], where)
    pos += hlen
    (dlen,) = _U32.unpack_from(view, pos)
    pos += 4
    if dlen > size - pos:
        raise BagDamaged(f"{where}: record data runs past the end of the chunk")
    return fields, view[pos : pos + dlen], pos + dlen


def _connection(fields: dict[str, bytes], data: bytes | memoryview, where: str) -> ScannedConnection:
    conn_id = field_u32(fields, "conn", where)
    topic = fields.get("topic", b"").decode("utf-8", "replace")
    inner = parse_header(data, where)
    msgtype = inner.get("type", b"").decode("utf-8", "replace")
    if not msgtype:
        raise BagDamaged(f"{where}: connection {conn_id} ({topic}) has no message type")
    return ScannedConnection(
        conn_id=conn_id,
        topic=topic or inner.get("topic", b"").decode("utf-8", "replace"),
        msgtype=normalize_msgtype(msgtype),
        md5sum=inner.get("md5sum", b"").decode("ascii", "replace"),
        message_definition=inner.get("message_definition", b"").decode("utf-8", "replace"),
    )


def scan_bag(f: BinaryIO, path: Path) -> ScanResult:
    """Read every record from the start of the bag up to the first one that is cut off or corrupt.

    Connection and message records are collected from complete chunks only; reading stops at
    the first damaged record, so a bag killed mid-chunk keeps everything before that chunk.
    """
    f.seek(0, 2)
    file_size = f.tell()
    header = read_bag_header(f, path, file_size)
    result = ScanResult(path=path, file_size=file_size, header=header, kept_bytes=header.end_offset)
    running_max = -1
    start_ns = None
    end_ns = 0
    offset = header.end_offset
    in_index = False
    f.seek(offset)
    while offset < file_size:
        op = None
        try:
            fields, data_offset, dlen, data = _read_record(f, file_size, read_data=False)
            where = f"{path}: record at byte {offset}"
            op = field_op(fields, where)
            if op == OP_CHUNK:
                compression = fields.get("compression", b"").decode("ascii", "replace")
                uncompressed = field_u32(fields, "size", where)
                f.seek(data_offset)
                raw = decompress_chunk(compression, _read_exact(f, dlen, where), uncompressed, where)
                found: list[ScannedConnection] = []
                messages: list[tuple[int, int]] = []
                for rec_fields, rec_data in iter_chunk_records(raw, where):
                    rec_op = field_op(rec_fields, where)
                    if rec_op == OP_CONNECTION:
                        found.append(_connection(rec_fields, rec_data, where))
                    elif rec_op == OP_MSG_DATA:
                        messages.append((field_u32(rec_fields, "conn", where), field_time(rec_fields, "time", where)))
                # The chunk is complete: commit what it holds.
                for conn in found:
                    result.connections.setdefault(conn.conn_id, conn)
                kept = 0
                for conn_id, t_ns in messages:
                    if conn_id not in result.connections:
                        result.orphan_messages += 1
                        continue
                    kept += 1
                    result.counts[conn_id] = result.counts.get(conn_id, 0) + 1
                    if t_ns < running_max:
                        result.max_lateness_ns = max(result.max_lateness_ns, running_max - t_ns)
                    else:
                        running_max = t_ns
                    start_ns = t_ns if start_ns is None else min(start_ns, t_ns)
                    end_ns = max(end_ns, t_ns)
                result.message_count += kept
                result.chunks.append(ScannedChunk(offset, data_offset, dlen, compression, uncompressed, kept))
            elif op == OP_CONNECTION:
                in_index = True
                f.seek(data_offset)
                conn = _connection(fields, _read_exact(f, dlen, where), where)
                result.connections.setdefault(conn.conn_id, conn)
            elif op == OP_CHUNK_INFO:
                result.has_index = in_index = True
            elif op == OP_INDEX_DATA and fields.get("ver") == b"\x01\x00\x00\x00":
                expected = 12 * field_u32(fields, "count", where)
                if expected != dlen:
                    # Some old writers put a wrong data length on index records; the entries are 12 bytes each.
                    result.index_fixes.append(offset)
                    dlen = expected
            f.seek(data_offset + dlen)
            offset = data_offset + dlen
            result.kept_bytes = offset
        except BagDamaged as err:
            result.damaged_at = offset
            result.damage = str(err)
            # A record whose header is unreadable is taken for a chunk unless the index region has begun.
            result.partial_chunk = op == OP_CHUNK or (op is None and not in_index)
            break
    result.start_ns = start_ns if start_ns is not None else 0
    result.end_ns = end_ns
    return result


def iter_scanned_messages(
    f: BinaryIO, scan: ScanResult, conn_ids: Iterable[int] | None = None
) -> Iterator[tuple[int, int, bytes]]:
    """``(t_ns, conn_id, rawdata)`` of the scanned chunks' messages, in non-decreasing time.

    Messages are read in file order and released through a heap once no later message can
    be earlier: the scan measured how far any message lies behind the latest time seen
    before it (``max_lateness_ns``), so a message is safe once the running maximum exceeds
    it by that much. Memory is bounded by the messages inside that window (zero for a bag
    whose records are in time order), not by the bag size.
    """
    wanted = set(scan.connections) if conn_ids is None else set(conn_ids)
    lateness = scan.max_lateness_ns
    heap: list[tuple[int, int, int, bytes]] = []
    seq = 0
    running_max = -1
    for chunk in scan.chunks:
        where = f"{scan.path}: chunk at byte {chunk.offset}"
        f.seek(chunk.data_offset)
        raw = decompress_chunk(
            chunk.compression, _read_exact(f, chunk.data_size, where), chunk.uncompressed_size, where
        )
        for fields, data in iter_chunk_records(raw, where):
            if field_op(fields, where) != OP_MSG_DATA:
                continue
            conn_id = field_u32(fields, "conn", where)
            if conn_id not in scan.connections:
                continue
            t_ns = field_time(fields, "time", where)
            running_max = max(running_max, t_ns)
            if conn_id in wanted:
                heapq.heappush(heap, (t_ns, seq, conn_id, bytes(data)))
                seq += 1
            while heap and heap[0][0] <= running_max - lateness:
                t, _, cid, payload = heapq.heappop(heap)
                yield t, cid, payload
    while heap:
        t, _, cid, payload = heapq.heappop(heap)
        yield t, cid, payload
