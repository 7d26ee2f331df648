"""convert: what goes into a bag comes out of the dataset, for every role and both ROS versions."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from huron_data import Dataset
from huron_data.convert import convert
from huron_data.format.schema import schema_problems
from huron_data.format.validate import validate_dataset
from huron_data.resources import schemas_root
from tests.bagfactory import BagSpec, true_pose, write_ros1_bag, write_ros2_bag
from tests.convert.test_convert_robust import run_cli


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    d = tmp_path_factory.mktemp("conv")
    spec = BagSpec(nan_scan=True)
    write_ros1_bag(d / "ros1.bag", spec)
    write_ros2_bag(d / "ros2_mcap", spec, storage="mcap")
    write_ros2_bag(d / "ros2_sqlite", spec, storage="sqlite3")
    sizes = {"spherical": (64, 32), "fisheye": (40, 30)}
    report = convert([d / "ros1.bag", d / "ros2_mcap", d / "ros2_sqlite"], d / "ds", image_sizes=sizes, progress=False)
    assert report.ok, [o.reason for o in report.failed]
    return d, Dataset(d / "ds"), spec


def test_every_table_matches_its_declared_schema(converted):
    _, ds, _ = converted
    for eid in ds.episode_ids:
        for name in ds.episode_meta(eid).tables:
            schema = pq.read_schema(ds.episode_dir(eid) / f"{name}.parquet")
            assert schema_problems(schema, name) == []
    assert schema_problems(pq.read_schema(ds.root / "episodes.parquet"), "episodes") == []


def test_manifest_matches_its_json_schema(converted):
    _, ds, _ = converted
    schema = json.loads((schemas_root() / "manifest.schema.json").read_text())
    jsonschema.validate(json.loads((ds.root / "manifest.json").read_text()), schema)
    jsonschema.validate(ds.manifest.to_json(), schema)


def test_odometry_values_equal_the_recorded_path(converted):
    _, ds, spec = converted
    for eid in ds.episode_ids:
        odo = ds.table("odometry", eid)
        assert odo.num_rows == int(spec.duration_s * spec.odom_hz)
        t = (odo["t_ns"].to_numpy() - spec.start_ns) / 1e9
        x, y, yaw = true_pose(t)
        np.testing.assert_allclose(odo["x"].to_numpy(), x, atol=1e-9)
        np.testing.assert_allclose(odo["y"].to_numpy(), y, atol=1e-9)
        np.testing.assert_allclose(odo["yaw"].to_numpy(), yaw, atol=1e-9)
        np.testing.assert_allclose(odo["twist_vx"].to_numpy(), 0.4)


def test_frames_carry_interpolated_pose_velocity_scan_and_bumper(converted):
    _, ds, spec = converted
    for eid in ds.episode_ids:
        frames = ds.frames(eid, "spherical")
        assert frames.num_rows == int(spec.duration_s * spec.cam_fps)
        t = (frames["t_ns"].to_numpy() - spec.start_ns) / 1e9
        x, y, yaw = true_pose(t)
        valid = frames["x"].is_valid().to_numpy(zero_copy_only=False)
        # frames after the last odometry sample have no pose; all others are interpolated
        assert valid[:-1].all()
        np.testing.assert_allclose(frames["x"].to_numpy(zero_copy_only=False)[valid], x[valid], atol=2e-4)
        np.testing.assert_allclose(frames["y"].to_numpy(zero_copy_only=False)[valid], y[valid], atol=2e-4)
        np.testing.assert_allclose(frames["yaw"].to_numpy(zero_copy_only=False)[valid], yaw[valid], atol=1e-6)
        np.testing.assert_allclose(frames["v"].to_numpy(zero_copy_only=False)[valid], 0.4, atol=1e-3)
        np.testing.assert_allclose(frames["omega"].to_numpy(zero_copy_only=False)[valid], 0.08, atol=1e-3)
        scan_t = ds.table("scan", eid)["t_ns"].to_numpy()
        idx = frames["scan_index"].to_numpy()
        assert (idx >= 0).all()
        np.testing.assert_array_equal(scan_t[idx] - frames["t_ns"].to_numpy(), frames["scan_dt_ns"].to_numpy())
        assert np.abs(frames["scan_dt_ns"].to_numpy()).max() <= 50_000_000
        # the bumper is pressed from 2.0 s to 2.5 s (messages 20..24 at 10 Hz)
        left = np.array(frames["bumper_left"].to_pylist(), dtype=object)
        pressed = {i for i, v in enumerate(left) if v}
        expected = {i for i, ti in enumerate(t) if 2.003 <= ti < 2.503}
        assert pressed == expected and expected
        assert left[0] is None  # before the first bumper message there is no state


def test_scans_keep_nan_and_inf(converted):
    _, ds, spec = converted
    ranges = np.stack(ds.table("scan", ds.episode_ids[0])["ranges"].to_numpy(zero_copy_only=False))
    assert ranges.shape == (int(spec.duration_s * spec.scan_hz), spec.beams)
    assert np.isnan(ranges[:, ::10]).all() and np.isinf(ranges[:, 5::10]).all()
    np.testing.assert_allclose(ranges[3, 1], 2.03, rtol=1e-6)


def test_ar_detections_in_sensor_and_base_frame(converted):
    _, ds, _ = converted
    for eid in ds.episode_ids:
        ar = ds.table("ar_detections", eid).to_pylist()
        assert ar and all(r["tag_id"] == 7 and r["frame_id"] == "fisheye_optical" for r in ar)
        r = ar[0]
        assert (r["sx"], r["sy"], r["sz"]) == (0.1, -0.05, 2.0)
        # optical z forward -> base x; optical x right -> base -y; optical y down -> base -z; camera at (0.1, 0, 0.3)
        np.testing.assert_allclose([r["bx"], r["by"], r["bz"]], [2.1, -0.1, 0.35], atol=1e-12)
        assert ds.extrinsics(eid).source == "tf_static"


def test_images_are_byte_exact_and_one_read_away(converted):
    d, ds, _ = converted
    with AnyReader([d / "ros1.bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/theta/image/compressed"]
        originals = [bytes(reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages(connections=conns)]
    for eid in ds.episode_ids:
        got = [ds.image(eid, "spherical", i) for i in range(len(originals))]
        assert got == originals
        rgb = ds.image(eid, "spherical", 3, decode=True)
        assert rgb.shape == (160, 320, 3) and rgb.dtype == np.uint8
        small = ds.image(eid, "fisheye", 3, size="small", decode=True)
        assert small.shape == (30, 40, 3)


def test_image_files_open_with_the_official_mcap_reader(converted):
    _, ds, _ = converted
    eid = ds.episode_ids[0]
    path = ds.episode_dir(eid) / "images" / "spherical.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == ds.frames(eid, "spherical").num_rows
        assert summary.chunk_indexes and all(ci.compression == "" for ci in summary.chunk_indexes)
        schema, channel, message = next(iter(reader.iter_messages()))
        assert schema.name == "sensor_msgs/CompressedImage" and channel.message_encoding == "ros1"
        assert channel.topic == "/theta/image/compressed"


def test_ros1_and_ros2_give_the_same_dataset(converted):
    _, ds, _ = converted
    a, b, c = (ds.table("odometry", e) for e in ("ros1", "ros2_mcap", "ros2_sqlite"))
    assert a.equals(b) and a.equals(c)
    fa, fb = (
        ds.frames("ros1").drop_columns(["image_offset", "small_offset"]),
        ds.frames("ros2_mcap").drop_columns(["image_offset", "small_offset"]),
    )
    assert fa.equals(fb)


def test_validate_passes_and_info_counts(converted):
    _, ds, spec = converted
    assert validate_dataset(ds.root) == []
    c = ds.manifest.counts
    assert c.episodes == 3 and c.frames == {"spherical": 54, "fisheye": 54}
    assert c.hours == pytest.approx(3 * (spec.duration_s - 0.05) / 3600, rel=0.05)
    row = ds.episodes.to_pylist()[0]
    assert row["n_bumper"] == 60 and row["n_ar_detections"] == 18
    assert row["distance_m"] == pytest.approx(0.4 * (spec.duration_s - 0.05), rel=0.01)
    assert dict(row["n_frames"]) == {"spherical": 18, "fisheye": 18}
    meta = ds.episode_meta(row["episode_id"])
    assert meta.counts.rows("bumper") == 60 and meta.counts.rows("ar_detections") == 18
    assert meta.counts.frames == {"spherical": 18, "fisheye": 18}


def test_repr_says_what_it_holds(converted):
    _, ds, _ = converted
    r = repr(ds)
    assert "episodes=3" in r and "spherical=54" in r


def test_info_shows_counts_per_stream_and_camera(converted, capsys):
    _, ds, _ = converted
    code, out, _ = run_cli(["info", ds.root], capsys)
    assert code == 0
    assert "frames    spherical 54  fisheye 54" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("ros1 "))
    assert line.endswith("odometry=120 scan=60 bumper=60 ar_detections=18 cmd_vel=60 spherical=18 fisheye=18")
    code, out, _ = run_cli(["info", ds.root, "--json"], capsys)
    summary = json.loads(out)
    assert summary["episodes"] == 3 and summary["frames"] == {"spherical": 54, "fisheye": 54}
    assert summary["per_episode"][0]["counts"]["tables"]["ar_detections"] == 18
