"""Write a small LeRobot v3.0 dataset shaped like ``lerobot/berkeley_gnm_sac_son``, by LeRobot's own writer.

Runs in the peers venv (lerobot-dataset, which imports as ``ledataset``), never in the project's venv::

    .venv-peers/bin/python tests/peers/write_lerobot.py OUT_DIR --json VALUES.json [--episodes 3] [--steps 20]

``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` / ``finalize`` write ``OUT_DIR`` (meta/, data/,
videos/); with ``--v21`` and lerobot 0.3 on PYTHONPATH it writes v2.1 instead (the committed fixture
tests/data/lerobot_v21). ``--json FILE`` gets every value written (images as their RGB mean and first pixel).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time

import numpy as np

FPS = 10
FEATURES = {
    "observation.images.image": {
        "dtype": "video",
        "shape": (120, 160, 3),
        "names": ["height", "width", "channels"],
    },
    "observation.state": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "yaw"]},
    "action": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
}


def episode_values(index: int, steps: int) -> dict:
    """Deterministic values of one episode: a curving drive, smooth images that change per step."""
    t = np.arange(steps, dtype=np.float64)
    yaw = 0.05 * t * (1 if index % 2 == 0 else -1) + 0.3 * index
    x = np.cumsum(0.2 * np.cos(yaw)) + index
    y = np.cumsum(0.2 * np.sin(yaw)) - index
    state = np.stack([x, y, yaw], axis=1).astype(np.float32)
    images = []
    for k in range(steps):
        u = np.linspace(0, 1, 160)[None, :, None]
        v = np.linspace(0, 1, 120)[:, None, None]
        base = np.array([40 + 8 * k, 90 + 3 * index, 160 - 5 * k], dtype=np.float64)[None, None, :]
        images.append(np.clip(base + 60 * u - 40 * v, 0, 255).astype(np.uint8))
    action = np.diff(state[:, :2], axis=0, append=state[-1:, :2]).astype(np.float32)
    return {"state": state, "images": images, "action": action}


def write(out: str, episodes: int, steps: int, v21: bool = False, **create: str) -> dict:
    """Write the dataset: LeRobot v3.0 with lerobot-dataset (``ledataset``), or v2.1 with lerobot 0.3 (``v21``)."""
    import cpu_torchvision

    cpu_torchvision.install()
    if v21:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    else:
        from ledataset.datasets.lerobot_dataset import LeRobotDataset

    started = time.perf_counter()
    ds = LeRobotDataset.create(
        repo_id="local/berkeley_gnm_sac_son", fps=FPS, features=FEATURES, root=out, use_videos=True, **create
    )
    written = []
    count = 0
    for i in range(episodes):
        ep = episode_values(i, steps + i)
        for k in range(len(ep["images"])):
            frame = {
                "observation.images.image": ep["images"][k],
                "observation.state": ep["state"][k],
                "action": ep["action"][k],
            }
            if v21:  # lerobot 0.3 takes the task as an argument
                ds.add_frame(frame, task="navigate to the goal")
            else:
                ds.add_frame({**frame, "task": "navigate to the goal"})
            count += 1
        ds.save_episode()
        written.append(
            {
                "episode_index": i,
                "steps": len(ep["images"]),
                "state": ep["state"].tolist(),
                "action": ep["action"].tolist(),
                "task": "navigate to the goal",
                "rgb_mean": [float(im.mean()) for im in ep["images"]],
                "rgb_pixel_0_0": [im[0, 0].tolist() for im in ep["images"]],
            }
        )
    if hasattr(ds, "finalize"):  # v3.0 writers buffer metadata until finalize(); v2.1 writes per episode
        ds.finalize()
    return {"root": out, "fps": FPS, "episodes": written, "frames": count, "seconds": time.perf_counter() - started}


def main() -> int:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    logging.disable(logging.WARNING)
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--json", required=True, help="where to write the values written")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--vcodec", default="libsvtav1")
    parser.add_argument("--v21", action="store_true", help="write v2.1 with lerobot 0.3 (on PYTHONPATH)")
    args = parser.parse_args()
    kwargs = {} if args.v21 else {"vcodec": args.vcodec}
    with open(args.json, "w") as f:
        json.dump(write(args.out, args.episodes, args.steps, args.v21, **kwargs), f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
