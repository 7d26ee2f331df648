"""find_recordings: recordings discovered once as RecordingRef objects (kind, files, name, size, mtime, digest, open),
with the names, sizes and modification times convert has always recorded for them."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
import xxhash

from huron_data.convert.inputs import RecordingRef, find_recordings, sidecar_labels
from huron_data.errors import ReaderError
from huron_data.readers.episodic import EpisodeAddress
from huron_data.readers.lerobot import LeRobotReader
from huron_data.readers.profile import load_profile
from huron_data.readers.recording import DecodedMessage
from huron_data.readers.rlds import RldsReader, load
from huron_data.readers.tfrecord import locate
from huron_data.readers.values import Actions, Encoded, Pose
from tests.bagfactory import T0, BagSpec, write_ros1_bag

DATA = Path(__file__).resolve().parents[1] / "data"
RLDS = DATA / "rlds" / "berkeley_gnm_sac_son" / "0.1.0"


def _digest(*paths: Path) -> tuple[str, str]:
    fast, slow = xxhash.xxh3_128(), hashlib.sha256()
    for p in paths:
        data = p.read_bytes()
        fast.update(data)
        slow.update(data)
    return fast.hexdigest(), slow.hexdigest()


def test_split_bags_are_one_recording_named_by_their_prefix(tmp_path):
    a = write_ros1_bag(tmp_path / "run_0.bag", BagSpec(duration_s=1))
    b = write_ros1_bag(tmp_path / "run_1.bag", BagSpec(duration_s=1, start_ns=T0 + 1_100_000_000))
    c = write_ros1_bag(tmp_path / "other.bag", BagSpec(duration_s=1))
    late = write_ros1_bag(tmp_path / "run_2.bag", BagSpec(duration_s=1, start_ns=T0 + 60_000_000_000))  # a gap
    refs = find_recordings([tmp_path])
    assert [(r.kind, r.name, [p.name for p in r.files]) for r in refs] == [
        ("ros1", "other", ["other.bag"]),
        ("ros1-split", "run", ["run_0.bag", "run_1.bag"]),
        ("ros1", "run_2", ["run_2.bag"]),
    ]
    split = refs[1]
    assert split.size == a.stat().st_size + b.stat().st_size
    assert [s.size for s in split.sources] == [a.stat().st_size, b.stat().st_size]
    assert [s.mtime_ns for s in split.sources] == [a.stat().st_mtime_ns, b.stat().st_mtime_ns]
    assert split.mtime_ns == max(a.stat().st_mtime_ns, b.stat().st_mtime_ns)
    assert split.paths == [str(a), str(b)]
    assert [d.xxh3_128 for d in split.digest(sha256=False)] == [_digest(a)[0], _digest(b)[0]]
    assert [d.sha256 for d in split.digest()] == [_digest(a)[1], _digest(b)[1]]
    with split.open() as rec:
        assert rec.kind == "ros1" and rec.paths == [a, b]
    alone = find_recordings([tmp_path], group_splits=False)
    assert [r.name for r in alone] == ["other", "run_0", "run_1", "run_2"] and c.exists() and late.exists()


def test_a_ros2_directory_is_one_recording_named_by_the_directory(realbags):
    bag = realbags / "tilt_laser_ros2_sqlite"
    (ref,) = find_recordings([bag])
    files = sorted(p for p in bag.rglob("*") if p.is_file())
    assert (ref.kind, ref.name, ref.files) == ("ros2", "tilt_laser_ros2_sqlite", (bag,))
    assert ref.size == sum(p.stat().st_size for p in files)  # every file of the directory, metadata.yaml too
    assert ref.mtime_ns == bag.stat().st_mtime_ns  # the directory's own
    (digest,) = ref.digest()
    assert (digest.xxh3_128, digest.sha256) == _digest(*files) and digest.size == ref.size
    assert digest.path == str(bag.resolve()) and digest.name == bag.name
    with ref.open() as rec:
        assert rec.kind == "ros2-sqlite3" and "/scan" in rec.topics


def test_bare_files_are_typed_by_their_magic_bytes(realbags, tmp_path):
    mcap = next((realbags / "tilt_laser_ros2_mcap").glob("*.mcap"))
    db3 = next((realbags / "tilt_laser_ros2_sqlite").glob("*.db3"))
    odd = tmp_path / "recording.dat"
    odd.write_bytes((realbags / "tilt_laser.bag").read_bytes())
    junk = tmp_path / "notes.bag"
    junk.write_text("not a bag")
    refs = find_recordings([mcap, db3, odd, junk])
    assert [(r.kind, r.name) for r in refs] == [
        ("mcap", mcap.stem),
        ("ros2-sqlite3", db3.stem),
        ("ros1", "recording"),
        ("unknown", "notes"),  # found; converting it fails in its own task, naming the file
    ]
    assert refs[2].size == odd.stat().st_size and refs[2].mtime_ns == odd.stat().st_mtime_ns


def test_rlds_episodes_are_addressed_and_measured_by_their_records():
    refs = find_recordings([DATA / "rlds"])  # TFDS's DATA_DIR layout: the dataset two levels down
    ds = load(RLDS)
    assert [r.kind for r in refs] == ["rlds-episode"] * 3
    assert [r.name for r in refs] == [f"berkeley_gnm_sac_son_train_{i:06d}" for i in range(3)]
    for i, ref in enumerate(refs):
        shard, record = ds.locate("train", i)
        assert ref.episode == EpisodeAddress(RLDS, "rlds", f"train:{i}")
        assert ref.files == (Path(f"{RLDS}#train:{i}"),)
        assert ref.size == locate(shard, record).length
        assert ref.mtime_ns == shard.stat().st_mtime_ns
        (digest,) = ref.digest()
        assert (digest.size, digest.mtime_ns, digest.xxh3_128, digest.sha256) == RldsReader().episode_digest(
            ref.episode, True
        )
    (one,) = find_recordings([f"{RLDS}#train:1"])  # an address given as an input
    assert (one.name, one.size) == (refs[1].name, refs[1].size)
    assert find_recordings([RLDS, f"{RLDS}#train:1"]) == refs  # the same episode twice is found once


@pytest.mark.parametrize("version", ["lerobot_v21", "lerobot_v30"])
def test_lerobot_episodes_are_addressed_and_measured_by_their_share(version):
    root = DATA / version / "berkeley_gnm_sac_son"
    refs = find_recordings([root])
    reader = LeRobotReader()
    ds = reader.load(root)
    assert [(r.kind, r.name) for r in refs] == [("lerobot-episode", f"berkeley_gnm_sac_son_{i:06d}") for i in range(3)]
    for i, ref in enumerate(refs):
        assert ref.episode == EpisodeAddress(root, "lerobot", str(i))
        ep = ds.episodes[i]
        own = [ep.data_file, *(video for video, _, _ in ep.videos.values())]
        assert ref.mtime_ns == max(p.stat().st_mtime_ns for p in own)
        assert ref.size == reader.episode_size(ref.episode) > 0
        if version == "lerobot_v21":  # one data file and one video per episode: their bytes
            assert ref.size == sum(p.stat().st_size for p in own)
    files = [*(root / "data").rglob("*.parquet"), *(root / "videos").rglob("*.mp4")]
    # every byte of the data and video files is some episode's: v2.1 its own files, v3.0 its share of each
    assert abs(sum(r.size for r in refs) - sum(p.stat().st_size for p in files)) <= len(refs)


def test_an_episode_opens_as_a_recording_of_decoded_values():
    (ref,) = find_recordings([f"{RLDS}#train:0"])
    with ref.open(profile=load_profile("oxe_sac_son")) as rec:
        assert rec.decoded and rec.kind == "rlds" and rec.times_derived_hz == 10.0
        assert rec.topics["/observation/state"].definition_source == "decoded"
        values = list(rec.iter_values())
    poses = [v for _, topic, v in values if topic == "/observation/state"]
    images = [v for _, topic, v in values if topic == "/observation/image"]
    actions = [v for _, topic, v in values if topic == "/actions"]
    assert len(poses) == len(images) == len(actions) == 21
    assert all(isinstance(p, Pose) for p in poses) and all(isinstance(i, Encoded) for i in images)
    assert all(isinstance(a, Actions) for a in actions)
    assert [t for t, topic, _ in values if topic == "/observation/state"] == [k * 100_000_000 for k in range(21)]
    assert images[0].format == "jpeg" and bytes(images[0].data[:2]) == b"\xff\xd8"
    assert [name for name, _ in actions[0].parts] == ["action", "action_angle"]
    with ref.open(profile=load_profile("oxe_sac_son")) as rec:
        msg = next(rec.iter_messages(["/observation/state"]))  # the generic message API gives the same values
        assert isinstance(msg, DecodedMessage) and msg.encoding == "decoded" and msg.rawdata == b""
        assert rec.deserialize(msg) is msg.value and msg.value == poses[0]
        with pytest.raises(ReaderError, match=r"read once per opening; open it again"):
            list(rec.iter_values())
    with ref.open(profile=load_profile("oxe_sac_son")) as rec:
        with pytest.raises(ReaderError, match=r"decoded values, not serialized messages"):
            next(rec._sources[0].iter_raw(rec._sources[0].conns))
    with pytest.raises(ReaderError, match=r"is an RLDS dataset: .*built-in profile 'oxe_sac_son' .*pass profile=FILE"):
        ref.open(profile=load_profile("huron"))


def test_sidecar_labels_sit_beside_the_recording(tmp_path):
    bag = write_ros1_bag(tmp_path / "hall.bag", BagSpec(duration_s=1))
    (tmp_path / "hall.labels.yaml").write_text("environment: hall\nsubset: naive\n")
    (ref,) = find_recordings([bag])
    assert isinstance(ref, RecordingRef) and sidecar_labels(ref) == {"environment": "hall", "subset": "naive"}
    os.utime(bag, ns=(1, 2))
    assert find_recordings([bag])[0].mtime_ns == 2  # stat'ed when found
