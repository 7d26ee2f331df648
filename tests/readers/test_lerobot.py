"""LeRobot input: fixtures written by LeRobot's own writers (tests/peers/write_lerobot.py): v3.0 by
lerobot-dataset 0.4, v2.1 by lerobot 0.3."""

from __future__ import annotations

import json

import numpy as np
import pytest

from huron_data.convert import convert
from huron_data.format.reader import Dataset
from tests.conftest import DATA
from tests.peers.write_lerobot import episode_values


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 99.0 if mse == 0 else 10 * np.log10(255.0**2 / mse)


def check_against_writer(root, values: dict) -> list[float]:
    ds = Dataset(root)
    assert len(ds.episode_ids) == len(values["episodes"])
    psnrs = []
    for eid, want in zip(ds.episode_ids, values["episodes"]):
        meta = ds.episode_meta(eid)
        n = want["steps"]
        assert eid.endswith(f"_{want['episode_index']:06d}") and meta.kind == "lerobot"
        assert meta.times_derived_hz == values["fps"] and meta.labels["task"] == want["task"]
        assert meta.counts.frames == {"fisheye": n} and meta.counts.rows("actions") == n
        frames = ds.frames(eid, "fisheye")
        assert frames["t_ns"].to_pylist() == [k * 100_000_000 for k in range(n)]
        state = np.array(want["state"], dtype=np.float32).astype(np.float64)
        np.testing.assert_array_equal(frames["x"].to_pylist(), state[:, 0])
        np.testing.assert_array_equal(frames["y"].to_pylist(), state[:, 1])
        np.testing.assert_allclose(frames["yaw"].to_pylist(), state[:, 2], rtol=0, atol=1e-6)
        actions = ds.table("actions", eid)
        np.testing.assert_array_equal(actions["values"].to_pylist(), np.array(want["action"], dtype=np.float32))
        source = episode_values(want["episode_index"], n)["images"]
        for k in range(n):
            psnrs.append(psnr(ds.image(eid, "fisheye", k, decode=True), source[k]))
    assert min(psnrs) > 30, psnrs
    return psnrs


@pytest.mark.parametrize("version", ["v30", "v21"])
def test_convert_lerobot_gives_the_values_written(tmp_path, version):
    fixture = DATA / f"lerobot_{version}"
    report = convert([fixture / "berkeley_gnm_sac_son"], tmp_path / "ds", profile="lerobot_sac_son", progress=False)
    assert [r.status for r in report.results] == ["done"] * 3, [r.reason for r in report.results]
    check_against_writer(tmp_path / "ds", json.loads((fixture / "values.json").read_text()))
    again = convert([fixture / "berkeley_gnm_sac_son"], tmp_path / "ds", profile="lerobot_sac_son", progress=False)
    assert [r.status for r in again.results] == ["skipped"] * 3


def test_one_episode_by_address(tmp_path):
    root = DATA / "lerobot_v30" / "berkeley_gnm_sac_son"
    report = convert([f"{root}#2"], tmp_path / "ds", profile="lerobot_sac_son", progress=False)
    assert [r.episode_id for r in report.done] == ["berkeley_gnm_sac_son_000002"]


def test_fresh_lerobot_from_its_writer(tmp_path):
    """The peers venv's LeRobot (lerobot-dataset) writes a new v3.0 dataset; converting it gives its values."""
    from tests.peers.run import run_peer

    values = run_peer("write_lerobot.py", str(tmp_path / "le"), "--episodes", "2", "--steps", "6", tmp_path=tmp_path)
    report = convert([tmp_path / "le"], tmp_path / "ds", profile="lerobot_sac_son", progress=False)
    assert [r.status for r in report.results] == ["done", "done"]
    check_against_writer(tmp_path / "ds", values)
