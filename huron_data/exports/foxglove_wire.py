"""Protobuf wire encoding of many messages at once, column by column, with NumPy.

The Foxglove export writes tens of thousands of small protobuf messages per episode (transforms, scans, scene
entities); building each as an object and serializing it costs far more than writing its bytes. Here ``n``
messages of one layout are :class:`Rows`: column blocks side by side, each an ``[n, w]`` byte matrix with a mask of
the bytes that are there (or a :class:`Slices` block cut from an encoded buffer). A field is a block, encoded for
all rows in a few NumPy operations; a message is its fields side by side (:func:`cat`), a sub-message its key and
length in front of its fields (:func:`message`). A field the wire leaves out (proto3 omits a zero or an empty
string) or a value shorter than its columns (a varint, a string) leaves its columns unmasked, and
:meth:`Rows.pack` squeezes every row to its encoding with one boolean index. A field whose value is the same in
every row is plain ``bytes``, encoded once (a :data:`Part` is either).

The bytes are the ones the Foxglove SDK's encoder (prost) writes for the same values: fields in field-number
order, scalars equal to zero left out (``-0.0`` too, as ``-0.0 == 0``), sub-messages always written (an empty one
as its key and a zero length), repeated doubles packed. Nothing here knows a schema: the field numbers are the
caller's (:mod:`huron_data.exports.foxglove_messages`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from itertools import chain
from typing import TypeAlias, overload

import numpy as np

VARINT, FIXED64, LENGTH_DELIMITED = 0, 1, 2
_F8 = np.dtype("<f8")
_DOUBLE = struct.Struct("<d")
# the smallest value of each varint size past one byte: 2**7, 2**14, ..., 2**63
_VARINT_SIZES = np.array([1 << (7 * k) for k in range(1, 10)], np.uint64)


def varint_bytes(value: int) -> bytes:
    """One unsigned varint (a key, a length)."""
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def key(field: int, wire_type: int) -> bytes:
    """The key of field number ``field`` with ``wire_type``."""
    return varint_bytes(field << 3 | wire_type)


def bytes_field(field: int, data: bytes) -> bytes:
    """One length-delimited field (a string, bytes, a whole sub-message); left out when empty, as proto3 does."""
    return key(field, LENGTH_DELIMITED) + varint_bytes(len(data)) + data if data else b""


def double_field(field: int, value: float) -> bytes:
    """One double field; left out when zero."""
    return key(field, FIXED64) + _DOUBLE.pack(value) if value != 0 else b""


def varint_field(field: int, value: int) -> bytes:
    """One integer, enum or bool field; left out when zero."""
    return key(field, VARINT) + varint_bytes(int(value) & 0xFFFF_FFFF_FFFF_FFFF) if value else b""


class Slices:
    """A column block of ``n`` rows cut from one buffer: row ``i`` is ``buffer[starts[i]:stops[i]]`` (entries of a
    repeated field encoded once, taken as runs: :meth:`Packed.runs`)."""

    __slots__ = ("buffer", "starts", "stops")

    def __init__(self, buffer: bytes, starts: np.ndarray, stops: np.ndarray):
        self.buffer = buffer
        self.starts = starts  # int64 [n]
        self.stops = stops  # int64 [n]

    def tolist(self) -> list[bytes]:
        """Each row's bytes."""
        buf = self.buffer
        return [buf[a:b] for a, b in zip(self.starts.tolist(), self.stops.tolist())]


Cells: TypeAlias = tuple[np.ndarray, np.ndarray | None]
"""A column block: bytes ``[n, w]`` and which of them are there (``bool [n, w]``; None: all)."""


