"""Where things live inside a dataset directory (huron-dataset v2, :data:`huron_data.format.versions.DATASET`).

::

    DATASET/
      manifest.json                 format version, tool, profile, options, sources, episode status
      episodes.parquet              one row per complete episode
      episodes/<episode_id>/        (or the directory the manifest's entry names: its ``dir``)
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

from huron_data.errors import DatasetError

MANIFEST = "manifest.json"
EPISODES_TABLE = "episodes.parquet"
EPISODES_DIR = "episodes"
DERIVED_DIR = "derived"
STAGING_DIR = ".staging"
EPISODE_META = "episode.json"
IMAGES_DIR = "images"

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
# what an episode entry's ``dir`` may be: a directory below episodes/, no . or .. segment (the manifest's schema,
# schemas/manifest.schema.json, declares the same pattern; a test keeps the two equal)
EPISODE_DIR_PATTERN = r"^episodes(/(?!\.\.?(/|$))[A-Za-z0-9._-]+)+$"
_EPISODE_DIR = re.compile(EPISODE_DIR_PATTERN)


def sanitize_episode_id(name: str) -> str:
    """A file-system-safe episode id from a recording name."""
    cleaned = _SAFE.sub("_", name).strip("._")
    return cleaned or "episode"


def episode_dir(root: Path, episode_id: str) -> Path:
    """``root/episodes/<episode_id>``."""
    return Path(root) / EPISODES_DIR / episode_id


def episode_rel_dir(episode_id: str, directory: str | None = None) -> str:
    """The directory of an episode relative to the dataset root: ``directory`` when the episode's manifest entry
    names one (``dir``: on object storage, which has no rename, a re-conversion is written beside the old one and
    the manifest switched to it in one write), else ``episodes/<episode_id>``."""
    if directory is None:
        return f"{EPISODES_DIR}/{episode_id}"
    if not _EPISODE_DIR.match(directory):
        raise DatasetError(
            f"episode {episode_id!r}: its directory {directory!r} (dir in the manifest) is not below {EPISODES_DIR}/; "
            "the manifest was edited: restore it, or re-run `huron-data convert`"
        )
    return directory


def table_path(root: Path, name: str, episode_id: str | None = None) -> Path:
    """Where table ``name`` of an episode lives (``episode_id=None``: a dataset-level table under ``derived/``)."""
    if episode_id is None:
        return Path(root) / DERIVED_DIR / f"{name}.parquet"
    return episode_dir(root, episode_id) / f"{name}.parquet"
