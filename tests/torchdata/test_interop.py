"""HuRoN as it is downloaded today (the Open X-Embodiment RLDS copy) trains through TorchDataset and the GNM export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import huron_data
from huron_data.exports.gnm import GnmExportOptions, run_export_gnm

RLDS = Path(__file__).resolve().parent.parent / "data" / "rlds" / "berkeley_gnm_sac_son" / "0.1.0"


@pytest.fixture(scope="module")
def oxe_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("oxe") / "ds"
    options = huron_data.ConvertOptions(inputs=(RLDS,), profile="oxe_sac_son", image_sizes={"fisheye": (160, 120)})
    report = huron_data.run_convert(root, options, progress=False)
    assert report.ok and len(report.done) == 3
    return root


def test_policy_samples_from_the_rlds_copy(oxe_dataset):
    with pytest.warns(UserWarning, match="no chained pairs"):
        tds = huron_data.TorchDataset(
            oxe_dataset, task="policy", split="all", camera="fisheye", rate=10.0, tolerance=0.04, context=2, n_future=4
        )
    assert len(tds) > 0
    s = tds[0]
    assert tuple(s["context"].shape) == (3, 3, 120, 160) and tuple(s["future_poses"].shape) == (4, 3)
    ds = huron_data.Dataset(oxe_dataset)
    eid = ds.episode_ids[int(s["episode_idx"])]
    frames = ds.frames(eid, "fisheye")
    i = int(s["frame_index"])
    x, y, yaw = (frames[k][i].as_py() for k in ("x", "y", "yaw"))
    j = int(s["goal_frame_index"])
    gx, gy = frames["x"][j].as_py() - x, frames["y"][j].as_py() - y
    c, sn = np.cos(yaw), np.sin(yaw)
    assert s["goal_pose"][0].item() == pytest.approx(c * gx + sn * gy, abs=1e-4)
    assert s["goal_pose"][1].item() == pytest.approx(-sn * gx + c * gy, abs=1e-4)


def test_gnm_export_of_the_rlds_copy(oxe_dataset, tmp_path):
    report = run_export_gnm(oxe_dataset, GnmExportOptions(out=tmp_path / "gnm", min_length=5), progress=False)
    assert report.n_segments >= 1 and report.frames >= 5
    assert all((tmp_path / "gnm" / seg.name / "traj_data.pkl").is_file() for seg in report.segments)
