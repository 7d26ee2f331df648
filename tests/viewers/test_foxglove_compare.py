"""Two Foxglove exports compared message by message, decoded: the check that a change to the export's writer did not
change what it writes. Run on two files it prints per topic what matched::

    python -m tests.viewers.test_foxglove_compare BEFORE.mcap AFTER.mcap

Equal means: the same topics, each with the same message encoding, schema (name, encoding, data) and channel
metadata; the same number of messages, each with the same log time, publish time and sequence; and every decoded
field equal (protobuf through decoders built from each file's own FileDescriptorSet by mcap-protobuf-support,
sub-messages compared as set or not; JSON through ``json.loads``; NaN equal to NaN). Byte-identical messages are
counted too. The tests below check the comparison on exports that must match and on ones that must not.
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("foxglove", reason="the foxglove tests need the [foxglove] extra")
pytest.importorskip("mcap_protobuf", reason="the foxglove tests need the [foxglove] extra")

from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from huron_data.exports.foxglove import FoxgloveExportOptions, run_export_foxglove  # noqa: E402


class Mismatch(AssertionError):
    """What differs first between the two files: the topic, the message and the field."""


def _read(path: Path) -> tuple[dict[str, tuple[Any, ...]], dict[str, list[tuple[int, int, int, bytes, Any]]]]:
    """Per topic: (encoding, metadata, schema name, schema encoding, schema data); and its messages as (log time,
    publish time, sequence, bytes, decoded)."""
    factory = DecoderFactory()
    channels: dict[str, tuple[Any, ...]] = {}
    messages: dict[str, list[tuple[int, int, int, bytes, Any]]] = defaultdict(list)
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            channels.setdefault(
                channel.topic,
                (channel.message_encoding, channel.metadata, schema.name, schema.encoding, bytes(schema.data)),
            )
            if channel.message_encoding == "protobuf":
                decoded = _fields(factory.decoder_for("protobuf", schema)(message.data))
            else:
                decoded = json.loads(message.data)
            messages[channel.topic].append(
                (message.log_time, message.publish_time, message.sequence, bytes(message.data), decoded)
            )
    return channels, messages


def _fields(msg: Any) -> dict[str, Any]:
    """Every field of a decoded protobuf message, defaults too; a sub-message as its fields, or None when not set."""
    out: dict[str, Any] = {}
    for fd in msg.DESCRIPTOR.fields:
        value = getattr(msg, fd.name)
        if fd.type == fd.TYPE_MESSAGE:
            if fd.is_repeated:
                out[fd.name] = [_fields(v) for v in value]
            else:
                out[fd.name] = _fields(value) if msg.HasField(fd.name) else None
        else:
            out[fd.name] = list(value) if fd.is_repeated else value
    return out


def _same(a: Any, b: Any, where: str) -> None:
    if isinstance(a, float) and isinstance(b, float):
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            raise Mismatch(f"{where}: {a!r} != {b!r}")
    elif isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            raise Mismatch(f"{where}: fields {sorted(a)} != {sorted(b)}")
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise Mismatch(f"{where}: {len(a)} entries != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif type(a) is not type(b) or a != b:
        raise Mismatch(f"{where}: {a!r} != {b!r}")


def compare(before: Path, after: Path) -> dict[str, tuple[int, int]]:
    """Raise :class:`Mismatch` at the first difference; else (messages, byte-identical ones) per topic."""
    channels_a, messages_a = _read(before)
    channels_b, messages_b = _read(after)
    if channels_a.keys() != channels_b.keys():
        raise Mismatch(f"topics {sorted(channels_a)} != {sorted(channels_b)}")
    out = {}
    for topic in sorted(channels_a):
        if channels_a[topic] != channels_b[topic]:
            raise Mismatch(f"{topic}: channel or schema differs")
        a, b = messages_a[topic], messages_b[topic]
        if len(a) != len(b):
            raise Mismatch(f"{topic}: {len(a)} messages != {len(b)}")
        identical = 0
        for i, (x, y) in enumerate(zip(a, b)):
            if x[:3] != y[:3]:
                raise Mismatch(f"{topic}[{i}]: (log time, publish time, sequence) {x[:3]} != {y[:3]}")
            _same(x[4], y[4], f"{topic}[{i}]")
            identical += x[3] == y[3]
        out[topic] = (len(a), identical)
    return out


def main(argv: list[str]) -> None:
    result = compare(Path(argv[0]), Path(argv[1]))
    for topic, (count, identical) in result.items():
        print(f"{topic:36s} {count:7d} messages decode equal, {identical} byte-identical")
    total, same = sum(c for c, _ in result.values()), sum(i for _, i in result.values())
    print(f"all {total} messages on {len(result)} topics decode equal; {same} byte-identical")


def _export(root: Path, out: Path, **options: Any) -> Path:
    report = run_export_foxglove(
        root, FoxgloveExportOptions(out=out, episodes=("episode_000",), **options), progress=False
    )
    assert report.ok, report.results
    return out / "episode_000.mcap"


def test_exports_that_differ_only_in_chunk_compression_compare_equal(viewer_world, tmp_path):
    root = viewer_world["dataset"]
    plain = _export(root, tmp_path / "plain", end_s=10)
    zstd = _export(root, tmp_path / "zstd", end_s=10, compression="zstd")
    assert plain.read_bytes() != zstd.read_bytes()
    result = compare(plain, zstd)
    assert {"/tf", "/scan", "/pedestrians", "/camera/spherical/image", "/robot/velocity"} <= set(result)
    assert all(count == identical > 0 for count, identical in result.values())


def test_a_changed_value_is_found_with_its_topic_and_field(viewer_world, tmp_path):
    root = viewer_world["dataset"]
    long_trails = _export(root, tmp_path / "long", end_s=10)
    short_trails = _export(root, tmp_path / "short", end_s=10, trail_s=0.5)
    with pytest.raises(Mismatch, match=r"^/pedestrians\[\d+\]\.entities\[\d+\]\.lines\[0\]\.points: \d+ entries"):
        compare(long_trails, short_trails)
    unprocessed = _export(viewer_world["bare"], tmp_path / "bare", end_s=10)  # no tracks, graph or boxes
    with pytest.raises(Mismatch, match="^topics"):
        compare(long_trails, unprocessed)


if __name__ == "__main__":
    main(sys.argv[1:])
