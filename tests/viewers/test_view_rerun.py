"""``huron-data view``: the .rrd is checked by ``rerun rrd verify`` and read back with Rerun's own loader
(``rerun.chunk.RrdReader`` and its DataFusion dataframe), and compared value by value with the dataset."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from click.testing import CliRunner

from cli.main import cli
from huron_data.format.reader import Dataset
from huron_data.geometry import velocities_from_poses
from huron_data.stage import OptionError
from huron_data.viewers.rerun import APPLICATION_ID, ViewOptions, recording_id, run_view
from huron_data.viewers.rerun_columns import HOLD_S
from tests.viewers.conftest import rerun_cli

pytest.importorskip("rerun", reason="the viewer tests need the [view] extra: pip install 'huron-data[view]'")

EP = "episode_000"


def run_cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, [*args], catch_exceptions=False)
    return result.exit_code, result.output


def main_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The installed ``huron-data`` entry point in a fresh process (errors as the user sees them)."""
    return subprocess.run(
        [sys.executable, "-c", "import sys; from cli.main import main; main(sys.argv[1:])", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def load(path: Path):
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    return reader, reader.stream().collect()


def rows(store, entity: str, component: str) -> pa.Table:
    """(t_ns as int64, the component) for the rows of ``entity`` that hold ``component``, leaving out the
    instants where a ``Clear`` of the entity (or of its parent) removed it."""
    parent = entity.rsplit("/", 1)[0]
    t = store.reader(index="t_ns", contents=[entity, parent], include_tombstone_columns=True).to_arrow_table()
    col = f"{entity}:{component}"
    if col not in t.column_names:
        return pa.table({"t_ns": pa.array([], pa.int64()), "value": pa.array([], pa.null())})
    keep = pc.is_valid(t[col])
    for e in (entity, parent):
        clear = f"{e}:Clear:is_recursive"
        if clear in t.column_names:
            keep = pc.and_(keep, pc.invert(pc.is_valid(t[clear])))
    t = t.filter(keep)
    return pa.table({"t_ns": t["t_ns"].cast(pa.int64()), "value": t[col]})


def entities(store) -> set[str]:
    names = store.reader(index="t_ns").to_arrow_table().column_names
    names += store.reader(index=None).to_arrow_table().column_names
    return {n.split(":")[0] for n in names if n.startswith("/")}


@pytest.fixture(scope="module")
def recording(viewer_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("rrd") / f"{EP}.rrd"
    code, output = run_cli("view", str(viewer_world["dataset"]), "--episode", EP, "--chain", "0", "-o", str(out), "-q")
    assert code == 0, output
    assert f"wrote {out}" in output
    reader, store = load(out)
    return {"path": out, "reader": reader, "store": store, "ds": Dataset(viewer_world["dataset"])}


def test_rerun_rrd_verify_accepts_the_recording(recording):
    done = subprocess.run(
        [rerun_cli(), "rrd", "verify", str(recording["path"])], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_one_recording_with_a_blueprint(recording):
    recs = recording["reader"].recordings()
    assert len(recs) == 1
    assert recs[0].application_id == APPLICATION_ID
    assert recs[0].recording_id == recording_id(recording["ds"], EP)
    assert len(recording["reader"].blueprints()) == 1
    assert not list(recording["path"].parent.glob(".*partial"))  # the file was written aside and renamed


def test_entity_paths(recording):
    ds, found = recording["ds"], entities(recording["store"])
    tracks = set(ds.table("pedestrians", EP)["track_id"].to_pylist())
    expected = {
        "/world",
        "/world/robot",
        "/world/robot/body",
        "/world/robot/scan",
        "/world/robot/ar_detections",
        "/world/path/head",
        "/world/anchors",
        "/world/graph/nodes",
        "/world/graph/edges",
        "/world/chain/current_path",
        "/world/chain/goal_path",
        "/world/chain/subgoal",
        "/world/chain/tag",
        "/cameras/spherical",
        "/cameras/fisheye",
        "/plots/robot/v",
        "/plots/robot/omega",
        "/plots/pedestrians/nearest_m",
        "/plots/bumper/left",
        "/plots/bumper/right",
        "/world/robot/frames/laser",
        "/world/robot/frames/fisheye_link/fisheye_optical",
    }
    expected |= {f"/world/pedestrians/{k}" for k in tracks} | {f"/world/pedestrians/{k}/trail" for k in tracks}
    assert expected <= found, sorted(expected - found)
    assert any(e.startswith("/world/path/piece_") for e in found)


def test_row_counts_per_timeline_equal_the_dataset(recording):
    ds, store = recording["ds"], recording["store"]
    meta = ds.episode_meta(EP)
    for cam in ("spherical", "fisheye"):
        assert rows(store, f"/cameras/{cam}", "EncodedImage:blob").num_rows == meta.counts.frames[cam]
    assert rows(store, "/world/robot/scan", "Points3D:positions").num_rows == meta.counts.rows("scan")
    assert rows(store, "/world/robot", "Transform3D:translation").num_rows == meta.counts.rows("odometry")
    assert rows(store, "/plots/robot/v", "Scalars:scalars").num_rows == meta.counts.rows("odometry")
    assert rows(store, "/plots/bumper/left", "Scalars:scalars").num_rows == meta.counts.rows("bumper")
    ped = ds.table("pedestrians", EP)
    for k in set(ped["track_id"].to_pylist()):
        n = pc.sum(pc.equal(ped["track_id"], k)).as_py()
        assert rows(store, f"/world/pedestrians/{k}", "Points3D:positions").num_rows == n, k
        assert rows(store, f"/world/pedestrians/{k}/trail", "LineStrips3D:strips").num_rows == n, k
    ar = ds.table("ar_detections", EP)
    groups = rows(store, "/world/robot/ar_detections", "Boxes3D:centers")
    boxes = sum(len(v) for v in groups["value"].to_pylist())
    assert boxes == pc.sum(pc.is_valid(ar["bx"])).as_py()


def test_images_are_the_stored_jpeg_bytes(recording):
    ds, store = recording["ds"], recording["store"]
    for cam in ("spherical", "fisheye"):
        got = rows(store, f"/cameras/{cam}", "EncodedImage:blob")
        frames = ds.frames(EP, cam)
        t = frames["t_ns"].to_numpy()
        for k in (0, len(t) // 2, len(t) - 1):
            i = int(np.flatnonzero(got["t_ns"].to_numpy() == t[k])[0])
            blob = got["value"][i].values.flatten().to_numpy().tobytes()
            assert blob == ds.image(EP, cam, int(frames["frame_index"][k].as_py()))


def test_robot_pose_and_velocity_equal_the_odometry(recording):
    ds, store = recording["ds"], recording["store"]
    odo = ds.table("odometry", EP)
    t = odo["t_ns"].to_numpy()
    got = rows(store, "/world/robot", "Transform3D:translation")
    assert np.array_equal(got["t_ns"].to_numpy(), np.sort(t))
    xyz = np.array([v[0] for v in got["value"].to_pylist()])
    want = np.stack([odo[c].to_numpy() for c in ("x", "y", "z")], axis=1)[np.argsort(t, kind="stable")]
    np.testing.assert_allclose(xyz, want, atol=1e-4)
    order = np.argsort(t, kind="stable")
    yaw_want = odo["yaw"].to_numpy()[order]
    quat = np.array([v[0] for v in rows(store, "/world/robot", "Transform3D:quaternion")["value"].to_pylist()])
    np.testing.assert_allclose(np.cos(2 * np.arctan2(quat[:, 2], quat[:, 3]) - yaw_want), 1.0, atol=1e-6)
    v_want, _ = velocities_from_poses(t[order], want[:, 0], want[:, 1], yaw_want)
    v_got = np.array([v[0] for v in rows(store, "/plots/robot/v", "Scalars:scalars")["value"].to_pylist()])
    np.testing.assert_allclose(v_got, v_want, atol=1e-9)


def test_track_positions_equal_the_pedestrians_table(recording):
    ds, store = recording["ds"], recording["store"]
    ped = ds.table("pedestrians", EP)
    k = max(set(ped["track_id"].to_pylist()), key=lambda i: pc.sum(pc.equal(ped["track_id"], i)).as_py())
    mine = ped.filter(pc.equal(ped["track_id"], k))
    got = rows(store, f"/world/pedestrians/{k}", "Points3D:positions")
    order = np.argsort(mine["t_ns"].to_numpy(), kind="stable")
    assert np.array_equal(got["t_ns"].to_numpy(), mine["t_ns"].to_numpy()[order])
    xy = np.array([v[0][:2] for v in got["value"].to_pylist()])
    want = np.stack([mine["x"].to_numpy(), mine["y"].to_numpy()], axis=1)[order]
    np.testing.assert_allclose(xy, want, atol=1e-4)
    labels = rows(store, f"/world/pedestrians/{k}", "Points3D:labels")["value"].to_pylist()
    assert all(lab[0].split(" ")[0] == str(k) for lab in labels)
    # every track that ends before the episode does is removed HOLD_S after its last instant
    end_ns = ds.episode_meta(EP).end_ns
    for j in set(ped["track_id"].to_pylist()):
        last = pc.max(ped.filter(pc.equal(ped["track_id"], j))["t_ns"]).as_py()
        t = store.reader(index="t_ns", contents=f"/world/pedestrians/{j}", include_tombstone_columns=True)
        t = t.to_arrow_table()
        col = f"/world/pedestrians/{j}:Clear:is_recursive"
        cleared = t.filter(pc.is_valid(t[col])) if col in t.column_names else t.slice(0, 0)
        want = [last + int(HOLD_S * 1e9)] if last + int(HOLD_S * 1e9) <= end_ns else []
        assert cleared["t_ns"].cast(pa.int64()).to_pylist() == want, j


def test_scan_points_are_the_valid_beams_in_the_base_frame(recording):
    ds, store = recording["ds"], recording["store"]
    scan = ds.table("scan", EP)
    got = rows(store, "/world/robot/scan", "Points3D:positions")
    T = ds.transform(EP, "base_link", "laser")
    for k in (0, scan.num_rows // 2):
        r = np.asarray(scan["ranges"][k].as_py(), dtype=np.float32)
        ok = np.isfinite(r) & (r >= scan["range_min"][k].as_py()) & (r <= scan["range_max"][k].as_py())
        ang = scan["angle_min"][k].as_py() + np.arange(len(r)) * scan["angle_increment"][k].as_py()
        i = int(np.flatnonzero(got["t_ns"].to_numpy() == scan["t_ns"][k].as_py())[0])
        pts = np.array(got["value"][i].as_py())
        assert len(pts) == ok.sum()
        want = (T[:3, :3] @ np.stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok]), 0 * r[ok]]) + T[:3, 3:]).T
        np.testing.assert_allclose(pts, want, atol=1e-4)


def test_camera_boxes_carry_the_track_ids(recording):
    ds, store = recording["ds"], recording["store"]
    det = ds.table("detections", EP)
    cam_rows = det.filter(pc.and_(pc.equal(det["sensor"], "spherical"), pc.is_valid(det["box_u0"])))
    assert cam_rows.num_rows > 0, "the HOG detector should box someone in 30 s"
    got = rows(store, "/cameras/spherical/detections", "Boxes2D:half_sizes")
    assert got.num_rows == ds.episode_meta(EP).counts.frames["spherical"]  # every frame: its boxes, or none
    assert sum(len(v) for v in got["value"].to_pylist()) == cam_rows.num_rows
    labels = [
        lab for v in rows(store, "/cameras/spherical/detections", "Boxes2D:labels")["value"].to_pylist() for lab in v
    ]
    want = ["-" if t is None else str(t) for t in cam_rows["track_id"].to_pylist()]
    assert sorted(labels) == sorted(want)


def test_camera_boxes_are_the_stored_boxes_in_the_pixels_of_the_stored_image(recording):
    """Whatever the camera's model (read from the dataset): the boxes are drawn where the detections table has them,
    in the stored image's pixels (a dual-fisheye camera's raw two-lens image: no panorama wrap); only an
    equirectangular camera's boxes that run past its seam are cut there."""
    from huron_data.viewers.panorama import split_at_seam

    ds, store = recording["ds"], recording["store"]
    cam = ds.episode_meta(EP).cameras["spherical"]
    det = ds.table("detections", EP)
    det = det.filter(pc.and_(pc.equal(det["sensor"], "spherical"), pc.is_valid(det["box_u0"])))
    frames = ds.frames(EP, "spherical")
    time_of = dict(zip(frames["frame_index"].to_pylist(), frames["t_ns"].to_pylist()))
    centers = rows(store, "/cameras/spherical/detections", "Boxes2D:centers")
    halves = rows(store, "/cameras/spherical/detections", "Boxes2D:half_sizes")
    at = {t: i for i, t in enumerate(centers["t_ns"].to_pylist())}
    checked = 0
    for f in sorted(set(det["frame_index"].to_pylist()))[:10]:
        mine = det.filter(pc.equal(det["frame_index"], f))
        want = np.stack([mine[c].to_numpy() for c in ("box_u0", "box_v0", "box_u1", "box_v1")], axis=1)
        if cam.model == "equirectangular":
            want, _ = split_at_seam(want, cam.width)
        i = at[time_of[f]]
        c, h = np.asarray(centers["value"][i].as_py()), np.asarray(halves["value"][i].as_py())
        got = np.c_[c - h, c + h]
        np.testing.assert_allclose(np.sort(got, axis=0), np.sort(want, axis=0), atol=1e-2)
        if cam.model == "equirectangular":  # cut at the seam: every piece in the image
            assert got[:, 0].min() >= -1e-2 and got[:, 2].max() <= cam.width + 1e-2
        checked += 1
    assert checked > 0
    assert "/panoramas/spherical" not in entities(store)  # no panorama unless asked for


def test_chain_subgoal_is_current_pose_times_T_gt(recording):
    ds, store = recording["ds"], recording["store"]
    pair = ds.derived_table("chain_pairs").to_pylist()[0]
    assert EP in (pair["current_episode_id"], pair["goal_episode_id"])
    t = store.reader(index=None, contents="/world/chain/**").to_arrow_table()
    label = t["/world/chain/subgoal:Arrows3D:labels"][0].as_py()[0]
    assert f"T_gt {pair['x']:.2f}, {pair['y']:.2f} m" in label


def test_start_and_end_cut_the_episode(viewer_world, tmp_path):
    out = tmp_path / "cut.rrd"
    code, output = run_cli(
        "view", str(viewer_world["dataset"]), "--episode", EP, "--start", "5", "--end", "15", "-o", str(out), "-q"
    )
    assert code == 0, output
    ds = Dataset(viewer_world["dataset"])
    t0 = ds.episode_meta(EP).start_ns
    t = ds.table("odometry", EP)["t_ns"].to_numpy()
    want = int(((t >= t0 + 5_000_000_000) & (t <= t0 + 15_000_000_000)).sum())
    _, store = load(out)
    got = rows(store, "/world/robot", "Transform3D:translation")
    assert got.num_rows == want
    assert got["t_ns"].to_numpy().min() >= t0 + 5_000_000_000


def test_several_episodes_are_separate_recordings(viewer_world, tmp_path):
    out = tmp_path / "many"
    code, output = run_cli(
        "view",
        str(viewer_world["dataset"]),
        "--episode",
        "episode_000",
        "--episode",
        "episode_001",
        "-o",
        str(out),
        "-q",
        "--workers",
        "2",
    )
    assert code == 0, output
    ids = set()
    for ep in ("episode_000", "episode_001"):
        reader, _ = load(out / f"{ep}.rrd")
        ids |= {r.recording_id for r in reader.recordings()}
    assert len(ids) == 2


def test_library_entry_point_reports_counts(viewer_world, tmp_path):
    report = run_view(
        viewer_world["dataset"], ViewOptions(episodes=(EP,), sink="save", out=tmp_path / "x.rrd"), progress=False
    )
    assert report.ok and report.files == [tmp_path / "x.rrd"]
    ds = Dataset(viewer_world["dataset"])
    assert report.frames == sum(ds.episode_meta(EP).counts.frames.values())
    counts = report.done[0].value["counts"]
    assert counts["world/robot/scan"] == ds.episode_meta(EP).counts.rows("scan")


# --------------------------------------------------------------------------- bad input: one clear line each


def _one_line_error(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode != 0
    assert "Traceback" not in done.stderr, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr
    return lines[0]


def test_unknown_episode(viewer_world, tmp_path):
    line = _one_line_error(
        main_cli(
            "view", str(viewer_world["dataset"]), "--episode", "nope", "-o", str(tmp_path / "x.rrd"), "-q", cwd=tmp_path
        )
    )
    assert "no complete episode 'nope'" in line and "episode_000" in line
    assert not (tmp_path / "x.rrd").exists()


def test_dataset_without_pedestrians_is_shown_without_tracks(viewer_world, tmp_path):
    out = tmp_path / "bare.rrd"
    done = main_cli("view", str(viewer_world["bare"]), "--episode", EP, "-o", str(out), "-q", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"warning: episode '{EP}' has no pedestrian tracks" in done.stderr
    _, store = load(out)
    found = entities(store)
    assert not any(e.startswith("/world/pedestrians") for e in found)
    assert "/world/robot/scan" in found and "/cameras/spherical" in found


def test_chain_on_a_dataset_without_chains(viewer_world, tmp_path):
    line = _one_line_error(
        main_cli(
            "view",
            str(viewer_world["bare"]),
            "--episode",
            EP,
            "--chain",
            "0",
            "-o",
            str(tmp_path / "x.rrd"),
            "-q",
            cwd=tmp_path,
        )
    )
    assert "has no chained pairs" in line and "huron-data chain" in line


def test_chain_id_out_of_range(viewer_world, tmp_path):
    line = _one_line_error(
        main_cli(
            "view", str(viewer_world["dataset"]), "--chain", "999", "-o", str(tmp_path / "x.rrd"), "-q", cwd=tmp_path
        )
    )
    assert "no chain 999" in line


def test_start_past_the_end(viewer_world, tmp_path):
    line = _one_line_error(
        main_cli(
            "view",
            str(viewer_world["dataset"]),
            "--episode",
            EP,
            "--start",
            "500",
            "-o",
            str(tmp_path / "x.rrd"),
            "-q",
            cwd=tmp_path,
        )
    )
    assert "lies past its end" in line and EP in line


def test_several_episodes_need_a_directory(viewer_world, tmp_path):
    line = _one_line_error(
        main_cli(
            "view",
            str(viewer_world["dataset"]),
            "--episode",
            "episode_000",
            "--episode",
            "episode_001",
            "-o",
            str(tmp_path / "x.rrd"),
            "-q",
            cwd=tmp_path,
        )
    )
    assert line.startswith("huron-data: error: -o/--output:") and "give a directory" in line


def test_options_name_the_field():
    with pytest.raises(OptionError, match="end_s") as err:
        ViewOptions(episodes=(EP,), start_s=10.0, end_s=5.0, sink="save", out="x.rrd")
    assert err.value.option == "end_s"
    with pytest.raises(OptionError, match="episodes"):
        ViewOptions(sink="save", out="x.rrd")


def test_without_rerun_the_view_says_how_to_install_it(viewer_world, tmp_path):
    block = (
        "import sys, importlib.abc\n"
        "class NoRerun(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rerun' or name.startswith('rerun.'):\n"
        "            raise ImportError('No module named ' + repr(name))\n"
        "sys.meta_path.insert(0, NoRerun())\n"
        "from cli.main import main; main(sys.argv[1:])\n"
    )
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            block,
            "view",
            str(viewer_world["dataset"]),
            "--episode",
            EP,
            "-o",
            str(tmp_path / "x.rrd"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    line = _one_line_error(done)
    assert "pip install 'huron-data[view]'" in line


def test_small_images_are_the_training_size_copies_with_scaled_boxes(viewer_world, tmp_path):
    out = tmp_path / "small.rrd"
    code, output = run_cli(
        "view", str(viewer_world["dataset"]), "--episode", EP, "--small-images", "-o", str(out), "-q"
    )
    assert code == 0, output
    ds = Dataset(viewer_world["dataset"])
    _, store = load(out)
    got = rows(store, "/cameras/spherical", "EncodedImage:blob")
    frames = ds.frames(EP, "spherical")
    k = frames.num_rows // 3
    i = int(np.flatnonzero(got["t_ns"].to_numpy() == frames["t_ns"][k].as_py())[0])
    blob = got["value"][i].values.flatten().to_numpy().tobytes()
    assert blob == ds.image(EP, "spherical", int(frames["frame_index"][k].as_py()), size="small")
    det = ds.table("detections", EP)
    cam = det.filter(pc.and_(pc.equal(det["sensor"], "spherical"), pc.is_valid(det["box_u0"])))
    half = rows(store, "/cameras/spherical/detections", "Boxes2D:half_sizes")
    widths = sorted(2 * v[0] for boxes in half["value"].to_pylist() for v in boxes)
    meta = ds.episode_meta(EP).cameras["spherical"]
    scale = meta.small_size[0] / meta.width
    want = sorted((u1 - u0) * scale for u0, u1 in zip(cam["box_u0"].to_pylist(), cam["box_u1"].to_pylist()))
    np.testing.assert_allclose(widths, want, rtol=1e-5)
