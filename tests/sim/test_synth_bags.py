"""Synthetic bags: topics, rates, stamps, AR tag poses, odometry drift, determinism."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from huron_data.errors import DatasetError, UsageError
from huron_data.geometry import (
    interpolate_poses,
    quat_to_yaw,
    se2_compose,
    se2_to_se3,
    se3_from_pose,
)
from huron_data.sim.synth import SynthOptions, load_truth, run_synth, synthesize, synthesize_episode
from huron_data.sim.synth_bag import typestore_for
from huron_data.stage import OptionError

MINUTES = 0.5
RATES = {
    "/theta/image/compressed": 3,
    "/fisheye_image/compressed": 3,
    "/ar_pose_marker": 3,
    "/scan": 10,
    "/odometry": 20,
    "/bumper": 10,
    "/cmd_vel": 10,
}


def _read(path, fmt="ros1"):
    out = defaultdict(list)
    with AnyReader([path], default_typestore=typestore_for(fmt)) as reader:
        for con, t_ns, raw in reader.messages():
            out[con.topic].append((t_ns, reader.deserialize(raw, con.msgtype)))
    return out


@pytest.fixture(scope="session")
def synth_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    report = run_synth(out, SynthOptions(episodes=2, minutes=MINUTES, seed=11, fmt="ros1", workers=2), progress=False)
    return out, report


@pytest.fixture(scope="session")
def synth_dir(synth_run):
    out, report = synth_run
    return out, report.paths


@pytest.fixture(scope="session")
def episode0(synth_dir):
    out, paths = synth_dir
    return _read(paths[0]), load_truth(out / "episode_000.truth")


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_layout_and_topics_at_rates(synth_dir, episode0):
    out, paths = synth_dir
    assert [p.name for p in paths] == ["episode_000.bag", "episode_001.bag"]
    assert (out / "world.json").is_file() and (out / "world.png").is_file()
    assert not list(out.glob(".partial_*"))
    msgs, truth = episode0
    assert set(msgs) == set(RATES) | {"/tf_static"}
    assert len(msgs["/tf_static"]) == 1
    duration = MINUTES * 60
    for topic, hz in RATES.items():
        assert abs(len(msgs[topic]) - hz * duration) <= 1, topic
    for topic in set(RATES) - {"/cmd_vel"}:
        t = np.array([m[0] for m in msgs[topic]])
        s = np.array([_stamp(m[1]) for m in msgs[topic]])
        delay = t - s
        assert np.all(delay > 0) and np.all(delay <= 5_000_000), topic
        assert np.allclose(np.diff(s), 1e9 / RATES[topic], atol=1000), topic
    theta = msgs["/theta/image/compressed"][0][1]
    assert theta.format == "jpeg" and theta.header.frame_id == "theta_link"
    import cv2

    img = cv2.imdecode(np.frombuffer(bytes(theta.data), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (640, 1280, 3)  # the RICOH THETA S raw dual-fisheye image
    assert img[:20, :20].max() < 20 and img[:20, 630:650].max() < 20  # black outside the lens circles
    assert img[600:630, 900:1020].max() < 80  # the robot's body at the bottom of the back lens
    assert img[300:340, 300:340].mean() > 40  # the scene ahead, in the front lens
    fe = msgs["/fisheye_image/compressed"][0][1]
    assert cv2.imdecode(np.frombuffer(bytes(fe.data), np.uint8), cv2.IMREAD_COLOR).shape == (480, 640, 3)
    scan = msgs["/scan"][0][1]
    assert len(scan.ranges) == 720 and scan.angle_min == pytest.approx(-np.pi) and scan.header.frame_id == "laser"
    odo = msgs["/odometry"][0][1]
    assert odo.header.frame_id == "odom" and odo.child_frame_id == "base_link"
    robot = truth["robot"]
    assert robot.num_rows == len(msgs["/odometry"])
    assert np.array_equal(robot["t_ns"].to_numpy(), [_stamp(m) for _, m in msgs["/odometry"]])


def _tf_static(msgs):
    T = {}
    for tr in msgs["/tf_static"][0][1].transforms:
        q = tr.transform.rotation
        p = tr.transform.translation
        T[(tr.header.frame_id, tr.child_frame_id)] = se3_from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
    return T


def test_tag_poses_match_world(episode0):
    msgs, truth = episode0
    tf = _tf_static(msgs)
    T_base_opt = tf[("base_link", "fisheye_link")] @ tf[("fisheye_link", "fisheye_optical")]
    assert np.allclose(T_base_opt[:3, 3], [0.10, 0.0, 0.30])
    robot = truth["robot"]
    tags = truth["tags"].to_pylist()
    tag_T = {t["tag_id"]: se3_from_pose([t["x"], t["y"], t["z"]], [t["qx"], t["qy"], t["qz"], t["qw"]]) for t in tags}
    n = 0
    for _t, m in msgs["/ar_pose_marker"]:
        assert m.header.frame_id == "fisheye_optical"
        for mk in m.markers:
            stamp = _stamp(mk.pose)
            x, y, yaw, ok = interpolate_poses(
                np.array([stamp]),
                robot["t_ns"].to_numpy(),
                robot["x"].to_numpy(),
                robot["y"].to_numpy(),
                robot["yaw"].to_numpy(),
            )
            assert ok[0]
            p, q = mk.pose.pose.position, mk.pose.pose.orientation
            T_cam_tag = se3_from_pose([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
            est = se2_to_se3(np.array([x[0], y[0], yaw[0]])) @ T_base_opt @ T_cam_tag
            gt = tag_T[mk.id]
            d = np.linalg.norm(T_cam_tag[:3, 3])
            assert d <= 4.0 + 0.1
            assert np.linalg.norm(est[:3, 3] - gt[:3, 3]) <= 5 * (0.008 + 0.004 * d) * np.sqrt(3)
            cos = (np.trace(est[:3, :3].T @ gt[:3, :3]) - 1) / 2
            assert np.degrees(np.arccos(np.clip(cos, -1, 1))) <= 5 * (1.0 + 0.3 * d) * np.sqrt(3)
            n += 1
    assert n >= 5


def test_odometry_drifts_plausibly_and_limits(episode0):
    msgs, truth = episode0
    robot = truth["robot"]
    doc = truth["truth"]
    T = doc["T_world_odom"]
    odo = [m for _, m in msgs["/odometry"]]
    pose = np.array(
        [
            [
                m.pose.pose.position.x,
                m.pose.pose.position.y,
                quat_to_yaw(0.0, 0.0, m.pose.pose.orientation.z, m.pose.pose.orientation.w),
            ]
            for m in odo
        ]
    )
    world_est = se2_compose(np.broadcast_to([T["x"], T["y"], T["yaw"]], pose.shape), pose)
    gt = np.stack([robot["x"].to_numpy(), robot["y"].to_numpy()], axis=1)
    err = np.hypot(*(world_est[:, :2] - gt).T)
    travelled = np.sum(np.abs(robot["v"].to_numpy())) * 0.05
    assert travelled > 3.0
    assert err.max() > 1e-3  # odometry is not the truth
    assert err.max() < 0.05 * travelled + 0.2
    assert np.all(np.abs(robot["v"].to_numpy()) <= 0.5 + 1e-9)
    assert np.all(np.abs(robot["omega"].to_numpy()) <= 1.0 + 1e-9)
    meas_v = np.array([m.twist.twist.linear.x for m in odo])
    assert np.all(np.abs(meas_v) <= 0.5 * 1.02 + 1e-9)
    cmd = np.array([[m.linear.x, m.angular.z] for _, m in msgs["/cmd_vel"]])
    assert np.all(np.abs(cmd[:, 0]) <= 0.5) and np.all(np.abs(cmd[:, 1]) <= 1.0)
    # bumper messages agree with the truth flag at the same time
    bt = np.array([_stamp(m) for _, m in msgs["/bumper"]])
    pressed = np.array([m.is_left_pressed or m.is_right_pressed for _, m in msgs["/bumper"]])
    k = np.clip(np.searchsorted(robot["t_ns"].to_numpy(), bt), 0, robot.num_rows - 1)
    near = np.abs(robot["t_ns"].to_numpy()[k] - bt) < 10_000_000
    assert np.array_equal(pressed[near], robot["bumper"].to_numpy()[k][near])


def test_pedestrians_truth(episode0):
    _msgs, truth = episode0
    ped = truth["pedestrians"]
    assert ped.num_rows > 0
    speeds = np.hypot(ped["vx"].to_numpy(), ped["vy"].to_numpy())
    assert np.all(speeds < 2.0)
    assert set(ped["state"].to_pylist()) <= {"walking", "standing"}
    pairs = list(zip(ped["t_ns"].to_pylist(), ped["ped_id"].to_pylist()))
    assert len(pairs) == len(set(pairs))


def test_determinism_and_episodes_differ(synth_dir, tmp_path):
    out, paths = synth_dir
    a = synthesize_episode(tmp_path / "a", 0, 0.1, seed=5)
    b = synthesize_episode(tmp_path / "b", 0, 0.1, seed=5)
    ta, tb = load_truth(tmp_path / "a" / "episode_000.truth"), load_truth(tmp_path / "b" / "episode_000.truth")
    for name in ("robot", "pedestrians", "tags"):
        assert ta[name].equals(tb[name])
    ia = [bytes(m.data) for _, m in _read(a)["/theta/image/compressed"]]
    ib = [bytes(m.data) for _, m in _read(b)["/theta/image/compressed"]]
    assert ia == ib
    t0, t1 = load_truth(out / "episode_000.truth"), load_truth(out / "episode_001.truth")
    assert not np.allclose(t0["robot"]["x"].to_numpy()[:50], t1["robot"]["x"].to_numpy()[:50])
    assert t0["truth"]["lighting"] != t1["truth"]["lighting"]
    assert t0["tags"].equals(t1["tags"])


def test_ros2_mcap_and_errors(tmp_path):
    path = synthesize_episode(tmp_path, 0, 0.1, seed=1, fmt="ros2-mcap")
    assert path.is_dir() and list(path.glob("*.mcap"))
    msgs = _read(path, "ros2-mcap")
    assert set(msgs) == set(RATES) | {"/tf_static"}
    with pytest.raises(UsageError, match="exists already"):
        synthesize_episode(tmp_path, 0, 0.1, seed=1, fmt="ros2-mcap")
    with pytest.raises(UsageError, match="fmt"):
        synthesize(tmp_path / "x", fmt="ros3")
    assert not (tmp_path / "x").exists()


def test_report_results_in_episode_order(synth_run):
    out, report = synth_run
    assert report.ok and [r.episode_id for r in report.results] == ["episode_000", "episode_001"]
    assert report.paths == [out / "episode_000.bag", out / "episode_001.bag"]
    for r in report.results:
        assert r.status == "done" and r.value["truth"] == str(out / f"{r.episode_id}.truth")
        assert set(r.value["timings"]) == {"sim", "render", "jpeg", "scan", "bag", "other"}
    assert report.summary["episodes"] == 2 and report.summary["fmt"] == "ros1"


def test_truth_uses_profile_names_and_version(episode0):
    _msgs, truth = episode0
    doc = truth["truth"]
    assert doc["format"] == "huron-synth" and doc["format_version"] == 2
    assert set(doc["camera_models"]) == {"spherical", "fisheye", "laser"}
    assert doc["camera_models"]["spherical"]["frame_id"] == "theta_link"
    assert doc["topics"]["spherical"] == {"topic": "/theta/image/compressed", "type": "sensor_msgs/msg/CompressedImage"}
    assert doc["topics"]["ar_detections"]["topic"] == "/ar_pose_marker"
    assert {"spherical", "fisheye", "ar_detections"} <= set(doc["rates_hz"])
    sensors = doc["parameters"]["sensors"]
    assert (sensors["spherical_model"], sensors["spherical_width"], sensors["spherical_height"]) == (
        "dual_fisheye",
        1280,
        640,
    )
    assert not any("theta" in k for k in doc["parameters"]["sensors"])
    # the truth's declaration of the spherical camera is the huron profile's dual fisheye at the rendered size
    from huron_data.cameras.models import model_from_params
    from huron_data.readers.profile import load_profile
    from huron_data.sim.synth import spherical_geometry

    sph = doc["camera_models"]["spherical"]
    assert sph["model"] == "dual_fisheye" and sph["mount_height_m"] == pytest.approx(0.35)
    profile = load_profile("huron").cameras["spherical"].params()
    assert sph["lenses"] == profile["lenses"] and sph["occlusions"] == profile["occlusions"]
    assert model_from_params(sph) == model_from_params(profile, 1280, 640) == spherical_geometry()


def test_truth_of_another_version_is_refused(tmp_path):
    synthesize_episode(tmp_path, 0, 0.05, seed=2)
    path = tmp_path / "episode_000.truth" / "truth.json"
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "format_version": 1}))
    with pytest.raises(DatasetError, match=r"huron-synth version 1.*regenerate it with `huron-data synth`"):
        load_truth(tmp_path / "episode_000.truth")


@pytest.mark.parametrize(
    "kwargs, option",
    [
        ({"fmt": "ros3"}, "fmt"),
        ({"episodes": 0}, "episodes"),
        ({"minutes": 0}, "minutes"),
        ({"workers": 0}, "workers"),
        ({"seed": 1.5}, "seed"),
        ({"spherical_model": "fisheye"}, "spherical_model"),
    ],
)
def test_options_errors_name_the_field(kwargs, option):
    with pytest.raises(OptionError) as info:
        SynthOptions(**kwargs)
    assert info.value.option == option
    assert "--" not in str(info.value)
    assert "workers" not in SynthOptions().to_json()


def test_cli_option_error_is_one_line_naming_the_flag(tmp_path, capsys):
    """A value click lets through (NaN is in no range) but the options refuse is reported with its flag."""
    from cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["synth", "-o", str(tmp_path / "x"), "--minutes", "nan", "--no-progress"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--minutes" in err and "Traceback" not in err, err


@pytest.mark.parametrize(
    "kwargs, option",
    [
        ({"spherical_model": "cubemap"}, "spherical_model"),
        ({"spherical_width": -2}, "spherical_width"),
        ({"spherical_pano_height": 1.5}, "spherical_pano_height"),
    ],
)
def test_sensor_config_errors_name_the_field(kwargs, option):
    from huron_data.sim.synth import SensorConfig

    with pytest.raises(OptionError) as info:
        SensorConfig(**kwargs)
    assert info.value.option == option and "SensorConfig" in str(info.value)
    if option == "spherical_model":
        assert "dual_fisheye" in str(info.value) and "equirectangular" in str(info.value)


def test_cli_spherical_model_equirectangular(tmp_path):
    """``--spherical-model equirectangular`` records the 960 x 480 panorama synth rendered before dual fisheye."""
    import cv2
    from click.testing import CliRunner

    from cli.main import cli
    from huron_data.sim.options import SphericalModel
    from huron_data.sim.synth import SPHERICAL_MODELS

    assert tuple(SPHERICAL_MODELS) == SphericalModel.values()  # every model the option offers renders
    out = tmp_path / "eq"
    args = ["synth", "-o", str(out), "--episodes", "1", "--minutes", "0.05", "--spherical-model", "equirectangular"]
    result = CliRunner().invoke(cli, [*args, "--no-progress"])
    assert result.exit_code == 0, result.output
    msgs = _read(out / "episode_000.bag")
    img = cv2.imdecode(np.frombuffer(bytes(msgs["/theta/image/compressed"][0][1].data), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (480, 960, 3) and img[:, :40].min(axis=(0, 1)).max() > 0  # a panorama: no black border
    doc = load_truth(out / "episode_000.truth")["truth"]
    assert doc["camera_models"]["spherical"]["model"] == "equirectangular"
    assert doc["parameters"]["sensors"]["spherical_model"] == "equirectangular"
    bad = CliRunner().invoke(cli, ["synth", "-o", str(tmp_path / "x"), "--spherical-model", "cubemap"])
    assert bad.exit_code == 2 and "--spherical-model" in bad.output
    # the ground truth and every other sensor do not depend on what the spherical camera renders
    synthesize_episode(tmp_path / "df", 0, 0.05, seed=0)
    df = _read(tmp_path / "df" / "episode_000.bag")
    truth_df = load_truth(tmp_path / "df" / "episode_000.truth")
    for name in ("robot", "pedestrians", "tags"):
        assert truth_df[name].equals(load_truth(out / "episode_000.truth")[name])
    for topic in set(RATES) - {"/theta/image/compressed"}:
        assert [t for t, _ in df[topic]] == [t for t, _ in msgs[topic]], topic
    assert df["/theta/image/compressed"][0][1].data.shape != msgs["/theta/image/compressed"][0][1].data.shape
