"""The dataset card (``README.md``) of a LeRobot export: where it came from, how it was resampled, what each
camera's frames are, the features."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from huron_data import __version__

CAMERA_TEXT = {
    "dual_fisheye": "the raw dual-fisheye frame as recorded (a RICOH THETA: two lens circles side by side, "
    "the front lens left, the back lens right; pixels outside the circles are not the scene), not a panorama",
    "equirectangular": "an equirectangular panorama (bearing 0, the camera's +x, at the centre column)",
    "equidistant": "a fisheye image (r = f * theta)",
    "pinhole": "a perspective image",
}


def _camera_lines(info: dict[str, Any]) -> str:
    lines = []
    for key, feature in info["features"].items():
        cam = feature.get("info") or {}
        model = cam.get("camera.model")
        if feature.get("dtype") != "video" or model is None:
            continue
        w, h = cam.get("video.width"), cam.get("video.height")
        what = CAMERA_TEXT.get(model, f"a {model} camera")
        lines.append(f"- `{key}`: {w}x{h}, {what}.")
    if lines:
        lines.append(
            "  Each camera's model is in `meta/info.json`, `features.<key>.info.camera.*` (lenses and occlusions in "
            "fractions of the image, intrinsics in pixels of the video); "
            "`huron_data.cameras.model_from_params` rebuilds it and `huron_data.cameras.to_equirectangular` "
            "turns a dual-fisheye frame into a panorama."
        )
    return "\n".join(lines)


def card(info: dict[str, Any], dataset: Path, cameras: list[str], codec: str) -> str:
    """The card of an export with ``meta/info.json`` ``info``, made from ``dataset``."""
    camera_text = _camera_lines(info)
    features = "\n".join(
        f"| `{k}` | {v['dtype']} | {v['shape']} | {', '.join(v['names']) if isinstance(v.get('names'), list) else ''} |"
        for k, v in info["features"].items()
    )
    return f"""---
license: other
tags: [LeRobot, huron-data, social-navigation, sacson]
configs:
- config_name: default
  data_files: data/*/*.parquet
---

# HuRoN (SACSoN) as a LeRobot v3.0 dataset

Exported by huron-data {__version__} from `{dataset}`: {info["total_episodes"]} episodes,
{info["total_frames"]} frames at {info["fps"]} fps, cameras {", ".join(cameras)} ({codec}).

Each episode was resampled onto a regular {info["fps"]} Hz grid: per step the nearest camera frame and the
odometry pose interpolated at the step's time (odom frame, REP-103: x forward, y left, yaw counter-clockwise).
`observation.state` is [x, y, yaw, v, omega]; `action` is [v, omega], the linear and angular velocity the
SACSoN policy predicts, derived from the odometry poses (central differences), as in the huron-data frames
table. `observation.scan` (when present) holds the nearest LiDAR scan; beams outside the scanner's range are 0.

{camera_text}

| feature | dtype | shape | names |
|---|---|---|---|
{features}

Read it with LeRobot: `LeRobotDataset(repo_id, root=PATH)`.
"""


__all__ = ["CAMERA_TEXT", "card"]
