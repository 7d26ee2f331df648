"""Policy samples: images, labels recomputed from the Parquet files, chained goals, layouts, mixing, workers."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, default_collate

from huron_data import TorchDataset
from huron_data.errors import UsageError
from huron_data.format.reader import Dataset
from huron_data.torchdata import integrate_unicycle, scale_images
from tests.torchdata.helpers import assert_batches_equal, read_episode_tables, to_robot_frame

PERIOD_NS = int(round(1e9 / 3.0))


@pytest.fixture(scope="module")
def pol(synth_dataset):
    return TorchDataset(synth_dataset, task="policy", split="all")


@pytest.fixture(scope="module")
def pol_sacson(synth_dataset):
    return TorchDataset(synth_dataset, task="policy", split="all", layout="sacson")


def test_default_layout_shapes_and_ranges(pol):
    assert pol.lengths[0] > 100 and pol.lengths[1] == pol.lengths[0]  # chain pool as large as the same-trajectory set
    for i in (0, pol.lengths[0] - 1, pol.lengths[0], len(pol) - 1):
        s = pol[i]
        assert s["context"].shape == (6, 3, 128, 256) and s["context"].dtype == torch.float32
        assert s["goal_image"].shape == (3, 128, 256)
        assert 0.0 <= float(s["context"].min()) and float(s["context"].max()) <= 1.0
        assert s["goal_pose"].shape == (3,) and s["future_poses"].shape == (8, 3) and s["velocities"].shape == (8, 2)
        assert s["context_mask"].shape == (6,) and s["context_mask"].dtype == torch.bool and s["context_mask"][0]
        assert s["ped_past"].shape == (8, 2) and s["robot_past"].shape == (8, 2) and s["ped_mask"].dtype == torch.bool
        assert s["bumper"].shape == () and s["bumper_future"].shape == (8,)
        assert bool(s["goal_chained"]) == (i >= pol.lengths[0])


def test_sacson_layout_shapes_and_ranges(pol_sacson):
    for i in (0, len(pol_sacson) - 1):
        s = pol_sacson[i]
        assert s["image"].shape == (48, 128, 128) and s["image"].dtype == torch.float32
        assert -1.0 <= float(s["image"].min()) and float(s["image"].max()) <= 1.0
        assert s["goal_pose"].shape == (4, 4) and s["future_traj"].shape == (16,) and s["vw"].shape == (16,)
        assert s["ped_past"].shape == (16,) and s["robot_past"].shape == (16,) and s["context_mask"].shape == (7,)
        g = s["goal_pose"]
        assert torch.allclose(g[3], torch.tensor([0.0, 0.0, 0.0, 1.0]))
        assert torch.allclose(g[1], torch.tensor([0.0, 1.0, 0.0, 0.0]), atol=1e-6)  # planar: y_cam (down) untouched


def test_sacson_matches_default_labels(pol, pol_sacson):
    for i in (5, len(pol) - 5):
        a, b = pol[i], pol_sacson[i]
        x, y, yaw = a["goal_pose"].tolist()
        g = b["goal_pose"]
        # camera axes: x right (= -y), z forward (= x); yaw about the down axis
        assert g[0, 3].item() == pytest.approx(-y, abs=1e-5) and g[2, 3].item() == pytest.approx(x, abs=1e-5)
        assert g[2, 2].item() == pytest.approx(np.cos(yaw), abs=1e-5) and g[0, 2].item() == pytest.approx(
            -np.sin(yaw), abs=1e-5
        )
        fp = a["future_poses"]
        assert torch.allclose(b["future_traj"][:8], -fp[:, 1]) and torch.allclose(b["future_traj"][8:], fp[:, 0])
        assert torch.allclose(b["vw"][0::2], a["velocities"][:, 0]) and torch.allclose(
            b["vw"][1::2], a["velocities"][:, 1]
        )


def test_labels_recomputed_from_parquet(pol, synth_dataset):
    ds = Dataset(synth_dataset)
    for i in range(0, pol.lengths[0], max(1, pol.lengths[0] // 10)):
        s = pol[i]
        eid = ds.episode_ids[int(s["episode_idx"])]
        f = read_episode_tables(synth_dataset, eid)["frames"]
        ft = f["t_ns"].to_numpy()
        fx, fy, fyaw = (f[c].to_numpy(zero_copy_only=False) for c in ("x", "y", "yaw"))
        j0 = int(s["frame_index"])
        assert ft[j0] == int(s["t_ns"])
        jg = int(s["goal_frame_index"])
        k = int(s["goal_steps"])
        assert 2 <= k <= 20 and abs(int(ft[jg]) - (int(ft[j0]) + k * PERIOD_NS)) <= 100_000_000
        gx, gy = to_robot_frame(fx[j0], fy[j0], fyaw[j0], fx[jg], fy[jg])
        gyaw = (fyaw[jg] - fyaw[j0] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(s["goal_pose"].numpy(), [gx, gy, gyaw], atol=1e-5)
        fut = [int(np.argmin(np.abs(ft - (ft[j0] + m * PERIOD_NS)))) for m in range(1, 9)]
        xy = to_robot_frame(fx[j0], fy[j0], fyaw[j0], fx[fut], fy[fut])
        np.testing.assert_allclose(s["future_poses"][:, :2].numpy(), xy, atol=1e-5)
        # the velocity labels integrate back to the future poses
        poses = integrate_unicycle(s["velocities"][:, 0].double(), s["velocities"][:, 1].double(), dt=1 / 3)
        np.testing.assert_allclose(poses[:, 2].numpy(), s["future_poses"][:, 2].numpy(), atol=1e-4)
        assert float((poses[:, :2] - s["future_poses"][:, :2].double()).norm(dim=-1).max()) < 0.03
        bl, br = f["bumper_left"].to_numpy(zero_copy_only=False), f["bumper_right"].to_numpy(zero_copy_only=False)
        assert s["bumper"].item() == float(bool(bl[j0]) or bool(br[j0]))


def test_context_images_are_the_stored_frames(pol, synth_dataset):
    ds = Dataset(synth_dataset)
    s = pol[40]
    eid = ds.episode_ids[int(s["episode_idx"])]
    j0 = int(s["frame_index"])
    for k in range(6):
        rgb = ds.image(eid, "spherical", j0 - k, size="small", decode=True)
        ref = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0
        assert s["context_mask"][k]
        assert torch.allclose(s["context"][k], ref, atol=1e-6), k


def test_context_at_episode_start_is_padded_and_masked(pol):
    first = [i for i in range(pol.lengths[0]) if pol.policy.labels(i)["frame_index"] < 3][:1]
    s = pol[first[0]]
    j0 = int(s["frame_index"])
    mask = s["context_mask"]
    assert mask[: j0 + 1].all() and not mask[j0 + 1 :].any()
    for k in range(j0 + 1, 6):
        assert torch.equal(s["context"][k], s["context"][j0])  # oldest available frame repeated


def test_chained_goals(pol, synth_dataset):
    from huron_data.processors.chain import ChainIndex

    ds = Dataset(synth_dataset)
    index = ChainIndex.from_dataset(ds, nm=18, rate=3.0, camera="spherical")
    n_same = pol.lengths[0]
    for i in range(n_same, len(pol), 97):
        s = pol[i]
        assert bool(s["goal_chained"]) and int(s["goal_steps"]) == -1
        assert int(s["goal_episode_idx"]) != int(s["episode_idx"])
        assert float(s["goal_pose"][0]) > 0  # the subgoal lies ahead
        m = int(s["match_id"])
        assert m in set(index.match_id.tolist())
        goal_img = ds.image(
            pol.episode_ids[int(s["goal_episode_idx"])],
            "spherical",
            int(s["goal_frame_index"]),
            size="small",
            decode=True,
        )
        assert torch.allclose(s["goal_image"], torch.from_numpy(goal_img).permute(2, 0, 1).float() / 255.0)


def test_half_chained_in_every_batch(pol):
    loader = DataLoader(pol, batch_sampler=pol.batch_sampler(batch_size=20, num_batches=4), num_workers=0)
    for batch in loader:
        assert int(batch["goal_chained"].sum()) == 10
    quarter = TorchDataset(pol.root, task="policy", split="all", chain_ratio=0.25)
    batch = next(iter(DataLoader(quarter, batch_sampler=quarter.batch_sampler(batch_size=20))))
    assert int(batch["goal_chained"].sum()) == 5


def test_no_chained_pairs_warns_once_and_uses_same_trajectory(bare_dataset):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = TorchDataset(bare_dataset, task="policy", split="all")
        TorchDataset(bare_dataset, task="policy", split="all")
    said = [w for w in caught if "same trajectory only" in str(w.message)]
    assert len(said) == 1
    assert d.lengths[1] == 0 and "same trajectory only" in repr(d)
    # no pedestrians table either: said, not silently zero pedestrians
    (ped,) = {str(w.message) for w in caught if "no pedestrian tracks" in str(w.message)}
    assert "1 of 1 episodes" in ped and "ped_mask 0" in ped and "huron-data pedestrians" in ped
    batch = next(iter(DataLoader(d, batch_sampler=d.batch_sampler(batch_size=8))))
    assert not batch["goal_chained"].any() and not batch["ped_mask"].any()


def _expected_halves(ds, eid, row):
    """The sacson halves of a stored frame, made here from the episode's camera model (works for either model)."""
    cam = ds.camera_model(eid, "spherical")
    rgb = ds.image(eid, "spherical", row, size="small", decode=True).astype(np.float32)
    scaled = ((rgb - 127.5) / 127.5).transpose(2, 0, 1)
    if cam.model == "dual_fisheye":
        keep = cam.geometry(256, 128).valid_mask()
        scaled = np.where(keep, scaled, -1.0)
        return scaled[:, :, :128], scaled[:, :, 128:]
    assert cam.model == "equirectangular", cam.model
    return scaled[:, :, 64:192], np.concatenate([scaled[:, :, 192:], scaled[:, :, :64]], axis=2)


