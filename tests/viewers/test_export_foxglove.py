"""``export --format foxglove``: each MCAP is read back with the ``mcap`` reader and the protobuf decoders
(``mcap-protobuf-support`` builds them from the schemas stored in the file), compared value by value with the
dataset, and validated record by record (chunk and data-section CRCs, the summary CRC, chunk and message indexes,
statistics)."""

from __future__ import annotations

import json
import math
import shutil
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest

from huron_data.errors import UsageError
from huron_data.format.reader import Dataset
from huron_data.geometry import velocities_from_poses
from huron_data.stage import OptionError

foxglove = pytest.importorskip("foxglove", reason="the foxglove tests need the [foxglove] extra")
mcap_protobuf = pytest.importorskip("mcap_protobuf", reason="the foxglove tests need the [foxglove] extra")

from mcap.opcode import Opcode  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import Footer, Message  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from huron_data.exports.foxglove import (  # noqa: E402
    JSON_SCHEMAS,
    LAYOUT,
    MARKER,
    FoxgloveExportOptions,
    run_export_foxglove,
)
from tests.viewers.layout_picture import draw, panels, topics  # noqa: E402

EPISODES = ("episode_000", "episode_001")


def validate_mcap(path: Path) -> dict[str, int]:
    """The mcap library's own checks, plus the summary CRC and the indexes; returns messages per topic."""
    data = path.read_bytes()
    assert data[:8] == data[-8:] == b"\x89MCAP0\r\n"
    records = list(StreamReader(str(path), validate_crcs=True).records)  # chunk CRCs and the data-section CRC
    footer = records[-1]
    assert isinstance(footer, Footer) and footer.summary_start > 0
    assert footer.summary_crc == zlib.crc32(data[footer.summary_start : len(data) - 8 - 4])
    streamed = Counter(r.channel_id for r in records if isinstance(r, Message))
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        for ci in summary.chunk_indexes:
            assert data[ci.chunk_start_offset] == Opcode.CHUNK
            for offset in ci.message_index_offsets.values():
                assert data[offset] == Opcode.MESSAGE_INDEX
        assert summary.statistics.message_count == sum(streamed.values())
        assert summary.statistics.channel_message_counts == dict(streamed)
        indexed = Counter(ch.id for _, ch, _ in reader.iter_messages())  # through the chunk and message indexes
        assert indexed == streamed
        return {summary.channels[k].topic: v for k, v in streamed.items()}


