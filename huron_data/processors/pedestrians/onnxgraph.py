"""The pruned SSDLite graph as an ONNX model, written here (neither TensorFlow, tf2onnx nor the onnx package).

:class:`SsdOnnxGraph` takes the nodes that :func:`~.tfgraph.prune_for_opencv` keeps (feature
extractor and box predictors: ``Conv2D``, ``DepthwiseConv2dNative``, ``FusedBatchNorm``,
``BiasAdd``, ``Relu6``, ``Add``) with the graph's constants, folds batch norms and biases into
the convolutions (TF ``SAME`` padding as ONNX ``SAME_UPPER``: the extra row/column after, as
TensorFlow pads) and writes an ONNX ``ModelProto`` (opset 13) in the protobuf wire format, with
NCHW input ``input`` of any height and width and one output per predictor named as in the graph:

* :meth:`~SsdOnnxGraph.float_model`: float32 throughout (``expose`` adds intermediate tensors as
  outputs, which is how :mod:`.calibrate_int8` measures their ranges);
* :meth:`~SsdOnnxGraph.int8_model`: static int8 in ONNX's QDQ form, which ONNX Runtime fuses into
  integer kernels (``QLinearConv``/``QLinearAdd``): every tensor passed between layers
  (:attr:`~SsdOnnxGraph.activations`) is u8 with the scale and zero point of its calibrated
  [min, max] (the table of :mod:`.int8_ranges`); Conv weights are s8, symmetric, one scale per output
  channel (computed here from the weights, so the same graph always gives the same model); biases
  int32 at scale input x weight; the network input stays float, so the Convs that read it do too.

ONNX Runtime runs it (:class:`~.detectors.SsdLiteDetector`); the model lives in memory only
(building it takes about 0.3 s).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from huron_data.errors import ProcessingError
from huron_data.processors.pedestrians.tfgraph import Node

OPSET = 13
IR_VERSION = 7
INPUT = "input"
RELU6_MAX = 6.0
_DTYPES = {np.dtype(np.float32): 1, np.dtype(np.uint8): 2, np.dtype(np.int8): 3, np.dtype(np.int32): 6}  # TensorProto
_ATTR_INT, _ATTR_STRING, _ATTR_INTS = 2, 3, 7  # AttributeProto.AttributeType
_S8_MAX = 127  # symmetric s8 weights use [-127, 127], so the zero point is 0 and -w is exact
_U8_MAX = 255
_INT32_MAX = 2**31 - 1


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
    """TensorProto: dims (1), data_type (2), name (8), raw_data (9); a 0-d array is a scalar (no dims)."""
    arr = np.asarray(arr)
    dims = b"".join(_int(1, d) for d in arr.shape)
    return dims + _int(2, _DTYPES[arr.dtype]) + _len(8, name) + _len(9, arr.tobytes(order="C"))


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
    tensor_type = _int(1, 1) + _len(2, shape)
    return _len(1, name) + _len(2, _len(1, tensor_type))


def _model(body: Sequence[bytes], inits: Sequence[bytes], outputs: Sequence[str]) -> bytes:
    graph = (
        b"".join(_len(1, b) for b in body)
        + _len(2, "ssdlite")
        + b"".join(_len(5, t) for t in inits)
        + _len(11, _value_info(INPUT, ["batch", 3, "height", "width"]))
        + b"".join(_len(12, _value_info(o, ["batch", f"c{i}", f"h{i}", f"w{i}"])) for i, o in enumerate(outputs))
    )
    opset = _len(1, "") + _int(2, OPSET)
    return _int(1, IR_VERSION) + _len(2, "huron-data") + _len(7, graph) + _len(8, opset)


@dataclass(frozen=True)
class _Conv:
    """A convolution with its batch norm or bias folded in, and the ReLU6 that follows it, if any."""

    name: str  # the graph's Conv2D / DepthwiseConv2dNative node
    source: str  # the tensor it reads
    out: str  # its output before the ReLU6 (the batch norm's or bias add's name)
    relu6: str | None  # the ReLU6 node that takes ``out`` and nothing else, if any
    weight: np.ndarray  # float32 [out channels, in channels / group, kh, kw]
    bias: np.ndarray  # float32 [out channels]
    attrs: tuple[bytes, ...]

    @property
    def result(self) -> str:
        return self.relu6 or self.out


@dataclass(frozen=True)
class _Add:
    name: str
    a: str
    b: str

    @property
    def result(self) -> str:
        return self.name


@dataclass(frozen=True)
class _ActivationQuant:
    """The u8 quantisation of one activation from its calibrated range, widened to hold 0 (which must be exact:
    the convolutions pad with it)."""

    scale: float
    zero_point: int

    @classmethod
    def of_range(cls, lo: float, hi: float) -> _ActivationQuant:
        lo, hi = min(float(lo), 0.0), max(float(hi), 0.0)
        scale = float(np.float32((hi - lo) / _U8_MAX))
        if scale == 0.0:  # a tensor that is 0 everywhere: any scale represents it
            return cls(1.0, 0)
        return cls(scale, int(np.clip(round(-lo / scale), 0, _U8_MAX)))


def _conv_quant(weight: np.ndarray, bias: np.ndarray, input_scale: float) -> tuple[np.ndarray, ...]:
    """(s8 weights, their float32 scale per output channel, int32 bias, its scale) of a Conv reading a u8 tensor
    of scale ``input_scale``.

    Weights are symmetric per channel (the largest |w| of a channel maps to 127); the bias is at scale input x
    weight, as the integer kernels add it to the int32 accumulator. A channel whose weights are all but 0 while
    its bias is not (one in this graph: weights below 5e-8) would need a bias beyond int32 at that scale, so its
    weight scale is raised until the bias fits: its weights then round to about 0, which they are.
    """
    absmax = np.abs(weight).reshape(len(weight), -1).max(axis=1).astype(np.float64)
    fits_bias = np.abs(bias.astype(np.float64)) / (float(input_scale) * _INT32_MAX)
    wscale = np.maximum(absmax / _S8_MAX, fits_bias)
    wscale = np.where(wscale > 0, wscale, 1.0).astype(np.float32)
    wq = np.clip(np.round(weight / wscale[:, None, None, None]), -_S8_MAX, _S8_MAX).astype(np.int8)
    bscale = (np.float32(input_scale) * wscale).astype(np.float32)
    bq = np.clip(np.round(bias.astype(np.float64) / bscale), -_INT32_MAX, _INT32_MAX).astype(np.int32)
    return wq, wscale, bq, bscale


class SsdOnnxGraph:
    """The layers of the pruned SSD graph (``nodes``, Placeholder first) computing ``outputs``, as ONNX models.

    ``const(name)`` gives the value of the graph's constant ``name`` (weights, batch-norm statistics).
    """

    def __init__(self, nodes: Sequence[Node], outputs: Sequence[str], const: Callable[[str], np.ndarray]):
        users: dict[str, list[Node]] = {}
        for n in nodes:
            for i in n.inputs:
                users.setdefault(i, []).append(n)
        alias: dict[str, str] = {}  # graph node -> the ONNX tensor holding its value
        layers: list[_Conv | _Add] = []
        for n in nodes:
            if n.op == "Placeholder":
                alias[n.name] = INPUT
            elif n.op in ("Conv2D", "DepthwiseConv2dNative"):
                conv = self._conv(n, alias[n.inputs[0]], users, const)
                layers.append(conv)
                alias[n.name] = alias[conv.out] = conv.out
                if conv.relu6:
                    alias[conv.relu6] = conv.relu6
            elif n.op in ("FusedBatchNorm", "BiasAdd", "Relu6"):
                if n.name not in alias:
                    raise ProcessingError(
                        f"graph node {n.name!r} ({n.op}) does not follow a convolution; not an SSD graph"
                    )
            elif n.op == "Add":
                layers.append(_Add(n.name, alias[n.inputs[0]], alias[n.inputs[1]]))
                alias[n.name] = n.name
            else:
                raise ProcessingError(f"graph node {n.name!r} has op {n.op!r}, which the ONNX writer does not know")
        missing = [o for o in outputs if alias.get(o) != o]
        if missing:
            raise ProcessingError(f"graph output {missing[0]!r} is not computed by the pruned graph")
        self.layers = layers
        self.outputs = list(outputs)

    @staticmethod
    def _conv(n: Node, source: str, users: Mapping[str, list[Node]], const: Callable[[str], np.ndarray]) -> _Conv:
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
        after = users.get(out, [])
        relu6 = after[0].name if len(after) == 1 and after[0].op == "Relu6" else None
        strides = list(n.attr["strides"][1]["i"][1:3])
        attrs = [_attr_ints("kernel_shape", [kh, kw]), _attr_ints("strides", strides), _attr_int("group", group)]
        if n.attr.get("padding", ("s", b"VALID"))[1] == b"SAME" and (kh > 1 or kw > 1 or max(strides) > 1):
            attrs.append(_attr_string("auto_pad", "SAME_UPPER"))
        return _Conv(n.name, source, out, relu6, weight.astype(np.float32), bias.astype(np.float32), tuple(attrs))

    @property
    def activations(self) -> list[str]:
        """The tensors passed between layers (each layer's result, after its ReLU6): what the int8 model
        quantises, and what :mod:`.calibrate_int8` needs the range of."""
        return [layer.result for layer in self.layers]

    def float_model(self, expose: Sequence[str] = ()) -> bytes:
        """The float32 model; ``expose`` names :attr:`activations` to add as outputs after the predictors'."""
        unknown = sorted(set(expose) - set(self.activations))
        if unknown:
            raise ProcessingError(f"{unknown[0]!r} is not an activation of the SSD graph")
        body: list[bytes] = []
        inits = [_tensor("relu6/min", np.array(0.0, np.float32)), _tensor("relu6/max", np.array(RELU6_MAX, np.float32))]
        for layer in self.layers:
            if isinstance(layer, _Add):
                body.append(_node("Add", [layer.a, layer.b], layer.name, layer.name))
                continue
            inits += [_tensor(f"{layer.name}/W", layer.weight), _tensor(f"{layer.name}/B", layer.bias)]
            body.append(
                _node("Conv", [layer.source, f"{layer.name}/W", f"{layer.name}/B"], layer.out, layer.name, layer.attrs)
            )
            if layer.relu6:
                body.append(_node("Clip", [layer.out, "relu6/min", "relu6/max"], layer.relu6, layer.relu6))
        return _model(body, inits, [*self.outputs, *expose])

    def int8_model(self, ranges: Mapping[str, tuple[float, float]]) -> bytes:
        """The static int8 QDQ model; ``ranges`` holds the calibrated (min, max) of every one of :attr:`activations`.

        A ReLU6 after a quantised Conv is left out: its output's calibrated range lies in [0, 6], and the u8
        quantisation to that range clamps below 0 as the ReLU6 does and above at the calibrated max (this is the
        form ONNX Runtime's quantiser writes, and the one its optimiser fuses into ``QLinearConv``).
        """
        missing = [t for t in self.activations if t not in ranges]
        if missing:
            raise ProcessingError(
                f"the int8 activation ranges have no entry for {missing[0]!r} ({len(missing)} missing); "
                "they were calibrated for another graph"
            )
        # a ReLU6 output lies in [0, 6] whatever was measured (a range read back from a model may overshoot by a
        # rounding error)
        relu6 = {layer.result for layer in self.layers if isinstance(layer, _Conv) and layer.relu6}
        quant: dict[str, _ActivationQuant] = {}
        for t in self.activations:
            lo, hi = ranges[t]
            if t in relu6:
                lo, hi = max(lo, 0.0), min(hi, RELU6_MAX)
            quant[t] = _ActivationQuant.of_range(lo, hi)
        outputs = set(self.outputs)
        body: list[bytes] = []
        inits = [_tensor("relu6/min", np.array(0.0, np.float32)), _tensor("relu6/max", np.array(RELU6_MAX, np.float32))]

        def read(t: str) -> str:
            return t if t == INPUT or t in outputs else f"{t}/dequantized"

        for layer in self.layers:
            result = layer.result
            raw = f"{result}/float" if result in outputs else result
            if isinstance(layer, _Add):
                body.append(_node("Add", [read(layer.a), read(layer.b)], raw, layer.name))
            elif layer.source == INPUT:  # float: the network input is not quantised
                inits += [_tensor(f"{layer.name}/W", layer.weight), _tensor(f"{layer.name}/B", layer.bias)]
                conv_out = layer.out if layer.relu6 else raw
                body.append(
                    _node("Conv", [INPUT, f"{layer.name}/W", f"{layer.name}/B"], conv_out, layer.name, layer.attrs)
                )
                if layer.relu6:
                    body.append(_node("Clip", [layer.out, "relu6/min", "relu6/max"], raw, layer.relu6))
            else:
                body += self._int8_conv(layer, quant[layer.source].scale, inits, read(layer.source), raw)
            q = quant[result]
            inits += [
                _tensor(f"{result}/scale", np.array(q.scale, np.float32)),
                _tensor(f"{result}/zero_point", np.array(q.zero_point, np.uint8)),
            ]
            params = [f"{result}/scale", f"{result}/zero_point"]
            quantized = f"{result}/quantized"
            body.append(_node("QuantizeLinear", [raw, *params], quantized, f"{result}/quantize"))
            body.append(_node("DequantizeLinear", [quantized, *params], read(result), f"{result}/dequantize"))
        return _model(body, inits, self.outputs)

    @staticmethod
    def _int8_conv(layer: _Conv, input_scale: float, inits: list[bytes], source: str, out: str) -> list[bytes]:
        """The nodes of a Conv on s8 weights and an int32 bias (appending their initializers to ``inits``)."""
        w, b = f"{layer.name}/W", f"{layer.name}/B"
        wq, wscale, bq, bscale = _conv_quant(layer.weight, layer.bias, input_scale)
        zeros = np.zeros(len(wscale))
        inits += [
            _tensor(f"{w}/quantized", wq),
            _tensor(f"{w}/scale", wscale),
            _tensor(f"{w}/zero_point", zeros.astype(np.int8)),
            _tensor(f"{b}/quantized", bq),
            _tensor(f"{b}/scale", bscale),
            _tensor(f"{b}/zero_point", zeros.astype(np.int32)),
        ]
        axis = [_attr_int("axis", 0)]
        return [
            _node("DequantizeLinear", [f"{w}/quantized", f"{w}/scale", f"{w}/zero_point"], w, f"{w}/dequantize", axis),
            _node("DequantizeLinear", [f"{b}/quantized", f"{b}/scale", f"{b}/zero_point"], b, f"{b}/dequantize", axis),
            _node("Conv", [source, w, b], out, layer.name, layer.attrs),
        ]
