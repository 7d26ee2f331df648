"""What a LeRobot export is asked for (:class:`LeRobotExportOptions`) and the constants of the v3.0 layout."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from huron_data.exports.fields import episodes_field, output_field
from huron_data.options import Choice, comma_list, option, workers_field
from huron_data.stage import StageOptions

CODEBASE_VERSION = "v3.0"


class Codec(Choice):
    H264 = "h264"
    AV1 = "av1"


CODECS: dict[str, str] = {Codec.H264: "libx264", Codec.AV1: "libsvtav1"}  # codec -> the FFmpeg encoder
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
STATE_NAMES = ["x", "y", "yaw", "v", "omega"]
ACTION_NAMES = ["v", "omega"]
DEFAULT_TASK = "navigate"


@dataclass(frozen=True)
class LeRobotExportOptions(StageOptions):
    """What to export and where: ``out`` (new, empty, or an earlier lerobot export), the ``cameras`` (default:
    every camera of the dataset), at ``fps`` (default: the first camera's median frame rate, rounded), with
    ``codec`` (h264 | av1), a keyframe every ``gop`` frames, quality ``crf``; ``episodes`` (default: all);
    ``task`` is the task text of episodes without a ``task`` label."""

    out: Path = output_field()
    cameras: tuple[str, ...] | None = option(
        None, metavar="CAM[,CAM]", parse=comma_list, help="Cameras to export.", default_help="all"
    )
    fps: int | None = option(None, minimum=1, help="Frames per second.", default_help="the data's")
    codec: Codec = option(Codec.H264, help="Video codec.")
    gop: int = 10
    crf: int = 23
    episodes: tuple[str, ...] | None = episodes_field(None)
    task: str = DEFAULT_TASK
    workers: int = workers_field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for name in ("cameras", "episodes"):
            value = getattr(self, name)
            if isinstance(value, str):
                value = tuple(v.strip() for v in value.split(",") if v.strip())
            elif isinstance(value, list):
                value = tuple(value)
            object.__setattr__(self, name, value or None)
        super().__post_init__()

    def validate(self) -> None:
        if self.fps is not None and (not _whole(self.fps) or self.fps < 1):
            self.fail("fps", f"must be a whole number of frames per second >= 1, not {self.fps!r}")
        if not _whole(self.gop) or self.gop < 1:
            self.fail("gop", f"must be a whole number of frames >= 1, not {self.gop!r}")
        if not _whole(self.crf) or not 0 <= self.crf <= 63:
            self.fail("crf", f"must be a quality in 0..63 (lower is better), not {self.crf!r}")
        if not isinstance(self.task, str) or not self.task:
            self.fail("task", "must be a non-empty task text")
        if not _whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


__all__ = [
    "ACTION_NAMES",
    "CHUNKS_SIZE",
    "CODEBASE_VERSION",
    "CODECS",
    "DATA_FILE_MB",
    "DEFAULT_TASK",
    "STATE_NAMES",
    "VIDEO_FILE_MB",
    "LeRobotExportOptions",
]
