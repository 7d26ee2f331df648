"""A minimal reader of TensorFlow frozen graphs (``GraphDef`` protobuf) and an OpenCV text-graph writer.

TensorFlow is not needed: the protobuf wire format is decoded here for the few
messages a frozen graph uses (GraphDef, NodeDef, AttrValue, TensorShapeProto,
TensorProto). :func:`ssd_text_graph` prunes an Object Detection API SSD graph to
its feature extractor and box predictors, so that ``cv2.dnn.readNetFromTensorflow``
runs it; anchor generation, box decoding and NMS are done in numpy
(:mod:`huron_data.processors.pedestrians.ssd`), which OpenCV's importer cannot run
from the graph's own while-loops.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeAlias, TypedDict, cast

from huron_data.errors import ProcessingError

if TYPE_CHECKING:
    import numpy as np

DTYPES = {
    1: "DT_FLOAT",
    2: "DT_DOUBLE",
    3: "DT_INT32",
    4: "DT_UINT8",
    5: "DT_INT16",
    6: "DT_INT8",
    7: "DT_STRING",
    9: "DT_INT64",
    10: "DT_BOOL",
    19: "DT_HALF",
}


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise ProcessingError("truncated protobuf varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7


def iter_fields(buf: bytes) -> Iterator[tuple[int, int, Any]]:
    """(field number, wire type, value) of one protobuf message; length-delimited values are bytes."""
    pos, n = 0, len(buf)
    while pos < n:
        key, pos = _varint(buf, pos)
        num, wt = key >> 3, key & 7
        val: int | bytes
        if wt == 0:
            val, pos = _varint(buf, pos)
        elif wt == 1:
            val, pos = buf[pos : pos + 8], pos + 8
        elif wt == 2:
            ln, pos = _varint(buf, pos)
            val, pos = buf[pos : pos + ln], pos + ln
        elif wt == 5:
            val, pos = buf[pos : pos + 4], pos + 4
        else:
            raise ProcessingError(f"unsupported protobuf wire type {wt} (field {num})")
        if pos > n:
            raise ProcessingError("truncated protobuf message")
        yield num, wt, val


def _packed_varints(val: int | bytes, wt: int) -> list[int]:
    """The varints of a field: one (wire type 0, ``val`` an int) or packed (``val`` bytes)."""
    if wt == 0:
        return [cast(int, val)]
    buf = cast(bytes, val)
    out, pos = [], 0
    while pos < len(buf):
        v, pos = _varint(buf, pos)
        out.append(v)
    return out


def _signed(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def _packed_floats(val: bytes, wt: int) -> list[float]:
    if wt == 5:
        return [struct.unpack("<f", val)[0]]
    return list(struct.unpack(f"<{len(val) // 4}f", val))


class AttrList(TypedDict):
    """The value of a ``list`` attribute, by kind."""

    s: list[bytes]
    i: list[int]
    f: list[float]
    b: list[bool]
    type: list[int]
    shape: list[list[int] | None]


AttrData: TypeAlias = bytes | int | float | bool | list[int] | None | AttrList
"""An attribute's value: bytes (``s``, ``tensor``), int (``i``, ``type``), float, bool, a shape (None: unknown
rank) or an :class:`AttrList` (``list``)."""


@dataclass
class Node:
    name: str
    op: str
    inputs: list[str] = field(default_factory=list)
    attr: dict = field(default_factory=dict)  # key -> (kind, value)


def _shape(buf: bytes) -> list[int] | None:
    dims, unknown = [], False
    for num, _, val in iter_fields(buf):
        if num == 2:
            size = -1
            for n2, _, v2 in iter_fields(val):
                if n2 == 1:
                    size = _signed(v2)
            dims.append(size)
        elif num == 3 and val:
            unknown = True
    return None if unknown else dims


def _attr_value(buf: bytes) -> tuple[str, AttrData]:
    for num, _, val in iter_fields(buf):
        if num == 1:
            lst: AttrList = {"s": [], "i": [], "f": [], "b": [], "type": [], "shape": []}
            for n2, w2, v2 in iter_fields(val):
                if n2 == 2:
                    lst["s"].append(bytes(v2))
                elif n2 == 3:
                    lst["i"] += [_signed(x) for x in _packed_varints(v2, w2)]
                elif n2 == 4:
                    lst["f"] += _packed_floats(v2, w2)
                elif n2 == 5:
                    lst["b"] += [bool(x) for x in _packed_varints(v2, w2)]
                elif n2 == 6:
                    lst["type"] += _packed_varints(v2, w2)
                elif n2 == 7:
                    lst["shape"].append(_shape(v2))
            return "list", lst
        if num == 2:
            return "s", bytes(val)
        if num == 3:
            return "i", _signed(val)
        if num == 4:
            return "f", struct.unpack("<f", val)[0]
        if num == 5:
            return "b", bool(val)
        if num == 6:
            return "type", val
        if num == 7:
            return "shape", _shape(val)
        if num == 8:
            return "tensor", bytes(val)
    return "list", {"s": [], "i": [], "f": [], "b": [], "type": [], "shape": []}


def parse_graph_def(data: bytes, where: str = "graph") -> list[Node]:
    """The nodes of a serialized ``GraphDef``."""
    nodes = []
    try:
        for num, _, val in iter_fields(data):
            if num != 1:
                continue
            node = Node("", "")
            for n2, _, v2 in iter_fields(val):
                if n2 == 1:
                    node.name = v2.decode()
                elif n2 == 2:
                    node.op = v2.decode()
                elif n2 == 3:
                    node.inputs.append(v2.decode())
                elif n2 == 5:
                    key, value = None, None
                    for n3, _, v3 in iter_fields(v2):
                        if n3 == 1:
                            key = v3.decode()
                        elif n3 == 2:
                            value = _attr_value(v3)
                    if key is not None and value is not None:
                        node.attr[key] = value
            nodes.append(node)
    except (UnicodeDecodeError, struct.error, IndexError) as err:
        raise ProcessingError(f"{where} is not a TensorFlow GraphDef ({err}); reinstall the model package") from err
    if not nodes:
        raise ProcessingError(f"{where} holds no graph nodes; reinstall the model package")
    return nodes


def tensor_values(buf: bytes) -> tuple[int, list[int], np.ndarray | None]:
    """(dtype, shape, values) of a serialized TensorProto (float and int tensors only)."""
    import numpy as np

    dtype, content = 1, b""
    shape: list[int] = []
    fvals: list[float] = []
    ivals: list[int] = []
    for num, wt, val in iter_fields(buf):
        if num == 1:
            dtype = val
        elif num == 2:
            shape = _shape(val) or []
        elif num == 4:
            content = bytes(val)
        elif num == 5:
            fvals += _packed_floats(val, wt)
        elif num == 7:
            ivals += [_signed(x) for x in _packed_varints(val, wt)]
    np_dtype = {1: np.float32, 3: np.int32, 9: np.int64}.get(dtype)
    if np_dtype is None:
        return dtype, shape, None
    if content:
        arr = np.frombuffer(content, dtype=np_dtype)
    else:
        arr = np.array(fvals if dtype == 1 else ivals, dtype=np_dtype)
    count = int(np.prod(shape)) if shape else 1
    if arr.size == 1 and count > 1:
        arr = np.full(count, arr[0], dtype=np_dtype)
    return dtype, shape, arr.reshape(shape) if arr.size == count else arr


def _text_attr(key: str, kind: str, value: AttrData) -> str | None:
    def q(b: bytes) -> str:
        return '"' + b.decode("latin-1").replace("\\", "\\\\").replace('"', '\\"') + '"'

    if kind == "s":
        body = f"s: {q(cast(bytes, value))}"
    elif kind == "i":
        body = f"i: {cast(int, value)}"
    elif kind == "f":
        body = f"f: {value!r}"
    elif kind == "b":
        body = f"b: {'true' if value else 'false'}"
    elif kind == "type":
        body = f"type: {DTYPES.get(cast(int, value), 'DT_FLOAT')}"
    elif kind == "shape":
        if value is None:
            body = "shape { unknown_rank: true }"
        else:
            body = "shape { " + " ".join(f"dim {{ size: {d} }}" for d in cast(list[int], value)) + " }"
    elif kind == "list":
        lst = cast(AttrList, value)
        parts = [f"s: {q(s)}" for s in lst["s"]] + [f"i: {i}" for i in lst["i"]]
        parts += [f"f: {f!r}" for f in lst["f"]] + [f"b: {'true' if b else 'false'}" for b in lst["b"]]
        parts += [f"type: {DTYPES.get(t, 'DT_FLOAT')}" for t in lst["type"]]
        body = "list { " + " ".join(parts) + " }"
    else:
        return None
    return f'  attr {{ key: "{key}" value {{ {body} }} }}'


def write_text_graph(nodes: list[Node]) -> str:
    """Nodes as a protobuf text-format GraphDef (what ``cv2.dnn`` reads as its ``config``)."""
    lines = []
    for node in nodes:
        lines.append("node {")
        lines.append(f'  name: "{node.name}"')
        lines.append(f'  op: "{node.op}"')
        for inp in node.inputs:
            lines.append(f'  input: "{inp}"')
        for key in sorted(node.attr):
            text = _text_attr(key, *node.attr[key])
            if text is not None:
                lines.append(text)
        lines.append("}")
    return "\n".join(lines) + "\n"


def prune_for_opencv(nodes: list[Node], outputs: list[str], input_name: str, new_input: str = "input") -> list[Node]:
    """The sub-graph that computes ``outputs`` from ``input_name``, ready for ``cv2.dnn``.

    ``input_name`` (a node of the graph) becomes a ``Placeholder`` called ``new_input``;
    ``Const`` nodes are left out (OpenCV takes their values from the binary graph by
    name) and ``Identity`` nodes are bypassed.
    """
    by_name = {n.name: n for n in nodes}
    missing = [o for o in outputs + [input_name] if o not in by_name]
    if missing:
        raise ProcessingError(f"graph has no node {missing[0]!r}; it is not the expected SSD graph")

    def resolve(name: str) -> str:
        base = name.lstrip("^").split(":")[0]
        seen = 0
        while base in by_name and by_name[base].op == "Identity" and base != input_name and seen < 100:
            base = by_name[base].inputs[0].lstrip("^").split(":")[0]
            seen += 1
        return base

    keep: dict[str, Node] = {}
    stack = list(outputs)
    while stack:
        name = resolve(stack.pop())
        if name in keep or name not in by_name:
            continue
        node = by_name[name]
        if name == input_name:
            keep[name] = Node(new_input, "Placeholder", [], {"dtype": ("type", 1)})
            continue
        if node.op == "Const":
            continue
        inputs = [resolve(i) for i in node.inputs if not i.startswith("^")]
        attr = {k: v for k, v in node.attr.items() if not k.startswith("_")}
        keep[name] = Node(name, node.op, [new_input if i == input_name else i for i in inputs], attr)
        stack.extend(i for i in inputs)
    order = {n.name: i for i, n in enumerate(nodes)}
    return sorted(keep.values(), key=lambda n: -1 if n.op == "Placeholder" else order[n.name])
