"""Synthetic recordings convert with huron-data convert, in both bag formats, and keep their truth."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data import Dataset
from huron_data.convert import convert
from huron_data.format.validate import validate_dataset
from huron_data.geometry import interpolate_poses, se2_relative
from huron_data.sim.synth import SensorConfig, load_truth, spherical_geometry, synthesize


@pytest.mark.parametrize("fmt, spherical_model", [("ros1", "dual_fisheye"), ("ros2-mcap", "equirectangular")])
def test_synthetic_bags_convert(tmp_path, fmt, spherical_model):
    paths = synthesize(
        tmp_path / "rec", episodes=1, minutes=0.25, seed=3, fmt=fmt, progress=False, spherical_model=spherical_model
    )
    # the huron profile declares the THETA's dual fisheye; recordings of stitched panoramas say so at convert
    models = {} if spherical_model == "dual_fisheye" else {"spherical": "equirectangular"}
    report = convert(
        paths, tmp_path / "ds", image_sizes={"spherical": (256, 128)}, camera_models=models, progress=False
    )
    assert report.ok, [o.reason for o in report.failed]
    ds = Dataset(tmp_path / "ds")
    (eid,) = ds.episode_ids
    meta = ds.episode_meta(eid)
    roles = {"spherical", "fisheye", "scan", "odometry", "bumper", "ar_detections", "cmd_vel", "tf_static"}
    assert set(meta.roles) >= roles
    assert meta.extrinsics.source == "tf_static"
    sensors = SensorConfig(spherical_model=spherical_model)
    W, H = sensors.spherical_width, sensors.spherical_height
    assert (W, H) == ((1280, 640) if spherical_model == "dual_fisheye" else (960, 480))
    assert ds.image(eid, "spherical", 0, decode=True).shape == (H, W, 3)
    assert ds.image(eid, "spherical", 0, size="small", decode=True).shape == (128, 256, 3)
    # the episode's camera model is what synth rendered (and what its truth declares), at the recorded size
    cam = meta.cameras["spherical"]
    assert (cam.model, cam.width, cam.height) == (spherical_model, W, H)
    truth_model = load_truth(paths[0].parent / f"{paths[0].name.split('.')[0]}.truth")["truth"]["camera_models"]
    if spherical_model == "dual_fisheye":
        assert cam.geometry() == spherical_geometry(sensors)
        assert cam.lenses == truth_model["spherical"]["lenses"]
        assert cam.occlusions == truth_model["spherical"]["occlusions"]
        assert cam.geometry(256, 128) == spherical_geometry(sensors).resized(256, 128)
    else:
        from huron_data.cameras.models import Equirectangular

        assert truth_model["spherical"]["model"] == "equirectangular"
        assert cam.geometry() == Equirectangular(960, 480)
    assert ds.image(eid, "fisheye", 0, decode=True).shape == (480, 640, 3)
    assert validate_dataset(ds.root) == []

    # odometry drifts from the truth, but relative motion over a few seconds agrees closely
    truth = load_truth(paths[0].parent / f"{paths[0].name.split('.')[0]}.truth")
    robot = truth["robot"]
    frames = ds.frames(eid, "spherical").to_pydict()
    t = np.asarray(frames["t_ns"])
    ok = np.array([v is not None for v in frames["x"]])
    t = t[ok]
    odo = np.stack([np.asarray(frames[k])[ok].astype(float) for k in ("x", "y", "yaw")], axis=1)
    tx, ty, tyaw, valid = interpolate_poses(
        t, robot["t_ns"].to_numpy(), robot["x"].to_numpy(), robot["y"].to_numpy(), robot["yaw"].to_numpy()
    )
    true = np.stack([tx, ty, tyaw], axis=1)
    step = 9  # 3 s at 3 fps
    rel_odo = se2_relative(odo[:-step], odo[step:])
    rel_true = se2_relative(true[:-step], true[step:])
    err = np.hypot(*(rel_odo[:, :2] - rel_true[:, :2]).T)
    assert np.median(err) < 0.05
