"""Session data for the torch adapter tests: a synthetic dataset with a pedestrians table and a simulation.

The pedestrians table is written through the dataset's own writer from the synthetic
ground truth (world frame -> odom frame through the episode's T_world_odom), so the
tests exercise real converted data end to end.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from huron_data.format.reader import Dataset
from huron_data.geometry import se2_inverse, wrap_angle
from huron_data.sim.synth import load_truth, synthesize

N_EPISODES = 3
MINUTES = 1.0


def pedestrians_from_truth(ds: Dataset, episode_id: str, truth_dir: Path, camera: str = "spherical") -> pa.Table:
    """The declared ``pedestrians`` table of one episode from the synthetic truth (odom frame, log times)."""
    truth = load_truth(truth_dir)
    peds = truth["pedestrians"]
    tw = truth["truth"]["T_world_odom"]
    T_odom_world = se2_inverse(np.array([tw["x"], tw["y"], tw["yaw"]]))
    frames = ds.frames(episode_id, camera)
    stamp = frames["stamp_ns"].to_numpy()
    t_ns = frames["t_ns"].to_numpy()
    pose = np.stack([frames[c].to_numpy(zero_copy_only=False) for c in ("x", "y", "yaw")], axis=-1).astype(float)
    ps = peds["t_ns"].to_numpy()
    row = np.searchsorted(stamp, ps)
    row = np.clip(row, 0, len(stamp) - 1)
    ok = stamp[row] == ps
    c, s = np.cos(T_odom_world[2]), np.sin(T_odom_world[2])
    xw, yw = peds["x"].to_numpy()[ok], peds["y"].to_numpy()[ok]
    vxw, vyw = peds["vx"].to_numpy()[ok], peds["vy"].to_numpy()[ok]
    x = T_odom_world[0] + c * xw - s * yw
    y = T_odom_world[1] + s * xw + c * yw
    vx, vy = c * vxw - s * vyw, s * vxw + c * vyw
    r = row[ok]
    dx, dy = x - pose[r, 0], y - pose[r, 1]
    n = int(ok.sum())
    null_f = pa.nulls(n, pa.float32())
    return pa.table({
        "track_id": pa.array(peds["ped_id"].to_numpy()[ok], pa.int32()),
        "t_ns": pa.array(t_ns[r], pa.int64()),
        "x": pa.array(x, pa.float64()), "y": pa.array(y, pa.float64()),
        "vx": pa.array(vx, pa.float64()), "vy": pa.array(vy, pa.float64()),
        "source": pa.array(["camera"] * n, pa.string()),
        "frame_index": pa.array(r.astype(np.int32), pa.int32()),
        "box_u0": null_f, "box_v0": null_f, "box_u1": null_f, "box_v1": null_f,
        "distance": pa.array(np.hypot(dx, dy), pa.float64()),
        "bearing": pa.array(wrap_angle(np.arctan2(dy, dx) - pose[r, 2]), pa.float64()),
    })


@pytest.fixture(scope="session")
def synth_dataset(tmp_path_factory) -> Path:
    from huron_data.convert import ConvertOptions, convert

    base = tmp_path_factory.mktemp("torch_synth")
    bags = synthesize(base / "synth", episodes=N_EPISODES, minutes=MINUTES, seed=0, fmt="ros1", workers=2, progress=False)
    root = base / "ds"
    report = convert(bags, root, options=ConvertOptions(image_sizes={"spherical": (256, 128), "fisheye": (160, 120)}),
                     progress=False, workers=2)
    if not report.ok:
        raise RuntimeError(f"synthetic conversion failed: {[o.reason for o in report.failed]}")
    ds = Dataset(root)
    for eid in ds.episode_ids:
        truth_dir = base / "synth" / f"{eid}.truth"
        ds.write_table("pedestrians", pedestrians_from_truth(ds, eid, truth_dir), eid)
    return root


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory) -> Path:
    from huron_data.sim.simulate import SimulationConfig, simulate_config, write_simulation

    out = tmp_path_factory.mktemp("torch_sim")
    config = SimulationConfig(n_scenarios=200, seed=0)
    write_simulation(out, simulate_config(config), config, n_examples=2)
    return out
