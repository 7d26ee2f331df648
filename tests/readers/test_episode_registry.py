"""The episode dataset formats are a table (EPISODE_FORMATS): kind -> reader class, imported when a dataset of that
kind is read. A third format is one EpisodeReader subclass and one line: this module's JSON steps format converts
end to end, its steps handed to the role writers as decoded values."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import xxhash

from huron_data.convert import convert
from huron_data.errors import UsageError
from huron_data.readers.episodic import (
    ACTIONS_TOPIC,
    ACTIONS_TYPE,
    EPISODE_FORMATS,
    ODOMETRY_TYPE,
    EpisodeAddress,
    EpisodeFormat,
    EpisodeReader,
    EpisodeSource,
    EpisodeSteps,
    StepsSpec,
    episode_reader,
)
from huron_data.readers.lerobot import LeRobotReader
from huron_data.readers.rlds import RldsReader
from huron_data.readers.sources import _KeyCounter
from huron_data.readers.values import Actions, Pose, Value

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


class JsonStepsReader(EpisodeReader):
    """A toy format: ``steps.json`` = {"name", "episodes": [{"poses": [[x, y, yaw]...], "actions": [[...]...]}]}."""

    kind = "jsonsteps"
    title = "a JSON steps dataset"
    builtin_profile = "jsonsteps"

    def load(self, directory: Path) -> dict:
        data: dict = json.loads((Path(directory) / "steps.json").read_text())
        return data

    def _episode(self, address: EpisodeAddress) -> dict:
        episode: dict = self.load(address.directory)["episodes"][int(address.selector)]
        return episode

    def addresses(self, root: Path) -> list[EpisodeAddress]:
        return [EpisodeAddress(Path(root), self.kind, str(i)) for i in range(len(self.load(root)["episodes"]))]

    def dataset_name(self, directory: Path) -> str:
        return str(self.load(directory)["name"])

    def episode_name(self, address: EpisodeAddress) -> str:
        return f"{self.dataset_name(address.directory)}_{int(address.selector):03d}"

    def episode_size(self, address: EpisodeAddress) -> int:
        return len(json.dumps(self._episode(address)).encode())

    def episode_mtime_ns(self, address: EpisodeAddress) -> int:
        return (Path(address.directory) / "steps.json").stat().st_mtime_ns

    def episode_digest(self, address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
        data = json.dumps(self._episode(address)).encode()
        sha = hashlib.sha256(data).hexdigest() if sha256 else None
        return len(data), self.episode_mtime_ns(address), xxhash.xxh3_128(data).hexdigest(), sha

    def open_episode(self, address: EpisodeAddress, steps: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
        episode = self._episode(address)
        poses, actions = np.asarray(episode["poses"], dtype=np.float64), np.asarray(episode["actions"], dtype=float)
        times = np.arange(len(poses), dtype=np.int64) * steps.period_ns
        pose_topic = next(r.topic for r in steps.features.values() if r.kind == "pose2d")

        def values() -> Iterator[tuple[int, str, Value]]:
            for k, t in enumerate(times.tolist()):
                yield t, pose_topic, Pose.planar(t, *poses[k])
                yield t, ACTIONS_TOPIC, Actions((("drive", actions[k]),))

        topics = {pose_topic: ODOMETRY_TYPE, ACTIONS_TOPIC: ACTIONS_TYPE}
        return EpisodeSource(Path(str(address)), keys, EpisodeSteps(times, float(steps.rate_hz or 1), topics, values()))


PROFILE = """
name: jsonsteps
require_any: [odometry]
datasets: {format: jsonsteps, names: [toy]}
steps:
  rate_hz: 5
  features:
    pose: {as: pose2d, fields: [x, y, yaw]}
    drive: {as: action}
roles:
  odometry: {kind: odometry, topics: [/pose], types: [nav_msgs/msg/Odometry], by_type: false}
  actions: {kind: other, topics: [/actions], types: [std_msgs/msg/Float64MultiArray], by_type: false}
