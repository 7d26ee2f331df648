"""huron-data export --format lerobot: LeRobot v3.0, read back by LeRobot's own loader and by our reader."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from huron_data.convert import convert
from huron_data.exports import get_exporter
from huron_data.exports.lerobot import LeRobotExportOptions, run_export_lerobot
from huron_data.format.reader import Dataset
from huron_data.stage import OptionError
from tests.conftest import DATA
from tests.readers.test_lerobot import psnr


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """The RLDS fixture converted: 3 episodes of 20-22 steps at 10 Hz, a fisheye camera."""
    root = tmp_path_factory.mktemp("source") / "ds"
    convert([DATA / "rlds"], root, profile="oxe_sac_son", progress=False)
    return root


@pytest.fixture(scope="module")
def exported(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "lerobot"
    report = run_export_lerobot(source, LeRobotExportOptions(out=out), progress=False)
    return out, report


def test_layout_and_metadata(exported, source):
    out, report = exported
    assert report.summary == {"episodes": 3, "frames": 63, "fps": 10, "tasks": 1}
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["total_episodes"] == 3
    assert info["features"]["observation.state"] == {
        "dtype": "float32",
        "shape": [5],
        "names": ["x", "y", "yaw", "v", "omega"],
    }
    assert info["features"]["observation.images.fisheye"]["shape"] == [120, 160, 3]
    assert set(info["features"]) >= {"action", "timestamp", "frame_index", "episode_index", "index", "task_index"}
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert set(stats["observation.state"]) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    state = np.concatenate(
        [
            np.stack(pq.read_table(f)["observation.state"].to_numpy(zero_copy_only=False))
            for f in sorted((out / "data").rglob("*.parquet"))
        ]
    )
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(stats["observation.state"]["std"], state.std(0), rtol=1e-5, atol=1e-6)
    assert np.all(np.array(stats["observation.state"]["q50"]) <= np.array(stats["observation.state"]["max"]))
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [e["length"] for e in episodes] == [21, 22, 20]
    assert (
        episodes[1]["dataset_from_index"] == 21
        and episodes[1]["videos/observation.images.fisheye/from_timestamp"] > 2.0
    )
    assert (out / "README.md").read_text().startswith("---")
    marker = json.loads((out / "huron_export.json").read_text())
    assert marker["status"] == "complete" and marker["export_format"] == "lerobot"


def test_rerun_reuses_nothing_stale_and_options_are_checked(exported, source, tmp_path):
    out, _ = exported
    again = run_export_lerobot(source, LeRobotExportOptions(out=out), progress=False)
    assert again.summary["episodes"] == 3
    with pytest.raises(OptionError, match="codec"):
        LeRobotExportOptions(out=tmp_path, codec="mpeg2")
    run, options = get_exporter("lerobot")
    assert options is LeRobotExportOptions and run is run_export_lerobot


def test_round_trip_through_our_reader(exported, source, tmp_path):
    out, _ = exported
    report = convert([out], tmp_path / "back", profile="lerobot_sac_son", progress=False)
    assert [r.status for r in report.results] == ["done"] * 3
    a, b = Dataset(source), Dataset(tmp_path / "back")
    worst = 99.0
    for ea, eb in zip(a.episode_ids, b.episode_ids):
        fa, fb = a.frames(ea, "fisheye"), b.frames(eb, "fisheye")
        assert fa.num_rows == fb.num_rows and fb["t_ns"].to_pylist() == fa["t_ns"].to_pylist()
        for col in ("x", "y", "yaw"):
            np.testing.assert_allclose(fb[col].to_pylist(), fa[col].to_pylist(), rtol=0, atol=1e-6)
        for k in range(fa.num_rows):
            worst = min(worst, psnr(a.image(ea, "fisheye", k, decode=True), b.image(eb, "fisheye", k, decode=True)))
        assert b.episode_meta(eb).labels["task"] == a.episode_meta(ea).labels["task"]
    print(f"round trip: worst image PSNR {worst:.1f} dB")
    assert worst > 30


def test_lerobot_loader_reads_the_export(exported, source, tmp_path):
    """LeRobot's own LeRobotDataset (torchcodec video backend, in the peers venv) reads the export back."""
    from tests.peers.run import run_peer

    out, _ = exported
    got = run_peer("read_lerobot.py", str(out), "--items", "0,25,62", tmp_path=tmp_path)
    assert got["num_episodes"] == 3 and got["num_frames"] == 63 and got["fps"] == 10
    assert got["features"]["observation.state"]["shape"] == [5] and got["camera_keys"] == ["observation.images.fisheye"]
    ds = Dataset(source)
    starts = {0: 0, 1: 21, 2: 43}
    for item in got["items"]:
        ep = int(item["episode_index"])
        k = item["i"] - starts[ep]
        eid = ds.episode_ids[ep]
        frames = ds.frames(eid, "fisheye")
        assert item["frame_index"] == k and abs(item["timestamp"] - k / 10) < 1e-6
        np.testing.assert_allclose(
            item["observation.state"][:3], [frames[c][k].as_py() for c in ("x", "y", "yaw")], atol=1e-6
        )
        np.testing.assert_allclose(item["action"], [frames["v"][k].as_py(), frames["omega"][k].as_py()], atol=1e-5)
        image = np.array(item["observation.images.fisheye"], dtype=np.uint8)
        assert psnr(image, ds.image(eid, "fisheye", k, decode=True)) > 30
        assert item["task"] == "navigate to the goal"


def test_cli_export(source, tmp_path):
    out = tmp_path / "cli"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cli.main",
            "export",
            str(source),
            "--format",
            "lerobot",
            "-o",
            str(out),
            "--fps",
            "5",
            "-q",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "LeRobot v3.0, 3 episodes" in proc.stdout
    assert json.loads((out / "meta" / "info.json").read_text())["fps"] == 5
