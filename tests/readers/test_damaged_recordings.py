"""Readers that lose messages must say so (issue 11, items 6 and 8).

Real recordings from tests/data/realbags are damaged byte by byte: a ROS 1 index whose
chunk-info records point at the wrong chunk, MCAP chunks (without CRC) whose message
record length is wrong or which hold zeroed 4 KB blocks, a chunk damaged under an intact
index, a corrupt embedded message definition.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from rosbags.rosbag1 import Reader as Rosbag1Reader

from cli.main import main
from huron_data import Dataset
from huron_data.errors import ReaderError
from huron_data.readers import open_recording

TILT_SCANS = 178  # /scan messages of tilt_laser.bag (and of its ROS 2 copies)


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def read_all(path: Path, topic: str = "/scan", **kwargs) -> tuple[list[tuple[int, bytes]], list[str]]:
    with open_recording(path, **kwargs) as rec:
        msgs = [(m.t_ns, bytes(m.rawdata)) for m in rec.iter_messages([topic])]
        return msgs, list(rec.warnings)


# ----------------------------------------------------------------- ROS 1: an index pointing at the wrong chunk


def chunk_pos_fields(data: bytes) -> list[int]:
    """File offsets of the 8-byte ``chunk_pos`` value of every chunk-info record (op 0x06) of a bag."""
    (index_pos,) = struct.unpack_from("<Q", data, data.index(b"index_pos=") + len(b"index_pos="))
    found, pos = [], index_pos
    while pos < len(data):
        (hlen,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + hlen]
        (dlen,) = struct.unpack_from("<I", data, pos + 4 + hlen)
        if b"op=\x06" in header:
            found.append(pos + 4 + header.index(b"chunk_pos=") + len(b"chunk_pos="))
        pos += 4 + hlen + 4 + dlen
    return found


@pytest.fixture
def tilt(realbags) -> bytes:
    return (realbags / "tilt_laser.bag").read_bytes()


def _with_chunk_positions(tilt: bytes, tmp_path: Path, name: str, order: list[int]) -> Path:
    data = bytearray(tilt)
    fields = chunk_pos_fields(tilt)
    positions = [struct.unpack_from("<Q", tilt, f)[0] for f in fields]
    for field, k in zip(fields, order):
        struct.pack_into("<Q", data, field, positions[k])
    path = tmp_path / name
    path.write_bytes(bytes(data))
    return path


def test_chunk_info_pointing_at_another_chunk_is_an_error_or_with_recover_a_scan(tilt, tmp_path, realbags):
    good, _ = read_all(realbags / "tilt_laser.bag")
    assert len(good) == TILT_SCANS
    bag = _with_chunk_positions(tilt, tmp_path, "twice.bag", [1, 1])  # rosbags would read chunk 1 twice
    with pytest.raises(
        ReaderError,
        match=rf"{bag} has an index that does not match its chunks \(several chunk-info records point at the chunk "
        r"at byte 823117\); reading it through the index would drop or repeat messages: pass recover=True",
    ):
        open_recording(bag)
    got, warnings = read_all(bag, recover=True)
    assert got == good
    assert any(
        "does not match its chunks" in w and "read by scanning the chunks: kept 2 of 2 chunks" in w for w in warnings
    )


def test_swapped_chunk_positions_are_found_by_the_counts(tilt, tmp_path, realbags):
    bag = _with_chunk_positions(tilt, tmp_path, "swapped.bag", [1, 0])
    with pytest.raises(
        ReaderError,
        match=r"chunk-info record 0 says the chunk at byte 823117 holds 205 messages of /gravity_vector, "
        r"the index data behind that chunk lists 151\); .*pass recover=True",
    ):
        open_recording(bag)
    got, _ = read_all(bag, recover=True)
    assert got == read_all(realbags / "tilt_laser.bag")[0]


def test_convert_says_what_to_do_and_recovers_every_scan(tilt, tmp_path, capsys):
    bag = _with_chunk_positions(tilt, tmp_path, "twice.bag", [1, 1])
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q", "--topic", "scan=/scan"], capsys)
    assert code == 1 and "Traceback" not in err
    assert "twice.bag has an index that does not match its chunks" in err and "pass --recover" in err
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q", "--topic", "scan=/scan", "--recover"], capsys)
    assert code == 0, err
    ds = Dataset(tmp_path / "ds")
    assert ds.table("scan", "twice").num_rows == TILT_SCANS
    assert not any("duplicate" in w for w in ds.episode_meta("twice").warnings)


def test_a_chunk_damaged_under_an_intact_index_does_not_suggest_recover_when_it_was_given(tilt, tmp_path, realbags):
    with Rosbag1Reader(realbags / "tilt_laser.bag") as r:
        scan = next(c for c in r.connections if c.topic == "/scan")
        entry = r.indexes[scan.id][150]
        datapos = r.chunks[entry.chunk_pos].datapos  # the chunks are uncompressed: offsets are file offsets
    data = bytearray(tilt)
    data[datapos + entry.offset : datapos + entry.offset + 16] = bytes(16)
    bag = tmp_path / "chunk.bag"
    bag.write_bytes(bytes(data))
    with pytest.raises(ReaderError, match=r"chunk\.bag: a chunk could not be read after t=\d+ .*try recover=True"):
        read_all(bag)
    with pytest.raises(ReaderError, match=r"a chunk could not be read .*which recover=True cannot repair") as err:
        read_all(bag, recover=True)
    assert "try recover=True" not in str(err.value)


# ----------------------------------------------------------------- MCAP chunks without CRC


def first_chunk_messages(data: bytes) -> list[int]:
    """Offsets of the message records (op 0x05) in the first chunk of an MCAP file with uncompressed chunks."""
    chunk = 8 + 1 + 8 + struct.unpack_from("<Q", data, 9)[0]  # magic, then the header record
    while data[chunk] != 0x06:
        chunk += 9 + struct.unpack_from("<Q", data, chunk + 1)[0]
    (compression_len,) = struct.unpack_from("<I", data, chunk + 1 + 8 + 8 + 8 + 8 + 4)
    assert compression_len == 0, "the test file's chunks are uncompressed"
    start = chunk + 1 + 8 + 8 + 8 + 8 + 4 + 4 + 8
    (records_len,) = struct.unpack_from("<Q", data, start - 8)
    found, pos = [], start
    while pos < start + records_len:
        if data[pos] == 0x05:
            found.append(pos)
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return found


@pytest.fixture
def tilt_mcap(realbags) -> bytes:
    return (realbags / "tilt_laser_ros2_mcap" / "tl_mcap.mcap").read_bytes()


def _damaged_mcap(tilt_mcap: bytes, tmp_path: Path, name: str, how: str) -> Path:
    data = bytearray(tilt_mcap)
    if how == "length":
        at = first_chunk_messages(tilt_mcap)[100] + 1
        struct.pack_into("<Q", data, at, struct.unpack_from("<Q", data, at)[0] + 1000)
    else:
        for start in (200_000, 700_000):
            data[start : start + 4096] = bytes(4096)
    path = tmp_path / name
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize(("how", "scans_kept", "lost_at_most"), [("length", 178, 1), ("zeroed blocks", 177, 10)])
def test_mcap_messages_lost_in_a_chunk_are_an_error_or_with_recover_a_warning(
    tilt_mcap, tmp_path, realbags, how, scans_kept, lost_at_most
):
    path = _damaged_mcap(tilt_mcap, tmp_path, "damaged.mcap", how)
    lost = (
        r"the MCAP summary counts 178 messages of the topics read, (\d+) were read \(/scan \1 of 178\): "
        r"the file is damaged inside its chunks"
    )
    # read in sequence, a chunk ends at the damage without the MCAP reader noticing: the counts do
    with pytest.raises(ReaderError, match=rf"{path}: {lost}; pass recover=True to keep what could be read"):
        read_all(path)
    # recover reads each message at the offset its chunk's message index gives: only what the damage covers is lost
    scans, _ = read_all(path, recover=True)
    assert len(scans) == scans_kept
    with open_recording(path, recover=True) as rec:
        got = [(m.topic, m.t_ns) for m in rec.iter_messages()]
        (warning,) = [w for w in rec.warnings if "MCAP summary counts" in w]
    total = sum(t.count for t in rec.topics.values())
    assert 0 < total - len(got) <= lost_at_most and got == sorted(got, key=lambda m: m[1])
    assert f"the MCAP summary counts {total} messages of the topics read, {len(got)} were read (" in warning
    assert "kept the messages whose records are intact (recover)" in warning
    original, _ = read_all(realbags / "tilt_laser_ros2_mcap" / "tl_mcap.mcap")
    assert len([m for m in scans if m in original]) >= scans_kept - 1  # damage inside data is not visible


def test_convert_of_a_damaged_mcap_fails_or_keeps_a_warning_in_the_episode(tilt_mcap, tmp_path, capsys):
    path = _damaged_mcap(tilt_mcap, tmp_path, "damaged.mcap", "zeroed blocks")
    code, _, err = run_cli(["convert", path, "-o", tmp_path / "ds", "-q", "--topic", "scan=/scan"], capsys)
    assert code == 1 and "Traceback" not in err
    assert "were read (/scan" in err and "pass --recover to keep what could be read" in err
    code, _, err = run_cli(["convert", path, "-o", tmp_path / "ds", "-q", "--topic", "scan=/scan", "--recover"], capsys)
    assert code == 0, err
    ds = Dataset(tmp_path / "ds")
    assert ds.table("scan", "damaged").num_rows == TILT_SCANS - 1
    assert any("were read (/scan 177 of 178)" in w for w in ds.episode_meta("damaged").warnings)


# ----------------------------------------------------------------- a corrupt embedded message definition


def test_a_corrupt_embedded_definition_is_one_line_and_the_type_store_decodes(tilt, tmp_path):
    data = bytearray(tilt)
    needle = b"float32 angle_min"
    for at in [i for i in range(len(tilt)) if tilt.startswith(needle, i)]:
        data[at : at + len(needle)] = b"}}oat32 angle_min"  # same length: every record stays in place
    bag = tmp_path / "baddef.bag"
    bag.write_bytes(bytes(data))
    with open_recording(bag) as rec:
        (warning,) = [w for w in rec.warnings if "could not be parsed" in w]
        assert "\n" not in warning and len(warning) < 400
        assert warning.startswith(f"{bag} topic /scan: the embedded definition of sensor_msgs/msg/LaserScan")
        assert "(syntax error at line" in warning and "}}oat32 angle_min" in warning
        assert rec.topics["/scan"].definition_source == "typestore"
        msg = next(rec.iter_messages(["/scan"]))
        assert len(rec.deserialize(msg).ranges) > 0