"""


@pytest.fixture
def jsonsteps(monkeypatch):
    """The toy format registered: one line in the table."""
    monkeypatch.setitem(EPISODE_FORMATS, "jsonsteps", EpisodeFormat(f"{__name__}:JsonStepsReader", ("steps.json",)))
    episode_reader.cache_clear()
    yield
    episode_reader.cache_clear()


def test_the_table_names_a_reader_per_kind():
    assert list(EPISODE_FORMATS) == ["rlds", "lerobot"]
    assert isinstance(episode_reader("rlds"), RldsReader) and episode_reader("rlds") is episode_reader("rlds")
    assert isinstance(episode_reader("lerobot"), LeRobotReader)
    assert (episode_reader("rlds").builtin_profile, episode_reader("lerobot").builtin_profile) == (
        "oxe_sac_son",
        "lerobot_sac_son",
    )
    with pytest.raises(UsageError, match=r"unknown episode dataset kind 'hdf5'; kinds: rlds, lerobot"):
        episode_reader("hdf5")


def test_a_third_format_is_one_class_and_one_line(tmp_path, jsonsteps):
    data = tmp_path / "toy"
    data.mkdir()
    poses = [[[0.1 * k, 0.05 * k, 0.2 * k] for k in range(6)], [[1.0, -1.0, -0.5 + 0.1 * k] for k in range(4)]]
    actions = [[[0.5, 0.01 * k] for k in range(len(p))] for p in poses]
    episodes = [{"poses": p, "actions": a} for p, a in zip(poses, actions)]
    (data / "steps.json").write_text(json.dumps({"name": "toy", "episodes": episodes}))
    profile = tmp_path / "jsonsteps.yaml"
    profile.write_text(PROFILE)
    report = convert([data], tmp_path / "ds", profile=str(profile), progress=False)
    assert report.ok and [r.episode_id for r in report.done] == ["toy_000", "toy_001"]
    for i, eid in enumerate(["toy_000", "toy_001"]):
        odometry = pq.read_table(tmp_path / "ds" / "episodes" / eid / "odometry.parquet").to_pydict()
        assert odometry["t_ns"] == [k * 200_000_000 for k in range(len(poses[i]))]
        assert odometry["x"] == [p[0] for p in poses[i]] and odometry["y"] == [p[1] for p in poses[i]]
        assert odometry["yaw"] == pytest.approx([p[2] for p in poses[i]], abs=1e-12)
        assert all(np.isnan(v) for v in odometry["twist_vx"])  # a pose: no measured twist
        rows = pq.read_table(tmp_path / "ds" / "episodes" / eid / "actions.parquet").to_pydict()
        assert rows["name"] == ["drive"] * len(poses[i]) and rows["values"] == actions[i]
    meta = json.loads((tmp_path / "ds" / "episodes" / "toy_001" / "episode.json").read_text())
    assert meta["kind"] == "jsonsteps" and meta["times_derived_hz"] == 5.0
    assert meta["sources"][0]["path"].endswith("toy#1")


def test_a_role_that_takes_messages_refuses_values(tmp_path, jsonsteps):
    data = tmp_path / "toy"
    data.mkdir()
    (data / "steps.json").write_text(
        json.dumps({"name": "toy", "episodes": [{"poses": [[0, 0, 0]], "actions": [[1]]}]})
    )
    profile = tmp_path / "scan_from_poses.yaml"
    profile.write_text(
        PROFILE.replace("odometry: {kind: odometry", "scan: {kind: scan").replace("require_any: [odometry]", "")
    )
    report = convert([data], tmp_path / "ds", profile=str(profile), keep_going=True, progress=False)
    (failed,) = report.failed
    assert failed.reason == "/pose: role scan takes messages, not Pose values; bind it to a topic of a recording"


def test_only_the_formats_read_are_imported():
    """Finding and converting ROS bags imports no episode reader; an RLDS dataset imports its own only."""
    script = (
        "import sys; from huron_data.convert.inputs import find_recordings; "
        f"find_recordings([{str(DATA / 'realbags' / 'tilt_laser.bag')!r}, {str(DATA / 'realbags')!r}]); "
        "print(sorted(m for m in ('huron_data.readers.rlds', 'huron_data.readers.lerobot') if m in sys.modules)); "
        f"find_recordings([{str(DATA / 'rlds')!r}]); "
        "print(sorted(m for m in ('huron_data.readers.rlds', 'huron_data.readers.lerobot') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split("\n")
    assert out[:2] == ["[]", "['huron_data.readers.rlds']"]
