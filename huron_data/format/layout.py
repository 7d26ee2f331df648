"""Where things live inside a dataset directory (huron-dataset v2, :data:`huron_data.format.versions.DATASET`).

::

    DATASET/
      manifest.json                 format version, tool, profile, options, sources, episode status
      episodes.parquet              one row per complete episode
      episodes/<episode_id>/
        episode.json                per-episode metadata: sources, counts, extrinsics, cameras, warnings
        odometry.parquet  scan.parquet  bumper.parquet  ar_detections.parquet  cmd_vel.parquet
        frames.parquet              one row per camera frame (pose, v, omega, scan, bumper, image location)
        images/<camera>.mcap        full-size images, sensor_msgs/CompressedImage (ros1), uncompressed chunks
        images/<camera>_<W>x<H>.mcap  training-size copies (optional)
        <processor tables>.parquet  pedestrians, detections, graph_* (written by processors)
        outputs.json                their inventory: size, xxh3-128, rows (huron_data.format.outputs)
      derived/                      dataset-level processor outputs (chains), with their outputs.json
      .staging/                     work in progress; never part of the dataset
"""

from __future__ import annotations

import re
from pathlib import Path

MANIFEST = "manifest.json"
EPISODES_TABLE = "episodes.parquet"
EPISODES_DIR = "episodes"
DERIVED_DIR = "derived"
STAGING_DIR = ".staging"
EPISODE_META = "episode.json"
IMAGES_DIR = "images"

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def sanitize_episode_id(name: str) -> str:
    """A file-system-safe episode id from a recording name."""
    cleaned = _SAFE.sub("_", name).strip("._")
    return cleaned or "episode"


def episode_dir(root: Path, episode_id: str) -> Path:
    """``root/episodes/<episode_id>``."""
    return Path(root) / EPISODES_DIR / episode_id


def table_path(root: Path, name: str, episode_id: str | None = None) -> Path:
    """Where table ``name`` of an episode lives (``episode_id=None``: a dataset-level table under ``derived/``)."""
    if episode_id is None:
        return Path(root) / DERIVED_DIR / f"{name}.parquet"
    return episode_dir(root, episode_id) / f"{name}.parquet"
