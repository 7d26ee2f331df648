"""TFRecord files and ``tf.train.Example`` records, without TensorFlow.

A TFRecord file is a sequence of records, each framed as::

    uint64 length | uint32 masked_crc32c(length) | bytes data[length] | uint32 masked_crc32c(data)

(little-endian; the mask is ``((crc >> 15 | crc << 17) + 0xa282ead8) mod 2**32``). Both checksums are
checked on every record read. :func:`iter_records` streams a file; :func:`locate` walks only the
length fields to find record ``n`` (one seek per record, no data read).

:func:`parse_example` decodes a ``tf.train.Example`` from the protobuf wire format directly::

    Example  { Features features = 1 }
    Features { map<string, Feature> feature = 1 }      # map entries: key = 1, value = 2
    Feature  { oneof { BytesList bytes_list = 1; FloatList float_list = 2; Int64List int64_list = 3 } }

Float lists become float32 arrays without copying (packed or not), int64 lists int64 arrays, byte
lists lists of ``memoryview`` slices of the record.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import google_crc32c
import numpy as np

from huron_data.errors import ReaderError

_LENGTH = struct.Struct("<QI")  # length, masked crc of the length
_CRC = struct.Struct("<I")
_MASK_DELTA = 0xA282EAD8
MAX_RECORD_BYTES = 1 << 34  # a larger length field is corruption, not data


def masked_crc32c(data: bytes | memoryview) -> int:
    """The CRC32C of ``data``, masked as TFRecord stores it."""
    crc = google_crc32c.value(bytes(data) if isinstance(data, memoryview) else data)
    return (((crc >> 15) | (crc << 17)) + _MASK_DELTA) & 0xFFFFFFFF


class TFRecordError(ReaderError):
    """A TFRecord file is cut off or corrupt; the message names the file, the record and the byte."""


@dataclass(frozen=True, slots=True)
class RecordSpan:
    """Where record ``index`` of a file lies: its data starts at ``offset`` and is ``length`` bytes long."""

    index: int
    offset: int
    length: int


def _read_header(f: BinaryIO, path: Path, index: int, pos: int, size: int) -> int | None:
    """The data length of the record starting at ``pos``; None at the clean end of the file."""
    head = f.read(_LENGTH.size)
    if not head:
        return None
    if len(head) < _LENGTH.size:
        raise TFRecordError(
            f"{path}: cut off inside the header of record {index} at byte {pos} (file is {size} bytes); "
            "the records before it are intact: download the shard again"
        )
    length, crc = _LENGTH.unpack(head)
    if masked_crc32c(head[:8]) != crc:
        raise TFRecordError(
            f"{path}: record {index} at byte {pos} has a corrupt length field (CRC mismatch), so it and every "
            "later record of this file cannot be located; download the shard again"
        )
    if length > MAX_RECORD_BYTES or pos + _LENGTH.size + length + _CRC.size > size:
        raise TFRecordError(
            f"{path}: record {index} at byte {pos} declares {length} bytes but the file ends at byte {size} "
            "(cut off); the records before it are intact: download the shard again"
        )
    return int(length)


def _check_data(path: Path, index: int, pos: int, data: bytes, crc_bytes: bytes) -> None:
    if len(crc_bytes) < _CRC.size or masked_crc32c(data) != _CRC.unpack(crc_bytes)[0]:
        raise TFRecordError(
            f"{path}: record {index} at byte {pos} is corrupt (data CRC mismatch, {len(data)} bytes); "
            "download the shard again"
        )


def iter_records(path: Path) -> Iterator[tuple[RecordSpan, bytes]]:
    """Every record of a TFRecord file in order, both CRCs checked; a bad record raises :class:`TFRecordError`."""
    path = Path(path)
    try:
        f = path.open("rb", buffering=1 << 20)
    except OSError as err:
        raise TFRecordError(f"{path} could not be read ({err.strerror}); check the path and its permissions") from err
    with f:
        size = f.seek(0, 2)
        f.seek(0)
        pos, index = 0, 0
        while True:
            length = _read_header(f, path, index, pos, size)
            if length is None:
                return
            data = f.read(length)
            _check_data(path, index, pos, data, f.read(_CRC.size))
            yield RecordSpan(index, pos + _LENGTH.size, length), data
            pos += _LENGTH.size + length + _CRC.size
            index += 1


@dataclass(frozen=True, slots=True)
class Census:
    """What walking a file's length fields found: ``records`` intact headers from the start, then either the
    clean end of the file (``damage`` None) or the first header that is cut off or corrupt (at byte ``stop``)."""

    records: int
    size: int
    stop: int
    damage: TFRecordError | None


def _open(path: Path) -> BinaryIO:
    try:
        return path.open("rb")
    except OSError as err:
        raise TFRecordError(f"{path} could not be read ({err.strerror}); check the path and its permissions") from err


def _headers(f: BinaryIO, path: Path) -> Iterator[tuple[int, int, int]]:
    """(index, position, data length) of each record of the open file ``f``, walking the length fields (each
    length CRC checked, no data read); a damaged length field raises :class:`TFRecordError`."""
    size = f.seek(0, 2)
    pos, i = 0, 0
    while True:
        f.seek(pos)
        length = _read_header(f, path, i, pos, size)
        if length is None:
            return
        yield i, pos, length
        pos += _LENGTH.size + length + _CRC.size
        i += 1


def census(path: Path) -> Census:
    """Count the records of a TFRecord file by walking its length fields (each length CRC checked, no data read).

    It never raises for a damaged file: it says where the intact records end and why."""
    path = Path(path)
    count, end = 0, 0
    with _open(path) as f:
        size = f.seek(0, 2)
        try:
            for i, pos, length in _headers(f, path):
                count, end = i + 1, pos + _LENGTH.size + length + _CRC.size
        except TFRecordError as err:
            return Census(count, size, end, err)
    return Census(count, size, end, None)


def locate(path: Path, index: int) -> RecordSpan:
    """Find record ``index`` by walking the length fields (each length CRC is checked; no data is read)."""
    path = Path(path)
    count = 0
    with _open(path) as f:
        for i, pos, length in _headers(f, path):
            if i == index:
                return RecordSpan(index, pos + _LENGTH.size, length)
            count = i + 1
    raise TFRecordError(f"{path} holds {count} records, so it has no record {index}; the dataset is incomplete")


def read_record(path: Path, span: RecordSpan) -> bytes:
    """The data of a located record, its CRC checked."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            f.seek(span.offset)
            data = f.read(span.length)
            crc = f.read(_CRC.size)
    except OSError as err:
        raise TFRecordError(f"{path} could not be read ({err.strerror})") from err
    if len(data) < span.length:
        raise TFRecordError(f"{path}: record {span.index} at byte {span.offset} is cut off; download the shard again")
    _check_data(path, span.index, span.offset - _LENGTH.size, data, crc)
    return data


