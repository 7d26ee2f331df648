"""The visualnav-transformer (GNM / ViNT / NoMaD) export, end to end on real bags written with rosbags.

Each recording drives forward, stops, reverses, and drives forward again; its
fisheye frames carry their message counter as 10 black/white blocks, so every
exported image can be traced back to the frame it came from.
"""

from __future__ import annotations

import json
import pickle
import pickletools
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from PIL import Image
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores

from huron_data.convert import convert
from huron_data.errors import DatasetError, ProcessingError, UsageError
from huron_data.exports import FORMATS, get_exporter
from huron_data.exports.gnm import (
    MARKER,
    GnmExportOptions,
    GnmExportReport,
    plan_episode,
    run_export_gnm,
    sample_by_time,
    split_episodes,
)
from huron_data.format.reader import Dataset
from huron_data.geometry import interpolate_poses
from huron_data.stage import OptionError
from tests.bagfactory import typestore_with_shipped

T0 = 1_700_000_000_000_000_000
ODOM_HZ = 20
FULL_W, FULL_H = 320, 240
BITS = 10
# (duration s, v m/s, omega rad/s): forward, stop, reverse, forward
PHASES = [(6.0, 0.5, 0.1), (2.0, 0.0, 0.0), (2.0, -0.3, 0.0), (6.0, 0.4, -0.15)]
FORWARD_WINDOWS_S = [(0.0, 6.0), (10.0, 16.0)]


def _velocity(t_s: float) -> tuple[float, float]:
    start = 0.0
    for dur, v, w in PHASES:
        if t_s < start + dur:
            return v, w
        start += dur
    return PHASES[-1][1], PHASES[-1][2]


def drive_path(duration_s: float, x0: float, y0: float, yaw0: float, dt: float = 0.001):
    """Poses every ``1/ODOM_HZ`` s of a unicycle following PHASES (Euler at ``dt``)."""
    x, y, yaw = x0, y0, yaw0
    out = []
    step = int(round(1.0 / (ODOM_HZ * dt)))
    n = int(round(duration_s / dt))
    for k in range(n + 1):
        if k % step == 0:
            out.append((k * dt, x, y, yaw))
        v, w = _velocity(k * dt)
        x += v * np.cos(yaw) * dt
        y += v * np.sin(yaw) * dt
        yaw = (yaw + w * dt + np.pi) % (2 * np.pi) - np.pi
    return out


