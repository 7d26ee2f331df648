"""Read a LeRobot dataset with LeRobot's own loader and print what it returns, as JSON, for a test to compare.

Runs in the peers venv::

    .venv-peers/bin/python tests/peers/read_lerobot.py ROOT --json OUT.json [--items 0,5,30]

``LeRobotDataset(repo_id, root=ROOT, video_backend="torchcodec")``: episode and frame counts, fps, the
features, and for each item asked for its numeric fields and its camera images (uint8 HWC).
"""

from __future__ import annotations

import argparse
import json
import logging
import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
logging.disable(logging.WARNING)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("root")
    parser.add_argument("--json", required=True)
    parser.add_argument("--items", default="0")
    args = parser.parse_args()
    import cpu_torchvision

    cpu_torchvision.install()
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/huron", root=args.root, video_backend="torchcodec")
    out = {
        "num_episodes": ds.num_episodes,
        "num_frames": ds.num_frames,
        "fps": ds.fps,
        "features": {k: {"dtype": v["dtype"], "shape": list(v["shape"])} for k, v in ds.features.items()},
        "camera_keys": list(ds.meta.camera_keys),
        "items": [],
    }
    for i in (int(x) for x in args.items.split(",")):
        item = ds[i]
        record = {"i": i, "task": item.get("task")}
        for key, value in item.items():
            if key in ds.meta.camera_keys:
                record[key] = (value.permute(1, 2, 0).numpy() * 255.0).round().clip(0, 255).astype("uint8").tolist()
            elif hasattr(value, "tolist"):
                record[key] = value.tolist()
        out["items"].append(record)
    with open(args.json, "w") as f:
        json.dump(out, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
