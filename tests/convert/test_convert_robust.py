"""convert under bad input, interruption, reruns and real recordings."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from cli.main import main
from huron_data import Dataset
from huron_data.convert import convert
from huron_data.format.validate import validate_dataset
from tests.bagfactory import BagSpec, write_ros1, write_ros1_bag


def run_cli(args, capsys):
    """Run the CLI as a user would; returns (exit code, stdout, stderr)."""
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def assert_one_line_error(err: str, *needles: str):
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip() and "convert:" not in ln]
    assert lines, "no error message"
    for n in needles:
        assert any(n in ln for ln in lines), (n, err)


# ----------------------------------------------------------------- reruns


def test_rerun_skips_same_bytes_and_reconverts_changes(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "run.bag", BagSpec(duration_s=3))
    code, out, _ = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 0 and "converted run" in out
    code, out, _ = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 0 and "skipped   run" in out and "0 converted, 1 skipped" in out
    # new options are a new conversion
    code, out, _ = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q", "--image-size", "spherical=32x16"], capsys)
    assert code == 0 and "1 converted" in out
    # new bytes too
    bag.unlink()
    write_ros1_bag(bag, BagSpec(duration_s=4))
    code, out, _ = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q", "--image-size", "spherical=32x16"], capsys)
    assert code == 0 and "1 converted" in out
    ds = Dataset(tmp_path / "ds")
    assert ds.episode_ids == ["run"] and ds.table("odometry", "run").num_rows == 80
    assert validate_dataset(ds.root) == []


def test_keep_going_records_failures_and_keeps_the_rest(tmp_path, capsys):
    good = write_ros1_bag(tmp_path / "good.bag", BagSpec(duration_s=2))
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + os.urandom(4000))
    code, out, err = run_cli(["convert", bad, good, "-o", tmp_path / "ds", "-q", "--keep-going"], capsys)
    assert code == 1
    assert "FAILED  bad:" in err and "bad.bag" in err and "converted good" in out
    ds = Dataset(tmp_path / "ds")
    assert ds.episode_ids == ["good"]
    assert "bad.bag" in ds.failed_episodes["bad"]
    # without --keep-going the run stops at the failure, but what was converted stays
    code, _, err = run_cli(["convert", good, bad, "-o", tmp_path / "ds2", "-q"], capsys)
    assert code == 1 and Dataset(tmp_path / "ds2").episode_ids == ["good"]


def test_a_failed_rerun_never_replaces_a_complete_episode(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "run.bag", BagSpec(duration_s=2))
    run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    bag.write_bytes(bag.read_bytes()[:200])  # the source got damaged
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 1 and "run.bag" in err
    ds = Dataset(tmp_path / "ds")
    assert ds.episode_ids == ["run"] and ds.manifest.episodes["run"].last_failure is not None
    assert validate_dataset(ds.root) == []


def test_sigkill_mid_conversion_then_rerun_completes(tmp_path):
    bags = [
        write_ros1_bag(
            tmp_path / f"ep{i}.bag",
            BagSpec(duration_s=20, cam_fps=10, image_size=(640, 320), start_ns=1_700_000_000_000_000_000 + i * 10**12),
        )
        for i in range(4)
    ]
    out = tmp_path / "ds"
    cmd = [sys.executable, "-c", "from cli.main import main; main()", "convert", *map(str, bags), "-o", str(out), "-q"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    # kill once the first episode is in and the second is being written
    while time.time() < deadline:
        staging = out / ".staging"
        if (out / "episodes" / "ep0").is_dir() and staging.is_dir() and any(staging.iterdir()):
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    ds = Dataset(out)
    # nothing half-written is taken for complete
    assert all((out / "episodes" / e).is_dir() for e in ds.episode_ids)
    assert validate_dataset(out) == []
    done_before = set(ds.episode_ids)
    assert len(done_before) < 4
    rerun = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(done_before)} skipped" in rerun.stdout
    ds = Dataset(out)
    assert ds.episode_ids == ["ep0", "ep1", "ep2", "ep3"]
    assert not any((out / ".staging").iterdir())
    assert validate_dataset(out) == []


def test_parallel_workers_give_the_same_dataset(tmp_path):
    bags = [
        write_ros1_bag(tmp_path / f"w{i}.bag", BagSpec(duration_s=3, start_ns=1_700_000_000_000_000_000 + i * 10**12))
        for i in range(3)
    ]
    r1 = convert(bags, tmp_path / "serial", progress=False)
    r2 = convert(bags, tmp_path / "parallel", workers=2, progress=False)
    assert r1.ok and r2.ok
    a, b = Dataset(tmp_path / "serial"), Dataset(tmp_path / "parallel")
    assert a.episode_ids == b.episode_ids
    for eid in a.episode_ids:
        assert a.table("frames", eid).equals(b.table("frames", eid))
        assert a.episode_meta(eid).files == b.episode_meta(eid).files


# ----------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "content, needle",
    [
        (b"", "empty"),
        (b"hello, this is a text file\n" * 20, "not a recording"),
        (os.urandom(3000), "not a recording"),
    ],
)
def test_non_recordings_get_one_clear_line(tmp_path, capsys, content, needle):
    f = tmp_path / "input.bag"
    f.write_bytes(content)
    code, _, err = run_cli(["convert", f, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 1
    assert_one_line_error(err, "input.bag", needle)


def test_truncated_bag_is_recovered_with_a_warning(tmp_path, capsys):
    bag = write_ros1_bag(
        tmp_path / "cut.bag", BagSpec(duration_s=20, cam_fps=10, image_size=(640, 320)), compression="lz4"
    )
    data = bag.read_bytes()
    bag.write_bytes(data[: int(len(data) * 0.6)])  # the battery died
    code, out, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 0, err
    assert "cut off" in err or "recovered" in err
    ds = Dataset(tmp_path / "ds")
    n = ds.table("odometry", "cut").num_rows
    assert 0 < n < 400
    assert validate_dataset(ds.root) == []


def test_bag_without_any_required_role(tmp_path, capsys):
    bag = write_ros1(tmp_path / "bumper.bag", {"/bumper": "ca_msgs/msg/Bumper"}, 3)
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 1 or code == 2
    assert_one_line_error(err, "bumper.bag", "none of the roles", "/bumper (ca_msgs/msg/Bumper", "--topic")


def test_real_bag_with_a_pose_topic_converts_its_poses_as_odometry(tmp_path, capsys, realbags):
    """PlotJuggler's ROS 2 sample has no nav_msgs/Odometry but a /pose PoseStamped (issue 21, item 4)."""
    code, _, err = run_cli(["convert", realbags / "rosbag2_sqlite_imu", "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 0, err
    ds = Dataset(tmp_path / "ds")
    ep = ds.episode_ids[0]
    role = ds.episode_meta(ep).roles["odometry"]
    assert (role.topic, role.msgtype, role.how) == ("/pose", "geometry_msgs/msg/PoseStamped", "name")
    odo = ds.table("odometry", ep)
    assert odo.num_rows == 1565 and np.isfinite(odo["x"].to_numpy()).all()


def test_topic_with_unexpected_type(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=2))
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "-q", "--topic", "scan=/odometry"], capsys)
    assert code in (1, 2)
    assert_one_line_error(err, "/odometry", "nav_msgs/msg/Odometry", "scan")


