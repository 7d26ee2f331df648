"""Recordings written in tmp_path with rosbags' writers and the mcap library, and malformed files."""

from __future__ import annotations

import sqlite3
import struct

import pytest
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Rosbag1Reader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores

from huron_data.errors import ReaderError, UsageError
from huron_data.readers import open_recording
from tests.bagfactory import T0, make_bumper, make_odom, typestore_with_shipped, write_ros1, write_ros2

CUSTOM = {"/bumper": "ca_msgs/msg/Bumper", "/ar_pose_marker": "ar_track_alvar_msgs/msg/AlvarMarkers"}


def test_ros1_custom_types_embedded(tmp_path):
    path = write_ros1(tmp_path / "custom.bag", CUSTOM, 6)
    with open_recording(path) as rec:
        assert {t: (i.msgtype, i.count, i.definition_source) for t, i in rec.topics.items()} == {
            "/bumper": ("ca_msgs/msg/Bumper", 6, "embedded"),
            "/ar_pose_marker": ("ar_track_alvar_msgs/msg/AlvarMarkers", 6, "embedded"),
        }
        bumpers = [rec.deserialize(m) for m in rec.iter_messages(["/bumper"])]
        markers = [rec.deserialize(m) for m in rec.iter_messages(["/ar_pose_marker"])]
    assert [b.is_left_pressed for b in bumpers] == [False, True, False, True, False, True]
    assert bumpers[5].light_signal_right == 55 and bumpers[5].header.seq == 5
    assert markers[2].markers[0].id == 9 and markers[2].markers[0].pose.pose.position.x == 3.0
    assert markers[0].header.frame_id == "fisheye_optical"


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_without_definitions_uses_shipped_msg(tmp_path, storage):
    path = write_ros2(tmp_path / "bag", {**CUSTOM, "/odom": "nav_msgs/msg/Odometry"}, 4, storage=storage, embed=False)
    with open_recording(path) as rec:
        assert rec.kind == f"ros2-{storage}"
        assert rec.topics["/bumper"].definition_source == "shipped"
        assert rec.topics["/ar_pose_marker"].definition_source == "shipped"
        assert rec.topics["/odom"].definition_source == "embedded"
        msgs = list(rec.iter_messages())
        assert len(msgs) == 12 and all(m.encoding == "cdr" for m in msgs)
        bumper = rec.deserialize(next(m for m in msgs if m.topic == "/bumper" and m.t_ns == T0 + 30_000_000))
        assert bumper.light_signal_front_left == 31 and bumper.is_left_pressed and bumper.is_right_pressed
        marker = rec.deserialize(next(m for m in msgs if m.topic == "/ar_pose_marker"))
        assert marker.markers[0].confidence == 3 and marker.markers[0].pose.header.frame_id == "fisheye_optical"


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bare_storage_file_without_metadata(tmp_path, storage):
    bag = write_ros2(tmp_path / "bag", CUSTOM, 3, storage=storage, embed=False)
    suffix = ".db3" if storage == "sqlite3" else ".mcap"
    (storage_file,) = bag.glob(f"*{suffix}")
    moved = storage_file.rename(tmp_path / "renamed.dat")  # detection is by magic bytes, not suffix
    with open_recording(moved) as rec:
        assert rec.kind == f"ros2-{storage}"
        assert rec.message_count == 6
        assert rec.deserialize(next(rec.iter_messages(["/bumper"]))).light_signal_left == 0


def test_unknown_type_reads_raw_but_not_decoded(tmp_path):
    path = write_ros2(tmp_path / "bag", CUSTOM, 2, storage="sqlite3", embed=False)
    con = sqlite3.connect(next(path.glob("*.db3")))
    con.execute("UPDATE topics SET type='acme_msgs/msg/Widget' WHERE name='/bumper'")
    con.commit()
    con.close()
    (path / "metadata.yaml").write_text(
        (path / "metadata.yaml").read_text().replace("ca_msgs/msg/Bumper", "acme_msgs/msg/Widget")
    )
    with open_recording(path) as rec:
        assert rec.topics["/bumper"].definition_source == "unknown"
        raw = list(rec.iter_messages(["/bumper"]))
        assert len(raw) == 2 and len(raw[0].rawdata) > 0
        with pytest.raises(
            ReaderError,
            match=r"topic /bumper .* has type acme_msgs/msg/Widget.*msg_paths=\[DIR\].*acme_msgs/Widget\.msg",
        ):
            rec.deserialize(raw[0])
    msgs = tmp_path / "msgs" / "acme_msgs"
    msgs.mkdir(parents=True)
    (msgs / "Widget.msg").write_text(open_bumper_msg())
    with open_recording(path, msg_paths=[tmp_path / "msgs"]) as rec:
        assert rec.topics["/bumper"].definition_source == "shipped"
        assert rec.deserialize(next(rec.iter_messages(["/bumper"]))).light_signal_left == 0