class Rows:
    """The encodings of ``n`` messages (or of fields of ``n`` messages) of one layout, as column blocks side by
    side; ``lengths[i]`` is row ``i``'s encoded length in all of them. In :data:`Cells` the columns are fixed per
    field, and what a row does not use of them (a left-out field, a short varint or string) is unkept; a
    :class:`Slices` block takes each row's bytes from a buffer.

    Joining fields and wrapping a sub-message only chain blocks, and :meth:`pack` copies each byte once: a copy
    per level of nesting would cost more than the encoding. The lengths are carried along for the same reason (a
    sub-message's length is its fields' lengths), not summed from the masks."""

    __slots__ = ("blocks", "lengths")

    def __init__(self, blocks: list[Cells | Slices], lengths: np.ndarray):
        self.blocks = blocks  # in column order
        self.lengths = lengths  # int64 [n]

    def __len__(self) -> int:
        return len(self.lengths)

    def take(self, index: np.ndarray) -> Rows:
        """Rows ``index`` (a per-track field given to each of the track's entities)."""
        blocks: list[Cells | Slices] = [
            Slices(b.buffer, b.starts[index], b.stops[index])
            if isinstance(b, Slices)
            else (b[0][index], None if b[1] is None else b[1][index])
            for b in self.blocks
        ]
        return Rows(blocks, self.lengths[index])

    def only(self, present: np.ndarray) -> Rows:
        """These rows where ``present``, left out elsewhere (an optional sub-message)."""
        mask = np.asarray(present, bool)
        blocks: list[Cells | Slices] = []
        for b in self.blocks:
            if isinstance(b, Slices):
                blocks.append(Slices(b.buffer, b.starts, np.where(mask, b.stops, b.starts)))
            else:
                data, keep = b
                blocks.append(
                    (data, np.broadcast_to(mask[:, None], data.shape) if keep is None else keep & mask[:, None])
                )
        return Rows(blocks, np.where(mask, self.lengths, 0))

    def pack(self) -> Packed:
        """The rows squeezed to their encodings, one after the other in one buffer."""
        offsets = np.zeros(len(self) + 1, np.int64)
        np.cumsum(self.lengths, out=offsets[1:])
        cells_only = [b for b in self.blocks if isinstance(b, tuple)]
        if len(cells_only) == len(self.blocks):
            return Packed(_compact(cells_only)[0].tobytes(), offsets)
        columns: list[list[bytes]] = []  # per run of cells, and per slices block: each row's bytes
        run: list[Cells] = []
        for b in [*self.blocks, None]:
            if isinstance(b, tuple):
                run.append(b)
                continue
            if run:
                cells, kept = _compact(run)
                ends = np.cumsum(kept).tolist()
                buffer = cells.tobytes()
                columns.append([buffer[a:z] for a, z in zip([0, *ends[:-1]], ends)])
                run = []
            if b is not None:
                columns.append(b.tolist())
        return Packed(b"".join(chain.from_iterable(zip(*columns))), offsets)


def _compact(blocks: Sequence[Cells]) -> tuple[np.ndarray, np.ndarray]:
    """The kept bytes of ``blocks``, row by row (uint8, flat), and how many of each row's."""
    data = np.concatenate([d for d, _ in blocks], axis=1)
    keep = np.ones(data.shape, bool)  # most blocks keep all their bytes: only the others are written
    at = 0
    for d, k in blocks:
        if k is not None:
            keep[:, at : at + d.shape[1]] = k
        at += d.shape[1]
    return data.reshape(-1)[keep.reshape(-1)], keep.sum(axis=1, dtype=np.int64)


Part: TypeAlias = Rows | bytes
"""A field (or fields) of ``n`` messages: :class:`Rows`, or ``bytes`` when it is the same in all of them."""


class Packed:
    """``n`` encoded messages in one buffer: message ``i`` is ``buffer[offsets[i]:offsets[i + 1]]``. Consecutive
    messages that are entries of one repeated field are one slice (:meth:`spans`)."""

    __slots__ = ("buffer", "offsets")

    def __init__(self, buffer: bytes, offsets: np.ndarray):
        self.buffer = buffer
        self.offsets = offsets  # int64 [n + 1]

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def tolist(self) -> list[bytes]:
        """Each message as its own ``bytes``."""
        buf, offsets = self.buffer, self.offsets.tolist()
        return [buf[a:b] for a, b in zip(offsets[:-1], offsets[1:])]

    def spans(self, starts: np.ndarray, stops: np.ndarray) -> list[bytes]:
        """Messages ``starts[i]`` to ``stops[i] - 1`` joined, for each ``i``."""
        buf = self.buffer
        return [buf[a:b] for a, b in zip(self.offsets[starts].tolist(), self.offsets[stops].tolist())]

    def runs(self, starts: np.ndarray, stops: np.ndarray) -> Rows:
        """A repeated field whose entries are these messages: row ``i`` holds messages ``starts[i]`` to
        ``stops[i] - 1``, cut from the buffer, not copied until packed."""
        a, b = self.offsets[starts], self.offsets[stops]
        return Rows([Slices(self.buffer, a, b)], b - a)

    def head(self, count: int) -> memoryview:
        """The first ``count`` messages joined, without a copy."""
        return memoryview(self.buffer)[: int(self.offsets[count])]


def cat(*parts: Part) -> Part:
    """The fields ``parts`` side by side, in field-number order (``bytes`` when every part is)."""
    n = next((len(p) for p in parts if isinstance(p, Rows)), None)
    return b"".join(p for p in parts if isinstance(p, bytes)) if n is None else _cat(n, parts)


