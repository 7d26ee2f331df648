"""The ``export_lerobot`` stage: a converted dataset as a LeRobot v3.0 dataset (what LeRobot's loader reads).

::

    OUT/
      meta/info.json                          codebase_version v3.0, fps, features (dtype, shape, names), chunking
      meta/stats.json                         per feature: min, max, mean, std, count, q01 q10 q50 q90 q99
      meta/tasks.parquet                      task text -> task_index
      meta/episodes/chunk-000/file-000.parquet  per episode: length, tasks, data rows, video file and time span
      data/chunk-000/file-000.parquet         one row per step (files roll over at 100 MB)
      videos/<key>/chunk-000/file-000.mp4     per camera, the episodes one after another (files roll over at 200 MB)
      README.md                               the dataset card
      huron_export.json                       what huron-data exported, from where, with which options

Each episode is resampled onto a regular grid at ``fps`` (LeRobot frames are ``frame_index / fps`` apart):
a step takes, per camera, the frame nearest in time (the training-size copy when the dataset has one) and
the pose, ``v`` and ``omega`` interpolated at the step's time. Features:

``observation.images.<camera>``  video (H.264 or AV1, a keyframe every ``gop`` frames) of the frames as recorded:
                                 a dual-fisheye camera (the HuRoN RICOH THETA S) gives its raw two-lens image, an
                                 equirectangular one its panorama; the camera model is in the feature's ``info``
                                 (``camera.model``, ``camera.lenses``, ...: :func:`camera_info`)
``observation.state``            [x, y, yaw, v, omega]: odometry pose in the odom frame and derived velocities
``action``                       [v, omega]: the velocities the SACSoN policy predicts, derived from odometry
                                 (central differences of the poses, as the frames table holds them)
``observation.scan``             the nearest LiDAR scan (beams outside [range_min, range_max] as 0), when every
                                 exported episode has one with the same number of beams

One task per episode encodes its videos and writes its rows under ``OUT/.staging`` (a rerun skips the
episodes already staged with the same plan); the assembly then concatenates them into the chunked files,
with the statistics merged from per-episode moments and histograms (streaming: no episode is held twice).

Commits (:func:`~huron_data.format.io.commit_rename`, each one atomic rename): the marker ``incomplete``; each
staged episode directory, renamed into ``.staging/episodes``; ``meta/``, ``data/``, ``videos/`` (each swapped with
its older version in one step: :func:`~huron_data.format.io.replace_dir`) and ``README.md``; last the marker
``complete``. So a kill leaves the earlier export (its marker ``complete``), or a marker that says
``incomplete`` (over old and new parts, each part whole), or the new export; the rerun, under the writer lock,
removes what the killed run left (temporary files, unfinished staging) and completes. A full disk is one
:class:`~huron_data.errors.DiskFullError` line.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data import __version__
from huron_data.errors import HuronError, ProcessingError, UsageError
from huron_data.format.io import (
    caused_by_disk_full,
    commit_rename,
    disk_full_as_error,
    disk_full_error,
    fsync_dir,
    fsync_tree,
    is_leftover_temp,
    json_text,
    remove_leftover_temps,
    remove_tree,
    replace_dir,
    write_json_atomic,
)
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import ASIDE, LOCK_FILE, WRITER_LOCK_FILE, staged_name, writer_lock
from huron_data.format.versions import EXPORT
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, StageOptions, StageReport, how

MARKER = "huron_export.json"
CODEBASE_VERSION = "v3.0"
CODECS = {"h264": "libx264", "av1": "libsvtav1"}
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
BINS = 2048
STATE_NAMES = ["x", "y", "yaw", "v", "omega"]
ACTION_NAMES = ["v", "omega"]
DEFAULT_TASK = "navigate"
PARTS = ("meta", "data", "videos")  # the directories of a LeRobot dataset, each replaced as a whole
CARD = "README.md"
EPISODES_STAGING = "episodes"  # .staging/episodes/<index>: the finished per-episode work a rerun reuses
ASSEMBLED = "assembled"  # .staging/assembled: the chunked files, built before they replace the parts


@dataclass(frozen=True)
class LeRobotExportOptions(StageOptions):
    """What to export and where: ``out`` (new, empty, or an earlier lerobot export), the ``cameras`` (default:
    every camera of the dataset), at ``fps`` (default: the first camera's median frame rate, rounded), with
    ``codec`` (h264 | av1), a keyframe every ``gop`` frames, quality ``crf``; ``episodes`` (default: all);
    ``task`` is the task text of episodes without a ``task`` label."""

    out: Path
    cameras: tuple[str, ...] | None = None
    fps: int | None = None
    codec: str = "h264"
    gop: int = 10
    crf: int = 23
    episodes: tuple[str, ...] | None = None
    task: str = DEFAULT_TASK
    workers: int = how(1)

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
        if self.codec not in CODECS:
            self.fail("codec", f"must be one of {', '.join(CODECS)}, not {self.codec!r}")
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


@dataclass
class LeRobotExportReport(StageReport):
    """What an export wrote: per dataset episode ``done`` (``value``: steps) or ``skipped`` (why)."""

    stage: ClassVar[str] = "export_lerobot"

    out: Path = field(default_factory=Path)
    fps: int = 0
    cameras: list[str] = field(default_factory=list)
    features: list[str] = field(default_factory=list)
    frames: int = 0
    reused: int = 0  # episodes staged by an earlier, interrupted run
    seconds: float = 0.0


# --------------------------------------------------------------------------- the plan


@dataclass
class EpisodePlan:
    """One exported episode: the grid, where each step's images come from, and its rows."""

    index: int
    episode_id: str
    task_index: int
    start_index: int  # global index of its first step
    t_ns: np.ndarray  # grid times
    frame_of: dict[str, np.ndarray]  # camera -> frame index per step
    state: np.ndarray  # [steps, 5]
    scan_rows: np.ndarray | None  # row of the scan table per step
    key: str = ""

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


def _default_fps(ds: Any, episodes: list[str], camera: str) -> int:
    meta = ds.episode_meta(episodes[0])
    if meta.times_derived_hz:
        return max(1, int(round(meta.times_derived_hz)))
    t = np.asarray(ds.frames(episodes[0], camera)["t_ns"].to_numpy(), dtype=np.int64)
    if len(t) < 2:
        return 1
    return max(1, int(round(1e9 / float(np.median(np.diff(t))))))


def plan_episode(ds: Any, eid: str, cameras: list[str], fps: int, scan_beams: int | None) -> dict[str, Any] | str:
    """The grid and sources of one episode, or why it is skipped."""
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


# --------------------------------------------------------------------------- per-episode work


class _Moments:
    """Streaming min / max / mean / std and histogram quantiles of a [n, d] feature (merged across episodes)."""

    def __init__(self, dims: int, lo: np.ndarray, hi: np.ndarray, bins: int = BINS) -> None:
        self.count = 0
        self.sum = np.zeros(dims)
        self.sumsq = np.zeros(dims)
        self.min = np.full(dims, np.inf)
        self.max = np.full(dims, -np.inf)
        self.lo, self.hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        self.hist = np.zeros((dims, bins), dtype=np.int64)

    def update(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
        self.count += len(v)
        self.sum += v.sum(0)
        self.sumsq += (v * v).sum(0)
        self.min = np.minimum(self.min, v.min(0))
        self.max = np.maximum(self.max, v.max(0))
        bins = self.hist.shape[1]
        width = np.where(self.hi > self.lo, self.hi - self.lo, 1.0)
        idx = np.clip(((v - self.lo) / width * bins).astype(np.int64), 0, bins - 1)
        for d in range(v.shape[1]):
            self.hist[d] += np.bincount(idx[:, d], minlength=bins)

    def merge(self, other: _Moments) -> None:
        self.count += other.count
        self.sum += other.sum
        self.sumsq += other.sumsq
        self.min = np.minimum(self.min, other.min)
        self.max = np.maximum(self.max, other.max)
        self.hist += other.hist

    def stats(self, shape: tuple[int, ...] = ()) -> dict[str, Any]:
        n = max(self.count, 1)
        mean = self.sum / n
        std = np.sqrt(np.maximum(self.sumsq / n - mean * mean, 0.0))
        out = {"min": self.min, "max": self.max, "mean": mean, "std": std}
        bins = self.hist.shape[1]
        cum = np.cumsum(self.hist, axis=1)
        for q in QUANTILES:
            values = []
            for d in range(self.hist.shape[0]):
                k = int(np.searchsorted(cum[d], q * cum[d, -1], side="left"))
                values.append(self.lo[d] + (self.hi[d] - self.lo[d]) * (min(k, bins - 1) + 0.5) / bins)
            out[f"q{int(round(q * 100)):02d}"] = np.clip(np.asarray(values), self.min, self.max)
        shaped = {k: np.asarray(v).reshape(shape or v.shape).tolist() for k, v in out.items()}
        shaped["count"] = [int(self.count)]
        return shaped


def _encode_video(path: Path, frames: Any, fps: int, codec: str, gop: int, crf: int, width: int, height: int) -> int:
    import av

    with av.open(str(path), "w", format="mp4") as container:
        stream = container.add_stream(CODECS[codec], rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.time_base = Fraction(1, fps)
        stream.gop_size = gop
        if codec == "h264":
            stream.options = {"crf": str(crf), "preset": "veryfast", "g": str(gop), "bf": "0"}
        else:
            stream.options = {"crf": str(crf), "g": str(gop), "preset": "10"}
        count = 0
        for k, rgb in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts = k
            for packet in stream.encode(frame):
                container.mux(packet)
            count += 1
        for packet in stream.encode():
            container.mux(packet)
    return count


def write_episode(
    root: str,
    out: str,
    plan: EpisodePlan,
    cameras: list[CameraPlan],
    fps: int,
    codec: str,
    gop: int,
    crf: int,
    lows: dict[str, list[float]],
    highs: dict[str, list[float]],
    scan_beams: int | None,
) -> dict[str, Any]:
    """Encode one episode's videos and write its rows under ``out/.staging/episodes``; returns its statistics."""
    staged = Path(out) / STAGING_DIR / EPISODES_STAGING / f"{plan.index:06d}"
    done = staged / "done.json"
    if done.is_file():
        previous = json.loads(done.read_text())
        if previous.get("key") == plan.key:
            return {**previous, "reused": True}
    remove_tree(staged)
    work = staged.parent / staged_name(staged.name, str(os.getpid()))
    try:
        work.mkdir(parents=True)
        result = _write_episode_files(root, work, plan, cameras, fps, codec, gop, crf, lows, highs, scan_beams)
        fsync_tree(work)
        commit_rename(work, staged)  # staged is not there: one atomic rename of the directory
        fsync_dir(staged.parent)
    except BaseException as err:
        written = _tree_bytes(work)
        remove_tree(work)
        if isinstance(err, Exception) and caused_by_disk_full(err):
            needed = max(written, _episode_bytes(root, plan, cameras, scan_beams))
            raise disk_full_error(out, needed, what=f"episode {plan.episode_id!r} of the lerobot export") from err
        raise
    return {**result, "reused": False}


def _tree_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.is_dir() else 0


def _episode_bytes(root: str, plan: EpisodePlan, cameras: list[CameraPlan], scan_beams: int | None) -> int:
    """About what one staged episode needs: its videos (as much as the stored images they are made of), its rows
    and its moments (the histograms)."""
    from huron_data.format.reader import Dataset

    dims = 5 + 2 + (scan_beams or 0)
    other = plan.length * dims * 4 + (dims * BINS + 3 * 256 * len(cameras)) * 8
    try:
        ds = Dataset(root)
        sizes = {c.name: np.asarray(ds.frames(plan.episode_id, c.name)["length"].to_numpy()) for c in cameras}
        return other + int(sum(int(sizes[c.name][plan.frame_of[c.name]].sum()) for c in cameras))
    except (HuronError, OSError, KeyError, IndexError, ValueError, pa.ArrowException):  # an estimate for a
        # message about the disk being full: it must not become a second error
        return other


def _write_episode_files(
    root: str,
    work: Path,
    plan: EpisodePlan,
    cameras: list[CameraPlan],
    fps: int,
    codec: str,
    gop: int,
    crf: int,
    lows: dict[str, list[float]],
    highs: dict[str, list[float]],
    scan_beams: int | None,
) -> dict[str, Any]:
    """The files of one staged episode, written into ``work``: the videos, the rows, the moments, ``done.json``."""
    import cv2

    from huron_data.format.reader import Dataset

    ds = Dataset(root)
    stats: dict[str, Any] = {}
    for cam in cameras:
        images = _Moments(3, np.zeros(3), np.ones(3), bins=256)

        def frames(cam: CameraPlan = cam, images: _Moments = images) -> Any:
            for i in plan.frame_of[cam.name]:
                rgb = ds.image(plan.episode_id, cam.name, int(i), size=cam.size, decode=True)
                if rgb.shape[1] != cam.width or rgb.shape[0] != cam.height:
                    rgb = cv2.resize(rgb, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
                images.update(rgb[::4, ::4].reshape(-1, 3) / 255.0)
                yield rgb

        _encode_video(work / f"{cam.name}.mp4", frames(), fps, codec, gop, crf, cam.width, cam.height)
        stats[f"observation.images.{cam.name}"] = images
    n = plan.length
    state = plan.state.astype(np.float32)
    action = state[:, 3:5]
    columns: dict[str, Any] = {
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(state.ravel(), pa.float32()), 5),
        "action": pa.FixedSizeListArray.from_arrays(pa.array(action.ravel(), pa.float32()), 2),
    }
    for name, values in (("observation.state", state), ("action", action)):
        m = _Moments(values.shape[1], np.asarray(lows[name]), np.asarray(highs[name]))
        m.update(values)
        stats[name] = m
    if scan_beams is not None and plan.scan_rows is not None:
        scan = ds.table("scan", plan.episode_id)
        ranges = np.stack(scan["ranges"].to_numpy(zero_copy_only=False)).astype(np.float32)[plan.scan_rows]
        rmin = np.asarray(scan["range_min"].to_numpy(), dtype=np.float32)[plan.scan_rows][:, None]
        rmax = np.asarray(scan["range_max"].to_numpy(), dtype=np.float32)[plan.scan_rows][:, None]
        ranges = np.where(np.isfinite(ranges) & (ranges >= rmin) & (ranges <= rmax), ranges, 0.0).astype(np.float32)
        columns["observation.scan"] = pa.FixedSizeListArray.from_arrays(
            pa.array(ranges.ravel(), pa.float32()), scan_beams
        )
        m = _Moments(scan_beams, np.asarray(lows["observation.scan"]), np.asarray(highs["observation.scan"]))
        m.update(ranges)
        stats["observation.scan"] = m
    frame_index = np.arange(n, dtype=np.int64)
    columns.update(
        {
            "timestamp": pa.array((frame_index / fps).astype(np.float32)),
            "frame_index": pa.array(frame_index),
            "episode_index": pa.array(np.full(n, plan.index, dtype=np.int64)),
            "index": pa.array(plan.start_index + frame_index),
            "task_index": pa.array(np.full(n, plan.task_index, dtype=np.int64)),
        }
    )
    pq.write_table(pa.table(columns), work / "data.parquet")
    np.savez(work / "stats.npz", **{f"{k}|{a}": getattr(m, a) for k, m in stats.items() for a in _STAT_FIELDS})
    result = {"key": plan.key, "steps": n}
    (work / "done.json").write_text(json.dumps(result))
    return result


_STAT_FIELDS = ("count", "sum", "sumsq", "min", "max", "lo", "hi", "hist")


def _load_moments(path: Path) -> dict[str, _Moments]:
    out: dict[str, _Moments] = {}
    with np.load(path) as z:
        keys = sorted({k.split("|")[0] for k in z.files})
        for key in keys:
            m = _Moments(1, np.zeros(1), np.ones(1))
            for a in _STAT_FIELDS:
                value = z[f"{key}|{a}"]
                setattr(m, a, int(value) if a == "count" else value)
            out[key] = m
    return out


# --------------------------------------------------------------------------- assembly


def _remux(sources: list[Path], target: Path) -> list[float]:
    """Concatenate videos of the same encoding into ``target`` without re-encoding; the start time of each."""
    import av

    starts = []
    offset = 0.0
    with av.open(str(target), "w", format="mp4") as out:
        ostream = None
        for src in sources:
            starts.append(offset)
            with av.open(str(src)) as inp:
                istream = inp.streams.video[0]
                if ostream is None:
                    ctx = istream.codec_context
                    try:
                        ostream = out.add_stream_from_template(istream)
                    except av.codec.codec.UnknownCodecError:  # AV1 decodes as libdav1d: describe the stream
                        ostream = out.add_stream(CODECS["av1"], rate=istream.average_rate)
                        ostream.width, ostream.height, ostream.pix_fmt = ctx.width, ctx.height, ctx.pix_fmt
                        ostream.time_base = istream.time_base
                        ostream.codec_context.extradata = ctx.extradata
                tb = istream.time_base
                shift = int(round(offset / float(tb)))
                last = 0.0
                for packet in inp.demux(istream):
                    if packet.dts is None:
                        continue
                    packet.pts = (packet.pts or 0) + shift
                    packet.dts += shift
                    end = float((packet.pts + (packet.duration or 0)) * tb)
                    last = max(last, end)
                    packet.stream = ostream
                    out.mux(packet)
                frames = istream.frames or 0
                rate = float(istream.average_rate or istream.base_rate or 1)
                offset = max(last, offset + frames / rate)
    return starts


def _tasks_table(tasks: list[str]) -> pa.Table:
    """meta/tasks.parquet as pandas writes a frame indexed by the task text (what LeRobot reads)."""
    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "__index_level_0__": pa.array(tasks, pa.large_string())}
    )
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def _check_output(out: Path) -> dict[str, Any] | None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory; choose a new or empty directory")
    if not out.is_dir():
        return None
    # what a killed export leaves beside the marker is ours too: the locks, staging, temporary files
    ours = (LOCK_FILE, WRITER_LOCK_FILE, STAGING_DIR)
    entries = sorted(p.name for p in out.iterdir() if p.name not in ours and not is_leftover_temp(p.name))
    if not entries:
        return None
    marker = out / MARKER
    if marker.is_file():
        try:
            previous = json.loads(marker.read_text())
        except (OSError, ValueError) as err:
            raise UsageError(f"output {out}: {MARKER} is unreadable ({err}); remove {out} or choose another") from err
        if isinstance(previous, dict) and previous.get("format") == EXPORT.name:
            EXPORT.check(previous, marker)
            if previous.get("export_format") != "lerobot":
                raise UsageError(
                    f"output {out} holds a {previous.get('export_format')!r} export, not lerobot; "
                    "choose another directory"
                )
            return previous
    shown = ", ".join(entries[:5]) + (" ..." if len(entries) > 5 else "")
    raise UsageError(
        f"output {out} is not empty and not a huron-data export (no {MARKER}; holds {shown}); "
        "choose a new or empty directory"
    )


def run_export_lerobot(
    dataset: Any, options: LeRobotExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> LeRobotExportReport:
    """Export ``dataset`` (a path or a :class:`~huron_data.Dataset`) as a LeRobot v3.0 dataset at ``options.out``."""
    from huron_data.format.reader import Dataset

    started = time.perf_counter()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    root, out = Path(ds.root), options.out
    if not ds.episode_ids:
        raise UsageError(f"dataset {root} has no complete episode; run `huron-data convert` first")
    if out.resolve() == root.resolve() or root.resolve() in out.resolve().parents:
        raise UsageError(f"output {out} lies inside the dataset {root}; choose a directory outside it")
    episodes = list(options.episodes or ds.episode_ids)
    unknown = sorted(set(episodes) - set(ds.episode_ids))
    if unknown:
        raise UsageError(f"episodes {', '.join(unknown)} are not complete episodes of {root}; set the episodes option")
    cams = list(options.cameras or ds.cameras())
    if not cams:
        raise UsageError(f"dataset {root} has no camera; LeRobot datasets need at least one (set the cameras option)")
    unknown = sorted(set(cams) - set(ds.cameras()))
    if unknown:
        raise UsageError(f"dataset {root} has no camera {', '.join(unknown)}; it has {', '.join(ds.cameras())}")
    fps = options.fps or _default_fps(ds, episodes, cams[0])
    report = LeRobotExportReport(dataset=root, out=out, fps=fps, cameras=cams)

    beams = set()
    for eid in episodes:
        n_scan = ds.episode_meta(eid).counts.rows("scan")
        beams.add(len(ds.table("scan", eid).slice(0, 1)["ranges"][0]) if n_scan else None)
    scan_beams = next(iter(beams)) if len(beams) == 1 else None
    if len(beams) > 1:
        report.warnings.append("observation.scan left out: not every episode has a scan with the same number of beams")

    raw_plans: list[tuple[str, dict[str, Any]]] = []
    for eid in episodes:
        planned = plan_episode(ds, eid, cams, fps, scan_beams)
        if isinstance(planned, str):
            report.results.append(EpisodeResult(eid, "skipped", planned))
        else:
            raw_plans.append((eid, planned))
    if not raw_plans:
        raise ProcessingError(f"dataset {root}: no episode can be exported with cameras {', '.join(cams)}")
    camera_plans = []
    for cam in cams:
        smalls = {tuple(ds.episode_meta(e).cameras[cam].small_size or ()) for e, _ in raw_plans}
        meta = ds.episode_meta(raw_plans[0][0]).cameras[cam]
        if len(smalls) == 1 and () not in smalls:
            w, h = next(iter(smalls))
            cam_plan = CameraPlan(cam, "small", int(w), int(h))
        else:
            first = ds.image(raw_plans[0][0], cam, 0, decode=True)
            cam_plan = CameraPlan(cam, "full", int(first.shape[1] or meta.width), int(first.shape[0] or meta.height))
        cam_plan.info = camera_info(meta, cam_plan.width, cam_plan.height)
        declared = {json.dumps(_declaration(ds.episode_meta(e).cameras[cam]), sort_keys=True) for e, _ in raw_plans}
        if len(declared) > 1:
            report.warnings.append(
                f"camera {cam!r} is declared differently across the episodes ({len(declared)} models); "
                f"meta/info.json records the first episode's ({meta.model})"
            )
        camera_plans.append(cam_plan)
    tasks = sorted({p["task"] or options.task for _, p in raw_plans})
    plans: list[EpisodePlan] = []
    start = 0
    for i, (eid, p) in enumerate(raw_plans):
        plan = EpisodePlan(
            i, eid, tasks.index(p["task"] or options.task), start, p["t_ns"], p["frame_of"], p["state"], p["scan_rows"]
        )
        start += plan.length
        plans.append(plan)
    state_all = np.concatenate([p.state for p in plans])
    lows = {"observation.state": state_all.min(0).tolist(), "action": state_all[:, 3:5].min(0).tolist()}
    highs = {"observation.state": state_all.max(0).tolist(), "action": state_all[:, 3:5].max(0).tolist()}
    if scan_beams is not None:
        rmax = max(
            float(np.max(ds.table("scan", e, columns=["range_max"])["range_max"].to_numpy())) for e, _ in raw_plans
        )
        lows["observation.scan"], highs["observation.scan"] = [0.0] * scan_beams, [rmax] * scan_beams
    signature = json.dumps(
        {
            "fps": fps,
            "codec": options.codec,
            "gop": options.gop,
            "crf": options.crf,
            "cameras": [c.__dict__ for c in camera_plans],
            "lows": lows,
            "highs": highs,
            "scan": scan_beams,
            "tool": __version__,
        },
        sort_keys=True,
    )
    for plan in plans:
        digest = hashlib.sha256(signature.encode())
        digest.update(
            json.dumps(
                [plan.episode_id, plan.task_index, plan.start_index, ds.episode_meta(plan.episode_id).task_key]
            ).encode()
        )
        for arr in (plan.t_ns, plan.state, *plan.frame_of.values()):
            digest.update(np.ascontiguousarray(arr).tobytes())
        plan.key = digest.hexdigest()

    _check_output(out)
    with writer_lock(out, "export_lerobot", heal=False), disk_full_as_error(out, what="the lerobot export"):
        previous = _check_output(out)  # again, now that no other export can be writing it
        _remove_leftovers(out)
        marker: dict[str, Any] = {
            **EXPORT.stamp(),
            "export_format": "lerobot",
            "status": "incomplete",
            "tool": {"name": "huron-data", "version": __version__},
            "created_ns": time.time_ns(),
            "source": {"dataset": str(root.resolve()), "episodes": [p.episode_id for p in plans]},
            "options": {**options.to_json(), "out": str(out), "fps": fps},
        }
        if previous is not None:
            marker["previous"] = previous.get("created_ns")
        write_json_atomic(out / MARKER, marker)
        runner_tasks = [
            Task(
                f"{p.index:06d}",
                write_episode,
                (
                    str(root),
                    str(out),
                    p,
                    camera_plans,
                    fps,
                    options.codec,
                    options.gop,
                    options.crf,
                    lows,
                    highs,
                    scan_beams,
                ),
                weight=p.length,
            )
            for p in plans
        ]
        for outcome in run_tasks(
            runner_tasks,
            executor or make_executor("local", options.workers),
            desc="export lerobot",
            unit="step",
            progress=progress,
        ):
            if outcome.error is not None:
                raise outcome.error
            report.reused += int(bool(outcome.value.get("reused")))
        try:
            _assemble(out, plans, camera_plans, tasks, fps, scan_beams, options, report)
        except Exception as err:
            if isinstance(err, HuronError) or not caused_by_disk_full(err):
                raise
            remove_tree(out / STAGING_DIR / ASSEMBLED)  # the half-written assembly
            needed = _tree_bytes(out / STAGING_DIR / EPISODES_STAGING)  # the files are those of the episodes
            raise disk_full_error(out, needed, what="the assembled lerobot dataset") from err
        for plan in plans:
            report.results.append(
                EpisodeResult(plan.episode_id, "done", value={"steps": plan.length, "episode_index": plan.index})
            )
        report.frames = sum(p.length for p in plans)
        report.seconds = time.perf_counter() - started
        report.summary = {"episodes": len(plans), "frames": report.frames, "fps": fps, "tasks": len(tasks)}
        marker.update(status="complete", finished_ns=time.time_ns(), counts=report.summary, warnings=report.warnings)
        write_json_atomic(out / MARKER, marker)
        remove_tree(out / STAGING_DIR)
    return report


def _remove_leftovers(out: Path) -> None:
    """What a killed export left in ``out`` (the caller holds its writer lock, so no export is writing): temporary
    files of atomic writes, unfinished staging, an assembly, parts set aside; the finished staged episodes stay
    (a rerun reuses those of the same plan)."""
    remove_leftover_temps(out)
    staging = out / STAGING_DIR
    if not staging.is_dir():
        return
    for entry in staging.iterdir():
        if entry.name == EPISODES_STAGING and entry.is_dir():
            for episode in entry.iterdir():
                if not (episode.name.isdigit() and episode.is_dir() and (episode / "done.json").is_file()):
                    _remove(episode)
        else:
            _remove(entry)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        remove_tree(path)
    else:
        path.unlink(missing_ok=True)


def _assemble(
    out: Path,
    plans: list[EpisodePlan],
    cameras: list[CameraPlan],
    tasks: list[str],
    fps: int,
    scan_beams: int | None,
    options: LeRobotExportOptions,
    report: LeRobotExportReport,
) -> None:
    """The staged episodes into the chunked v3.0 files, written beside the old ones and then moved into place (the
    marker says ``incomplete`` meanwhile): each part in one atomic step, old or new."""
    staged = out / STAGING_DIR / EPISODES_STAGING
    build = out / STAGING_DIR / ASSEMBLED
    remove_tree(build)
    (build / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    rows: list[dict[str, Any]] = [
        {"episode_index": p.index, "tasks": [tasks[p.task_index]], "length": p.length} for p in plans
    ]

    def roll(paths: list[Path], limit_mb: int) -> list[list[int]]:
        groups: list[list[int]] = [[]]
        size = 0
        for i, path in enumerate(paths):
            s = path.stat().st_size
            if groups[-1] and size + s > limit_mb * 1e6:
                groups.append([])
                size = 0
            groups[-1].append(i)
            size += s
        return groups

    def location(file_number: int) -> tuple[int, int]:
        return divmod(file_number, CHUNKS_SIZE)

    data_files = [staged / f"{p.index:06d}" / "data.parquet" for p in plans]
    for number, group in enumerate(roll(data_files, DATA_FILE_MB)):
        chunk, file = location(number)
        target = build / "data" / f"chunk-{chunk:03d}" / f"file-{file:03d}.parquet"
        target.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables([pq.read_table(data_files[i]) for i in group]), target)
        for i in group:
            p = plans[i]
            rows[i].update(
                {
                    "data/chunk_index": chunk,
                    "data/file_index": file,
                    "dataset_from_index": p.start_index,
                    "dataset_to_index": p.start_index + p.length,
                }
            )
    for cam in cameras:
        key = f"observation.images.{cam.name}"
        videos = [staged / f"{p.index:06d}" / f"{cam.name}.mp4" for p in plans]
        for number, group in enumerate(roll(videos, VIDEO_FILE_MB)):
            chunk, file = location(number)
            target = build / "videos" / key / f"chunk-{chunk:03d}" / f"file-{file:03d}.mp4"
            target.parent.mkdir(parents=True, exist_ok=True)
            starts = _remux([videos[i] for i in group], target)
            for i, begin in zip(group, starts):
                rows[i].update(
                    {
                        f"videos/{key}/chunk_index": chunk,
                        f"videos/{key}/file_index": file,
                        f"videos/{key}/from_timestamp": float(begin),
                        f"videos/{key}/to_timestamp": float(begin + plans[i].length / fps),
                    }
                )
    for row in rows:
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
    pq.write_table(pa.Table.from_pylist(rows), build / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    pq.write_table(_tasks_table(tasks), build / "meta" / "tasks.parquet")

    merged: dict[str, _Moments] = {}
    for p in plans:
        for key, m in _load_moments(staged / f"{p.index:06d}" / "stats.npz").items():
            if key in merged:
                merged[key].merge(m)
            else:
                merged[key] = m
    stats: dict[str, Any] = {}
    features: dict[str, Any] = {}
    for cam in cameras:
        key = f"observation.images.{cam.name}"
        features[key] = {
            "dtype": "video",
            "shape": [cam.height, cam.width, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": cam.height,
                "video.width": cam.width,
                "video.codec": options.codec,
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": fps,
                "video.channels": 3,
                "has_audio": False,
                **cam.info,
            },
        }
        stats[key] = merged[key].stats((3, 1, 1))
    features["observation.state"] = {"dtype": "float32", "shape": [5], "names": STATE_NAMES}
    features["action"] = {"dtype": "float32", "shape": [2], "names": ACTION_NAMES}
    stats["observation.state"], stats["action"] = merged["observation.state"].stats(), merged["action"].stats()
    if scan_beams is not None:
        features["observation.scan"] = {"dtype": "float32", "shape": [scan_beams], "names": None}
        stats["observation.scan"] = merged["observation.scan"].stats()
    index_columns = {
        "timestamp": np.concatenate([np.arange(p.length) / fps for p in plans]).astype(np.float32),
        "frame_index": np.concatenate([np.arange(p.length) for p in plans]),
        "episode_index": np.concatenate([np.full(p.length, p.index) for p in plans]),
        "index": np.arange(sum(p.length for p in plans)),
        "task_index": np.concatenate([np.full(p.length, p.task_index) for p in plans]),
    }
    for name, values in index_columns.items():
        dtype = "float32" if name == "timestamp" else "int64"
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
        m = _Moments(1, np.array([values.min()], dtype=np.float64), np.array([values.max()], dtype=np.float64))
        m.update(values.reshape(-1, 1))
        stats[name] = m.stats()
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "huron",
        "total_episodes": len(plans),
        "total_frames": int(sum(p.length for p in plans)),
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB,
        "fps": fps,
        "splits": {"train": f"0:{len(plans)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    }
    (build / "meta" / "info.json").write_text(json_text(info))
    (build / "meta" / "stats.json").write_text(json_text(stats))
    (build / CARD).write_text(_card(info, report, options))
    report.features = list(features)
    fsync_tree(build)  # durable before any of it is committed
    for name in PARTS:
        # an older part is exchanged with the new one in one step and then removed (it lies in the build)
        replace_dir(build / name, out / name, out / STAGING_DIR / staged_name(name, ASIDE))
    commit_rename(build / CARD, out / CARD)
    fsync_dir(out)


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


def _card(info: dict[str, Any], report: LeRobotExportReport, options: LeRobotExportOptions) -> str:
    cameras = _camera_lines(info)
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

Exported by huron-data {__version__} from `{report.dataset}`: {info["total_episodes"]} episodes,
{info["total_frames"]} frames at {info["fps"]} fps, cameras {", ".join(report.cameras)} ({options.codec}).

Each episode was resampled onto a regular {info["fps"]} Hz grid: per step the nearest camera frame and the
odometry pose interpolated at the step's time (odom frame, REP-103: x forward, y left, yaw counter-clockwise).
`observation.state` is [x, y, yaw, v, omega]; `action` is [v, omega], the linear and angular velocity the
SACSoN policy predicts, derived from the odometry poses (central differences), as in the huron-data frames
table. `observation.scan` (when present) holds the nearest LiDAR scan; beams outside the scanner's range are 0.

{cameras}

| feature | dtype | shape | names |
|---|---|---|---|
{features}

Read it with LeRobot: `LeRobotDataset(repo_id, root=PATH)`.
"""


__all__ = ["LeRobotExportOptions", "LeRobotExportReport", "plan_episode", "run_export_lerobot", "write_episode"]