def test_sacson_halves_of_a_stored_frame(pol_sacson, synth_dataset):
    ds = Dataset(synth_dataset)
    for i in (10, len(pol_sacson) - 3):  # a same-trajectory and a chained sample
        s = pol_sacson[i]
        eid = ds.episode_ids[int(s["episode_idx"])]
        front, back = _expected_halves(ds, eid, int(s["frame_index"]))
        np.testing.assert_allclose(s["image"][:3].numpy(), front, atol=1e-6)
        np.testing.assert_allclose(s["image"][3:6].numpy(), back, atol=1e-6)
        goal_eid = pol_sacson.episode_ids[int(s["goal_episode_idx"])]
        gfront, gback = _expected_halves(ds, goal_eid, int(s["goal_frame_index"]))
        np.testing.assert_allclose(s["image"][42:45].numpy(), gfront, atol=1e-6)
        np.testing.assert_allclose(s["image"][45:48].numpy(), gback, atol=1e-6)


def test_sacson_masks_are_made_once_per_camera(synth_dataset, monkeypatch):
    from huron_data.cameras.models import CameraModel
    from huron_data.torchdata.layouts import _dual_fisheye_split

    _dual_fisheye_split.cache_clear()
    calls = []
    real = CameraModel.valid_mask
    monkeypatch.setattr(CameraModel, "valid_mask", lambda self: calls.append(1) or real(self))
    d = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", chain_ratio=0.0)
    made = len(calls)
    assert made <= 1  # three episodes, one camera: one mask (none for an equirectangular camera)
    assert all(p is d.camera_prepared[0] for p in d.camera_prepared)
    for i in range(0, len(d), max(1, len(d) // 10)):
        d[i]
    assert len(calls) == made  # never per sample


def test_uint8_images_with_collate_equal_float(synth_dataset, pol_sacson):
    u8 = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", image_dtype="uint8")
    idx = [0, 7, len(u8) - 1]
    assert u8[0]["image"].dtype == torch.uint8
    a = u8.collate([u8[i] for i in idx])
    b = default_collate([pol_sacson[i] for i in idx])
    assert torch.equal(a["image"], b["image"])
    assert torch.equal(scale_images(u8[7]["image"], "sacson"), pol_sacson[7]["image"])


def test_two_workers_give_the_same_samples(synth_dataset):
    d = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", image_dtype="uint8")
    sampler = list(d.batch_sampler(batch_size=8, num_batches=4, seed=2))
    a = list(DataLoader(d, batch_sampler=sampler, num_workers=0, collate_fn=d.collate))
    b = list(DataLoader(d, batch_sampler=sampler, num_workers=2, collate_fn=d.collate))
    for x, y in zip(a, b):
        for k in x:
            assert torch.equal(x[k], y[k]), k


def test_split_episodes_are_disjoint(synth_dataset):
    splits = {
        s: set(
            TorchDataset(
                synth_dataset, task="policy", split=s, chain_ratio=0.0, split_fractions=(0.34, 0.33, 0.33)
            ).episode_ids
        )
        for s in ("train", "val", "test")
    }
    assert all(len(v) == 1 for v in splits.values())
    assert len(set.union(*splits.values())) == 3


def test_repr(pol):
    text = repr(pol)
    assert "TorchDataset policy (default layout)" in text and "chained goals (N_m=18)" in text
    assert "Context: now + 5 past images" in text


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"goal_range": (0, 5)}, r"goal_range must be integers \(lo, hi\) with 1 <= lo <= hi"),
        ({"chain_ratio": -0.1}, r"chain_ratio must be in \[0, 1\]"),
        ({"sim_root": "x"}, r"option 'sim_root' applies to task='predictor' only"),
        ({"image_dtype": "float16"}, r"image_dtype must be one of 'float32', 'uint8'"),
        ({"layout": "sacson", "camera": "fisheye"}, r"layout='sacson' splits a 360-degree camera .*camera 'fisheye'"),
    ],
)
def test_invalid_policy_options(synth_dataset, kwargs, match):
    with pytest.raises(UsageError, match=match):
        TorchDataset(synth_dataset, task="policy", **kwargs)