# --------------------------------------------------------------------------- tf.train.Example

Value = np.ndarray | list[memoryview]


class ExampleError(ReaderError):
    """A record is not a well-formed ``tf.train.Example``."""


def _varint(buf: memoryview, pos: int, end: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= end:
            raise ExampleError("varint runs past the end of its field")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            if result >> 64:
                raise ExampleError("varint larger than 64 bits")
            return result, pos
        shift += 7
        if shift > 63:
            raise ExampleError("varint longer than 10 bytes")


def _fields(buf: memoryview, pos: int, end: int) -> Iterator[tuple[int, int, int, int]]:
    """(field number, wire type, start, stop) of each field in buf[pos:end]; varints give (value, -1)."""
    while pos < end:
        key, pos = _varint(buf, pos, end)
        number, wire = key >> 3, key & 7
        if wire == 2:
            n, pos = _varint(buf, pos, end)
            if pos + n > end:
                raise ExampleError(f"field {number} of {n} bytes runs past the end of its message")
            yield number, wire, pos, pos + n
            pos += n
        elif wire == 0:
            value, pos = _varint(buf, pos, end)
            yield number, wire, value, -1
        elif wire in (5, 1):
            width = 4 if wire == 5 else 8
            if pos + width > end:
                raise ExampleError(f"fixed-size field {number} runs past the end of its message")
            yield number, wire, pos, pos + width
            pos += width
        else:
            raise ExampleError(f"field {number} has wire type {wire}, which tf.train.Example does not use")


def _signed(values: list[int]) -> np.ndarray:
    return np.array(values, dtype=np.uint64).view(np.int64)


def _packed_varints(buf: memoryview, start: int, stop: int) -> list[int]:
    data = bytes(buf[start:stop])
    if data and data[-1] & 0x80:
        raise ExampleError("packed int64 list ends inside a varint")
    if all(b < 0x80 for b in data):  # every value < 128 (flags, small counts): one byte each
        return list(data)
    out, pos = [], 0
    view = memoryview(data)
    while pos < len(data):
        v, pos = _varint(view, pos, len(data))
        out.append(v)
    return out


_LISTS = {1: "bytes_list", 2: "float_list", 3: "int64_list"}
_LIST_WIRES = {1: (2,), 2: (2, 5), 3: (2, 0)}  # the wire types each list's values may be written with


def _feature(buf: memoryview, start: int, stop: int) -> Value:
    """One ``Feature``. A wire type a field of ``tf.train.Example`` is never written with is an
    :class:`ExampleError` (a damaged record), not values read from the wrong bytes."""
    for number, wire, a, b in _fields(buf, start, stop):
        if number not in _LISTS:
            continue  # an unknown field: skipped, as protobuf does
        if wire != 2:
            raise ExampleError(f"Feature.{_LISTS[number]} has wire type {wire}, not a message")
        values = [(s, e) for n, w, s, e in _fields(buf, a, b) if _check_value(number, n, w)]
        if number == 1:  # BytesList
            return [buf[s:e] for s, e in values]
        if number == 2:  # FloatList: packed (wire 2) or one fixed32 per value (wire 5)
            if any((e - s) % 4 for s, e in values):
                raise ExampleError("a packed float list is not a whole number of 4-byte floats")
            parts = [np.frombuffer(buf[s:e], dtype="<f4") for s, e in values]
            if not parts:
                return np.zeros(0, dtype=np.float32)
            return parts[0] if len(parts) == 1 else np.concatenate(parts)
        ints: list[int] = []
        for s, e in values:
            if e == -1:  # one varint: (value, -1)
                ints.append(s)
            else:
                ints.extend(_packed_varints(buf, s, e))
        return _signed(ints)
    return np.zeros(0, dtype=np.float32)  # a Feature with no kind set: an empty list


def _check_value(kind: int, number: int, wire: int) -> bool:
    """Whether a field of a value list holds values (field 1 with its list's wire types); other fields are skipped."""
    if number != 1:
        return False
    if wire not in _LIST_WIRES[kind]:
        raise ExampleError(f"{_LISTS[kind]} holds a value of wire type {wire}")
    return True


def parse_example(data: bytes | memoryview) -> dict[str, Value]:
    """The features of a serialized ``tf.train.Example``: name -> float32 / int64 array, or list of bytes views."""
    buf = memoryview(data)
    out: dict[str, Value] = {}
    for number, wire, a, b in _fields(buf, 0, len(buf)):
        if number != 1:
            continue
        _message(wire, "Example.features")
        for n, w, s, e in _fields(buf, a, b):
            if n != 1:
                continue
            _message(w, "Features.feature")
            key: str | None = None
            value: Value | None = None
            for fn, fw, fs, fe in _fields(buf, s, e):
                if fn == 1:
                    _message(fw, "a feature's name")
                    key = bytes(buf[fs:fe]).decode("utf-8", errors="replace")
                elif fn == 2:
                    _message(fw, "a feature's value")
                    value = _feature(buf, fs, fe)
            if key is None:
                raise ExampleError("a feature has no name")
            out[key] = value if value is not None else np.zeros(0, dtype=np.float32)
    return out


def _message(wire: int, what: str) -> None:
    if wire != 2:
        raise ExampleError(f"{what} has wire type {wire}, not length-delimited")


__all__ = [
    "Census",
    "ExampleError",
    "RecordSpan",
    "TFRecordError",
    "census",
    "iter_records",
    "locate",
    "masked_crc32c",
    "parse_example",
    "read_record",
]
