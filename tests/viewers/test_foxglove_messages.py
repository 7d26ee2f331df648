"""The bulk protobuf encoders of the Foxglove export (:mod:`huron_data.exports.foxglove_wire`,
:mod:`huron_data.exports.foxglove_messages`) against the Foxglove SDK's own encoder: for the same values each
message is the same bytes as ``foxglove.messages.<Type>(...).encode()``, over values that probe the wire's corners
(zeros and ``-0.0`` left out, NaN and infinities kept, every varint size, empty and non-ASCII strings, sub-messages
written even when empty); and protobuf's own decoder, built from the SDK's schema, reads the values back."""

from __future__ import annotations

import math

import numpy as np
import pytest

foxglove = pytest.importorskip("foxglove", reason="the foxglove tests need the [foxglove] extra")

import foxglove.messages as fm  # noqa: E402
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory  # noqa: E402

from huron_data.exports import foxglove_messages as fox  # noqa: E402
from huron_data.exports import foxglove_wire as wire  # noqa: E402

RNG = np.random.default_rng(7)
AWKWARD = [0.0, -0.0, 1.0, -2.5, math.nan, math.inf, -math.inf, 5e-324, 1.7976931348623157e308, 0.1]
# every varint size of the nanoseconds, and the largest second the SDK's 32-bit seconds hold
TIMES = np.array([0, 1, 127, 128, 999_999_999, 10**9, 1_700_041_127_002_935_869, 4_294_967_295_999_999_999])


def mixed(n: int, k: int) -> np.ndarray:
    """``[n, k]`` doubles: random ones, with the awkward values in the first rows."""
    v = RNG.normal(size=(n, k)) * 10
    flat = v.reshape(-1)
    flat[: len(AWKWARD)] = AWKWARD
    return v


