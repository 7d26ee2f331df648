"""The frames table: one row per camera frame, aligned with odometry, scan and bumper by log time."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.format.schema import table_spec
from huron_data.geometry import interpolate_poses, velocities_from_poses

# the columns of each stream table that the frames table needs (a scan table can be hundreds of MB)
ALIGNED_COLUMNS: dict[str, list[str] | None] = {"odometry": None, "scan": ["t_ns"], "bumper": ["t_ns", "left", "right"]}


@dataclass
class FrameStream:
    """The frames of one camera: times, formats, and where each image (and its training-size copy) lies."""

    camera: str
    file: str
    t_ns: list[int] = field(default_factory=list)
    stamp_ns: list[int] = field(default_factory=list)
    formats: list[str] = field(default_factory=list)
    locations: list[tuple[int, int]] = field(default_factory=list)
    small_file: str | None = None
    small_locations: list[tuple[int, int]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t_ns)


def read_aligned_tables(staging: Path, rows: dict[str, int]) -> dict[str, pa.Table]:
    """The written stream tables the frames are aligned with (those with rows), only the columns needed.

    Read with ``ParquetFile``: ``pq.read_table`` goes through pyarrow's dataset layer, whose import (with
    ``pyarrow.compute``) costs a tenth of a second that a conversion has no other use for."""
    return {
        name: pq.ParquetFile(staging / f"{name}.parquet").read(columns=cols)
        for name, cols in ALIGNED_COLUMNS.items()
        if rows.get(name)
    }


def distance_m(odometry: pa.Table | None) -> float:
    """Path length of the odometry in the plane (0 without two samples)."""
    if odometry is None or odometry.num_rows < 2:
        return 0.0
    x, y = odometry["x"].to_numpy(), odometry["y"].to_numpy()
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def build_frames(
    streams: list[FrameStream], tables: dict[str, pa.Table], pose_tolerance_ns: int, scan_tolerance_ns: int
) -> pa.Table:
    """The frames table of an episode (docs/FORMAT.md, "Conventions")."""
    schema = table_spec("frames").arrow_schema()
    odo, scan, bump = tables.get("odometry"), tables.get("scan"), tables.get("bumper")
    if odo is not None:
        ot = odo["t_ns"].to_numpy()
        ox, oy, oyaw = odo["x"].to_numpy(), odo["y"].to_numpy(), odo["yaw"].to_numpy()
        ov, ow = velocities_from_poses(ot, ox, oy, oyaw)
    st = scan["t_ns"].to_numpy() if scan is not None else None
    if bump is not None:
        bt = bump["t_ns"].to_numpy()
        bl, br = bump["left"].to_numpy(zero_copy_only=False), bump["right"].to_numpy(zero_copy_only=False)
    parts = []
    for stream in streams:
        t = np.asarray(stream.t_ns, dtype=np.int64)
        n = len(t)
        cols: dict[str, Any] = {
            "camera": pa.array([stream.camera] * n, pa.string()),
            "frame_index": pa.array(np.arange(n, dtype=np.int32)),
            "t_ns": pa.array(t),
            "stamp_ns": pa.array(np.asarray(stream.stamp_ns, dtype=np.int64)),
        }
        if odo is not None and n:
            x, y, yaw, valid = interpolate_poses(t, ot, ox, oy, oyaw, tolerance_ns=pose_tolerance_ns)
            v = np.interp(t, ot, ov)
            w = np.interp(t, ot, ow)
            mask = ~valid
            for name, arr in (("x", x), ("y", y), ("yaw", yaw), ("v", v), ("omega", w)):
                cols[name] = pa.array(arr, pa.float64(), mask=mask)
        else:
            for name in ("x", "y", "yaw", "v", "omega"):
                cols[name] = pa.nulls(n, pa.float64())
        if st is not None and len(st) and n:
            hi = np.clip(np.searchsorted(st, t), 0, len(st) - 1)
            lo = np.clip(hi - 1, 0, len(st) - 1)
            nearest = np.where(np.abs(st[hi] - t) <= np.abs(st[lo] - t), hi, lo)
            dt = st[nearest] - t
            ok = np.abs(dt) <= scan_tolerance_ns
            cols["scan_index"] = pa.array(np.where(ok, nearest, -1).astype(np.int32))
            cols["scan_dt_ns"] = pa.array(dt.astype(np.int64), mask=~ok)
        else:
            cols["scan_index"] = pa.array(np.full(n, -1, dtype=np.int32))
            cols["scan_dt_ns"] = pa.nulls(n, pa.int64())
        if bump is not None and len(bt) and n:
            idx = np.searchsorted(bt, t, side="right") - 1
            before = idx < 0
            idx = np.clip(idx, 0, len(bt) - 1)
            cols["bumper_left"] = pa.array(bl[idx].astype(bool), mask=before)
            cols["bumper_right"] = pa.array(br[idx].astype(bool), mask=before)
        else:
            cols["bumper_left"] = pa.nulls(n, pa.bool_())
            cols["bumper_right"] = pa.nulls(n, pa.bool_())
        cols["image_file"] = pa.array([stream.file] * n, pa.string())
        cols["image_offset"] = pa.array([o for o, _ in stream.locations], pa.int64())
        cols["image_length"] = pa.array([ln for _, ln in stream.locations], pa.int64())
        cols["image_format"] = pa.array(stream.formats, pa.string())
        if stream.small_file is not None:
            cols["small_file"] = pa.array([stream.small_file] * n, pa.string())
            cols["small_offset"] = pa.array([o for o, _ in stream.small_locations], pa.int64())
            cols["small_length"] = pa.array([ln for _, ln in stream.small_locations], pa.int64())
        else:
            cols["small_file"] = pa.nulls(n, pa.string())
            cols["small_offset"] = pa.nulls(n, pa.int64())
            cols["small_length"] = pa.nulls(n, pa.int64())
        parts.append(pa.table([cols[f.name] for f in schema], schema=schema))
    if not parts:
        return schema.empty_table()
    return pa.concat_tables(parts)


__all__ = ["ALIGNED_COLUMNS", "FrameStream", "build_frames", "distance_m", "read_aligned_tables"]
