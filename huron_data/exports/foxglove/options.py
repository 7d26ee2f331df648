"""What a Foxglove export is asked for (:class:`FoxgloveExportOptions`), the schemas of its JSON topics, and
the SDK it needs."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from huron_data.errors import UsageError
from huron_data.exports.fields import episodes_field, output_field
from huron_data.options import Choice, option, workers_field
from huron_data.viewers.window import SceneWindow, is_whole

EXPORT_FORMAT = "foxglove"
LAYOUT = "layout.json"


class Compression(Choice):
    """The MCAP chunk compression (JPEGs do not shrink: ``none`` is the fastest)."""

    NONE = "none"
    LZ4 = "lz4"
    ZSTD = "zstd"


COMPRESSIONS = Compression.values()
INSTALL_HINT = "pip install 'huron-data[foxglove]'"

JSON_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "/robot/velocity": (
        "huron.RobotVelocity",
        {
            "type": "object",
            "title": "huron.RobotVelocity",
            "properties": {
                "v": {"type": "number", "description": "forward speed from the odometry poses, m/s"},
                "omega": {"type": "number", "description": "yaw rate from the odometry poses, rad/s"},
            },
        },
    ),
    "/pedestrians/nearest": (
        "huron.NearestPedestrian",
        {
            "type": "object",
            "title": "huron.NearestPedestrian",
            "properties": {"distance_m": {"type": "number", "description": "nearest pedestrian to base_link, m"}},
        },
    ),
    "/bumper": (
        "huron.Bumper",
        {
            "type": "object",
            "title": "huron.Bumper",
            "properties": {"left": {"type": "boolean"}, "right": {"type": "boolean"}},
        },
    ),
}


def import_foxglove() -> Any:
    """The ``foxglove`` SDK module, or one line saying how to install it."""
    try:
        import foxglove
        import foxglove.messages  # noqa: F401
    except ImportError as err:
        raise UsageError(f"the foxglove export needs the Foxglove SDK (foxglove-sdk 0.30): {INSTALL_HINT}") from err
    return foxglove


@dataclass(frozen=True)
class FoxgloveExportOptions(SceneWindow):
    """Where (``out``: new, empty, or an earlier foxglove export) and what: ``episodes`` (default all), cut to
    ``[start_s, end_s)`` seconds from each start, ``images`` ``full`` or ``small``, pedestrian trails of ``trail_s``
    seconds, the chained pair ``chain`` drawn in its two episodes, with ``panorama`` each dual-fisheye camera also
    as a 2:1 equirectangular panorama (its boxes mapped through the model), chunk ``compression`` (JPEGs do not
    shrink: ``none`` is the fastest). ``workers`` episodes are written at once."""

    out: Path = output_field()
    episodes: tuple[str, ...] = episodes_field(())
    compression: Compression = option(Compression.NONE, help="MCAP chunk compression.")
    workers: int = workers_field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if isinstance(self.episodes, str):
            object.__setattr__(self, "episodes", (self.episodes,))
        object.__setattr__(self, "episodes", tuple(self.episodes))
        super().__post_init__()

    def validate(self) -> None:
        if not all(isinstance(e, str) and e for e in self.episodes):
            self.fail("episodes", f"must be episode ids, not {self.episodes!r}")
        super().validate()
        if not is_whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")

    @property
    def episode_key(self) -> str:
        """What decides one episode's file: every option but where the export goes and which episodes."""
        d = {k: v for k, v in self.to_json().items() if k not in ("out", "episodes")}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


__all__ = [
    "COMPRESSIONS",
    "EXPORT_FORMAT",
    "INSTALL_HINT",
    "JSON_SCHEMAS",
    "LAYOUT",
    "FoxgloveExportOptions",
    "import_foxglove",
]