def test_unknown_role_and_bad_options_are_usage_errors(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=1))
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--topic", "laser=/scan"], capsys)
    assert code == 2 and "unknown role" in err and "scan" in err
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--image-size", "spherical=big"], capsys)
    assert code == 2 and "--image-size" in err
    code, _, err = run_cli(["convert", tmp_path / "missing.bag", "-o", tmp_path / "ds"], capsys)
    assert code == 2 and "missing.bag" in err


def test_output_holding_something_else_is_refused(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=1))
    out = tmp_path / "photos"
    out.mkdir()
    (out / "holiday.jpg").write_bytes(b"x")
    code, _, err = run_cli(["convert", bag, "-o", out], capsys)
    assert code == 2 and "not a huron-data dataset" in err and "holiday.jpg" in err
    assert (out / "holiday.jpg").read_bytes() == b"x"


def test_duplicates_and_backward_stamps_are_handled_and_reported(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "d.bag", BagSpec(duration_s=3, duplicate_odometry=5, stamp_jitter_back=True))
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds"], capsys)
    assert code == 0
    assert "dropped 5 duplicate" in err and "stamps go backwards" in err
    ds = Dataset(tmp_path / "ds")
    odo = ds.table("odometry", "d")
    assert odo.num_rows == 60 and np.all(np.diff(odo["t_ns"].to_numpy()) > 0)


