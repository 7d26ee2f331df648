"""One episode of a LeRobot export, the piece a rerun reuses: ``OUT/.cache/<episode>/`` holds its videos (one MP4
per camera, as they go into the chunked video files), its rows (``data.parquet``: the columns that are its own,
``observation.state``, ``action``, ``observation.scan``, ``timestamp``, ``frame_index``), the moments of its
images (``images.npz``) and ``done.json`` (the keys it was made with). Written under ``OUT/.staging``, made
durable and moved into place in one step; what depends on the other episodes (the global indices, the
statistics' histogram ranges, the chunking) is added when the export is assembled.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import HuronError
from huron_data.exports.lerobot.moments import Moments, save_moments
from huron_data.exports.lerobot.options import CODECS
from huron_data.exports.lerobot.plan import CameraPlan, EpisodePlan
from huron_data.exports.target import CACHE_DIR
from huron_data.format.io import caused_by_disk_full, disk_full_error, fsync_dir, fsync_tree, remove_tree, replace_dir
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import ASIDE, staged_name

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset

DATA = "data.parquet"
IMAGE_MOMENTS = "images.npz"
DONE = "done.json"


def piece_dir(out: Path | str, episode_id: str) -> Path:
    """Where an episode's piece lies in the export."""
    return Path(out) / CACHE_DIR / episode_id


def write_episode(
    out: str,
    root: str,
    plan: EpisodePlan,
    cameras: list[CameraPlan],
    fps: int,
    codec: str,
    gop: int,
    crf: int,
    keys: dict[str, str],
) -> dict[str, Any]:
    """Encode one episode's videos and write its rows into its piece (a task of the runner); returns its steps.

    ``keys`` (its source and options keys) go into ``done.json``. A full disk is one
    :class:`~huron_data.errors.DiskFullError` naming the episode; nothing of the piece stays."""
    final = piece_dir(out, plan.episode_id)
    staging = Path(out) / STAGING_DIR
    work = staging / staged_name(plan.episode_id, str(os.getpid()))
    try:
        work.mkdir(parents=True)
        _write_videos(root, work, plan, cameras, fps, codec, gop, crf)
        pq.write_table(episode_rows(root, plan, fps), work / DATA)
        (work / DONE).write_text(json.dumps({**keys, "steps": plan.length}))
        fsync_tree(work)  # durable before it is committed
        final.parent.mkdir(exist_ok=True)
        replace_dir(work, final, staging / staged_name(plan.episode_id, ASIDE))
        fsync_dir(final.parent)
    except BaseException as err:
        written = _tree_bytes(work)
        remove_tree(work)
        if isinstance(err, Exception) and caused_by_disk_full(err):
            needed = max(written, _episode_bytes(root, plan, cameras))
            raise disk_full_error(out, needed, what=f"episode {plan.episode_id!r} of the lerobot export") from err
        raise
    return {"steps": plan.length}


def read_done(path: Path) -> dict[str, Any] | None:
    """An episode piece's ``done.json`` (None when it is not there or not readable)."""
    try:
        doc = json.loads((path / DONE).read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _write_videos(
    root: str, work: Path, plan: EpisodePlan, cameras: list[CameraPlan], fps: int, codec: str, gop: int, crf: int
) -> None:
    """One MP4 per camera, and the moments of the images (every fourth pixel) in ``images.npz``."""
    from huron_data.format.reader import Dataset

    ds = Dataset(root)
    moments: dict[str, Moments] = {}
    for cam in cameras:
        images = Moments(3, np.zeros(3), np.ones(3), bins=256)
        frames = _frames(ds, plan, cam, images)
        encode_video(work / f"{cam.name}.mp4", frames, fps, codec, gop, crf, cam.width, cam.height)
        moments[f"observation.images.{cam.name}"] = images
    save_moments(work / IMAGE_MOMENTS, moments)


def _frames(ds: Dataset, plan: EpisodePlan, cam: CameraPlan, images: Moments) -> Iterator[np.ndarray]:
    """The episode's frames of ``cam`` at its export size (RGB), each added to ``images`` as it goes."""
    import cv2

    for i in plan.frame_of[cam.name]:
        rgb = ds.image(plan.episode_id, cam.name, int(i), size=cam.size, decode=True)
        if rgb.shape[1] != cam.width or rgb.shape[0] != cam.height:
            rgb = cv2.resize(rgb, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
        images.update(rgb[::4, ::4].reshape(-1, 3) / 255.0)
        yield rgb


def encode_video(
    path: Path, frames: Iterator[np.ndarray], fps: int, codec: str, gop: int, crf: int, width: int, height: int
) -> int:
    """Encode RGB ``frames`` into an MP4 at ``fps`` (H.264 or AV1, a keyframe every ``gop``, no B-frames);
    returns the frames written."""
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


def episode_rows(root: str, plan: EpisodePlan, fps: int) -> pa.Table:
    """The columns of the episode's rows that are its own: state, action, the scan (beams outside the scanner's
    range as 0) when planned, timestamp and frame index."""
    n = plan.length
    state = plan.state.astype(np.float32)
    action = state[:, 3:5]
    columns: dict[str, Any] = {
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(state.ravel(), pa.float32()), 5),
        "action": pa.FixedSizeListArray.from_arrays(pa.array(action.ravel(), pa.float32()), 2),
    }
    if plan.scan_rows is not None:
        from huron_data.format.reader import Dataset

        scan = Dataset(root).table("scan", plan.episode_id)
        rows = plan.scan_rows
        ranges = np.stack(scan["ranges"].to_numpy(zero_copy_only=False)).astype(np.float32)[rows]
        rmin = np.asarray(scan["range_min"].to_numpy(), dtype=np.float32)[rows][:, None]
        rmax = np.asarray(scan["range_max"].to_numpy(), dtype=np.float32)[rows][:, None]
        ranges = np.where(np.isfinite(ranges) & (ranges >= rmin) & (ranges <= rmax), ranges, 0.0).astype(np.float32)
        columns["observation.scan"] = pa.FixedSizeListArray.from_arrays(
            pa.array(ranges.ravel(), pa.float32()), ranges.shape[1]
        )
    frame_index = np.arange(n, dtype=np.int64)
    columns["timestamp"] = pa.array((frame_index / fps).astype(np.float32))
    columns["frame_index"] = pa.array(frame_index)
    return pa.table(columns)


def _tree_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.is_dir() else 0


def _episode_bytes(root: str, plan: EpisodePlan, cameras: list[CameraPlan]) -> int:
    """About what one episode's piece needs: its videos (as much as the stored images they are made of), its rows
    and the moments of its images."""
    from huron_data.format.reader import Dataset

    rows = plan.length * (5 + 2) * 4 + 3 * 256 * len(cameras) * 8
    try:
        ds = Dataset(root)
        if plan.scan_rows is not None:
            rows += plan.length * len(ds.table("scan", plan.episode_id).slice(0, 1)["ranges"][0]) * 4
        sizes = {c.name: np.asarray(ds.frames(plan.episode_id, c.name)["length"].to_numpy()) for c in cameras}
        return rows + int(sum(int(sizes[c.name][plan.frame_of[c.name]].sum()) for c in cameras))
    except (HuronError, OSError, KeyError, IndexError, ValueError, pa.ArrowException):  # an estimate for a
        # message about the disk being full: it must not become a second error
        return rows


__all__ = ["DATA", "DONE", "IMAGE_MOMENTS", "encode_video", "episode_rows", "piece_dir", "read_done", "write_episode"]