def counter_image(j: int, shade: int) -> np.ndarray:
    img = np.full((FULL_H, FULL_W, 3), shade, np.uint8)
    img[FULL_H // 2 :, :, 1] = np.linspace(40, 220, FULL_W, dtype=np.uint8)[None, :]
    block = FULL_W // BITS
    for b in range(BITS):
        img[: FULL_H // 2, b * block : (b + 1) * block] = 255 if (j >> b) & 1 else 0
    cv2.putText(img, str(j), (10, FULL_H - 20), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (255, 255, 255), 2)
    return img


def read_counter(img_bgr: np.ndarray) -> int:
    h, w = img_bgr.shape[:2]
    block = w / BITS
    row = img_bgr[h // 4, :, :].mean(axis=1)
    return sum(1 << b for b in range(BITS) if row[int((b + 0.5) * block)] > 128)


def write_drive_bag(
    path: Path,
    *,
    x0=0.0,
    y0=0.0,
    yaw0=0.0,
    shade=90,
    duration_s=16.0,
    dropout_s=None,
    seed=0,
    camera_topic="/fisheye_image/compressed",
) -> dict[int, int]:
    """A ROS 1 bag: nav_msgs/Odometry at 20 Hz on /odometry and JPEG frames at ~10 Hz (jittered).

    Returns {frame counter: log time ns}; frames inside ``dropout_s`` (start, end) are not written.
    """
    ts = typestore_with_shipped(Stores.ROS1_NOETIC)
    t = ts.types
    rng = np.random.default_rng(seed)
    frame_times = {}
    msgs = []
    for k, (ts_s, x, y, yaw) in enumerate(drive_path(duration_s, x0, y0, yaw0)):
        t_ns = T0 + int(round(ts_s * 1e9))
        stamp = t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        header = t["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id="odom")
        q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))
        pose = t["geometry_msgs/msg/PoseWithCovariance"](
            t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0), q), np.zeros(36)
        )
        v, w = _velocity(ts_s)
        vec = t["geometry_msgs/msg/Vector3"]
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            t["geometry_msgs/msg/Twist"](vec(x=v, y=0.0, z=0.0), vec(x=0.0, y=0.0, z=w)), np.zeros(36)
        )
        msg = t["nav_msgs/msg/Odometry"](header, child_frame_id="base_link", pose=pose, twist=twist)
        msgs.append((t_ns, "odom", ts.serialize_ros1(msg, "nav_msgs/msg/Odometry")))
    j = 0
    while True:
        t_s = 0.03 + 0.1 * j + rng.uniform(-0.008, 0.008)
        if t_s > duration_s - 0.05:
            break
        if dropout_s is None or not dropout_s[0] <= t_s < dropout_s[1]:
            t_ns = T0 + int(round(t_s * 1e9))
            ok, enc = cv2.imencode(".jpg", counter_image(j, shade), [cv2.IMWRITE_JPEG_QUALITY, 90])
            stamp = t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
            header = t["std_msgs/msg/Header"](seq=j, stamp=stamp, frame_id="fisheye_optical")
            msg = t["sensor_msgs/msg/CompressedImage"](header, format="jpeg", data=enc.reshape(-1))
            msgs.append((t_ns, "image", ts.serialize_ros1(msg, "sensor_msgs/msg/CompressedImage")))
            frame_times[j] = t_ns
        j += 1
    msgs.sort(key=lambda m: m[0])
    with Writer(path) as writer:
        conns = {
            "odom": writer.add_connection("/odometry", "nav_msgs/msg/Odometry", typestore=ts),
            "image": writer.add_connection(camera_topic, "sensor_msgs/msg/CompressedImage", typestore=ts),
        }
        for t_ns, kind, data in msgs:
            writer.write(conns[kind], t_ns, data)
    return frame_times


EPISODES = {
    "walk-a": dict(x0=0.0, y0=0.0, yaw0=0.0, shade=60),
    "walk-b": dict(x0=5.0, y0=-2.0, yaw0=3.0, shade=110),  # crosses yaw = pi
    "walk-c": dict(x0=-3.0, y0=4.0, yaw0=-1.2, shade=150, dropout_s=(12.0, 13.0)),
    "walk-d": dict(x0=1.0, y0=1.0, yaw0=1.5, shade=190),
}


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """(dataset root, {episode: {counter: t_ns}}): four episodes, fisheye 160x120 training copies."""
    base = tmp_path_factory.mktemp("gnm")
    bags = base / "bags"
    bags.mkdir()
    times = {}
    for i, (name, kw) in enumerate(EPISODES.items()):
        times[name] = write_drive_bag(bags / f"{name}.bag", seed=i, **kw)
    root = base / "dataset"
    report = convert([bags], root, image_sizes={"fisheye": (160, 120)}, progress=False)
    assert report.ok, [o.reason for o in report.failed]
    return root, times


def export(root: Path, out: Path, **fields) -> GnmExportReport:
    return run_export_gnm(root, GnmExportOptions(out=out, **fields), progress=False)


def _segments(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir() and (p / "traj_data.pkl").is_file())


def _load(seg: Path) -> dict:
    with open(seg / "traj_data.pkl", "rb") as f:
        return pickle.load(f)


def _samples(out: Path):
    import pyarrow.parquet as pq

    return pq.read_table(out / "samples.parquet").to_pylist()


@pytest.fixture(scope="module")
def default_export(drive, tmp_path_factory):
    root, _ = drive
    out = tmp_path_factory.mktemp("gnm_out") / "export"
    report = export(root, out, min_length=10)
    return out, report


# --------------------------------------------------------------------------- pure parts