def test_fisheye_camera_default_layout(synth_dataset):
    d = TorchDataset(synth_dataset, task="policy", split="all", camera="fisheye", chain_ratio=0.0)
    s = d[0]
    assert s["context"].shape == (6, 3, 120, 160)
    img = cv2.cvtColor(
        Dataset(synth_dataset).image(
            d.episode_ids[int(s["episode_idx"])], "fisheye", int(s["frame_index"]), size="small", decode=True
        ),
        cv2.COLOR_RGB2BGR,
    )
    assert torch.allclose(s["context"][0], torch.from_numpy(img[..., ::-1].copy()).permute(2, 0, 1).float() / 255.0)


@pytest.mark.parametrize("layout", ["sacson", "default"])
def test_loader_batches_equal_the_collated_samples(synth_dataset, layout):
    """tds.loader() carries uint8 images through its workers and scales them once per batch: the batches are
    those of DataLoader(tds, batch_sampler=...) with default_collate, in values, shapes and dtypes."""
    tds = TorchDataset(synth_dataset, task="policy", split="all", layout=layout)
    assert tds.options.image_dtype == "float32"
    ids = list(tds.batch_sampler(batch_size=8, num_batches=3, seed=5))
    for workers in (0, 2):
        loader = tds.loader(8, num_batches=3, seed=5, num_workers=workers)
        assert len(loader) == 3
        batches = list(loader)
        assert_batches_equal(tds, batches, ids)
    image = "image" if layout == "sacson" else "goal_image"
    assert batches[0][image].dtype == torch.float32 and tds.sample_image_dtype == "float32"  # tds itself untouched


