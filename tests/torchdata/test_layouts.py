"""Layouts: the sacson image split, and the layout objects chosen by name."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.errors import UsageError
from huron_data.torchdata import layouts
from huron_data.torchdata.layouts import DefaultLayout, SacsonLayout, get_layout


def test_front_half_is_the_forward_direction():
    w, h = 256, 128
    img = np.zeros((h, w, 3), np.uint8)  # BGR
    img[:, w // 2 - 4 : w // 2 + 4] = (0, 0, 255)  # red stripe at column W/2: straight ahead
    img[:, :4] = (255, 0, 0)  # blue stripes at columns 0 and W-1: straight behind
    img[:, -4:] = (255, 0, 0)
    img[:, w // 4 + 8 : w // 4 + 12] = (0, 255, 0)  # green: left (bearing +90 deg) lies at column W/4
    out = layouts.sacson_images([img])
    assert out.shape == (6, 128, 128)
    front, back = out[:3], out[3:]
    red_cols = np.flatnonzero(front[0, 0] > 0.9)  # channel 0 = R of the front half
    assert red_cols.min() == 60 and red_cols.max() == 67  # centred on column 64 of the 128-wide half
    blue_cols = np.flatnonzero(back[2, 0] > 0.9)  # channel 5 = B of the back half
    assert set(blue_cols) == set(range(60, 68))  # columns W-4..W-1 and 0..3 meet in the middle of the back half
    assert np.flatnonzero(front[1, 0] > 0.9).min() == 8  # left of forward appears at the left of the front half
    assert float(out.min()) == -1.0 and float(out.max()) == 1.0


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
