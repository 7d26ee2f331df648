"""Top-down map of one episode: robot path, pedestrian tracks, AR tags (odom frame)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from huron_data.format.reader import Dataset
from huron_data.geometry import interpolate_poses, transform_points_2d


def plot_episode(ds: Dataset, episode: str, out_png: str | Path) -> Path:
    """Write a PNG of the odometry path, the tracks of ``pedestrians`` and the AR tags seen (through the odometry)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    odo = ds.table("odometry", episode).to_pydict()
    ped = ds.table("pedestrians", episode).to_pydict()
    ar = ds.table("ar_detections", episode).to_pydict()
    fig, ax = plt.subplots(figsize=(8, 8))
    if odo["t_ns"]:
        ax.plot(odo["x"], odo["y"], "k-", lw=1.5, label="robot (odometry)")
        ax.plot(odo["x"][0], odo["y"][0], "ko", ms=6)
    tid = np.asarray(ped["track_id"])
    cmap = plt.get_cmap("tab20")
    for k, i in enumerate(np.unique(tid)):
        m = tid == i
        ax.plot(
            np.asarray(ped["x"])[m],
            np.asarray(ped["y"])[m],
            "-",
            color=cmap(k % 20),
            lw=1,
            label="pedestrian tracks" if k == 0 else None,
        )
    if ar["t_ns"] and odo["t_ns"]:
        ok = np.array([v is not None for v in ar["bx"]])
        if ok.any():
            t = np.asarray(ar["t_ns"], dtype=np.int64)[ok]
            x, y, yaw, valid = interpolate_poses(
                t,
                np.asarray(odo["t_ns"]),
                np.asarray(odo["x"]),
                np.asarray(odo["y"]),
                np.asarray(odo["yaw"]),
                500_000_000,
            )
            b = np.stack(
                [
                    np.asarray(ar["bx"], dtype=object)[ok].astype(float),
                    np.asarray(ar["by"], dtype=object)[ok].astype(float),
                ],
                axis=1,
            )
            pts = np.array(
                [transform_points_2d(np.array([x[i], y[i], yaw[i]]), b[i : i + 1])[0] for i in range(len(t))]
            )
            pts = pts[valid]
            ids = np.asarray(ar["tag_id"])[ok][valid]
            ax.scatter(pts[:, 0], pts[:, 1], marker="s", s=12, c="tab:red", label="AR tags")
            for i in np.unique(ids):
                p = pts[ids == i].mean(axis=0)
                ax.annotate(str(int(i)), p, fontsize=8, color="tab:red")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m] (odom)")
    ax.set_title(f"{episode}: {len(np.unique(tid))} pedestrian tracks")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
