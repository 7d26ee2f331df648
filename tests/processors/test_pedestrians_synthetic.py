"""End-to-end extraction on synthetic recordings, scored against their ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from huron_data.convert import convert
from huron_data.errors import ProcessingError
from huron_data.format.reader import Dataset
from huron_data.format.schema import check_table
from huron_data.processors.pedestrians import PedestrianOptions, run_pedestrians
from huron_data.processors.pedestrians.evaluate import combine, evaluate_episode
from huron_data.sim.synth import synthesize

PROFILE = Path(__file__).resolve().parents[2] / "schemas" / "profiles" / "huron.yaml"


@pytest.fixture(scope="session")
def synth_bags(tmp_path_factory):
    out = tmp_path_factory.mktemp("ped_synth")
    return out, synthesize(out, episodes=2, minutes=1.0, seed=3, workers=1, progress=False)


@pytest.fixture(scope="session")
def synth_ds(synth_bags, tmp_path_factory):
    root = tmp_path_factory.mktemp("ped_ds") / "ds"
    convert(synth_bags[1], root, progress=False)
    return root


def _profile_without(tmp_path, roles):
    doc = yaml.safe_load(PROFILE.read_text())
    for r in roles:
        doc["roles"].pop(r)
        doc.get("cameras", {}).pop(r, None)
        doc["require_any"] = [x for x in doc["require_any"] if x != r]
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_lidar_tracks_match_truth(synth_ds, synth_bags):
    res = run_pedestrians(synth_ds, PedestrianOptions(detector="lidar"), workers=2, progress=False)
    ds = Dataset(synth_ds)
    scores = [evaluate_episode(ds, e, synth_bags[0] / f"{e}.truth") for e in ds.episode_ids]
    pooled = combine(scores)
    assert pooled["rmse_m"] <= 0.15
    assert pooled["recall"] >= 0.9
    assert pooled["switches_per_100_track_s"] <= 4.0
    for e in ds.episode_ids:
        check_table(ds.table("pedestrians", e), "pedestrians")
        check_table(ds.table("detections", e), "detections")
    s = res["summary"]
    assert s["sources"] == ["scan", "odometry"] and s["tracks"] > 0
    assert s["metrics"]["mean_distance_m"] > 0 and s["metrics"]["box_area_px2"] is None
    assert isinstance(s["interactions"], int)
    m = json.loads((synth_ds / "manifest.json").read_text())
    assert m["derived"]["pedestrians"]["options"]["detector"] == "lidar"
    assert set(m["derived"]["pedestrians"]["episodes"]) == set(ds.episode_ids)


def test_rerun_skips_processed_episodes(synth_ds):
    run_pedestrians(synth_ds, PedestrianOptions(detector="lidar"), progress=False)
    before = {e: (synth_ds / "episodes" / e / "pedestrians.parquet").stat().st_mtime_ns for e in Dataset(synth_ds).episode_ids}
    logs = []
    run_pedestrians(synth_ds, PedestrianOptions(detector="lidar"), progress=False, log=logs.append)
    after = {e: (synth_ds / "episodes" / e / "pedestrians.parquet").stat().st_mtime_ns for e in before}
    assert before == after and any("already processed" in m for m in logs)


def test_fused_uses_camera_and_lidar(synth_ds, synth_bags):
    ds = Dataset(synth_ds)
    e = ds.episode_ids[0]
    res = run_pedestrians(synth_ds, PedestrianOptions(detector="fused", camera_detector="hog", frame_step=12),
                          episodes=[e], progress=False)
    ep = res["episodes"][e]
    assert ep["sources"] == ["spherical", "scan", "odometry"]
    assert ep["image_detector"] == "hog" and ep["detections"]["camera"] > 0
    cf = ep["camera_frames"]  # LiDAR gating (default 8 m): a frame is either looked at or gated out
    assert cf["frames"] == cf["detected"] + cf["gated_out"] and cf["detected"] > 0 and cf["passes"] == cf["detected"]
    det = Dataset(synth_ds).table("detections", e).to_pydict()
    cam = [i for i, s in enumerate(det["sensor"]) if s == "spherical"]
    assert {det["range_source"][i] for i in cam} <= {"lidar_cluster", "lidar_beams", "ground", "none"}
    placed = [i for i in cam if det["range_source"][i] == "lidar_cluster"]
    assert placed, "camera boxes should take their range from the LiDAR legs inside them"
    r = evaluate_episode(Dataset(synth_ds), e, synth_bags[0] / f"{e}.truth")
    assert r["rmse_m"] <= 0.2 and r["recall"] >= 0.8
    assert res["summary"]["metrics"]["box_area_px2"] > 0


def test_camera_only_dataset(synth_bags, tmp_path):
    root = tmp_path / "noscan"
    convert([synth_bags[1][0]], root, profile=str(_profile_without(tmp_path, ["scan"])), progress=False)
    ds = Dataset(root)
    assert not ds.has_table("scan", ds.episode_ids[0])
    res = run_pedestrians(root, PedestrianOptions(detector="fused", camera_detector="hog", frame_step=12), progress=False)
    ep = res["episodes"][ds.episode_ids[0]]
    assert ep["sources"] == ["spherical", "fisheye"][:1] + ["odometry"] and ep["lidar_detector"] is False
    assert ep["camera_frames"]["gated_out"] == 0 and ep["camera_frames"]["detected"] == ep["camera_frames"]["frames"]
    det = Dataset(root).table("detections", ds.episode_ids[0]).to_pydict()
    assert set(det["range_source"]) <= {"ground", "none"} and set(det["sensor"]) == {"spherical"}
    with pytest.raises(ProcessingError, match="needs a scan"):
        run_pedestrians(root, PedestrianOptions(detector="lidar"), progress=False)


def test_lidar_only_dataset_without_camera(synth_bags, tmp_path):
    root = tmp_path / "nocam"
    convert([synth_bags[1][1]], root, profile=str(_profile_without(tmp_path, ["spherical", "fisheye"])), progress=False)
    res = run_pedestrians(root, PedestrianOptions(detector="fused"), progress=False)
    ds = Dataset(root)
    ep = res["episodes"][ds.episode_ids[0]]
    assert ep["sources"] == ["scan", "odometry"] and ep["image_detector"] is None
    assert res["summary"]["metrics"]["box_area_px2"] is None
    r = evaluate_episode(ds, ds.episode_ids[0], synth_bags[0] / f"{ds.episode_ids[0]}.truth")
    assert r["recall"] >= 0.85


def test_real_scan_without_odometry(realbags, tmp_path):
    root = tmp_path / "tilt"
    convert([realbags / "tilt_laser.bag"], root, progress=False)
    ds = Dataset(root)
    res = run_pedestrians(root, PedestrianOptions(detector="fused"), progress=False)
    ep = res["episodes"][ds.episode_ids[0]]
    assert ep["sources"] == ["scan"] and ep["frame"].startswith("base_link")
    t = pq.read_table(root / "episodes" / ds.episode_ids[0] / "pedestrians.parquet")
    check_table(t, "pedestrians")
    assert np.all(np.isfinite(t["distance"].to_numpy()))


def test_camera_gate_option_is_checked():
    from huron_data.errors import UsageError

    with pytest.raises(UsageError, match="--camera-gate"):
        PedestrianOptions(camera_gate_m=-1.0).check()
    assert PedestrianOptions().camera_gate_m == 8.0
    assert PedestrianOptions(camera_gate_m=0.0).key != PedestrianOptions().key  # re-run when the gate changes