def _cat(n: int, parts: Sequence[Part]) -> Rows:
    """:func:`cat` of ``n`` rows: their blocks chained, nothing copied."""
    blocks: list[Cells | Slices] = []
    lengths = np.full(n, sum(len(p) for p in parts if isinstance(p, bytes)), np.int64)
    for part in parts:
        if isinstance(part, Rows):
            blocks.extend(part.blocks)
            lengths += part.lengths
        elif part:
            blocks.append((np.broadcast_to(np.frombuffer(part, np.uint8), (n, len(part))), None))
    return Rows(blocks, lengths)


def rows(part: Part, n: int) -> Rows:
    """``part`` as :class:`Rows` of ``n`` (a constant field that some rows leave out, :meth:`Rows.only`)."""
    return part if isinstance(part, Rows) else _cat(n, (part,))


def _varints(values: np.ndarray) -> Rows:
    """Bare varints (no key) of int64 ``values``, negatives as 10-byte two's complement like protobuf's int64."""
    v = np.asarray(values, np.int64)
    n = len(v)
    if not n or (v.min() >= 0 and v.max() < 0x80):  # lengths of small messages: one byte each
        return Rows([(v.astype(np.uint8).reshape(n, 1), None)], np.ones(n, np.int64))
    u = v.view(np.uint64)
    size = np.searchsorted(_VARINT_SIZES, u, side="right") + 1
    col = np.arange(int(size.max()))
    groups = (u[:, None] >> (np.uint64(7) * col.astype(np.uint64))).astype(np.uint8) & 0x7F
    groups |= (col < (size - 1)[:, None]).view(np.uint8) << 7
    return Rows([(groups, col < size[:, None])], size.astype(np.int64))


def varint(field: int, values: np.ndarray) -> Rows:
    """An integer, enum or bool field (varint wire type) per row; left out where zero."""
    v = np.asarray(values).astype(np.int64)
    return _cat(len(v), (key(field, VARINT), _varints(v))).only(v != 0)


def doubles(fields: Sequence[int], values: np.ndarray) -> Rows:
    """Double fields per row: ``values`` is ``[n, len(fields)]`` (x, y, z of a vector); each left out where zero."""
    v = np.ascontiguousarray(values, _F8).reshape(-1, len(fields))
    keys = [key(f, FIXED64) for f in fields]
    if len({len(k) for k in keys}) > 1:  # fields on both sides of 16: keys of one and of two bytes
        return _cat(len(v), [doubles((f,), v[:, i : i + 1]) for i, f in enumerate(fields)])
    n, count, width = len(v), len(fields), len(keys[0]) + 8
    present = v != 0
    data = np.empty((n, count, width), np.uint8)
    data[:, :, :-8] = np.frombuffer(b"".join(keys), np.uint8).reshape(count, width - 8)
    data[:, :, -8:] = v.view(np.uint8).reshape(n, count, 8)
    return Rows([(data.reshape(n, count * width), np.repeat(present, width, axis=1))], present.sum(axis=1) * width)


@overload
def message(field: int, inner: Rows) -> Rows: ...
@overload
def message(field: int, inner: bytes) -> bytes: ...
def message(field: int, inner: Part) -> Part:
    """A sub-message field: key, length, ``inner``; written even when ``inner`` is empty (prost writes a set
    sub-message, however empty)."""
    if isinstance(inner, bytes):
        return key(field, LENGTH_DELIMITED) + varint_bytes(len(inner)) + inner
    return _cat(len(inner), (key(field, LENGTH_DELIMITED), _varints(inner.lengths), inner))


def string(field: int, texts: Sequence[str]) -> Rows:
    """A string field per row; left out where empty."""
    raw = [t.encode() for t in texts]
    n = len(raw)
    lengths = np.fromiter(map(len, raw), np.int64, n)
    width = int(lengths.max()) if n else 0
    chars = np.array(raw, dtype=f"S{width}").view(np.uint8).reshape(n, width) if width else np.zeros((n, 0), np.uint8)
    body = Rows([(chars, np.arange(width) < lengths[:, None])], lengths)
    return _cat(n, (key(field, LENGTH_DELIMITED), _varints(lengths), body)).only(lengths > 0)


def packed_doubles_key(field: int, count: int) -> bytes:
    """The key and length of a packed repeated double field of ``count`` values (empty when ``count`` is 0: the
    field is left out); its values are the raw little-endian doubles that follow."""
    return key(field, LENGTH_DELIMITED) + varint_bytes(8 * count) if count else b""


__all__ = [
    "Packed",
    "Part",
    "Rows",
    "Slices",
    "bytes_field",
    "cat",
    "double_field",
    "doubles",
    "key",
    "message",
    "packed_doubles_key",
    "rows",
    "string",
    "varint",
    "varint_bytes",
    "varint_field",
]