def open_bumper_msg() -> str:
    from huron_data.resources import msg_dir

    return (msg_dir() / "ca_msgs" / "Bumper.msg").read_text()


def test_split_ros1_recording_is_one_ordered_stream(tmp_path):
    odd = [T0 + i * 20_000_000 + 10_000_000 for i in range(50)]
    even = [T0 + i * 20_000_000 for i in range(50)]
    a = write_ros1(tmp_path / "run_0.bag", {"/odom": "nav_msgs/msg/Odometry"}, 50, times=even)
    b = write_ros1(tmp_path / "run_1.bag", {"/bumper": "ca_msgs/msg/Bumper"}, 50, times=odd)
    with open_recording([a, b]) as rec:
        assert rec.paths == [a, b] and rec.message_count == 100
        msgs = list(rec.iter_messages())
    assert [m.t_ns for m in msgs] == sorted(even + odd)
    assert [m.topic for m in msgs[:4]] == ["/odom", "/bumper", "/odom", "/bumper"]


def test_out_of_order_messages_in_a_chunk_come_out_ordered(tmp_path):
    times = [T0 + d for d in (50, 10, 40, 20, 30, 0, 90, 60, 80, 70)]
    path = write_ros1(tmp_path / "shuffled.bag", {"/odom": "nav_msgs/msg/Odometry"}, 10, times=times)
    with open_recording(path) as rec:
        assert [m.t_ns for m in rec.iter_messages()] == sorted(times)
    # the same bag without its index goes through the scanner, which must order it too
    cut = tmp_path / "noindex.bag"
    data = bytearray(path.read_bytes())
    index_pos = struct.unpack_from("<Q", data, data.index(b"index_pos=") + 10)[0]
    cut.write_bytes(bytes(data[:index_pos]))
    with open_recording(cut) as rec:
        assert rec.message_count == 10
        assert [m.t_ns for m in rec.iter_messages()] == sorted(times)
        assert [rec.deserialize(m).pose.pose.position.x for m in rec.iter_messages()][0] == pytest.approx(0.5)


def _chunked_bag(tmp_path, compression=None):
    path = write_ros1(
        tmp_path / "long.bag",
        {"/odom": "nav_msgs/msg/Odometry", **CUSTOM},
        120,
        compression=compression,
        chunk_threshold=8_000,
    )
    with Rosbag1Reader(path) as reader:
        chunks = [(ci.pos, sum(ci.connection_counts.values())) for ci in reader.chunk_infos]
    return path, chunks


@pytest.mark.parametrize("compression", [None, Writer1.CompressionFormat.LZ4, Writer1.CompressionFormat.BZ2])
def test_cut_off_bag_recovers_up_to_last_complete_chunk(tmp_path, compression):
    path, chunks = _chunked_bag(tmp_path, compression)
    assert len(chunks) >= 5
    data = path.read_bytes()
    for k in (1, len(chunks) // 2, len(chunks) - 1):
        for extra in (3, 40, 200):
            cut = tmp_path / f"cut_{k}_{extra}.bag"
            cut.write_bytes(data[: chunks[k][0] + extra])
            expected = sum(n for _, n in chunks[:k])
            with open_recording(cut) as rec:
                assert rec.message_count == expected
                assert sum(1 for _ in rec.iter_messages()) == expected
                (warning,) = [w for w in rec.warnings if "was cut off" in w]
                assert f"kept {k} of {k + 1} chunks" in warning and f"{expected} messages" in warning
                assert "% of bytes" in warning


def test_cut_off_inside_the_bag_header(tmp_path):
    path, _ = _chunked_bag(tmp_path)
    cut = tmp_path / "head.bag"
    cut.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ReaderError, match=r"head\.bag is a ROS 1 bag whose header record is cut off"):
        open_recording(cut)


