"""Layouts: the sacson image split (dual fisheye and equirectangular), and the layout objects chosen by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from huron_data.errors import UsageError
from huron_data.format.meta import CameraMeta
from huron_data.readers.profile import load_profile
from huron_data.torchdata import layouts
from huron_data.torchdata.layouts import (
    EQUIRECTANGULAR_SPLIT,
    SACSON,
    DefaultLayout,
    SacsonLayout,
    SacsonSplit,
    dual_fisheye_split,
    get_layout,
    lut_scale,
    pixel_lut,
    sacson_images,
)

THETA = Path(__file__).resolve().parent.parent / "data" / "theta"


def huron_spherical(**changes) -> CameraMeta:
    """The huron profile's spherical camera (dual fisheye, 1280x640 recorded, 256x128 copies) as an episode has it."""
    decl = load_profile("huron").cameras["spherical"].params()
    decl.update({"topic": "/theta/image/compressed", "file": "images/spherical.mcap", "small_size": [256, 128]})
    decl.update(changes)
    return CameraMeta.from_json(decl)


def released_mask() -> np.ndarray:
    return np.loadtxt(THETA / "mask_360view.csv", delimiter=",") > 0.5


def test_equirectangular_front_half_is_the_forward_direction():
    w, h = 256, 128
    img = np.zeros((h, w, 3), np.uint8)  # BGR
    img[:, w // 2 - 4 : w // 2 + 4] = (0, 0, 255)  # red stripe at column W/2: straight ahead
    img[:, :4] = (255, 0, 0)  # blue stripes at columns 0 and W-1: straight behind
    img[:, -4:] = (255, 0, 0)
    img[:, w // 4 + 8 : w // 4 + 12] = (0, 255, 0)  # green: left (bearing +90 deg) lies at column W/4
    out = layouts.sacson_images([img], split=EQUIRECTANGULAR_SPLIT)
    assert out.shape == (6, 128, 128)
    front, back = out[:3], out[3:]
    red_cols = np.flatnonzero(front[0, 0] > 0.9)  # channel 0 = R of the front half
    assert red_cols.min() == 60 and red_cols.max() == 67  # centred on column 64 of the 128-wide half
    blue_cols = np.flatnonzero(back[2, 0] > 0.9)  # channel 5 = B of the back half
    assert set(blue_cols) == set(range(60, 68))  # columns W-4..W-1 and 0..3 meet in the middle of the back half
    assert np.flatnonzero(front[1, 0] > 0.9).min() == 8  # left of forward appears at the left of the front half
    assert float(out.min()) == -1.0 and float(out.max()) == 1.0


def test_dual_fisheye_halves_are_the_lenses_masked_as_released():
    """front = columns [0, 128) (front lens), back = [128, 256) (back lens), RGB, -1 outside the mask, as released."""
    w, h = 256, 128
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)  # BGR
    mask = released_mask()
    out = sacson_images([img], split=dual_fisheye_split(mask))
    assert out.shape == (6, 128, 128) and out.dtype == np.float32
    # the released preprocessing (NHirose/SACSoN sacson.py): scale, mask * (x + 1) - 1, halves, BGR -> RGB
    x = (img.transpose(2, 0, 1)[None].astype(np.float32) - 127.5) / 127.5
    x = mask.reshape(1, 1, h, w).astype(np.float32) * (x + 1.0) - 1.0
    ref = np.concatenate([x[:, :, :, :128][:, ::-1], x[:, :, :, 128:][:, ::-1]], axis=1)[0]
    np.testing.assert_allclose(out, ref, atol=1e-6)
    assert np.all(out[:, ~mask[:, :128]][:3] == -1.0) and np.all(out[3:][:, ~mask[:, 128:]] == -1.0)
    # uint8 path: masked pixels are 0, and the table scales them to the float values exactly
    u8 = sacson_images([img], "uint8", split=dual_fisheye_split(mask))
    assert u8.dtype == np.uint8 and np.all(u8[:3][:, ~mask[:, :128]] == 0)
    scaled = np.empty(u8.shape, np.float32)
    assert np.array_equal(lut_scale(u8, pixel_lut(SACSON), scaled), out)
    assert pixel_lut(SACSON)[0] == -1.0


def test_a_split_per_image_for_goals_from_another_camera():
    rng = np.random.default_rng(4)
    imgs = [rng.integers(0, 256, (128, 256, 3), dtype=np.uint8) for _ in range(4)]
    a, b = dual_fisheye_split(released_mask()), EQUIRECTANGULAR_SPLIT
    mixed = sacson_images(imgs, split=[a, a, a, b])
    np.testing.assert_array_equal(mixed[:18], sacson_images(imgs[:3], split=a))
    np.testing.assert_array_equal(mixed[18:], sacson_images(imgs[3:], split=b))
    with pytest.raises(ValueError, match="4 images and 2 splits"):
        sacson_images(imgs, split=[a, b])


def test_the_split_comes_from_the_camera_model_once_per_camera():
    cam = huron_spherical()
    split = SACSON.prepare_camera(cam, "ep0", "spherical")
    assert isinstance(split, SacsonSplit) and split.model == "dual_fisheye"
    expected = cam.geometry(256, 128).valid_mask()
    np.testing.assert_array_equal(split.mask, expected)
    iou = (split.mask & released_mask()).sum() / (split.mask | released_mask()).sum()
    assert iou > 0.99  # the profile's lens circles and robot body (0.997)
    assert SACSON.prepare_camera(huron_spherical(topic="/other"), "ep1", "spherical") is split  # one mask per camera
    assert SACSON.prepare_camera(huron_spherical(width=1920, height=960), "ep2", "spherical") is split  # any size
    assert not split.keep.flags.writeable
    equi = CameraMeta(model="equirectangular", width=1280, height=640, frame_id="theta_link", small_size=(256, 128))
    assert SACSON.prepare_camera(equi, "ep3", "spherical") is EQUIRECTANGULAR_SPLIT
    assert EQUIRECTANGULAR_SPLIT.mask.all() and "all pixels" in repr(EQUIRECTANGULAR_SPLIT)


@pytest.mark.parametrize(
    "camera",
    [
        CameraMeta(model="equidistant", width=640, height=480, frame_id="f", fx=155.0, cx=320.0, cy=240.0),
        CameraMeta(model="pinhole", width=640, height=480, frame_id="f", fx=500.0, cx=320.0, cy=240.0),
    ],
)
def test_other_camera_models_are_refused_with_what_to_do(camera):
    with pytest.raises(UsageError) as err:
        SACSON.prepare_camera(camera, "2019-01-01-ep", "front_cam")
    msg = str(err.value)
    assert "camera 'front_cam' of episode '2019-01-01-ep'" in msg and repr(camera.model) in msg
    assert "camera='spherical'" in msg and "layout='default'" in msg and "--camera-model front_cam=dual_fisheye" in msg


def test_a_broken_lens_declaration_names_the_episode():
    cam = huron_spherical(lenses=[{"name": "front", "cx": 0.25, "cy": 0.5, "rx": 0.0, "ry": 0.5}])
    with pytest.raises(UsageError, match=r"camera 'spherical' of episode 'ep9' has no usable dual_fisheye model"):
        SACSON.prepare_camera(cam, "ep9", "spherical")


def test_layouts_are_chosen_once_by_name():
    assert isinstance(get_layout("default"), DefaultLayout) and isinstance(get_layout("sacson"), SacsonLayout)
    assert get_layout("sacson") is get_layout(get_layout("sacson"))
    with pytest.raises(UsageError, match=r"unknown layout 'gnm'; valid values: 'default', 'sacson'"):
        get_layout("gnm")


def test_trajectory_conversions():
    past = np.array([[1.0, 2.0], [3.0, 4.0]], np.float32)  # oldest first
    np.testing.assert_array_equal(layouts.DEFAULT.past(past), past)
    np.testing.assert_array_equal(layouts.SACSON.past(past), [-4.0, -2.0, 3.0, 1.0])  # newest first, x_cam then z_cam
    np.testing.assert_array_equal(layouts.SACSON.future(past), [-2.0, -4.0, 1.0, 3.0])
    motion = layouts.SACSON.motion(np.zeros(3, np.float32), np.zeros((8, 3), np.float32), np.ones((8, 2), np.float32))
    assert set(motion) == {"goal_pose", "future_traj", "vw"} and motion["goal_pose"].shape == (4, 4)
    assert set(layouts.DEFAULT.motion(np.zeros(3), np.zeros((8, 3)), np.zeros((8, 2)))) == {
        "goal_pose",
        "future_poses",
        "velocities",
    }
