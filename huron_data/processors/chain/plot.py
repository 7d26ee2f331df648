"""A picture of one chained pair: both trajectories in one frame through the match, the tag, the two frames and T_gt."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from huron_data.errors import ProcessingError, UsageError
from huron_data.format.reader import Dataset
from huron_data.geometry import se2_compose, se2_inverse, unflatten_se3


def _odometry_path(ds: Dataset, episode: str) -> np.ndarray:
    t = ds.table("odometry", episode, columns=["t_ns", "x", "y", "yaw"])
    order = np.argsort(t["t_ns"].to_numpy(), kind="stable")
    return np.stack([t[c].to_numpy()[order] for c in ("x", "y", "yaw")], axis=-1)


def _frame_pose(ds: Dataset, episode: str, camera: str, frame_index: int) -> np.ndarray:
    f = ds.frames(episode, camera)
    idx = np.flatnonzero(f["frame_index"].to_numpy() == frame_index)
    if not len(idx) or f["x"][int(idx[0])].as_py() is None:
        raise ProcessingError(
            f"episode {episode!r} camera {camera!r} frame {frame_index} has no pose; re-run `huron-data chain`"
        )
    return np.array([f[c][int(idx[0])].as_py() for c in ("x", "y", "yaw")])


def plot_chain(ds: Dataset, chain_id: int, out_png: str | Path, *, dpi: int = 120) -> Path:
    """Draw materialized pair ``chain_id`` (``pair_id`` of ``derived/chain_pairs.parquet``) into ``out_png``.

    s_c's odometry is drawn in its own odom frame; s_g's is mapped into it through the
    match, ``T_oc_og = T_oc_anchor . T_c_g . T_og_anchor^-1``. Arrows mark the current
    frame (n_c - n_cr) and the subgoal (n_g + n_gr); the square is the tag.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs, matches, anchors = (ds.derived_table(n) for n in ("chain_pairs", "chain_matches", "chain_anchors"))
    if not 0 <= int(chain_id) < pairs.num_rows:
        raise UsageError(
            f"dataset {ds.root} has {pairs.num_rows} chained pairs; no chain id {chain_id} "
            "(ids are pair_id of derived/chain_pairs.parquet; `huron-data chain --materialize K` makes more)"
        )
    pr = pairs.slice(int(chain_id), 1).to_pylist()[0]
    mt = matches.slice(pr["match_id"], 1).to_pylist()[0]
    ac = anchors.slice(mt["current_anchor_id"], 1).to_pylist()[0]
    ag = anchors.slice(mt["goal_anchor_id"], 1).to_pylist()[0]
    camera = ac["camera"]
    anchor_c = np.array([ac["odom_x"], ac["odom_y"], ac["odom_yaw"]])
    anchor_g = np.array([ag["odom_x"], ag["odom_y"], ag["odom_yaw"]])
    T_cg = np.array([mt["x"], mt["y"], mt["yaw"]])
    T_oc_og = se2_compose(se2_compose(anchor_c, T_cg), se2_inverse(anchor_g))
    path_c = _odometry_path(ds, pr["current_episode_id"])
    path_g = se2_compose(T_oc_og, _odometry_path(ds, pr["goal_episode_id"]))
    cur = _frame_pose(ds, pr["current_episode_id"], camera, pr["current_frame"])
    goal = se2_compose(T_oc_og, _frame_pose(ds, pr["goal_episode_id"], camera, pr["goal_frame"]))
    goal_via_tgt = se2_compose(cur, np.array([pr["x"], pr["y"], pr["yaw"]]))
    T_mc = unflatten_se3(np.asarray(ac["T_base_tag"]))
    c, s = np.cos(anchor_c[2]), np.sin(anchor_c[2])
    tag_xy = anchor_c[:2] + np.array([[c, -s], [s, c]]) @ T_mc[:2, 3]

    fig, ax = plt.subplots(figsize=(8, 7))
    ax.plot(path_c[:, 0], path_c[:, 1], color="tab:blue", lw=1.2, label=f"s_c {pr['current_episode_id']} (odom)")
    ax.plot(
        path_g[:, 0], path_g[:, 1], color="tab:orange", lw=1.2, label=f"s_g {pr['goal_episode_id']} (mapped via tag)"
    )
    anchors_drawn = ((anchor_c, "tab:blue", "anchor n_c"), (se2_compose(T_oc_og, anchor_g), "tab:orange", "anchor n_g"))
    for pose, color, name in anchors_drawn:
        ax.plot(*pose[:2], "o", color=color, ms=5, mfc="none")
        ax.annotate(
            name, (float(pose[0]), float(pose[1])), textcoords="offset points", xytext=(4, -10), fontsize=7, color=color
        )
    span = max(np.ptp(np.r_[path_c[:, 0], path_g[:, 0]]), np.ptp(np.r_[path_c[:, 1], path_g[:, 1]]), 1.0)
    L = 0.04 * span
    for pose, color, name in ((cur, "tab:green", "current n_c - n_cr"), (goal, "tab:red", "subgoal n_g + n_gr")):
        ax.arrow(
            pose[0],
            pose[1],
            L * np.cos(pose[2]),
            L * np.sin(pose[2]),
            color=color,
            width=0.15 * L,
            length_includes_head=True,
            label=name,
        )
    ax.plot(*goal_via_tgt[:2], "x", color="k", ms=8, label="current . T_gt")
    ax.plot(*tag_xy, "s", color="k", ms=8, mfc="yellow", label=f"tag {pr['tag_id']}")
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.set_xlabel(f"x [m] (odom frame of {pr['current_episode_id']})")
    ax.set_ylabel("y [m]")
    ax.set_title(f"chain {chain_id}: match {pr['match_id']}, n_cr={pr['n_cr']}, n_gr={pr['n_gr']}", fontsize=10)
    ax.text(
        0.02,
        0.02,
        f"T_gt: x={pr['x']:.3f} m, y={pr['y']:.3f} m, yaw={np.degrees(pr['yaw']):.1f} deg\n"
        f"T_c_g: x={mt['x']:.3f}, y={mt['y']:.3f}, yaw={np.degrees(mt['yaw']):.1f} deg, "
        f"tilt {mt['tilt_deg']:.2f} deg",
        transform=ax.transAxes,
        fontsize=8,
        va="bottom",
        bbox={"fc": "white", "alpha": 0.8, "lw": 0},
    )
    ax.legend(fontsize=7, loc="upper right")
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return out