def test_plain_mcap_with_ros1msg_schema(tmp_path):
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)

    path = tmp_path / "plain.mcap"
    msgdef, _ = ts.generate_msgdef("ca_msgs/msg/Bumper")
    with path.open("wb") as f:
        w = McapWriter(f)
        w.start(profile="", library="test")
        sid = w.register_schema("ca_msgs/Bumper", "ros1msg", msgdef.encode())
        cid = w.register_channel("/bumper", "ros1", sid)
        jid = w.register_schema("Note", "jsonschema", b"{}")
        jcid = w.register_channel("/notes", "json", jid)
        for i in (2, 0, 1):  # log times out of order in the file
            w.add_message(
                cid,
                log_time=T0 + i,
                data=bytes(ts.serialize_ros1(make_bumper(ts, i, True), "ca_msgs/msg/Bumper")),
                publish_time=T0 + i,
            )
        w.add_message(jcid, log_time=T0, data=b"{}", publish_time=T0)
        w.finish()
    with open_recording(path) as rec:
        assert rec.kind == "mcap"
        assert rec.topics["/bumper"].msgtype == "ca_msgs/msg/Bumper"
        assert rec.topics["/bumper"].definition_source == "embedded"
        assert "/notes" not in rec.topics
        assert any("/notes" in w and "json" in w for w in rec.warnings)
        msgs = list(rec.iter_messages())
        assert [m.t_ns for m in msgs] == [T0, T0 + 1, T0 + 2]
        assert [rec.deserialize(m).header.seq for m in msgs] == [0, 1, 2]


def _write_chunked_mcap(path, n):
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)
    msgdef, _ = ts.generate_msgdef("nav_msgs/msg/Odometry")
    with path.open("wb") as f:
        w = McapWriter(f, chunk_size=4000)
        w.start(profile="", library="test")
        cid = w.register_channel("/odom", "ros1", w.register_schema("nav_msgs/Odometry", "ros1msg", msgdef.encode()))
        for i in range(n):
            raw = bytes(ts.serialize_ros1(make_odom(ts, i, True), "nav_msgs/msg/Odometry"))
            w.add_message(cid, log_time=T0 + i * 1000, data=raw, publish_time=T0)
        w.finish()
    return path


def test_truncated_mcap_read_by_streaming(tmp_path):
    data = _write_chunked_mcap(tmp_path / "full.mcap", 200).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with open_recording(cut) as rec:
        assert any("cut off" in w and "streaming" in w for w in rec.warnings)
        n = rec.message_count
        assert 0 < n < 200
        msgs = list(rec.iter_messages())
        assert [m.t_ns for m in msgs] == [T0 + i * 1000 for i in range(n)]
        assert rec.deserialize(msgs[-1]).pose.pose.position.x == pytest.approx(0.1 * (n - 1))


def test_empty_file(tmp_path):
    path = tmp_path / "empty.bag"
    path.write_bytes(b"")
    with pytest.raises(ReaderError, match=r"empty\.bag is empty \(0 bytes\)"):
        open_recording(path)


def test_text_file(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello robot\n" * 10)
    with pytest.raises(
        ReaderError,
        match=r"notes\.txt is not a recording \(expected a ROS 1 bag, a ROS 2 bag directory, \.db3 or \.mcap\)",
    ):
        open_recording(path)


def test_random_bytes_with_bag_suffix(tmp_path):
    path = tmp_path / "random.bag"
    path.write_bytes(bytes((i * 7919 + 13) % 256 for i in range(5000)))
    with pytest.raises(ReaderError, match=r"random\.bag is not a recording"):
        open_recording(path)


def test_truncated_sqlite(tmp_path):
    bag = write_ros2(tmp_path / "bag", CUSTOM, 50, storage="sqlite3", embed=False)
    (db,) = bag.glob("*.db3")
    data = db.read_bytes()
    cut = tmp_path / "cut.db3"
    cut.write_bytes(data[:1500])
    with pytest.raises(ReaderError, match=r"cut\.db3 is not a readable ROS 2 sqlite3 bag.*truncated or corrupt"):
        open_recording(cut)


def test_missing_path_and_mixed_kinds(tmp_path):
    with pytest.raises(UsageError, match=r"nothere\.bag does not exist"):
        open_recording(tmp_path / "nothere.bag")
    a = write_ros1(tmp_path / "a.bag", CUSTOM, 2)
    bag = write_ros2(tmp_path / "bag", CUSTOM, 2, storage="mcap", embed=True)
    with pytest.raises(UsageError, match=r"must all be of one kind"):
        open_recording([a, next(bag.glob("*.mcap"))])


def test_directory_without_metadata(tmp_path):
    bag = write_ros2(tmp_path / "bag", CUSTOM, 2, storage="sqlite3", embed=False)
    (bag / "metadata.yaml").unlink()
    with pytest.raises(ReaderError, match=r"has no metadata\.yaml.*pass those files directly"):
        open_recording(bag)


def test_bag_cut_inside_its_index_keeps_every_chunk(tmp_path):
    path, chunks = _chunked_bag(tmp_path)
    cut = tmp_path / "tail.bag"
    cut.write_bytes(path.read_bytes()[:-30])
    with open_recording(cut) as rec:
        assert rec.message_count == sum(n for _, n in chunks)
        assert any(f"kept {len(chunks)} of {len(chunks)} chunks" in w for w in rec.warnings)