def read_topics(path: Path) -> dict[str, list[tuple[int, object]]]:
    """(log time, decoded message) per topic, protobuf through decoders built from the file's own schemas."""
    factory = DecoderFactory()
    out: dict[str, list[tuple[int, object]]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding == "protobuf":
                decoded = factory.decoder_for("protobuf", schema)(message.data)
            else:
                decoded = json.loads(message.data)
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


@pytest.fixture(scope="module")
def export(viewer_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("foxglove") / "export"
    report = run_export_foxglove(
        viewer_world["dataset"], FoxgloveExportOptions(out=out, chain=0, workers=2), progress=False
    )
    assert report.ok, report.results
    return {"out": out, "report": report, "ds": Dataset(viewer_world["dataset"])}


def test_every_mcap_passes_validation_and_counts_equal_the_dataset(export):
    ds = export["ds"]
    for ep in EPISODES:
        counts = validate_mcap(export["out"] / f"{ep}.mcap")
        meta = ds.episode_meta(ep)
        ped = ds.table("pedestrians", ep)
        ar = ds.table("ar_detections", ep)
        want = {
            **{
                f"/camera/{cam}/{kind}": meta.counts.frames[cam]
                for cam in ("spherical", "fisheye")
                for kind in ("image", "boxes")
            },
            "/scan": meta.counts.rows("scan"),
            "/tf": meta.counts.rows("odometry"),
            "/robot/velocity": meta.counts.rows("odometry"),
            "/bumper": meta.counts.rows("bumper"),
            "/pedestrians": len(set(ped["t_ns"].to_pylist())),
            "/pedestrians/nearest": len(set(ped["t_ns"].to_pylist())),
            "/ar/detections": len(set(ar.filter(pc.is_valid(ar["bx"]))["t_ns"].to_pylist())),
            "/tf_static": 1,
            "/graph": 1,
            "/chain": 1,
        }
        anchors = ds.derived_table("chain_anchors")
        if pc.sum(pc.equal(anchors["episode_id"], ep)).as_py():
            want["/ar/anchors"] = 1
        path = counts.pop("/robot/path")
        assert abs(path - meta.duration_s) <= 2  # the path so far, once a second
        assert counts == want


def test_every_schema_is_a_foxglove_well_known_schema(export):
    import foxglove.messages as fm

    with open(export["out"] / "episode_000.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if channel.topic in JSON_SCHEMAS:  # the scalars: plain JSON messages with a JSON Schema
            assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema")
            assert schema.name == JSON_SCHEMAS[channel.topic][0]
            continue
        assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf"), channel.topic
        assert schema.name.startswith("foxglove."), schema.name
        assert schema.data == getattr(fm, schema.name.split(".", 1)[1]).get_schema().data, schema.name


def test_poses_images_and_scans_equal_the_source(export):
    ds, ep = export["ds"], "episode_000"
    topics = read_topics(export["out"] / f"{ep}.mcap")
    odo = ds.table("odometry", ep)
    order = np.argsort(odo["t_ns"].to_numpy(), kind="stable")
    t = odo["t_ns"].to_numpy()[order]
    x, y, yaw = (odo[c].to_numpy()[order] for c in ("x", "y", "yaw"))
    tf = topics["/tf"]
    assert [lt for lt, _ in tf] == t.tolist()
    for k in (0, len(tf) // 2, len(tf) - 1):
        (tr,) = tf[k][1].transforms
        assert (tr.parent_frame_id, tr.child_frame_id) == ("odom", "base_link")
        assert tr.timestamp.seconds * 10**9 + tr.timestamp.nanos == t[k]
        assert (tr.translation.x, tr.translation.y) == pytest.approx((x[k], y[k]), abs=1e-12)
        assert 2 * np.arctan2(tr.rotation.z, tr.rotation.w) == pytest.approx(yaw[k], abs=1e-9)
    (static,) = topics["/tf_static"]
    edges = {(e["parent"], e["child"]) for e in ds.episode_meta(ep).extrinsics.edges}
    assert {(tr.parent_frame_id, tr.child_frame_id) for tr in static[1].transforms} == edges
    v, omega = velocities_from_poses(t, x, y, yaw)
    vel = topics["/robot/velocity"]
    np.testing.assert_allclose([m["v"] for _, m in vel], v, atol=1e-12)
    np.testing.assert_allclose([m["omega"] for _, m in vel], omega, atol=1e-12)
    path = topics["/robot/path"][-1][1]
    assert path.frame_id == "odom" and path.poses[-1].position.x == pytest.approx(x[-1], abs=1e-12)

    scan = ds.table("scan", ep)
    got = topics["/scan"]
    for k in (0, scan.num_rows // 2, scan.num_rows - 1):
        msg = got[k][1]
        want = np.asarray(scan["ranges"][k].as_py(), dtype=np.float32)
        have = np.asarray(msg.ranges, dtype=np.float64)
        assert np.array_equal(have.astype(np.float32), want, equal_nan=True)
        assert msg.frame_id == "laser"
        assert msg.start_angle == pytest.approx(scan["angle_min"][k].as_py())
        assert msg.end_angle == pytest.approx(
            scan["angle_min"][k].as_py() + scan["angle_increment"][k].as_py() * (len(want) - 1), abs=1e-6
        )

    for cam in ("spherical", "fisheye"):
        frames = ds.frames(ep, cam)
        images = topics[f"/camera/{cam}/image"]
        for k in (0, frames.num_rows - 1):
            msg = images[k][1]
            assert msg.data == ds.image(ep, cam, int(frames["frame_index"][k].as_py()))  # copied, not re-encoded
            assert msg.format == "jpeg" and msg.frame_id == ds.episode_meta(ep).cameras[cam].frame_id


def test_pedestrians_and_boxes_equal_the_tracks_and_detections(export):
    ds, ep = export["ds"], "episode_000"
    topics = read_topics(export["out"] / f"{ep}.mcap")
    ped = ds.table("pedestrians", ep)
    t0 = sorted(set(ped["t_ns"].to_pylist()))[len(set(ped["t_ns"].to_pylist())) // 2]
    at = ped.filter(pc.equal(ped["t_ns"], t0))
    (update,) = [m for lt, m in topics["/pedestrians"] if lt == t0]
    got = {e.id: (e.cylinders[0].pose.position.x, e.cylinders[0].pose.position.y) for e in update.entities}
    want = {
        f"pedestrian/{k}": (px, py)
        for k, px, py in zip(at["track_id"].to_pylist(), at["x"].to_pylist(), at["y"].to_pylist())
    }
    assert got.keys() == want.keys()
    for k in want:
        assert got[k] == pytest.approx(want[k], abs=1e-12)
    assert all(e.frame_id == "odom" and e.lifetime.nanos > 0 for e in update.entities)
    det = ds.table("detections", ep)
    cam = det.filter(pc.and_(pc.equal(det["sensor"], "spherical"), pc.is_valid(det["box_u0"])))
    boxes = topics["/camera/spherical/boxes"]
    assert sum(len(m.points) for _, m in boxes) == cam.num_rows > 0
    assert sorted(tx.text for _, m in boxes for tx in m.texts) == sorted(
        "-" if t is None else str(t) for t in cam["track_id"].to_pylist()
    )
    images = {lt for lt, _ in topics["/camera/spherical/image"]}
    assert {lt for lt, _ in boxes} == images  # every frame has its annotations message, boxes or none


def _sdk_message(msg):
    """The Foxglove SDK's message object holding the values of the decoded protobuf message ``msg``: encoded by
    the SDK, it gives the bytes the SDK would have written for these values."""
    import foxglove.messages as fm

    if msg.DESCRIPTOR.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        cls = fm.Timestamp if msg.DESCRIPTOR.name == "Timestamp" else fm.Duration
        return cls(sec=msg.seconds, nsec=msg.nanos)
    fields = {}
    for fd in msg.DESCRIPTOR.fields:
        value = getattr(msg, fd.name)
        if fd.type == fd.TYPE_MESSAGE:
            if fd.is_repeated:
                fields[fd.name] = [_sdk_message(v) for v in value]
            elif msg.HasField(fd.name):  # a sub-message that was written, however empty
                fields[fd.name] = _sdk_message(value)
        elif fd.type == fd.TYPE_ENUM:  # LinePrimitive.Type -> LinePrimitiveLineType.LineStrip, ...
            member = "".join(w.title() for w in fd.enum_type.values_by_number[value].name.split("_"))
            owner = fd.containing_type.name
            enum = next(getattr(fm, n) for n in dir(fm) if n.startswith(owner) and hasattr(getattr(fm, n), member))
            fields[fd.name] = getattr(enum, member)
        else:
            fields[fd.name] = list(value) if fd.is_repeated else value
    return getattr(fm, msg.DESCRIPTOR.name)(**fields)


def test_every_message_is_the_bytes_the_sdk_encodes_for_its_values(export):
    factory = DecoderFactory()
    seen = Counter()
    with open(export["out"] / "episode_000.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "protobuf":
                continue
            decoded = factory.decoder_for("protobuf", schema)(message.data)
            assert _sdk_message(decoded).encode() == message.data, (channel.topic, message.log_time)
            seen[schema.name] += 1
    assert {"foxglove.FrameTransforms", "foxglove.LaserScan", "foxglove.SceneUpdate", "foxglove.PosesInFrame"} <= set(
        seen
    )
    assert {"foxglove.CompressedImage", "foxglove.ImageAnnotations"} <= set(seen)


def _json(values) -> list:
    """What the JSON topics hold for ``values``: the number, or null where it is not finite."""
    return [v if math.isfinite(v) else None for v in np.asarray(values, np.float64).tolist()]


def test_every_bulk_message_decodes_to_the_dataset(export):
    """Every message of the streams the writer encodes in bulk, decoded by protobuf, against the dataset: poses,
    scans, AR tags, images and the scalars exactly; pedestrians against the tracks (trails and boxes against what
    the scene derives: the trail's rows, the boxes at the logged image size)."""
    from huron_data.geometry import yaw_to_quat
    from huron_data.viewers.scene import INTERACTION_COLOR, EpisodeScene, track_color

    ds, ep = export["ds"], "episode_000"
    got = read_topics(export["out"] / f"{ep}.mcap")
    scene = EpisodeScene(ds, ep, chain=0)

    odo = ds.table("odometry", ep)
    order = np.argsort(odo["t_ns"].to_numpy(), kind="stable")
    t, x, y, z, yaw = (odo[c].to_numpy()[order] for c in ("t_ns", "x", "y", "z", "yaw"))
    quat = yaw_to_quat(yaw)
    assert [lt for lt, _ in got["/tf"]] == t.tolist()
    for k, (_, msg) in enumerate(got["/tf"]):
        (tr,) = msg.transforms
        assert tr.timestamp.seconds * 10**9 + tr.timestamp.nanos == t[k]
        assert (tr.translation.x, tr.translation.y, tr.translation.z) == (x[k], y[k], z[k])
        assert (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w) == tuple(quat[k])

    def planar(j):
        return (x[j], y[j], z[j], 0.0, 0.0, math.sin(yaw[j] / 2.0), math.cos(yaw[j] / 2.0))

    step = (t - scene.lo_ns) // 500_000_000  # the path drawn: one pose every 0.5 s, the message's own pose last
    drawn = np.flatnonzero(np.r_[True, step[1:] != step[:-1]])
    for lt, msg in got["/robot/path"]:
        k = int(np.searchsorted(t, lt))
        poses = [
            (p.position.x, p.position.y, p.position.z, *(getattr(p.orientation, c) for c in "xyzw")) for p in msg.poses
        ]
        assert msg.frame_id == "odom" and poses == [planar(j) for j in drawn[drawn < k]] + [planar(k)]

    scan = ds.table("scan", ep)
    assert len(got["/scan"]) == scan.num_rows
    for k, (lt, msg) in enumerate(got["/scan"]):
        want = np.asarray(scan["ranges"][k].as_py(), dtype=np.float32).astype(np.float64)
        assert lt == scan["t_ns"][k].as_py() and np.array_equal(np.asarray(msg.ranges), want, equal_nan=True)
        a0, inc = (float(np.float32(scan[c][k].as_py())) for c in ("angle_min", "angle_increment"))
        assert (msg.start_angle, msg.end_angle) == (a0, a0 + inc * (len(want) - 1))

    updates = got["/pedestrians"]
    assert [lt for lt, _ in updates] == sorted({int(v) for tr in scene.tracks for v in tr.t_ns})
    entities = 0
    for lt, msg in updates:
        at = [tr for tr in scene.tracks if lt in tr.t_ns]
        assert [e.id for e in msg.entities] == [f"pedestrian/{tr.track_id}" for tr in at]
        for e, tr in zip(msg.entities, at):
            k = int(np.searchsorted(tr.t_ns, lt))
            close = bool(tr.close[k])
            (cyl,) = e.cylinders
            assert (cyl.pose.position.x, cyl.pose.position.y, cyl.pose.position.z) == (tr.xy[k, 0], tr.xy[k, 1], 0.85)
            (text,) = e.texts
            assert text.text == (f"{tr.track_id} ({tr.distance[k]:.1f} m)" if close else str(tr.track_id))
            rgb = INTERACTION_COLOR if close else track_color(tr.track_id)
            assert (text.color.r, text.color.g, text.color.b, text.color.a) == (*(c / 255.0 for c in rgb), 1.0)
            assert cyl.color.a == 0.8 and [(m.key, m.value) for m in e.metadata] == [("track_id", str(tr.track_id))]
            assert (e.timestamp.seconds * 10**9 + e.timestamp.nanos, e.frame_id) == (lt, "odom")
            if k == 0:
                assert not e.lines
            else:
                (line,) = e.lines
                assert [(p.x, p.y, p.z) for p in line.points] == [(px, py, 0.02) for px, py in scene.trail(tr, k)]
            entities += 1
    assert entities == sum(len(tr.t_ns) for tr in scene.tracks) > 0

    ar = scene.ar_detections
    assert len(got["/ar/detections"]) == len(scene.ar_groups) > 0
    for (lt, msg), (t_group, rows) in zip(got["/ar/detections"], scene.ar_groups):
        assert lt == t_group and [e.id for e in msg.entities] == [f"ar/{v}" for v in ar["tag_id"][rows].tolist()]
        for e, xyz, q in zip(msg.entities, ar["xyz"][rows], ar["quat"][rows]):
            (cube,) = e.cubes
            p, o = cube.pose.position, cube.pose.orientation
            assert (p.x, p.y, p.z, o.x, o.y, o.z, o.w) == (*xyz, *q) and e.frame_id == "base_link"
            assert (e.texts[0].pose.position.z, e.texts[0].text) == (xyz[2] + 0.25, e.id.replace("ar/", "tag "))

    for cam in ("spherical", "fisheye"):
        frames, boxes = scene.frames(cam), scene.boxes(cam)
        images, annotations = got[f"/camera/{cam}/image"], got[f"/camera/{cam}/boxes"]
        assert [lt for lt, _ in images] == [lt for lt, _ in annotations] == frames.t_ns.tolist()
        for (_, image), (_, ann), idx in zip(images, annotations, frames["frame_index"].tolist()):
            assert image.data == ds.image(ep, cam, idx) and image.format == "jpeg"
            bx = boxes.get(idx)
            corners = [[(p.x, p.y) for p in outline.points] for outline in ann.points]
            assert corners == ([] if bx is None else [[(a, b), (c, b), (c, d), (a, d)] for a, b, c, d in bx.xyxy])
            labels = [] if bx is None else [str(i) if i >= 0 else "-" for i in bx.track_ids.tolist()]
            assert [tx.text for tx in ann.texts] == labels

    v, omega = velocities_from_poses(t, x, y, yaw)
    assert [(m["v"], m["omega"]) for _, m in got["/robot/velocity"]] == list(zip(_json(v), _json(omega)))
    bumper = ds.table("bumper", ep)
    assert [(m["left"], m["right"]) for _, m in got["/bumper"]] == list(
        zip(bumper["left"].to_pylist(), bumper["right"].to_pylist())
    )
    nearest = [m["distance_m"] for _, m in got["/pedestrians/nearest"]]
    assert nearest == _json(scene.nearest_pedestrian["distance"])


def test_marker_layout_and_readme(export):
    out = export["out"]
    marker = json.loads((out / MARKER).read_text())
    assert marker["format"] == "huron-export" and marker["export_format"] == "foxglove"
    assert marker["status"] == "complete" and set(marker["episodes"]) == set(EPISODES)
    for entry in marker["episodes"].values():
        assert entry["bytes"] == (out / entry["file"]).stat().st_size
        assert entry["messages"] == validate_mcap(out / entry["file"])
    assert not (out / ".staging").exists()
    layout = json.loads((out / LAYOUT).read_text())
    text = json.dumps(layout)
    assert {"Image", "Plot"} <= {p for p in _panel_types(layout)} and len(list(_panel_types(layout))) >= 4
    for topic in ("/camera/spherical/image", "/camera/spherical/boxes", "/scan", "/pedestrians", "/robot/velocity.v"):
        assert topic in text
    assert "huron-data export" in (out / "README.md").read_text()


def test_layout_panels_tile_the_window_and_show_topics_the_files_have(export, tmp_path):
    layout = json.loads((export["out"] / LAYOUT).read_text())
    placed = panels(layout["content"])
    assert sum(w * h for (_, _, w, h), _ in placed) == pytest.approx(1.0)
    written = set(validate_mcap(export["out"] / "episode_000.mcap"))
    for _, panel in placed:
        for topic in topics(panel):
            assert topic in written or topic.rsplit(".", 1)[0] in written, topic
    assert draw(layout, tmp_path / "layout.png").stat().st_size > 10_000


def _panel_types(node):
    if isinstance(node, dict):
        if node.get("type") == "panel":
            yield node["panelType"]
        for v in node.values():
            yield from _panel_types(v)
    elif isinstance(node, list):
        for v in node:
            yield from _panel_types(v)


def test_a_second_run_skips_what_is_done_and_an_option_change_redoes_it(export, viewer_world):
    out = export["out"]
    before = {ep: (out / f"{ep}.mcap").stat().st_mtime_ns for ep in EPISODES}
    again = run_export_foxglove(viewer_world["dataset"], FoxgloveExportOptions(out=out, chain=0), progress=False)
    assert [r.status for r in again.results] == ["skipped", "skipped"]
    assert {ep: (out / f"{ep}.mcap").stat().st_mtime_ns for ep in EPISODES} == before
    redo = run_export_foxglove(
        viewer_world["dataset"],
        FoxgloveExportOptions(out=out, chain=0, trail_s=1.0, episodes=("episode_001",)),
        progress=False,
    )
    assert [(r.episode_id, r.status) for r in redo.results] == [("episode_001", "done")]
    assert not (out / "episode_000.mcap").exists()  # the export holds what the last run asked for
    marker = json.loads((out / MARKER).read_text())
    assert set(marker["episodes"]) == {"episode_001"} and marker["status"] == "complete"


def test_a_failed_episode_leaves_no_file_and_the_export_incomplete(viewer_world, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(viewer_world["dataset"], broken)
    images = broken / "episodes" / "episode_001" / "images" / "fisheye.mcap"
    with open(images, "r+b") as f:
        f.truncate(images.stat().st_size // 2)
    out = tmp_path / "out"
    report = run_export_foxglove(broken, FoxgloveExportOptions(out=out), progress=False)
    assert [(r.episode_id, r.status) for r in report.results] == [("episode_000", "done"), ("episode_001", "failed")]
    assert "fisheye.mcap" in report.failed[0].reason and "huron-data validate" in report.failed[0].reason
    assert sorted(p.name for p in out.glob("*.mcap")) == ["episode_000.mcap"]
    assert not (out / ".staging").exists()
    marker = json.loads((out / MARKER).read_text())
    assert marker["status"] == "incomplete" and set(marker["episodes"]) == {"episode_000"}
    validate_mcap(out / "episode_000.mcap")


def test_bad_input_is_one_clear_error(viewer_world, tmp_path):
    root = viewer_world["dataset"]
    with pytest.raises(UsageError, match="no complete episode 'nope'"):
        run_export_foxglove(root, FoxgloveExportOptions(out=tmp_path / "a", episodes=("nope",)), progress=False)
    with pytest.raises(UsageError, match="has no chained pairs.*huron-data chain"):
        run_export_foxglove(viewer_world["bare"], FoxgloveExportOptions(out=tmp_path / "b", chain=0), progress=False)
    with pytest.raises(UsageError, match="lies inside the dataset"):
        run_export_foxglove(root, FoxgloveExportOptions(out=root / "fox"), progress=False)
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not empty and not a huron-data export"):
        run_export_foxglove(root, FoxgloveExportOptions(out=tmp_path / "c"), progress=False)
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["notes.txt"]
    with pytest.raises(OptionError, match="compression") as err:
        FoxgloveExportOptions(out=tmp_path / "d", compression="bz2")
    assert err.value.option == "compression"
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_dataset_without_pedestrians_exports_without_them(viewer_world, tmp_path):
    report = run_export_foxglove(
        viewer_world["bare"], FoxgloveExportOptions(out=tmp_path / "bare", episodes=("episode_000",)), progress=False
    )
    assert report.ok and any("no pedestrian tracks" in w for w in report.warnings)
    counts = validate_mcap(tmp_path / "bare" / "episode_000.mcap")
    assert "/pedestrians" not in counts and "/camera/spherical/boxes" not in counts
    assert (
        counts["/camera/spherical/image"]
        == Dataset(viewer_world["bare"]).episode_meta("episode_000").counts.frames["spherical"]
    )


def test_the_export_command_writes_foxglove_and_a_second_writer_is_refused(viewer_world, tmp_path):
    import subprocess
    import sys

    from huron_data.format.manifest import writer_lock

    out = tmp_path / "fox_cli"
    cmd = [
        sys.executable,
        "-m",
        "cli.main",
        "export",
        str(viewer_world["dataset"]),
        "--format",
        "foxglove",
        "-o",
        str(out),
        "--end",
        "4",
        "-q",
    ]
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "2 MCAP files (2 written, 0 unchanged)" in done.stdout and (out / "layout.json").is_file()
    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert again.returncode == 0 and "(0 written, 2 unchanged)" in again.stdout
    with writer_lock(out, "test", heal=False):
        busy = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert busy.returncode != 0 and "is being written by test" in busy.stderr
    assert len(busy.stderr.strip().splitlines()) == 1 and "Traceback" not in busy.stderr
    bad = subprocess.run([*cmd[:-3], "--trail", "-1"], cwd=tmp_path, capture_output=True, text=True)
    assert bad.returncode == 2 and "--trail" in bad.stderr and "Traceback" not in bad.stderr