def test_loader_keeps_uint8_when_asked_and_float_for_transforms(synth_dataset):
    u8 = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", image_dtype="uint8")
    batch = next(iter(u8.loader(4, num_batches=1)))
    assert batch["image"].dtype == torch.uint8 and batch["image"].shape == (4, 48, 128, 128)
    seen = []

    def transform(sample):
        seen.append(sample["image"].dtype)
        return sample

    t = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", transform=transform)
    batch = next(iter(t.loader(4, num_batches=1)))
    assert seen == [torch.float32] * 4 and batch["image"].dtype == torch.float32
    with pytest.raises(UsageError, match="loader\\(\\) draws its own mixed batches.*collate_fn"):
        t.loader(4, collate_fn=default_collate)


def test_a_pedestrians_table_gone_missing_is_an_error_not_zeros(synth_dataset, tmp_path):
    """The table was written (outputs.json lists it) and then deleted: the policy dataset refuses, naming it."""
    import shutil

    from huron_data.errors import DatasetError

    root = tmp_path / "ds"
    shutil.copytree(synth_dataset, root)
    eid = Dataset(root).episode_ids[1]
    (root / "episodes" / eid / "pedestrians.parquet").unlink()
    with pytest.raises(DatasetError, match=rf"{eid}/pedestrians.parquet.*the file is missing"):
        TorchDataset(root, task="policy", split="all")
    with pytest.raises(DatasetError, match="the file is missing"):
        TorchDataset(root, task="predictor", split="all")
