"""The sacson layout on the one real HuRoN frame (RICOH THETA S raw dual fisheye) against the released preprocessing,
the equirectangular split for stitched panoramas, and the refusal of other camera models (issue 19, item 4).

Independent of what the synthetic world renders: the frames are the authors' sample written into a real bag.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from huron_data.errors import UsageError
from huron_data.format.reader import Dataset
from tests.torchdata.helpers import assert_batches_equal
from tests.torchdata.sacson_real import convert_real_frame, measure, policy_dataset, released, released_mask


@pytest.fixture(scope="module")
def real_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("theta_real")


@pytest.fixture(scope="module")
def real_ds(real_dir):
    return convert_real_frame(real_dir)  # the huron profile: spherical = dual_fisheye


@pytest.fixture(scope="module")
def real_tds(real_ds):
    return policy_dataset(real_ds)


@pytest.fixture(scope="module")
def figures(real_tds):
    return measure(real_tds)


def test_the_converted_real_frame_is_a_dual_fisheye_camera(real_ds, real_tds):
    ds = Dataset(real_ds)
    cam = ds.camera_model(ds.episode_ids[0], "spherical")
    assert cam.model == "dual_fisheye" and (cam.width, cam.height) == (1280, 640) and cam.small_size == (256, 128)
    s = real_tds[0]
    assert s["image"].shape == (48, 128, 128) and s["image"].dtype == torch.float32
    assert float(s["image"].min()) == -1.0 and float(s["image"].max()) <= 1.0


def test_real_frame_matches_the_released_preprocessing(figures):
    """Measured (docs/TORCH.md, benchmarks/bench_sacson_real.py): MAD 0.019 on [-1, 1]; the mask boundary 0.0007 of
    it (IoU 0.997), the rest the recording's JPEG (0.002) and the converter's 256x128 copy (0.018: its 1/4-size
    JPEG decode and INTER_AREA 0.011, its JPEG quality 95 0.012; the parts overlap)."""
    assert figures["mad"] <= 0.03
    assert figures["mad_front"] <= 0.03 and figures["mad_back"] <= 0.03  # front half = front lens, back = back lens
    assert figures["mad_halves_swapped"] > 0.3  # a wrong split is far off
    assert figures["part_mask"] <= 0.002 and figures["mask_iou"] > 0.99
    assert figures["part_bag_jpeg"] + figures["part_copy"] + figures["part_mask"] >= figures["mad"] - 1e-6


def test_real_frame_against_the_released_call_as_it_runs(figures):
    """The released ``cv2.resize(img, (256, 128), cv2.INTER_AREA)`` passes INTER_AREA as ``dst``: it resizes
    bilinearly. Against that call the tensors differ by 0.031 (the bilinear vs area resize alone: 0.0145)."""
    assert figures["mad_as_called"] <= 0.04
    assert 0.005 <= figures["part_resize_as_called"] <= 0.03


def test_masked_pixels_are_minus_one_and_the_rest_is_scaled(real_tds, real_ds):
    s = real_tds[0]
    split = real_tds.camera_prepared[0]
    mask = split.mask
    cur = s["image"][:6].numpy()
    front_out, back_out = ~mask[:, :128], ~mask[:, 128:]
    assert np.all(cur[:3][:, front_out] == -1.0) and np.all(cur[3:][:, back_out] == -1.0)
    ds = Dataset(real_ds)
    rgb = ds.image(ds.episode_ids[0], "spherical", int(s["frame_index"]), size="small", decode=True)
    scaled = ((rgb.astype(np.float32) - 127.5) / 127.5).transpose(2, 0, 1)
    np.testing.assert_allclose(cur[:3][:, ~front_out], scaled[:, :, :128][:, ~front_out], atol=1e-6)
    np.testing.assert_allclose(cur[3:][:, ~back_out], scaled[:, :, 128:][:, ~back_out], atol=1e-6)
    # every image of the sample (context and goal) is split the same way
    assert np.all(s["image"].numpy().reshape(8, 2, 3, 128, 128)[:, 0][:, :, front_out] == -1.0)


def test_uint8_and_the_loader_give_the_same_masked_values(real_ds, real_tds):
    u8 = policy_dataset(real_ds, image_dtype="uint8")
    assert u8[3]["image"].dtype == torch.uint8
    assert torch.equal(u8.collate([u8[3]])["image"][0], real_tds[3]["image"])
    ids = list(real_tds.batch_sampler(4, num_batches=2, seed=1))
    loader = real_tds.loader(4, num_batches=2, seed=1, num_workers=2)
    assert_batches_equal(real_tds, list(loader), ids)


def test_equirectangular_cameras_keep_the_centred_split(real_dir):
    root = convert_real_frame(real_dir, camera_model="equirectangular")
    ds = Dataset(root)
    eid = ds.episode_ids[0]
    assert ds.camera_model(eid, "spherical").model == "equirectangular"
    tds = policy_dataset(root)
    s = tds[2]
    rgb = ds.image(eid, "spherical", int(s["frame_index"]), size="small", decode=True).astype(np.float32)
    scaled = ((rgb - 127.5) / 127.5).transpose(2, 0, 1)
    np.testing.assert_allclose(s["image"][:3].numpy(), scaled[:, :, 64:192], atol=1e-6)  # centred on column W/2
    back = np.concatenate([scaled[:, :, 192:], scaled[:, :, :64]], axis=2)  # centred on W = 0, wrapped
    np.testing.assert_allclose(s["image"][3:6].numpy(), back, atol=1e-6)
    assert tds.camera_prepared[0].keep is None  # no mask: a panorama sees everywhere


def test_a_fisheye_camera_is_refused_naming_episode_camera_and_remedy(real_ds):
    eid = Dataset(real_ds).episode_ids[0]
    with pytest.raises(UsageError) as err:
        policy_dataset(real_ds, camera="fisheye")
    msg = str(err.value)
    assert f"camera 'fisheye' of episode {eid!r} is 'equidistant'" in msg
    assert "camera='spherical'" in msg and "layout='default'" in msg and "--camera-model" in msg


def test_the_released_reference_is_the_released_sample():
    """Sanity of the reference: the released call as it runs, on the upsampled frame, gives back the sample's own
    tensor (bilinear at 1/5 samples the cubic upsample at its nodes)."""
    import cv2

    from tests.torchdata.sacson_real import THETA, real_frame

    sample = cv2.imread(str(THETA / "sample_cur.png"), cv2.IMREAD_COLOR)
    mask = released_mask()
    x = (sample[..., ::-1].astype(np.float32) - 127.5) / 127.5
    x = np.where(mask[..., None], x, -1.0).transpose(2, 0, 1)
    tensor = np.concatenate([x[:, :, :128], x[:, :, 128:]])
    np.testing.assert_allclose(released(real_frame(), mask, "as_called"), tensor, atol=1e-5)
