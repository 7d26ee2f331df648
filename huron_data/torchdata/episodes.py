"""Per-episode numpy arrays read once at construction: one camera's frames, its poses, bumper, pedestrians."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from huron_data.errors import DatasetError
from huron_data.format.reader import Dataset
from huron_data.torchdata.sampling import Tracks


def _column(table: pa.Table, name: str, fill: Any) -> np.ndarray:
    col = table.column(name)
    if col.null_count:
        col = col.fill_null(fill)
    return col.to_numpy()


@dataclass
class EpisodeFrames:
    """The frames of one camera of one episode, by row (row == frame_index, checked)."""

    episode_id: str
    t_ns: np.ndarray  # [F] int64, sorted
    pose: np.ndarray  # [F, 3] odom x, y, yaw (NaN without odometry cover)
    pose_valid: np.ndarray  # [F] bool
    bumper: np.ndarray  # [F] bool, left or right pressed
    bumper_valid: np.ndarray  # [F] bool, false before the first bumper message / without a bumper

    @classmethod
    def read(cls, ds: Dataset, episode_id: str, camera: str) -> EpisodeFrames:
        t = ds.frames(episode_id, camera)
        fi = t.column("frame_index").to_numpy()
        if not np.array_equal(fi, np.arange(len(fi))):
            raise DatasetError(
                f"episode {episode_id!r} camera {camera!r}: frames are not stored as frame_index 0..{len(fi) - 1} "
                f"in order; run `huron-data validate {ds.root}`"
            )
        t_ns = t.column("t_ns").to_numpy().astype(np.int64)
        if len(t_ns) > 1 and np.any(np.diff(t_ns) < 0):
            raise DatasetError(
                f"episode {episode_id!r} camera {camera!r}: frame t_ns decreases; run `huron-data validate {ds.root}`"
            )
        pose = np.stack([_column(t, c, np.nan).astype(float) for c in ("x", "y", "yaw")], axis=-1)
        left, right = t.column("bumper_left"), t.column("bumper_right")
        bumper_valid = ~(np.asarray(left.is_null(), dtype=bool) | np.asarray(right.is_null(), dtype=bool))
        bumper = _column(t, "bumper_left", False).astype(bool) | _column(t, "bumper_right", False).astype(bool)
        return cls(episode_id, t_ns, pose, np.isfinite(pose).all(axis=1), bumper, bumper_valid)


def read_tracks(ds: Dataset, episode_id: str) -> Tracks | None:
    """The episode's ``pedestrians`` table as :class:`Tracks`; None when it was never written (``huron-data
    pedestrians`` has not run). A table the dataset lists but which is missing or damaged is the
    :class:`DatasetError` of :meth:`Dataset.table`: never silently no pedestrians."""
    if not ds.table_written("pedestrians", episode_id):
        return None
    t = ds.table("pedestrians", episode_id, columns=["track_id", "t_ns", "x", "y", "vx", "vy"])
    return Tracks(*(t.column(c).to_numpy() for c in ("track_id", "t_ns", "x", "y", "vx", "vy")))
