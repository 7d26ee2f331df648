"""The pruned SSDLite graph as an ONNX model, written here (neither TensorFlow, tf2onnx nor the onnx package).

:func:`ssd_onnx_model` takes the nodes that :func:`~.tfgraph.prune_for_opencv` keeps (feature
extractor and box predictors: ``Conv2D``, ``DepthwiseConv2dNative``, ``FusedBatchNorm``,
``BiasAdd``, ``Relu6``, ``Add``) with the graph's constants and writes an ONNX ``ModelProto``
(opset 13) in the protobuf wire format: batch norms and biases folded into the convolutions,
TF ``SAME`` padding as ONNX ``SAME_UPPER`` (the extra row/column after, as TensorFlow pads),
NCHW input ``input`` of any height and width, one output per predictor named as in the graph.
ONNX Runtime runs it (:class:`~.detectors.SsdLiteDetector`); the model lives in memory only
(building it takes about 0.3 s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from huron_data.errors import ProcessingError
from huron_data.processors.pedestrians.tfgraph import Node

OPSET = 13
IR_VERSION = 7
_FLOAT, _INT64 = 1, 7  # TensorProto.DataType
_ATTR_INT, _ATTR_STRING, _ATTR_INTS = 2, 3, 7  # AttributeProto.AttributeType


def _varint(value: int) -> bytes:
    out = bytearray()
    value &= (1 << 64) - 1
    while True:
        low = value & 0x7F
        value >>= 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _int(num: int, value: int) -> bytes:
    return _varint(num << 3) + _varint(value)


def _len(num: int, payload: bytes | str) -> bytes:
    data = payload.encode() if isinstance(payload, str) else payload
    return _varint(num << 3 | 2) + _varint(len(data)) + data


def _tensor(name: str, arr: np.ndarray) -> bytes:
    """TensorProto: dims (1), data_type (2), name (8), raw_data (9)."""
    arr = np.ascontiguousarray(arr)
    dtype = {np.dtype(np.float32): _FLOAT, np.dtype(np.int64): _INT64}[arr.dtype]
    return b"".join(_int(1, d) for d in arr.shape) + _int(2, dtype) + _len(8, name) + _len(9, arr.tobytes())


def _attr_int(name: str, value: int) -> bytes:
    return _len(1, name) + _int(3, value) + _int(20, _ATTR_INT)


def _attr_ints(name: str, values: Sequence[int]) -> bytes:
    return _len(1, name) + b"".join(_int(8, v) for v in values) + _int(20, _ATTR_INTS)


def _attr_string(name: str, value: str) -> bytes:
    return _len(1, name) + _len(4, value) + _int(20, _ATTR_STRING)


def _node(op: str, inputs: Sequence[str], output: str, name: str, attrs: Sequence[bytes] = ()) -> bytes:
    """NodeProto: input (1), output (2), name (3), op_type (4), attribute (5)."""
    body = b"".join(_len(1, i) for i in inputs) + _len(2, output) + _len(3, name) + _len(4, op)
    return body + b"".join(_len(5, a) for a in attrs)


def _value_info(name: str, dims: Sequence[int | str]) -> bytes:
    """ValueInfoProto of a float tensor; a str dimension is symbolic (dim_param)."""
    shape = b"".join(_len(1, _len(2, d) if isinstance(d, str) else _int(1, d)) for d in dims)
    tensor_type = _int(1, _FLOAT) + _len(2, shape)
    return _len(1, name) + _len(2, _len(1, tensor_type))


def ssd_onnx_model(nodes: Sequence[Node], outputs: Sequence[str], const: Callable[[str], np.ndarray]) -> bytes:
    """ONNX model bytes of the pruned graph ``nodes`` (Placeholder first) computing ``outputs``.

    ``const(name)`` gives the value of the graph's constant ``name`` (weights, batch-norm statistics).
    """
    by_name = {n.name: n for n in nodes}
    users: dict[str, list[Node]] = {}
    for n in nodes:
        for i in n.inputs:
            users.setdefault(i, []).append(n)
    alias: dict[str, str] = {}  # graph node -> the ONNX tensor holding its value
    body: list[bytes] = []
    inits: list[bytes] = [
        _tensor("relu6/min", np.array(0.0, np.float32)),
        _tensor("relu6/max", np.array(6.0, np.float32)),
    ]
    for n in nodes:
        if n.op == "Placeholder":
            alias[n.name] = "input"
        elif n.op in ("Conv2D", "DepthwiseConv2dNative"):
            w = np.asarray(const(n.inputs[1]), np.float64)  # [kh, kw, in, out] or [kh, kw, in, multiplier]
            kh, kw, cin, cout = w.shape
            if n.op == "Conv2D":
                weight, group = w.transpose(3, 2, 0, 1), 1
            else:
                weight, group = w.transpose(2, 3, 0, 1).reshape(cin * cout, 1, kh, kw), cin
            bias = np.zeros(weight.shape[0])
            out = n.name
            follow = users.get(n.name, [])
            if len(follow) == 1 and follow[0].op == "FusedBatchNorm":
                bn = follow[0]
                gamma, beta, mean, var = (np.asarray(const(x), np.float64) for x in bn.inputs[1:5])
                scale = gamma / np.sqrt(var + float(bn.attr["epsilon"][1]))
                weight, bias, out = weight * scale[:, None, None, None], beta - mean * scale, bn.name
            elif len(follow) == 1 and follow[0].op == "BiasAdd":
                bias, out = np.asarray(const(follow[0].inputs[1]), np.float64), follow[0].name
            strides = list(n.attr["strides"][1]["i"][1:3])
            attrs = [_attr_ints("kernel_shape", [kh, kw]), _attr_ints("strides", strides), _attr_int("group", group)]
            if n.attr.get("padding", ("s", b"VALID"))[1] == b"SAME" and (kh > 1 or kw > 1 or max(strides) > 1):
                attrs.append(_attr_string("auto_pad", "SAME_UPPER"))
            inits += [
                _tensor(f"{n.name}/W", weight.astype(np.float32)),
                _tensor(f"{n.name}/B", bias.astype(np.float32)),
            ]
            body.append(_node("Conv", [alias[n.inputs[0]], f"{n.name}/W", f"{n.name}/B"], out, n.name, attrs))
            alias[n.name] = alias[out] = out
        elif n.op in ("FusedBatchNorm", "BiasAdd"):
            if n.name not in alias:
                raise ProcessingError(f"graph node {n.name!r} ({n.op}) does not follow a convolution; not an SSD graph")
        elif n.op == "Relu6":
            body.append(_node("Clip", [alias[n.inputs[0]], "relu6/min", "relu6/max"], n.name, n.name))
            alias[n.name] = n.name
        elif n.op == "Add":
            body.append(_node("Add", [alias[n.inputs[0]], alias[n.inputs[1]]], n.name, n.name))
            alias[n.name] = n.name
        else:
            raise ProcessingError(f"graph node {n.name!r} has op {n.op!r}, which the ONNX writer does not know")
    missing = [o for o in outputs if o not in alias or o not in by_name]
    if missing:
        raise ProcessingError(f"graph output {missing[0]!r} is not computed by the pruned graph")
    graph = (
        b"".join(_len(1, b) for b in body)
        + _len(2, "ssdlite")
        + b"".join(_len(5, t) for t in inits)
        + _len(11, _value_info("input", ["batch", 3, "height", "width"]))
        + b"".join(_len(12, _value_info(o, ["batch", f"c{i}", f"h{i}", f"w{i}"])) for i, o in enumerate(outputs))
    )
    opset = _len(1, "") + _int(2, OPSET)
    return _int(1, IR_VERSION) + _len(2, "huron-data") + _len(7, graph) + _len(8, opset)
