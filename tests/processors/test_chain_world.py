"""The synthetic world the chaining and graph tests share, built once per test session.

Two synthetic episodes (AR noise, odometry drift, ground truth) plus a copy of the
first recording with the ``/ar_pose_marker`` topic filtered out (written with rosbags'
own reader and writer), all converted into one dataset.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Reader, Writer

from huron_data.convert import convert
from huron_data.format.reader import Dataset
from huron_data.geometry import interpolate_poses, se2_relative
from huron_data.sim.synth import load_truth, synthesize

EPISODES = 2
MINUTES = 1.0
NO_TAGS_EPISODE = "no_tags"


def copy_without_topic(src: Path, dst: Path, topic: str) -> Path:
    """A byte-for-byte copy of ROS 1 bag ``src`` without ``topic``."""
    with Reader(src) as reader, Writer(dst) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic == topic:
                continue
            conns[c.id] = writer.add_connection(
                c.topic,
                c.msgtype,
                msgdef=c.msgdef.data,
                md5sum=c.digest,
                callerid=c.ext.callerid,
                latching=c.ext.latching,
            )
        for c, t_ns, raw in reader.messages(connections=[c for c in reader.connections if c.id in conns]):
            writer.write(conns[c.id], t_ns, raw)
    return dst


def build_chain_world(base: Path) -> dict:
    """Synthesize and convert (once: later calls with the same ``base`` reuse it)."""
    base = Path(base)
    ready = base / "ready.json"
    if ready.is_file():
        return {k: Path(v) for k, v in json.loads(ready.read_text()).items()}
    syn = base / "synth"
    bags = synthesize(syn, episodes=EPISODES, minutes=MINUTES, seed=0, workers=2, progress=False)
    no_tags = copy_without_topic(bags[0], syn / f"{NO_TAGS_EPISODE}.bag", "/ar_pose_marker")
    dataset = base / "dataset"
    convert([*bags, no_tags], dataset, progress=False)
    paths = {"synth": syn, "dataset": dataset}
    ready.write_text(json.dumps({k: str(v) for k, v in paths.items()}))
    return paths


def truth_pose(synth_dir: Path, episode: str, t_ns) -> np.ndarray:
    """True world pose (x, y, yaw) of ``episode`` at log times ``t_ns``."""
    robot = load_truth(Path(synth_dir) / f"{episode}.truth")["robot"]
    x, y, yaw, ok = interpolate_poses(
        np.asarray(t_ns, dtype=np.int64),
        robot["t_ns"].to_numpy(),
        robot["x"].to_numpy(),
        robot["y"].to_numpy(),
        robot["yaw"].to_numpy(),
    )
    if not ok.all():
        raise ValueError(f"truth of {episode} does not cover the requested times")
    return np.stack([x, y, yaw], axis=-1)


def true_T_gt(synth_dir: Path, cur_ep, cur_t, goal_ep, goal_t) -> np.ndarray:
    """Ground-truth T_gt: inverse(true pose at the current frame) . true pose at the subgoal frame."""
    out = np.zeros((len(cur_ep), 3))
    for ce in set(cur_ep):
        for ge in set(goal_ep):
            sel = np.flatnonzero((np.asarray(cur_ep) == ce) & (np.asarray(goal_ep) == ge))
            if len(sel):
                out[sel] = se2_relative(
                    truth_pose(synth_dir, ce, np.asarray(cur_t)[sel]),
                    truth_pose(synth_dir, ge, np.asarray(goal_t)[sel]),
                )
    return out


def test_world_has_an_episode_without_ar_tags(tmp_path_factory):
    paths = build_chain_world(tmp_path_factory.getbasetemp() / "chain_world")
    ds = Dataset(paths["dataset"])
    assert NO_TAGS_EPISODE in ds.episode_ids
    assert ds.table("ar_detections", NO_TAGS_EPISODE).num_rows == 0
    assert ds.table("odometry", NO_TAGS_EPISODE).num_rows > 0
    assert ds.table("ar_detections", "episode_000").num_rows > 0
