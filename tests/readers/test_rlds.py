"""RLDS (TFDS) input: the committed fixture was written by TFDS's own builder (tests/peers/write_rlds.py)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from huron_data.convert import convert
from huron_data.errors import ReaderError, UsageError
from huron_data.format.reader import Dataset
from huron_data.readers.tfrecord import TFRecordError, iter_records, locate, masked_crc32c, parse_example
from tests.conftest import DATA

RLDS = DATA / "rlds" / "berkeley_gnm_sac_son" / "0.1.0"
SHARD0 = RLDS / "berkeley_gnm_sac_son-train.tfrecord-00000-of-00002"


def expected() -> dict[str, dict]:
    """What TFDS's own reader returned for the fixture, by episode_metadata/file_path."""
    return {e["file_path"]: e for e in json.loads((DATA / "rlds" / "values.json").read_text())["episodes"]}


def check_against_tfds(root: Path, values: dict[str, dict]) -> None:
    ds = Dataset(root)
    assert len(ds.episode_ids) == len(values)
    for eid in ds.episode_ids:
        meta = ds.episode_meta(eid)
        want = values[meta.labels["episode_metadata/file_path"]]
        n = want["steps"]
        assert meta.times_derived_hz == 10.0 and meta.kind == "rlds"
        assert meta.counts.frames == {"fisheye": n} and meta.counts.rows("odometry") == n
        assert meta.labels["task"] == "navigate to the goal"
        frames = ds.frames(eid, "fisheye")
        assert frames["t_ns"].to_pylist() == [k * 100_000_000 for k in range(n)]
        state = np.array(want["state"])
        for i, col in enumerate(("x", "y")):
            np.testing.assert_array_equal(np.array(frames[col].to_pylist()), state[:, i])
        np.testing.assert_allclose(np.array(frames["yaw"].to_pylist()), state[:, 2], rtol=0, atol=1e-12)  # via quat
        assert all(v is not None for v in frames["v"].to_pylist())
        for k in (0, n // 2, n - 1):  # JPEG bytes copied as they are: the very bytes TFDS returns
            assert hashlib.sha256(ds.image(eid, "fisheye", k)).hexdigest() == want["jpeg_sha256"][k]
            pixel = ds.image(eid, "fisheye", k, decode=True)[0, 0].astype(int)  # decoders differ by an IDCT rounding
            assert np.abs(pixel - want["rgb_pixel_0_0"][k]).max() <= 2
        actions = ds.table("actions", eid).to_pylist()
        assert [a["name"] for a in actions[:2]] == ["action", "action_angle"]
        np.testing.assert_array_equal([a["values"] for a in actions if a["name"] == "action"], want["action"])
        np.testing.assert_array_equal(
            [a["values"] for a in actions if a["name"] == "action_angle"], want["action_angle"]
        )


def test_tfrecord_framing_and_example():
    records = list(iter_records(SHARD0))
    assert [r.index for r, _ in records] == [0, 1]
    assert locate(SHARD0, 1) == records[1][0]
    assert masked_crc32c(b"") == 0xA282EAD8  # crc32c("") is 0: only the mask remains
    ex = parse_example(records[0][1])
    assert len(ex["steps/observation/image"]) * 3 == len(ex["steps/observation/state"])
    assert ex["steps/is_first"].dtype == np.int64 and ex["steps/is_first"][0] == 1


def test_convert_rlds_gives_the_values_tfds_reads(tmp_path):
    report = convert([RLDS.parent], tmp_path / "ds", profile="oxe_sac_son", progress=False)
    assert [r.status for r in report.results] == ["done"] * 3
    check_against_tfds(tmp_path / "ds", expected())
    again = convert([RLDS], tmp_path / "ds", profile="oxe_sac_son", progress=False)
    assert [r.status for r in again.results] == ["skipped"] * 3  # the same bytes: each episode's record digest


def test_corrupt_shards_name_the_shard_and_spare_the_others(tmp_path):
    root = tmp_path / "rlds"
    shutil.copytree(RLDS, root)
    shard0 = root / SHARD0.name
    data = bytearray(shard0.read_bytes())
    span = locate(shard0, 1)
    data[span.offset + 100] ^= 0xFF  # a bit flip inside record 1's data
    shard0.write_bytes(bytes(data))
    with pytest.raises(TFRecordError, match=r"record 1 at byte \d+ is corrupt \(data CRC mismatch"):
        list(iter_records(shard0))
    shard1 = root / "berkeley_gnm_sac_son-train.tfrecord-00001-of-00002"
    shard1.write_bytes(shard1.read_bytes()[:-50])  # cut off
    report = convert([root], tmp_path / "ds", profile="oxe_sac_son", keep_going=True, progress=False)
    status = {r.episode_id: (r.status, r.reason) for r in report.results}
    assert status["berkeley_gnm_sac_son_train_000000"][0] == "done"
    reason1 = status["berkeley_gnm_sac_son_train_000001"][1]
    assert SHARD0.name in reason1 and "data CRC mismatch" in reason1
    reason2 = status["berkeley_gnm_sac_son_train_000002"][1]
    assert shard1.name in reason2 and "cut off" in reason2
    assert Dataset(tmp_path / "ds").episode_ids == ["berkeley_gnm_sac_son_train_000000"]


def test_rlds_needs_a_steps_profile_and_other_directories_are_refused(tmp_path):
    # the OXE copy names itself (dataset_info.json: berkeley_gnm_sac_son): its profile is picked by itself
    report = convert([RLDS], tmp_path / "known", progress=False, keep_going=True)
    assert report.ok and len(report.done) == 3 and "profile 'oxe_sac_son' picked" in report.warnings[0]
    # another RLDS dataset needs a profile with a steps section, and is told which built-in to start from
    other = tmp_path / "other_dataset" / "0.1.0"
    shutil.copytree(RLDS, other)
    info = json.loads((other / "dataset_info.json").read_text())
    (other / "dataset_info.json").write_text(json.dumps({**info, "name": "other_dataset"}))
    for shard in other.glob("berkeley_gnm_sac_son-*"):  # TFDS names the shards after the dataset
        shard.rename(other / shard.name.replace("berkeley_gnm_sac_son", "other_dataset"))
    report = convert([other], tmp_path / "ds", progress=False, keep_going=True)
    assert all(r.status == "failed" for r in report.results) and not report.warnings
    assert "oxe_sac_son" in report.results[0].reason and "profile=FILE" in report.results[0].reason
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("x")
    with pytest.raises(UsageError, match="not an episode dataset"):
        convert([tmp_path / "empty"], tmp_path / "ds2", progress=False)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "dataset_info.json").write_text("{}")
    (tmp_path / "bad" / "features.json").write_text('{"featuresDict": {"features": {}}}')
    with pytest.raises(ReaderError, match="no 'steps' sequence"):
        convert([tmp_path / "bad"], tmp_path / "ds3", profile="oxe_sac_son", progress=False)


def test_fresh_rlds_from_the_tfds_writer(tmp_path):
    """The peers venv's TFDS writes a new dataset; converting it gives what TFDS's reader returns."""
    from tests.peers.run import run_peer

    values = run_peer("write_rlds.py", str(tmp_path / "tfds"), "--episodes", "2", "--steps", "8", tmp_path=tmp_path)
    report = convert([tmp_path / "tfds"], tmp_path / "ds", profile="oxe_sac_son", progress=False)
    assert [r.status for r in report.results] == ["done", "done"]
    check_against_tfds(tmp_path / "ds", {e["file_path"]: e for e in values["episodes"]})
