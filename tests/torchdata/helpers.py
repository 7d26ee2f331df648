"""Helpers of the torch adapter tests: truth -> pedestrians table, raw Parquet reads, an independent transform."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from huron_data.format.reader import Dataset
from huron_data.geometry import se2_inverse, wrap_angle
from huron_data.sim.synth import load_truth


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
    return pa.table(
        {
            "track_id": pa.array(peds["ped_id"].to_numpy()[ok], pa.int32()),
            "t_ns": pa.array(t_ns[r], pa.int64()),
            "x": pa.array(x, pa.float64()),
            "y": pa.array(y, pa.float64()),
            "vx": pa.array(vx, pa.float64()),
            "vy": pa.array(vy, pa.float64()),
            "source": pa.array(["camera"] * n, pa.string()),
            "frame_index": pa.array(r.astype(np.int32), pa.int32()),
            "box_u0": null_f,
            "box_v0": null_f,
            "box_u1": null_f,
            "box_v1": null_f,
            "distance": pa.array(np.hypot(dx, dy), pa.float64()),
            "bearing": pa.array(wrap_angle(np.arctan2(dy, dx) - pose[r, 2]), pa.float64()),
        }
    )


def read_episode_tables(root: Path, episode_id: str, camera: str = "spherical") -> dict:
    """frames (one camera) and pedestrians of an episode straight from their Parquet files."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    edir = Path(root) / "episodes" / episode_id
    frames = pq.read_table(edir / "frames.parquet")
    frames = frames.filter(pc.equal(frames["camera"], camera))
    out = {"frames": frames}
    if (edir / "pedestrians.parquet").is_file():
        out["pedestrians"] = pq.read_table(edir / "pedestrians.parquet")
    return out


def to_robot_frame(x0, y0, yaw0, x, y):
    """Independent of huron_data.geometry: rotate (x - x0, y - y0) by -yaw0."""
    dx, dy = np.asarray(x) - x0, np.asarray(y) - y0
    return np.stack([np.cos(yaw0) * dx + np.sin(yaw0) * dy, -np.sin(yaw0) * dx + np.cos(yaw0) * dy], axis=-1)


def assert_batches_equal(tds, batches, ids):
    """Every batch equals ``default_collate`` of its samples ``tds[i]``: same keys, dtypes, shapes and values."""
    import torch
    from torch.utils.data import default_collate

    assert len(batches) == len(ids)
    for batch, idx in zip(batches, ids):
        ref = default_collate([tds[i] for i in idx])
        assert batch.keys() == ref.keys()
        for k in ref:
            assert batch[k].dtype == ref[k].dtype and batch[k].shape == ref[k].shape, k
            assert torch.equal(batch[k], ref[k]), k