def test_split_recording_is_one_episode(tmp_path):
    a = write_ros1_bag(tmp_path / "run_0.bag", BagSpec(duration_s=3))
    b = write_ros1_bag(
        tmp_path / "run_1.bag", BagSpec(duration_s=3, start_ns=1_700_000_000_000_000_000 + 3_000_000_000)
    )
    other = write_ros1_bag(tmp_path / "run_7.bag", BagSpec(duration_s=3, start_ns=1_800_000_000_000_000_000))
    report = convert([a, b, other], tmp_path / "ds", progress=False)
    assert report.ok
    ds = Dataset(tmp_path / "ds")
    assert len(ds.episode_ids) == 2
    joined = [e for e in ds.episode_ids if len(ds.episode_meta(e).sources) == 2]
    assert joined == ["run"]
    odo = ds.table("odometry", "run")
    assert odo.num_rows == 120 and np.all(np.diff(odo["t_ns"].to_numpy()) > 0)


def test_labels_from_flags_and_sidecar(tmp_path):
    bag = write_ros1_bag(tmp_path / "hall.bag", BagSpec(duration_s=1))
    (tmp_path / "hall.labels.yaml").write_text("environment: hall\nsubset: interaction-enriched\n")
    convert([bag], tmp_path / "ds", labels={"robot": "vizbot1"}, progress=False)
    row = Dataset(tmp_path / "ds").episodes.to_pylist()[0]
    assert row["environment"] == "hall" and row["subset"] == "interaction-enriched"
    assert json.loads(row["labels_json"]) == {
        "environment": "hall",
        "robot": "vizbot1",
        "subset": "interaction-enriched",
    }