def ts(t: int):
    return fm.Timestamp(sec=int(t) // 10**9, nsec=int(t) % 10**9)


def vec(v) -> object:
    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def quat(q) -> object:
    return fm.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def color(c) -> object:
    return fm.Color(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


def packed(part, n: int) -> list[bytes]:
    return wire.rows(part, n).pack().tolist()


def decoder(name: str):
    """protobuf's message class of ``foxglove.<name>``, from the SDK's FileDescriptorSet."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(fox.schema(name).data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(f"foxglove.{name}"))


def test_varints_match_protobuf_for_every_size_and_negatives():
    values = np.array([0, 1, 127, 128, 16383, 16384, 2**31 - 1, -1, -(2**31)], np.int64)
    got = packed(wire.varint(3, values), len(values))
    assert got[0] == b""  # proto3 leaves a zero out
    for v, b in zip(values.tolist()[1:], got[1:]):
        # FieldDescriptorProto.number is int32 field 3 (proto2, so only its zero differs): negatives as 10 bytes
        assert b == descriptor_pb2.FieldDescriptorProto(number=v).SerializeToString(), v
    big = np.array([2**35, 2**62, 2**63 - 1], np.int64)
    assert packed(wire.varint(1, big), 3) == [wire.varint_field(1, v) for v in big.tolist()]
    assert [wire.varint_bytes(v) for v in (0, 127, 128, 300)] == [b"\x00", b"\x7f", b"\x80\x01", b"\xac\x02"]


def test_vectors_colors_and_poses_match_the_sdk():
    n = 64
    xyz, q, rgba = mixed(n, 3), mixed(n, 4), mixed(n, 4)
    got = zip(
        packed(fox.vector3(1, xyz), n), packed(fox.color(3, rgba), n), packed(fox.pose(1, xyz, q), n), strict=True
    )
    for i, (v, c, p) in enumerate(got):
        assert v == fm.Pose(position=vec(xyz[i])).encode(), xyz[i]
        assert c == fm.CubePrimitive(color=color(rgba[i])).encode(), rgba[i]
        assert p == fm.CubePrimitive(pose=fm.Pose(position=vec(xyz[i]), orientation=quat(q[i]))).encode()
    # a constant is encoded once, as bytes; a set sub-message of zeros is written, empty
    assert fox.vector3(1, (0.0, -0.0, 0.0)) == b"\n\x00" == fm.Pose(position=fm.Vector3()).encode()
    assert fox.color(3, (1.0, 0.0, 0.5, 1.0)) == fm.CubePrimitive(color=color((1.0, 0.0, 0.5, 1.0))).encode()


def test_images_and_timestamps_match_the_sdk():
    images = fox.CompressedImages(TIMES, "fisheye_optical", "jpeg")
    jpeg = b"\xff\xd8" + bytes(range(256)) * 3 + b"\xff\xd9"
    for j, t in enumerate(TIMES.tolist()):
        want = fm.CompressedImage(timestamp=ts(t), frame_id="fisheye_optical", data=jpeg, format="jpeg")
        assert images.message(j, jpeg) == want.encode(), t
        assert (
            images.message(j, b"")
            == fm.CompressedImage(timestamp=ts(t), frame_id="fisheye_optical", format="jpeg").encode()
        )
    assert fox.timestamp(4, 500_000_000) == fm.SceneEntity(lifetime=fm.Duration(sec=0, nsec=500_000_000)).encode()


def test_frame_transforms_laser_scans_and_paths_match_the_sdk():
    n = 40
    t = TIMES[np.arange(n) % len(TIMES)]
    xyz, q = mixed(n, 3), mixed(n, 4)
    for i, b in enumerate(fox.frame_transforms(t, "odom", "base_link", xyz, q)):
        transform = fm.FrameTransform(
            timestamp=ts(t[i]),
            parent_frame_id="odom",
            child_frame_id="base_link",
            translation=vec(xyz[i]),
            rotation=quat(q[i]),
        )
        assert b == fm.FrameTransforms(transforms=[transform]).encode(), i

    with np.errstate(over="ignore"):  # the largest double is an infinity as a float32, as a LiDAR may give
        ranges = mixed(n, 7).astype(np.float32)
    a0 = np.r_[0.0, RNG.normal(size=n - 1)].astype(np.float32)
    inc = np.r_[0.0, np.full(n - 1, 0.0175)].astype(np.float32)
    origin = fm.Pose(position=fm.Vector3(), orientation=fm.Quaternion(w=1.0))
    for i, b in enumerate(fox.laser_scans(t, "laser", a0, inc, ranges)):
        want = fm.LaserScan(
            timestamp=ts(t[i]),
            frame_id="laser",
            pose=origin,
            start_angle=float(a0[i]),
            end_angle=float(a0[i]) + float(inc[i]) * 6,
            ranges=ranges[i].astype(np.float64).tolist(),
        )
        assert b == want.encode(), i
    (no_beams,) = fox.laser_scans(t[:1], "laser", a0[:1], inc[:1], np.zeros((1, 0), np.float32))
    assert no_beams == fm.LaserScan(timestamp=ts(t[0]), frame_id="laser", pose=origin).encode()

    yaw = mixed(n, 1)[:, 0]
    yaw[~np.isfinite(yaw)] = 0.0
    planar = fox.planar_quat(yaw)
    assert planar[:, 2].tolist() == [math.sin(y / 2.0) for y in yaw.tolist()]  # the C library's, bit for bit
    poses = fox.pose_entries(3, xyz, planar)
    heads = fox.poses_in_frame_heads(t, "odom")
    for i in (0, 1, n - 1):
        path = heads[i] + bytes(poses.head(i + 1))
        want = [fm.Pose(position=vec(xyz[j]), orientation=quat(planar[j])) for j in range(i + 1)]
        assert path == fm.PosesInFrame(timestamp=ts(t[i]), frame_id="odom", poses=want).encode(), i


def test_image_annotations_match_the_sdk():
    t = TIMES[:6]
    frame_of_box = np.array([0, 0, 2, 3, 3, 3])  # frames 1, 4 and 5 have no boxes
    xyxy = np.abs(mixed(6, 4))
    xyxy[0] = (0.0, 2.0, 10.0, 20.0)  # a box at u = 0 and one whose label lands at v = 0
    labels = ["7", "-", "12", "ü", "", "3"]
    rgb = RNG.integers(0, 256, (6, 3)).astype(np.float64)
    rgb[1] = (200, 200, 200)
    got = fox.image_annotations(t, frame_of_box, xyxy, labels, rgb)
    for f in range(len(t)):
        points, texts = [], []
        for k in np.flatnonzero(frame_of_box == f).tolist():
            u0, v0, u1, v1 = map(float, xyxy[k])
            c = fm.Color(r=rgb[k, 0] / 255.0, g=rgb[k, 1] / 255.0, b=rgb[k, 2] / 255.0, a=1.0)
            points.append(
                fm.PointsAnnotation(
                    timestamp=ts(t[f]),
                    type=fm.PointsAnnotationType.LineLoop,
                    thickness=2.0,
                    outline_color=c,
                    points=[fm.Point2(x=u, y=v) for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))],
                )
            )
            texts.append(
                fm.TextAnnotation(
                    timestamp=ts(t[f]),
                    position=fm.Point2(x=u0, y=v0 - 2.0),
                    text=labels[k],
                    font_size=14.0,
                    text_color=c,
                    background_color=fm.Color(r=0.0, g=0.0, b=0.0, a=0.6),
                )
            )
        assert got[f] == fm.ImageAnnotations(timestamp=ts(t[f]), points=points, texts=texts).encode(), f
    assert fox.image_annotations(t, np.zeros(0, np.int64), np.zeros((0, 4)), [], np.zeros((0, 3))) == [
        fm.ImageAnnotations(timestamp=ts(x)).encode() for x in t.tolist()
    ]


def test_scene_entities_with_trails_match_the_sdk():
    n = 12
    t = TIMES[np.arange(n) % len(TIMES)]
    xyz, q, fill, ink = mixed(n, 3), mixed(n, 4), mixed(n, 4), mixed(n, 4)
    trail_xyz = mixed(30, 3)
    points = fox.point_entries(trail_xyz).pack()
    starts = RNG.integers(0, 30, n)
    stops = np.minimum(starts + RNG.integers(0, 8, n), 30)  # runs of 0 to 7 points
    has_line = np.arange(n) % 3 != 0
    labels = [f"{k} ({abs(float(xyz[k, 0])):.1f} m)" if k % 2 else "" for k in range(n)]
    ids = wire.string(3, [f"pedestrian/{k}" for k in range(n)])
    metadata = wire.rows(fox.key_values(6, "track_id", [str(k) if k else "" for k in range(n)]), n)
    entities = fox.scene_entities(
        t,
        "odom",
        ids,
        500_000_000,
        metadata,
        fox.cube_primitive(8, xyz, q, (0.2, 0.2, 0.01), fill),
        fox.cylinder_primitive(10, xyz, (0.5, 0.5, 1.7), fill),
        wire.rows(fox.line_primitive(11, points.runs(starts, stops), ink), n).only(has_line),
        fox.text_primitive(13, xyz, labels, ink),
    )
    for k, b in enumerate(entities.tolist()):
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            thickness=0.04,
            pose=fm.Pose(position=fm.Vector3(), orientation=fm.Quaternion(w=1.0)),
            color=color(ink[k]),
            points=[fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in trail_xyz[starts[k] : stops[k]]],
        )
        entity = fm.SceneEntity(
            timestamp=ts(t[k]),
            frame_id="odom",
            id=f"pedestrian/{k}",
            lifetime=fm.Duration(sec=0, nsec=500_000_000),
            metadata=[fm.KeyValuePair(key="track_id", value=str(k) if k else "")],
            cubes=[
                fm.CubePrimitive(
                    pose=fm.Pose(position=vec(xyz[k]), orientation=quat(q[k])),
                    size=fm.Vector3(x=0.2, y=0.2, z=0.01),
                    color=color(fill[k]),
                )
            ],
            cylinders=[
                fm.CylinderPrimitive(
                    pose=fm.Pose(position=vec(xyz[k]), orientation=fm.Quaternion(w=1.0)),
                    size=fm.Vector3(x=0.5, y=0.5, z=1.7),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=color(fill[k]),
                )
            ],
            lines=[line] if has_line[k] else [],
            texts=[
                fm.TextPrimitive(
                    pose=fm.Pose(position=vec(xyz[k]), orientation=fm.Quaternion(w=1.0)),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=color(ink[k]),
                    text=labels[k],
                )
            ],
        )
        assert b == fm.SceneUpdate(entities=[entity]).encode(), k
    update = entities.spans(np.array([0, 5]), np.array([5, n]))  # an update is its entities' entries
    assert update == [b"".join(entities.tolist()[:5]), b"".join(entities.tolist()[5:])]


def test_the_schemas_are_the_ones_the_sdk_typed_channels_carry():
    from foxglove.channels import (
        CompressedImageChannel,
        FrameTransformsChannel,
        ImageAnnotationsChannel,
        LaserScanChannel,
        PosesInFrameChannel,
        SceneUpdateChannel,
    )

    ctx = foxglove.Context()
    for cls in (
        CompressedImageChannel,
        FrameTransformsChannel,
        ImageAnnotationsChannel,
        LaserScanChannel,
        PosesInFrameChannel,
        SceneUpdateChannel,
    ):
        typed = cls(f"/{cls.__name__}", context=ctx).schema()
        ours = fox.schema(cls.__name__.removesuffix("Channel"))
        assert (ours.name, ours.encoding, ours.data) == (typed.name, typed.encoding, typed.data)
        assert ours.name.startswith("foxglove.") and ours.encoding == "protobuf"


def test_protobuf_reads_the_values_back():
    ranges = np.array([[0.0, -0.0, math.nan, math.inf, 1.5]], np.float32)
    (b,) = fox.laser_scans(TIMES[6:7], "laser", np.float32([-1.5]), np.float32([0.25]), ranges)
    scan = decoder("LaserScan").FromString(b)
    assert (scan.timestamp.seconds, scan.timestamp.nanos) == divmod(int(TIMES[6]), 10**9)
    assert scan.frame_id == "laser" and scan.pose.orientation.w == 1.0 and scan.pose.HasField("position")
    assert (scan.start_angle, scan.end_angle) == (-1.5, -1.5 + 0.25 * 4)
    got = np.array(scan.ranges)
    assert np.array_equal(got, ranges[0].astype(np.float64), equal_nan=True)
    assert math.copysign(1.0, got[1]) == -1.0  # packed doubles keep their bits

    (transforms,) = fox.frame_transforms(TIMES[:1], "odom", "base_link", np.array([[-0.0, 2.0, 0.0]]), [[0, 0, 0, 1]])
    (tf,) = decoder("FrameTransforms").FromString(transforms).transforms
    assert (tf.parent_frame_id, tf.child_frame_id) == ("odom", "base_link")
    assert (tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.w) == (0.0, 2.0, 0.0, 1.0)
    assert tf.HasField("timestamp") and tf.timestamp.seconds == 0


def test_rows_take_only_and_runs():
    points = fox.point_entries(np.arange(1, 19, dtype=np.float64).reshape(6, 3)).pack()
    runs = points.runs(np.array([0, 2, 5]), np.array([2, 2, 6]))  # two points, none, one
    assert runs.lengths.tolist() == [2 * 29, 0, 29]
    picked = runs.take(np.array([2, 0])).only(np.array([True, False]))
    assert picked.pack().tolist() == [points.tolist()[5], b""]
    mixed_rows = wire.cat(b"\x08\x01", runs, wire.string(6, ["a", "", "bc"]))
    assert mixed_rows.pack().tolist() == [
        b"\x08\x01" + b"".join(points.tolist()[:2]) + b"\x32\x01a",
        b"\x08\x01",
        b"\x08\x01" + points.tolist()[5] + b"\x32\x02bc",
    ]


def test_fields_past_15_take_two_byte_keys_as_protobuf_writes_them():
    proto = descriptor_pb2.FileDescriptorProto(name="wide.proto", package="t", syntax="proto3")
    wide = proto.message_type.add(name="Wide")
    for name, number, kind in (("a", 1, "TYPE_DOUBLE"), ("b", 20, "TYPE_DOUBLE"), ("c", 21, "TYPE_INT64")):
        wide.field.add(name=name, number=number, type=getattr(descriptor_pb2.FieldDescriptorProto, kind))
    wide.field.add(name="d", number=300, type=descriptor_pb2.FieldDescriptorProto.TYPE_STRING)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(proto)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("t.Wide"))
    n = 30
    v = mixed(n, 2)
    v[v == 0] = 0.0  # protobuf's own writer keeps a -0.0 that prost leaves out: compare the rest
    c = RNG.integers(-(2**40), 2**40, n)
    c[:3] = 0
    d = [f"row {i}" * (i % 3) for i in range(n)]
    got = wire.cat(wire.doubles((1, 20), v), wire.varint(21, c), wire.string(300, d))
    for i, b in enumerate(packed(got, n)):
        want = cls(a=v[i, 0], b=v[i, 1], c=int(c[i]), d=d[i]).SerializeToString()
        assert b == want, i
        assert cls.FromString(b).d == d[i]
