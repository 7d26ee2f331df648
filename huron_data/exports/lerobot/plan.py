"""Planning a LeRobot export (reads tables, writes nothing): each episode resampled onto a regular grid at
``fps``, per step the nearest frame of each camera and the pose, ``v`` and ``omega`` interpolated at the step's
time; which image size each camera is exported at, and what its model is."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset


@dataclass
class EpisodePlan:
    """One exported episode: the grid, where each step's images come from, its state rows, its task text and the
    largest range of its scanner (the histogram range of ``observation.scan``). Its place in the dataset (episode
    and task index, first global index) is given when the export is assembled."""

    episode_id: str
    t_ns: np.ndarray  # grid times
    frame_of: dict[str, np.ndarray]  # camera -> frame index per step
    state: np.ndarray  # [steps, 5]
    scan_rows: np.ndarray | None  # row of the scan table per step
    task: str
    range_max: float = 0.0

    @property
    def length(self) -> int:
        return len(self.t_ns)


@dataclass
class CameraPlan:
    name: str
    size: str  # "small" | "full"
    width: int
    height: int
    info: dict[str, Any] = field(default_factory=dict)  # camera.* keys of the feature's info (camera_info)

    def key(self) -> dict[str, Any]:
        """What of the camera decides its video (not its model's description)."""
        return {"name": self.name, "size": self.size, "width": self.width, "height": self.height}


def camera_info(cam: Any, width: int, height: int) -> dict[str, Any]:
    """The ``camera.*`` keys of a video feature's ``info``: what the frames are and how pixels map to rays.

    ``camera.model`` (``dual_fisheye``, ``equirectangular``, ``equidistant``, ``pinhole``, or ``unknown``),
    ``camera.frame_id`` (REP-103 axes for dual fisheye and equirectangular, optical axes for the others),
    ``camera.recorded_size`` [W, H]; for dual fisheye ``camera.lenses`` and ``camera.occlusions`` (fractions of
    the image: they hold at the exported size as at the recorded one); for intrinsics cameras
    ``camera.intrinsics`` {fx, fy, cx, cy} in pixels of the exported video, and ``camera.fov_deg``.
    ``huron_data.cameras.model_from_params({"model": ..., "width": W, "height": H, **lenses or intrinsics})``
    rebuilds the model.
    """
    out: dict[str, Any] = {
        "camera.model": cam.model,
        "camera.frame_id": cam.frame_id,
        "camera.recorded_size": [int(cam.width), int(cam.height)],
    }
    if cam.lenses is not None:
        out["camera.lenses"] = [dict(x) for x in cam.lenses]
        out["camera.occlusions"] = [dict(x) for x in cam.occlusions or []]
    if cam.fx is not None and cam.cx is not None and cam.cy is not None and cam.width and cam.height:
        sx, sy = width / cam.width, height / cam.height
        fy = cam.fy if cam.fy is not None else cam.fx
        out["camera.intrinsics"] = {"fx": cam.fx * sx, "fy": fy * sy, "cx": cam.cx * sx, "cy": cam.cy * sy}
    if cam.fov_deg is not None:
        out["camera.fov_deg"] = cam.fov_deg
    if cam.mount_height_m is not None:
        out["camera.mount_height_m"] = cam.mount_height_m
    return out


def _declaration(cam: Any) -> dict[str, Any]:
    """A camera's model declaration without where its files are (and its size where the model has none)."""
    drop = {"topic", "file", "small_size"}
    if cam.model in ("dual_fisheye", "equirectangular"):
        drop |= {"width", "height"}
    return {k: v for k, v in cam.to_json().items() if k not in drop}


def plan_cameras(ds: Dataset, episodes: list[str], cameras: list[str], warnings: list[str]) -> list[CameraPlan]:
    """Per camera the image size exported (the training-size copy when every episode has one of one size, else
    the recorded frames) and its model (the first episode's; a warning where the episodes declare it
    differently)."""
    plans = []
    for cam in cameras:
        smalls = {tuple(ds.episode_meta(e).cameras[cam].small_size or ()) for e in episodes}
        meta = ds.episode_meta(episodes[0]).cameras[cam]
        if len(smalls) == 1 and () not in smalls:
            w, h = next(iter(smalls))
            plan = CameraPlan(cam, "small", int(w), int(h))
        else:
            first = ds.image(episodes[0], cam, 0, decode=True)
            plan = CameraPlan(cam, "full", int(first.shape[1] or meta.width), int(first.shape[0] or meta.height))
        plan.info = camera_info(meta, plan.width, plan.height)
        declared = {json.dumps(_declaration(ds.episode_meta(e).cameras[cam]), sort_keys=True) for e in episodes}
        if len(declared) > 1:
            warnings.append(
                f"camera {cam!r} is declared differently across the episodes ({len(declared)} models); "
                f"meta/info.json records the first episode's ({meta.model})"
            )
        plans.append(plan)
    return plans


def scan_beams(ds: Dataset, episodes: list[str], warnings: list[str]) -> int | None:
    """The beams of ``observation.scan``: None (and a warning) unless every episode has a scan of one beam count."""
    beams = set()
    for eid in episodes:
        n_scan = ds.episode_meta(eid).counts.rows("scan")
        beams.add(len(ds.table("scan", eid).slice(0, 1)["ranges"][0]) if n_scan else None)
    if len(beams) > 1:
        warnings.append("observation.scan left out: not every episode has a scan with the same number of beams")
    return next(iter(beams)) if len(beams) == 1 else None


def _interp(t: np.ndarray, ts: np.ndarray, values: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    if ok.sum() < 1:
        return np.full(len(t), np.nan)
    return np.interp(t, ts[ok], values[ok], left=np.nan, right=np.nan)


def _nearest(grid: np.ndarray, ts: np.ndarray) -> np.ndarray:
    i = np.clip(np.searchsorted(ts, grid), 1, len(ts) - 1) if len(ts) > 1 else np.zeros(len(grid), dtype=np.int64)
    if len(ts) > 1:
        i = np.where(np.abs(ts[i - 1] - grid) <= np.abs(ts[i] - grid), i - 1, i)
    return i.astype(np.int64)


def _column(table: pa.Table, name: str) -> np.ndarray:
    return np.asarray(table[name].to_numpy(zero_copy_only=False), dtype=np.float64)


def default_fps(ds: Dataset, episodes: list[str], camera: str) -> int:
    """The first episode's frame rate: the rate its times were derived at, else its median frame interval's."""
    meta = ds.episode_meta(episodes[0])
    if meta.times_derived_hz:
        return max(1, int(round(meta.times_derived_hz)))
    t = np.asarray(ds.frames(episodes[0], camera)["t_ns"].to_numpy(), dtype=np.int64)
    if len(t) < 2:
        return 1
    return max(1, int(round(1e9 / float(np.median(np.diff(t))))))


def plan_episode(ds: Dataset, eid: str, cameras: list[str], fps: int, scan_beams: int | None) -> dict[str, Any] | str:
    """The grid and sources of one episode (``t_ns``, ``frame_of``, ``state``, ``scan_rows``, ``task``), or why it
    is skipped."""
    meta = ds.episode_meta(eid)
    missing = [c for c in cameras if c not in meta.cameras]
    if missing:
        return f"no camera {', '.join(missing)} (it has: {', '.join(meta.cameras) or 'none'})"
    frames = {c: ds.frames(eid, c) for c in cameras}
    if any(f.num_rows == 0 for f in frames.values()):
        return "a camera has no frames"
    first = frames[cameras[0]]
    ts = np.asarray(first["t_ns"].to_numpy(), dtype=np.int64)
    x, y, yaw = (_column(first, k) for k in ("x", "y", "yaw"))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    if not ok.any():
        return "no frame has a pose (the episode has no odometry)"
    start = max(int(ts[ok][0]), *(int(f["t_ns"][0].as_py()) for f in frames.values()))
    stop = min(int(ts[ok][-1]), *(int(f["t_ns"][-1].as_py()) for f in frames.values()))
    period = 1e9 / fps
    n = int(np.floor((stop - start) / period + 1e-6)) + 1 if stop >= start else 0
    if n < 1:
        return "its cameras and odometry do not overlap in time"
    grid = start + np.round(np.arange(n) * period).astype(np.int64)
    state = np.stack(
        [
            _interp(grid, ts, x),
            _interp(grid, ts, y),
            _interp(grid, ts, np.unwrap(np.where(ok, yaw, 0.0))),
            _interp(grid, ts, _column(first, "v")),
            _interp(grid, ts, _column(first, "omega")),
        ],
        axis=1,
    )
    state[:, 2] = (state[:, 2] + np.pi) % (2 * np.pi) - np.pi
    state[~np.isfinite(state)] = 0.0  # v / omega at the ends of odometry
    frame_of = {c: _nearest(grid, np.asarray(f["t_ns"].to_numpy(), dtype=np.int64)) for c, f in frames.items()}
    scan_rows = None
    if scan_beams is not None:
        scan_t = np.asarray(ds.table("scan", eid, columns=["t_ns"])["t_ns"].to_numpy(), dtype=np.int64)
        scan_rows = _nearest(grid, scan_t)
    return {"t_ns": grid, "frame_of": frame_of, "state": state, "scan_rows": scan_rows, "task": meta.labels.get("task")}


__all__ = [
    "CameraPlan",
    "EpisodePlan",
    "camera_info",
    "default_fps",
    "plan_cameras",
    "plan_episode",
    "scan_beams",
]