def test_validate_finds_corruption(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "v.bag", BagSpec(duration_s=2))
    convert([bag], tmp_path / "ds", progress=False)
    img = tmp_path / "ds" / "episodes" / "v" / "images" / "spherical.mcap"
    data = bytearray(img.read_bytes())
    data[len(data) // 2] ^= 0xFF
    img.write_bytes(bytes(data))
    (tmp_path / "ds" / "episodes" / "v" / "bumper.parquet").unlink()
    code, _, err = run_cli(["validate", tmp_path / "ds"], capsys)
    assert code == 1
    assert "spherical.mcap fails its xxh3_128" in err and "bumper.parquet is missing" in err
    code, _, err = run_cli(["validate", tmp_path / "nothing"], capsys)
    assert code == 1 and "does not exist" in err


# ----------------------------------------------------------------- real recordings


def test_real_recordings_convert(tmp_path, realbags, capsys):
    inputs = [
        realbags / n for n in ("husky_gps_data.bag", "tilt_laser.bag", "tilt_laser_ros2_mcap", "tilt_laser_ros2_sqlite")
    ]
    code, out, err = run_cli(["convert", *inputs, "-o", tmp_path / "ds", "-q"], capsys)
    assert code == 0, err
    ds = Dataset(tmp_path / "ds")
    assert ds.episode_ids == ["husky_gps_data", "tilt_laser", "tilt_laser_ros2_mcap", "tilt_laser_ros2_sqlite"]
    # values equal a direct rosbags read
    with AnyReader([realbags / "husky_gps_data.bag"]) as r:
        conns = [c for c in r.connections if c.topic == "/encoder"]
        xs = [r.deserialize(raw, c.msgtype).pose.pose.position.x for c, _, raw in r.messages(connections=conns)]
        cmd = [c for c in r.connections if c.topic == "/husky/cmd_vel"]
        vx = [r.deserialize(raw, c.msgtype).linear.x for c, _, raw in r.messages(connections=cmd)]
    np.testing.assert_array_equal(ds.table("odometry", "husky_gps_data")["x"].to_numpy(), xs)
    np.testing.assert_array_equal(ds.table("cmd_vel", "husky_gps_data")["linear_x"].to_numpy(), vx)
    with AnyReader([realbags / "tilt_laser.bag"]) as r:
        conns = [c for c in r.connections if c.topic == "/scan"]
        scans = [np.asarray(r.deserialize(raw, c.msgtype).ranges) for c, _, raw in r.messages(connections=conns)]
    for eid in ("tilt_laser", "tilt_laser_ros2_mcap", "tilt_laser_ros2_sqlite"):
        got = np.stack(ds.table("scan", eid)["ranges"].to_numpy(zero_copy_only=False))
        np.testing.assert_array_equal(got, np.stack(scans))
    assert validate_dataset(ds.root) == []


def test_real_camera_bag_with_topic_override(tmp_path, realbags, capsys):
    code, _, err = run_cli(["convert", realbags / "aruco_images.bag", "-o", tmp_path / "ds", "-q"], capsys)
    assert code in (1, 2) and "--topic fisheye=/raspicam_node/image/compressed" in err
    code, _, err = run_cli(
        [
            "convert",
            realbags / "aruco_images.bag",
            "-o",
            tmp_path / "ds",
            "-q",
            "--topic",
            "fisheye=/raspicam_node/image/compressed",
            "--image-size",
            "fisheye=160x120",
        ],
        capsys,
    )
    assert code == 0, err
    ds = Dataset(tmp_path / "ds")
    with AnyReader([realbags / "aruco_images.bag"]) as r:
        conns = [c for c in r.connections if c.topic == "/raspicam_node/image/compressed"]
        ((c, _, raw),) = list(r.messages(connections=conns))
        jpeg = bytes(r.deserialize(raw, c.msgtype).data)
    assert ds.image("aruco_images", "fisheye", 0) == jpeg
    assert ds.image("aruco_images", "fisheye", 0, decode=True).shape == (960, 1280, 3)
    assert ds.image("aruco_images", "fisheye", 0, size="small", decode=True).shape == (120, 160, 3)


def test_broken_index_bag_clear_error_then_recover(tmp_path, realbags, capsys):
    code, _, err = run_cli(
        ["convert", realbags / "broken_index_demo.bag", "-o", tmp_path / "ds", "-q", "--topic", "scan=/scan"], capsys
    )
    assert code == 1
    assert_one_line_error(err, "broken_index_demo.bag", "--recover")
    code, _, err = run_cli(
        ["convert", realbags / "broken_index_demo.bag", "-o", tmp_path / "ds", "-q", "--recover"], capsys
    )
    assert code == 0, err
    assert Dataset(tmp_path / "ds").table("scan", "broken_index_demo").num_rows > 0


def test_turtlesim_bags_have_no_huron_roles(tmp_path, realbags, capsys):
    for name in ("turtlesim_lz4.bag", "turtlesim_bz2.bag"):
        code, _, err = run_cli(["convert", realbags / name, "-o", tmp_path / name, "-q"], capsys)
        assert code in (1, 2)
        assert_one_line_error(err, name, "none of the roles", "/turtle1/pose")


def test_validate_checks_frame_offsets_against_the_mcap_index(tmp_path, capsys):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    bag = write_ros1_bag(tmp_path / "o.bag", BagSpec(duration_s=2))
    convert([bag], tmp_path / "ds", progress=False)
    path = tmp_path / "ds" / "episodes" / "o" / "frames.parquet"
    frames = pq.read_table(path)
    bump = pc.multiply(pc.equal(frames["frame_index"], 2).cast("int64"), 3000)
    shifted = pc.add(frames["image_offset"], bump)  # frame 2 of each camera now points into another message
    pq.write_table(frames.set_column(frames.schema.get_field_index("image_offset"), "image_offset", shifted), path)
    code, _, err = run_cli(["validate", tmp_path / "ds", "--no-checksums"], capsys)
    assert code == 1
    assert "frame row 2 does not lie in message 2 of images/spherical.mcap" in err