def test_sample_by_time_nearest_within_tolerance_and_gaps():
    period = 250_000_000
    t = np.array([0, 90, 210, 330, 460, 1400, 1520], dtype=np.int64) * 1_000_000
    targets, rows = sample_by_time(t, 4.0, period // 2)
    assert targets.tolist() == [i * period for i in range(7)]
    # 0 -> 0 ms, 250 -> 210, 500 -> 460, 750 / 1000 / 1250: nothing within 125 ms, 1500 -> 1520
    assert rows.tolist() == [0, 2, 4, -1, -1, -1, 6]


def test_split_is_seeded_by_episode_and_nonempty():
    eps = [f"e{i}" for i in range(5)]
    a = split_episodes(eps, 0.8, seed=3)
    assert a == split_episodes(list(reversed(eps)), 0.8, seed=3)
    assert len(a[0]) == 4 and len(a[1]) == 1 and sorted(a[0] + a[1]) == eps
    assert split_episodes(["x", "y"], 0.99, 0)[1] and split_episodes(["x", "y"], 0.01, 0)[0]


# --------------------------------------------------------------------------- the export


def test_round_trip_poses_and_copied_images(drive, default_export):
    root, times = drive
    out, report = default_export
    ds = Dataset(root)
    by_seg: dict[str, list[dict]] = {}
    for row in _samples(out):
        by_seg.setdefault(row["segment"], []).append(row)
    segs = _segments(out)
    assert [s.name for s in segs] == sorted(s.name for s in report.segments)
    assert report.frames == sum(len(v) for v in by_seg.values())
    assert report.copied_images == report.frames  # 160x120 copies exist: bytes copied, not re-encoded
    for seg in segs:
        data = _load(seg)
        rows = sorted(by_seg[seg.name], key=lambda r: r["index"])
        eid = rows[0]["episode_id"]
        assert seg.name.startswith(f"{eid}_")
        frames = ds.frames(eid, "fisheye")
        fx, fy, fyaw = (frames[c].to_numpy() for c in ("x", "y", "yaw"))
        ft = frames["t_ns"].to_numpy()
        odo = ds.table("odometry", eid)
        fi = np.array([r["frame_index"] for r in rows])
        np.testing.assert_array_equal(data["position"], np.stack([fx[fi], fy[fi]], axis=1))
        np.testing.assert_array_equal(data["yaw"], fyaw[fi])
        ix, iy, iyaw, valid = interpolate_poses(
            ft[fi], odo["t_ns"].to_numpy(), odo["x"].to_numpy(), odo["y"].to_numpy(), odo["yaw"].to_numpy()
        )
        assert valid.all()
        np.testing.assert_allclose(data["position"], np.stack([ix, iy], axis=1), atol=1e-9)
        np.testing.assert_allclose(np.angle(np.exp(1j * (data["yaw"] - iyaw))), 0.0, atol=1e-9)
        dt = np.diff(ft[fi])
        assert (np.abs(dt - 250_000_000) <= 250_000_000).all()
        for i, f in enumerate(fi):
            jpg = (seg / f"{i}.jpg").read_bytes()
            assert jpg == ds.image(eid, "fisheye", int(f), size="small")
            img = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
            assert img.shape == (120, 160, 3)
            assert times[eid][read_counter(img)] == ft[f]


def test_resized_images_equal_own_decode_and_resize(drive, tmp_path):
    root, times = drive
    ds = Dataset(root)
    report = export(root, tmp_path / "out", image_size="80x60", min_length=10)
    assert report.copied_images == 0
    rows = _samples(tmp_path / "out")
    for row in rows[:: max(1, len(rows) // 40)]:
        jpg = (tmp_path / "out" / row["segment"] / f"{row['index']}.jpg").read_bytes()
        rgb = ds.image(row["episode_id"], "fisheye", row["frame_index"], decode=True)
        mine = cv2.resize(np.ascontiguousarray(rgb[:, :, ::-1]), (80, 60), interpolation=cv2.INTER_AREA)
        ok, enc = cv2.imencode(".jpg", mine, [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert jpg == enc.tobytes()
        got = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
        assert np.abs(got.astype(int) - mine.astype(int)).mean() < 3.0
        assert times[row["episode_id"]][read_counter(got)] == row["t_ns"]


def test_segments_move_forward_and_gaps_break(drive, default_export):
    root, _ = drive
    out, report = default_export
    stop = 0.05
    t_of = {}
    for row in _samples(out):
        t_of.setdefault(row["segment"], {})[row["index"]] = row["t_ns"]
    for seg in _segments(out):
        data = _load(seg)
        p, yaw = data["position"], data["yaw"]
        t = np.array([t_of[seg.name][i] for i in range(len(p))])
        d = np.diff(p, axis=0)
        assert (np.cos(yaw[:-1]) * d[:, 0] + np.sin(yaw[:-1]) * d[:, 1] >= 0).all()
        assert (np.hypot(d[:, 0], d[:, 1]) / (np.diff(t) * 1e-9) >= stop).all()
    for row_seg in report.segments:
        t0 = (row_seg.start_ns - T0) / 1e9
        t1 = (row_seg.end_ns - T0) / 1e9
        # a segment lies inside one forward phase (never across the stop or the reverse)
        assert any(a - 0.2 <= t0 and t1 <= b + 0.2 for a, b in FORWARD_WINDOWS_S), (row_seg.name, t0, t1)
    per_ep = {}
    for s in report.segments:
        per_ep.setdefault(s.episode_id, []).append(s)
    assert len(per_ep["walk-a"]) == 2
    # the 1 s camera dropout in walk-c's second forward phase splits it in two
    for s in per_ep["walk-c"]:
        assert not ((s.start_ns - T0) / 1e9 < 12.0 and (s.end_ns - T0) / 1e9 > 13.0)
    kept, counts, (t, *_rest) = plan_episode(Dataset(root).frames("walk-c", "fisheye"), 4.0, 125_000_000, 0.05, 3)
    assert len(kept) == 3 and counts.no_frame >= 3
    assert [(t[k[0]] - T0) / 1e9 < 12.0 < (t[k[-1]] - T0) / 1e9 for k in kept] == [False] * 3
    c = report.per_episode["walk-a"]
    assert c.stops >= 1 and c.backward >= 1 and c.segments == 2


def test_splits_by_episode_every_folder_once(default_export):
    out, report = default_export
    base = out / "splits" / "sacson"
    train = (base / "train" / "traj_names.txt").read_text().split("\n")
    test = (base / "test" / "traj_names.txt").read_text().split("\n")
    train, test = [n for n in train if n], [n for n in test if n]
    folders = [s.name for s in _segments(out)]
    assert sorted(train + test) == sorted(folders)
    assert len(set(train + test)) == len(train + test)
    ep_of = {s.name: s.episode_id for s in report.segments}
    assert {ep_of[n] for n in train}.isdisjoint({ep_of[n] for n in test})
    assert len({ep_of[n] for n in train}) == 3 and len({ep_of[n] for n in test}) == 1
    marker = json.loads((out / MARKER).read_text())
    assert marker["status"] == "complete" and sorted(marker["segments"]) == sorted(folders)


def test_loads_like_their_loader(default_export):
    """What ViNT_Dataset does: traj_names.txt, traj_data.pkl, {i}.jpg, index, local actions."""
    out, _ = default_export
    cfg = yaml.safe_load((out / "data_config.yaml").read_text())
    spacing = cfg["sacson"]["metric_waypoint_spacing"]
    assert spacing > 0
    datasets = yaml.safe_load((out / "datasets.yaml").read_text())["sacson"]
    split_folder = Path(datasets["train"])
    names = [n for n in (split_folder / "traj_names.txt").read_text().split("\n") if n]
    context, horizon, end_slack = 5, 5, 3
    n_samples = 0
    for name in names:
        raw = (Path(datasets["data_folder"]) / name / "traj_data.pkl").read_bytes()
        globals_used = [
            arg for op, arg, _ in pickletools.genops(raw) if op.name in ("GLOBAL", "STACK_GLOBAL", "SHORT_BINUNICODE")
        ]
        assert not any("numpy._core" in str(g) or "numpy.core" in str(g) for g in globals_used)
        traj = pickle.loads(raw)
        assert set(traj) == {"position", "yaw"}
        assert traj["position"].dtype == np.float64 and traj["yaw"].dtype == np.float64
        T = len(traj["position"])
        assert traj["position"].shape == (T, 2) and traj["yaw"].shape == (T,)
        for i in range(T):
            assert (Path(datasets["data_folder"]) / name / f"{i}.jpg").is_file()
        with Image.open(Path(datasets["data_folder"]) / name / f"{T - 1}.jpg") as img:  # their img_path_to_data
            assert img.mode == "RGB" and img.size == (160, 120)
        assert not (Path(datasets["data_folder"]) / name / f"{T}.jpg").exists()
        for cur in range(context, T - end_slack - horizon):
            pos = traj["position"][cur : cur + horizon + 1]
            c, s = np.cos(traj["yaw"][cur]), np.sin(traj["yaw"][cur])
            local = (pos - pos[0]) @ np.array([[c, -s], [s, c]])
            assert (local[1:, 0] > 0).all()  # waypoints ahead of the robot
            n_samples += 1
    assert n_samples > 0


def test_rate_changes_spacing(drive, tmp_path):
    root, _ = drive
    r4 = export(root, tmp_path / "r4", rate=4.0, min_length=5)
    r2 = export(root, tmp_path / "r2", rate=2.0, min_length=5)
    assert r2.spacing_m == pytest.approx(2 * r4.spacing_m, rel=0.08)
    assert r2.frames < 0.6 * r4.frames
    steps = []
    for seg in _segments(tmp_path / "r4"):
        p = _load(seg)["position"]
        steps.append(np.hypot(*np.diff(p, axis=0).T))
    assert r4.spacing_m == pytest.approx(float(np.concatenate(steps).mean()), rel=1e-12)
    cfg = yaml.safe_load((tmp_path / "r2" / "data_config.yaml").read_text())
    assert cfg["sacson"]["metric_waypoint_spacing"] == pytest.approx(r2.spacing_m, abs=1e-4)


def test_missing_camera_names_camera_and_cameras(drive, tmp_path):
    root, _ = drive
    with pytest.raises(UsageError, match=r"no camera 'spherical'.*fisheye"):
        export(root, tmp_path / "out", camera="spherical")
    assert not (tmp_path / "out").exists()


def test_refuses_foreign_output_and_replaces_own(drive, tmp_path):
    root, _ = drive
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match=r"not empty and not a huron-data export"):
        export(root, foreign, min_length=10)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]

    out = tmp_path / "out"
    first = export(root, out, min_length=10)
    # an interrupted later run: marker says incomplete, half a segment in staging
    marker = json.loads((out / MARKER).read_text())
    marker["status"] = "incomplete"
    (out / MARKER).write_text(json.dumps(marker))
    (out / ".staging" / "walk-a_0.123").mkdir(parents=True)
    second = export(root, out, min_length=20)
    assert second.n_segments < first.n_segments
    assert sorted(p.name for p in _segments(out)) == sorted(s.name for s in second.segments)
    assert not (out / ".staging").exists()
    assert json.loads((out / MARKER).read_text())["status"] == "complete"
    with pytest.raises(ProcessingError, match=r"no trajectory segment of at least 500"):
        export(root, out, min_length=500)


def test_workers_give_identical_export(drive, tmp_path):
    root, _ = drive
    export(root, tmp_path / "one", image_size=(64, 48), workers=1, min_length=10)
    export(root, tmp_path / "two", image_size=(64, 48), workers=2, min_length=10)
    a = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*") if p.is_file())
    b = sorted(p.relative_to(tmp_path / "two") for p in (tmp_path / "two").rglob("*") if p.is_file())
    assert a == b
    for rel in a:
        if rel.suffix in (".jpg", ".pkl") or rel.name == "traj_names.txt":
            assert (tmp_path / "one" / rel).read_bytes() == (tmp_path / "two" / rel).read_bytes(), rel


def test_plan_counts_null_pose(drive):
    root, _ = drive
    ds = Dataset(root)
    frames = ds.frames("walk-a", "fisheye")
    import pyarrow as pa

    mask = np.zeros(frames.num_rows, bool)
    mask[25:30] = True  # five frames without pose in the first forward phase
    x = pa.array(frames["x"].to_numpy(), mask=mask)
    frames = frames.set_column(frames.schema.get_field_index("x"), "x", x)
    kept, counts, _ = plan_episode(frames, 4.0, 125_000_000, 0.05, 5)
    assert counts.no_pose >= 1
    assert counts.segments == 3  # the first forward phase is cut at the missing poses


def test_cli_end_to_end(drive, tmp_path):
    from cli.main import cli

    root, _ = drive
    out = tmp_path / "cli_out"
    result = CliRunner().invoke(
        cli,
        [
            "export",
            str(root),
            "--format",
            "gnm",
            "-o",
            str(out),
            "--rate",
            "4",
            "--split",
            "0.5",
            "--seed",
            "7",
            "--min-length",
            "10",
            "--name",
            "huron",
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "segments" in result.output and "README.md" in result.output
    assert (out / "splits" / "huron" / "train" / "traj_names.txt").is_file()
    readme = (out / "README.md").read_text()
    assert "huron-data export" in readme and "data_folder" in readme and "metric_waypoint_spacing" in readme
    bad = CliRunner().invoke(cli, ["export", str(root), "-o", str(tmp_path / "x"), "--camera", "spherical", "-q"])
    assert bad.exit_code != 0 and isinstance(bad.exception, UsageError)
    assert "fisheye" in str(bad.exception)
    wrong = CliRunner().invoke(cli, ["export", str(root), "--format", "rlds", "-o", str(tmp_path / "y")])
    assert wrong.exit_code == 2 and "gnm" in wrong.output


@pytest.mark.parametrize(
    "fields, option",
    [
        ({"rate": 0.0}, "rate"),
        ({"image_size": "160by120"}, "image_size"),
        ({"image_size": (0, 120)}, "image_size"),
        ({"split": 1.5}, "split"),
        ({"min_length": 0}, "min_length"),
        ({"stop_speed": -0.1}, "stop_speed"),
        ({"tolerance_s": -1.0}, "tolerance_s"),
        ({"name": ".hidden"}, "name"),
        ({"quality": 101}, "quality"),
        ({"workers": 0}, "workers"),
    ],
)
def test_options_errors_name_the_field(tmp_path, fields, option):
    with pytest.raises(OptionError) as info:
        GnmExportOptions(out=tmp_path / "out", **fields)
    assert info.value.option == option
    assert "--" not in str(info.value)


def test_options_sizes_and_how_fields(tmp_path):
    o = GnmExportOptions(out=str(tmp_path / "out"), image_size="80x60")
    assert o.out == tmp_path / "out" and o.image_size == (80, 60) and o.size == (80, 60)
    assert GnmExportOptions(out=tmp_path, camera="spherical").size == (256, 128)
    assert GnmExportOptions(out=tmp_path, rate=4.0).tolerance_ns == 125_000_000
    assert GnmExportOptions(out=tmp_path, workers=3).key == GnmExportOptions(out=tmp_path).key


def test_registry_maps_format_to_stage_and_options():
    assert "gnm" in FORMATS
    run, options_class = get_exporter("gnm")
    assert run is run_export_gnm and options_class is GnmExportOptions
    with pytest.raises(UsageError, match=r"unknown export format 'rlds'; formats: .*gnm"):
        get_exporter("rlds")


def test_report_results_per_episode(default_export):
    _out, report = default_export
    assert [r.episode_id for r in report.results] == sorted(EPISODES)
    assert all(r.status == "done" for r in report.results) and report.skipped_episodes == {}
    assert report.per_episode["walk-a"].segments == 2
    assert report.summary["segments"] == report.n_segments and report.summary["frames"] == report.frames


def test_marker_is_versioned_and_newer_is_refused(drive, tmp_path):
    root, _ = drive
    out = tmp_path / "out"
    export(root, out, min_length=10)
    marker = json.loads((out / MARKER).read_text())
    assert marker["format"] == "huron-export" and marker["format_version"] == 1 and marker["export_format"] == "gnm"
    (out / MARKER).write_text(json.dumps({**marker, "format_version": 99}))
    with pytest.raises(DatasetError, match="newer than huron-data"):
        export(root, out, min_length=10)


def test_cli_option_error_is_one_line_naming_the_flag(drive, tmp_path, capsys):
    from cli.main import main

    root, _ = drive
    for args, flag in ((["--image-size", "0x10"], "--image-size"), (["--name", ".x"], "--name")):
        with pytest.raises(SystemExit) as info:
            main(["export", str(root), "-o", str(tmp_path / "x"), "-q", *args])
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"huron-data: error: {flag}: ") and "Traceback" not in err, err
    assert not (tmp_path / "x").exists()
