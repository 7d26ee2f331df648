"""Predictor samples: shapes, layouts, coordinates recomputed from the Parquet files, splits, mixing, workers."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler

from huron_data import TorchDataset
from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import Dataset
from tests.torchdata.helpers import read_episode_tables, to_robot_frame

PERIOD_NS = int(round(1e9 / 3.0))
TOL_NS = 100_000_000


@pytest.fixture(scope="module")
def pred(synth_dataset, sim_dir):
    return TorchDataset(synth_dataset, task="predictor", split="all", sim_root=sim_dir)


def test_shapes_dtypes_and_ranges(pred):
    n_real, n_sim = pred.lengths
    assert n_real > 50 and n_sim > 1000
    for i in (0, n_real - 1, n_real, len(pred) - 1):
        s = pred[i]
        for k in ("ped_past", "robot_past"):
            assert s[k].shape == (8, 2) and s[k].dtype == torch.float32
        for k in ("ped_future", "robot_future"):
            assert s[k].shape == (8, 2) and s[k].dtype == torch.float32
        assert torch.allclose(s["robot_past"][-1], torch.zeros(2), atol=1e-6)  # now = origin of the robot frame
        assert torch.linalg.vector_norm(s["ped_past"][-1]) <= 10.0 + 1e-6
        assert all(torch.isfinite(s[k]).all() for k in ("ped_past", "ped_future", "robot_past", "robot_future"))
        assert s["source"].item() == int(i >= n_real)
        assert s["t_ns"].dtype == torch.int64


def test_sacson_layout_is_the_default_flattened(synth_dataset):
    d = TorchDataset(synth_dataset, task="predictor", split="all")
    s = TorchDataset(synth_dataset, task="predictor", split="all", layout="sacson")
    for i in (0, len(d) // 2, len(d) - 1):
        a, b = d[i], s[i]
        for k in ("ped_past", "robot_past"):
            past = a[k].flip(0)  # newest first
            assert b[k].shape == (16,)
            assert torch.allclose(b[k][:8], -past[:, 1]) and torch.allclose(b[k][8:], past[:, 0])
        for k in ("ped_future", "robot_future"):
            assert torch.allclose(b[k][:8], -a[k][:, 1]) and torch.allclose(b[k][8:], a[k][:, 0])
        assert b["robot_past"][0] == 0 and b["robot_past"][8] == 0  # index 0 = now


def _nearest_row(t, q):
    j = int(np.argmin(np.abs(t - q)))
    return j, abs(int(t[j]) - int(q)) <= TOL_NS


def test_real_coordinates_recomputed_from_parquet(pred, synth_dataset):
    ds = Dataset(synth_dataset)
    rng = np.random.default_rng(1)
    picks = rng.choice(pred.lengths[0], size=12, replace=False)
    for i in picks:
        s = pred[int(i)]
        eid = ds.episode_ids[int(s["episode_idx"])]
        tables = read_episode_tables(synth_dataset, eid)
        f, p = tables["frames"], tables["pedestrians"]
        ft = f["t_ns"].to_numpy()
        fx, fy, fyaw = (f[c].to_numpy(zero_copy_only=False) for c in ("x", "y", "yaw"))
        t0 = int(s["t_ns"])
        j0 = int(np.flatnonzero(ft == t0)[0])
        assert j0 == int(s["frame_index"])
        tid = int(s["track_id"])
        mine = p.filter(p["track_id"].to_numpy() == tid)
        pt, px, py = mine["t_ns"].to_numpy(), mine["x"].to_numpy(), mine["y"].to_numpy()
        robot, ped = [], []
        for k in range(-7, 9):
            q = t0 + k * PERIOD_NS
            jf, okf = _nearest_row(ft, q)
            jp, okp = _nearest_row(pt, q)
            assert okf and okp
            robot.append((fx[jf], fy[jf]))
            ped.append((px[jp], py[jp]))
        robot, ped = np.array(robot), np.array(ped)
        r = to_robot_frame(fx[j0], fy[j0], fyaw[j0], robot[:, 0], robot[:, 1])
        h = to_robot_frame(fx[j0], fy[j0], fyaw[j0], ped[:, 0], ped[:, 1])
        np.testing.assert_allclose(s["robot_past"].numpy(), r[:8], atol=1e-5)
        np.testing.assert_allclose(s["robot_future"].numpy(), r[8:], atol=1e-5)
        np.testing.assert_allclose(s["ped_past"].numpy(), h[:8], atol=1e-5)
        np.testing.assert_allclose(s["ped_future"].numpy(), h[8:], atol=1e-5)


def test_chosen_pedestrian_is_the_nearest_non_stationary(pred, synth_dataset):
    ds = Dataset(synth_dataset)
    for i in range(0, pred.lengths[0], max(1, pred.lengths[0] // 15)):
        s = pred[i]
        eid = ds.episode_ids[int(s["episode_idx"])]
        tables = read_episode_tables(synth_dataset, eid)
        f, p = tables["frames"], tables["pedestrians"]
        j0 = int(s["frame_index"])
        x0, y0 = f["x"][j0].as_py(), f["y"][j0].as_py()
        t0 = int(s["t_ns"])
        chosen = float(torch.linalg.vector_norm(s["ped_past"][-1]))
        tid = p["track_id"].to_numpy()
        for other in np.unique(tid):
            m = tid == other
            pt, px, py = p["t_ns"].to_numpy()[m], p["x"].to_numpy()[m], p["y"].to_numpy()[m]
            sp = np.hypot(p["vx"].to_numpy()[m], p["vy"].to_numpy()[m])
            rows = []
            for k in range(-7, 9):
                j, ok = _nearest_row(pt, t0 + k * PERIOD_NS)
                if not ok:
                    break
                rows.append(j)
            if len(rows) < 16:
                continue
            rows = np.array(rows)
            moving = np.hypot(px[rows[-1]] - px[rows[0]], py[rows[-1]] - py[rows[0]]) >= 0.3 or sp[rows].mean() > 0.2
            d = float(np.hypot(px[rows[7]] - x0, py[rows[7]] - y0))
            if moving and other != int(s["track_id"]):
                assert d >= chosen - 1e-6, f"track {other} at {d:.2f} m is nearer than the chosen {chosen:.2f} m"


def test_sim_coordinates_recomputed_from_parquet(pred, sim_dir):
    table = pq.read_table(sim_dir / "social_force.parquet")
    scen, step, agent = (table[c].to_numpy() for c in ("scenario", "step", "agent"))
    x, y, vx, vy = (table[c].to_numpy() for c in ("x", "y", "vx", "vy"))
    n_real = pred.lengths[0]
    checked = 0
    for i in range(n_real, len(pred), 397):
        s = pred[i]
        sc, st = int(s["scenario"]), int(s["frame_index"])
        sel = scen == sc

        def at(a, k, sel=sel):
            m = sel & (agent == a) & (step == k)
            return x[m][0], y[m][0], vx[m][0], vy[m][0]

        rx, ry, rvx, rvy = at(0, st)
        if np.hypot(rvx, rvy) < 0.05:
            continue  # heading is carried from an earlier step; checked where the robot moves
        yaw = np.arctan2(rvy, rvx)
        r = np.array([at(0, st + k)[:2] for k in range(-7, 9)])
        h = np.array([at(1, st + k)[:2] for k in range(-7, 9)])
        np.testing.assert_allclose(s["robot_past"].numpy(), to_robot_frame(rx, ry, yaw, r[:8, 0], r[:8, 1]), atol=1e-5)
        np.testing.assert_allclose(
            s["robot_future"].numpy(), to_robot_frame(rx, ry, yaw, r[8:, 0], r[8:, 1]), atol=1e-5
        )
        np.testing.assert_allclose(s["ped_past"].numpy(), to_robot_frame(rx, ry, yaw, h[:8, 0], h[:8, 1]), atol=1e-5)
        np.testing.assert_allclose(s["ped_future"].numpy(), to_robot_frame(rx, ry, yaw, h[8:, 0], h[8:, 1]), atol=1e-5)
        checked += 1
    assert checked >= 3


def test_splits_never_share_an_episode_or_scenario(synth_dataset, sim_dir):
    eps, scen = {}, {}
    for split in ("train", "val", "test"):
        d = TorchDataset(
            synth_dataset, task="predictor", split=split, sim_root=sim_dir, split_fractions=(0.34, 0.33, 0.33)
        )
        eps[split] = set(d.episode_ids)
        scen[split] = set(d.sim.scenario.tolist())
        real_eps = {d.episode_ids[int(d[i]["episode_idx"])] for i in range(0, d.lengths[0], 7)}
        assert real_eps <= eps[split]
    names = list(eps)
    for a in range(3):
        for b in range(a + 1, 3):
            assert not eps[names[a]] & eps[names[b]]
            assert not scen[names[a]] & scen[names[b]]
    assert set().union(*eps.values()) == set(Dataset(synth_dataset).episode_ids)
    again = TorchDataset(synth_dataset, task="predictor", split="train", split_fractions=(0.34, 0.33, 0.33))
    assert again.episode_ids == sorted(eps["train"])
    other_seed = {
        tuple(
            TorchDataset(
                synth_dataset, task="predictor", split="train", seed=s, split_fractions=(0.34, 0.33, 0.33)
            ).episode_ids
        )
        for s in range(6)
    }
    assert len(other_seed) > 1


def test_half_real_half_sim_in_every_batch(pred):
    sampler = pred.batch_sampler(batch_size=80, seed=3)
    assert len(sampler) == int(np.ceil(pred.lengths[0] / 40))
    loader = DataLoader(pred, batch_sampler=sampler, num_workers=0)
    n = 0
    for batch in loader:
        assert batch["source"].shape == (80,)
        assert int((batch["source"] == 0).sum()) == 40 and int((batch["source"] == 1).sum()) == 40
        n += 1
    assert n == len(sampler)
    ratio = TorchDataset(pred.root, task="predictor", split="all", sim_root=pred.options.sim_root, sim_ratio=0.25)
    b = next(iter(DataLoader(ratio, batch_sampler=ratio.batch_sampler(80))))
    assert int((b["source"] == 1).sum()) == 20


def test_two_workers_give_the_same_samples(pred):
    sampler = list(pred.batch_sampler(batch_size=16, seed=5, num_batches=6))
    a = list(DataLoader(pred, batch_sampler=sampler, num_workers=0))
    b = list(DataLoader(pred, batch_sampler=sampler, num_workers=2))
    assert len(a) == len(b) == 6
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for k in x:
            assert torch.equal(x[k], y[k]), k


def test_distributed_sampler_partitions_the_dataset(synth_dataset):
    d = TorchDataset(synth_dataset, task="predictor", split="all")
    seen = []
    for rank in range(2):
        sampler = DistributedSampler(d, num_replicas=2, rank=rank, shuffle=True, seed=0)
        idx = list(sampler)
        seen.append(set(idx))
        batch = next(iter(DataLoader(d, batch_size=8, sampler=sampler)))
        assert batch["ped_past"].shape == (8, 8, 2)
    assert len(seen[0] | seen[1]) == len(d)


def test_repr_and_options(pred):
    text = repr(pred)
    assert "predictor" in text and "social force" in text and f"Number of samples: {len(pred)}" in text
    assert "Split: all (3 episodes" in text
    assert pred.options.n_past == 7 and pred.options.n_future == 8 and pred.options.rate == 3.0


def test_transform_is_called(synth_dataset):
    calls = []

    def scale(sample):
        calls.append(1)
        sample["ped_past"] = sample["ped_past"] / 10.0
        return sample

    d = TorchDataset(synth_dataset, task="predictor", split="all", transform=scale)
    plain = TorchDataset(synth_dataset, task="predictor", split="all")
    assert torch.allclose(d[3]["ped_past"] * 10.0, plain[3]["ped_past"]) and calls == [1]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "planner"}, r"unknown task 'planner'; valid values: 'predictor', 'policy'"),
        ({"split": "dev"}, r"unknown split 'dev'; valid values: 'train', 'val', 'test', 'all'"),
        ({"layout": "gnm"}, r"unknown layout 'gnm'; valid values: 'default', 'sacson'"),
        ({"camera": "lidar"}, r"unknown camera 'lidar'; valid values: 'spherical', 'fisheye'"),
        ({"rate": 0}, r"rate must be a positive number"),
        ({"tolerance": 1.0}, r"tolerance must be in \(0, 0.5/rate"),
        ({"n_future": 0}, r"n_future must be an integer >= 1"),
        ({"split_fractions": (0.5, 0.5, 0.5)}, r"split_fractions must be three fractions"),
        ({"sim_ratio": 2.0}, r"sim_ratio must be in \[0, 1\]"),
        ({"horizon": 8}, r"unknown option 'horizon' for task='predictor'; valid options: rate, tolerance"),
        ({"chain_ratio": 0.5}, r"option 'chain_ratio' applies to task='policy' only"),
        ({"transform": 3}, r"transform must be callable"),
    ],
)
def test_invalid_options_list_valid_values(synth_dataset, kwargs, match):
    args = {"task": "predictor", **kwargs}
    with pytest.raises(UsageError, match=match):
        TorchDataset(synth_dataset, **args)


def test_missing_pedestrians_table_says_what_to_run(bare_dataset):
    with pytest.raises(DatasetError, match=r"has a pedestrians table; run `huron-data pedestrians"):
        TorchDataset(bare_dataset, task="predictor", split="all")


def test_sim_with_another_rate_is_refused(synth_dataset, sim_dir):
    with pytest.raises(UsageError, match=r"does not divide the dataset period"):
        TorchDataset(synth_dataset, task="predictor", split="all", sim_root=sim_dir, rate=2.5, tolerance=0.1)


def test_missing_sim_root(synth_dataset, tmp_path):
    with pytest.raises(DatasetError, match=r"does not exist; create it with `huron-data simulate"):
        TorchDataset(synth_dataset, task="predictor", split="all", sim_root=tmp_path / "nope")
