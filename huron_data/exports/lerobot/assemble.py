"""Assembling a LeRobot export from its episodes' pieces: the chunked v3.0 files, written beside the old ones
under ``OUT/.staging/assembled`` and then moved into place, each part (``meta/``, ``data/``, ``videos/``) in one
atomic step, the card last.

What depends on all the exported episodes is made here, so that a piece depends on its episode only: the episode,
task and global indices; the histogram ranges of the statistics (each episode's moments over the export's range,
merged in episode order); the chunking (data files roll over at 100 MB, video files at 200 MB: sizes as the
episode's complete rows, and its video, have them). The videos are concatenated without re-encoding.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.exports.lerobot.card import card
from huron_data.exports.lerobot.episode import DATA, IMAGE_MOMENTS, piece_dir
from huron_data.exports.lerobot.moments import Moments, load_moments, merge_into
from huron_data.exports.lerobot.options import (
    ACTION_NAMES,
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    CODECS,
    DATA_FILE_MB,
    STATE_NAMES,
    VIDEO_FILE_MB,
)
from huron_data.exports.lerobot.plan import CameraPlan, EpisodePlan
from huron_data.format.io import commit_rename, fsync_dir, fsync_tree, json_text, remove_tree, replace_dir
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import ASIDE, staged_name

PARTS = ("meta", "data", "videos")  # the directories of a LeRobot dataset, each replaced as a whole
CARD = "README.md"
ASSEMBLED = "assembled"  # .staging/assembled: the chunked files, built before they replace the parts
ROW_BOUND = 48  # bytes a step's three index columns take at most in a data file, compressed or not
FILE_BOUND = 65536  # and the bytes of a file's footer and page headers at most


@dataclass
class Placed:
    """An exported episode in its place: its episode index, its task's index and its first global index."""

    plan: EpisodePlan
    index: int
    task_index: int
    start: int


def place(episodes: list[EpisodePlan], tasks: list[str]) -> list[Placed]:
    """The episodes numbered in export order, each after the steps of those before it."""
    placed, start = [], 0
    for i, plan in enumerate(episodes):
        placed.append(Placed(plan, i, tasks.index(plan.task), start))
        start += plan.length
    return placed


def assemble(
    out: Path,
    episodes: list[EpisodePlan],
    cameras: list[CameraPlan],
    fps: int,
    scan_beams: int | None,
    codec: str,
    dataset: Path,
) -> dict[str, Any]:
    """Build the LeRobot dataset of ``episodes`` (their pieces in ``out/.cache``) and move it into ``out``;
    returns ``meta/info.json``'s content."""
    build = out / STAGING_DIR / ASSEMBLED
    remove_tree(build)
    (build / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    tasks = sorted({p.task for p in episodes})
    placed = place(episodes, tasks)
    rows: list[dict[str, Any]] = [
        {"episode_index": p.index, "tasks": [p.plan.task], "length": p.plan.length} for p in placed
    ]
    merged: dict[str, Moments] = {}
    _write_data(out, build, placed, rows, merged, _ranges(episodes, scan_beams))
    for cam in cameras:
        _write_videos(out, build, placed, cam, fps, rows)
    for row in rows:
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
    pq.write_table(pa.Table.from_pylist(rows), build / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    pq.write_table(tasks_table(tasks), build / "meta" / "tasks.parquet")
    for p in placed:
        for key, m in load_moments(piece_dir(out, p.plan.episode_id) / IMAGE_MOMENTS).items():
            merge_into(merged, key, m)
    features, stats = _features(placed, cameras, fps, codec, scan_beams, merged)
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "huron",
        "total_episodes": len(placed),
        "total_frames": int(sum(p.plan.length for p in placed)),
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB,
        "fps": fps,
        "splits": {"train": f"0:{len(placed)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    }
    (build / "meta" / "info.json").write_text(json_text(info))
    (build / "meta" / "stats.json").write_text(json_text(stats))
    (build / CARD).write_text(card(info, dataset, [c.name for c in cameras], codec))
    _commit(out, build)
    return info


def _commit(out: Path, build: Path) -> None:
    """The built parts into ``out``: durable first, then each exchanged with its older version in one step (the
    older one, which then lies in the build, removed), the card last."""
    fsync_tree(build)
    for name in PARTS:
        replace_dir(build / name, out / name, out / STAGING_DIR / staged_name(name, ASIDE))
    commit_rename(build / CARD, out / CARD)
    fsync_dir(out)


def _roll(sizes: list[int], limit_mb: int) -> list[list[int]]:
    """Consecutive groups of items of ``sizes`` (bytes), a new group where the next would pass ``limit_mb``."""
    groups: list[list[int]] = [[]]
    size = 0
    for i, s in enumerate(sizes):
        if groups[-1] and size + s > limit_mb * 1e6:
            groups.append([])
            size = 0
        groups[-1].append(i)
        size += s
    return groups


def full_rows(out: Path, p: Placed) -> pa.Table:
    """An episode's rows as the data files hold them: its piece's columns, then its episode, global and task
    indices."""
    table = pq.read_table(piece_dir(out, p.plan.episode_id) / DATA)
    n = table.num_rows
    frame_index = np.arange(n, dtype=np.int64)
    table = table.append_column("episode_index", pa.array(np.full(n, p.index, dtype=np.int64)))
    table = table.append_column("index", pa.array(p.start + frame_index))
    return table.append_column("task_index", pa.array(np.full(n, p.task_index, dtype=np.int64)))


def _data_sizes(out: Path, placed: list[Placed]) -> list[int]:
    """The size of each episode's rows as a Parquet file of its own: what the data files roll over by. Exact where
    it matters: when the episodes could pass one file's limit (a bound from their pieces' sizes says whether)."""
    pieces = [(piece_dir(out, p.plan.episode_id) / DATA).stat().st_size for p in placed]
    bound = sum(s + ROW_BOUND * p.plan.length + FILE_BOUND for s, p in zip(pieces, placed))
    if bound <= DATA_FILE_MB * 1e6:
        return pieces  # one file, whatever the exact sizes
    sizes = []
    for p in placed:
        sink = pa.BufferOutputStream()
        pq.write_table(full_rows(out, p), sink)
        sizes.append(len(sink.getvalue()))
    return sizes


def _write_data(
    out: Path,
    build: Path,
    placed: list[Placed],
    rows: list[dict[str, Any]],
    merged: dict[str, Moments],
    ranges: tuple[dict[str, list[float]], dict[str, list[float]]],
) -> None:
    """``data/chunk-*/file-*.parquet``; each episode's place in them into ``rows`` and the moments of its state,
    action and scan into ``merged``."""
    lows, highs = ranges
    for number, group in enumerate(_roll(_data_sizes(out, placed), DATA_FILE_MB)):
        chunk, file = divmod(number, CHUNKS_SIZE)
        target = build / "data" / f"chunk-{chunk:03d}" / f"file-{file:03d}.parquet"
        target.parent.mkdir(parents=True, exist_ok=True)
        tables = [full_rows(out, placed[i]) for i in group]
        pq.write_table(pa.concat_tables(tables), target)
        for i, table in zip(group, tables):
            p = placed[i]
            rows[i].update(
                {
                    "data/chunk_index": chunk,
                    "data/file_index": file,
                    "dataset_from_index": p.start,
                    "dataset_to_index": p.start + p.plan.length,
                }
            )
            for key in lows:
                merge_into(merged, key, Moments.of(_matrix(table[key]), lows[key], highs[key]))


def _matrix(column: pa.ChunkedArray) -> np.ndarray:
    """A fixed-size-list column as a [rows, width] array."""
    values = column.combine_chunks()
    return np.asarray(values.flatten().to_numpy()).reshape(len(values), -1)


def _ranges(
    episodes: list[EpisodePlan], scan_beams: int | None
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """The range of the histograms of state, action and scan: their extremes over the exported episodes."""
    state_all = np.concatenate([p.state for p in episodes])
    lows = {"observation.state": state_all.min(0).tolist(), "action": state_all[:, 3:5].min(0).tolist()}
    highs = {"observation.state": state_all.max(0).tolist(), "action": state_all[:, 3:5].max(0).tolist()}
    if scan_beams is not None:
        rmax = max(p.range_max for p in episodes)
        lows["observation.scan"], highs["observation.scan"] = [0.0] * scan_beams, [rmax] * scan_beams
    return lows, highs


def _write_videos(
    out: Path, build: Path, placed: list[Placed], cam: CameraPlan, fps: int, rows: list[dict[str, Any]]
) -> None:
    """``videos/<key>/chunk-*/file-*.mp4`` of one camera; each episode's place in them into ``rows``."""
    key = f"observation.images.{cam.name}"
    videos = [piece_dir(out, p.plan.episode_id) / f"{cam.name}.mp4" for p in placed]
    for number, group in enumerate(_roll([v.stat().st_size for v in videos], VIDEO_FILE_MB)):
        chunk, file = divmod(number, CHUNKS_SIZE)
        target = build / "videos" / key / f"chunk-{chunk:03d}" / f"file-{file:03d}.mp4"
        target.parent.mkdir(parents=True, exist_ok=True)
        starts = remux([videos[i] for i in group], target)
        for i, begin in zip(group, starts):
            rows[i].update(
                {
                    f"videos/{key}/chunk_index": chunk,
                    f"videos/{key}/file_index": file,
                    f"videos/{key}/from_timestamp": float(begin),
                    f"videos/{key}/to_timestamp": float(begin + placed[i].plan.length / fps),
                }
            )


def _features(
    placed: list[Placed],
    cameras: list[CameraPlan],
    fps: int,
    codec: str,
    scan_beams: int | None,
    merged: dict[str, Moments],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``info.json``'s features and ``stats.json``, feature by feature in the same order."""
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
                "video.codec": codec,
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
        "timestamp": np.concatenate([np.arange(p.plan.length) / fps for p in placed]).astype(np.float32),
        "frame_index": np.concatenate([np.arange(p.plan.length) for p in placed]),
        "episode_index": np.concatenate([np.full(p.plan.length, p.index) for p in placed]),
        "index": np.arange(sum(p.plan.length for p in placed)),
        "task_index": np.concatenate([np.full(p.plan.length, p.task_index) for p in placed]),
    }
    for name, values in index_columns.items():
        dtype = "float32" if name == "timestamp" else "int64"
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
        m = Moments(1, np.array([values.min()], dtype=np.float64), np.array([values.max()], dtype=np.float64))
        m.update(values.reshape(-1, 1))
        stats[name] = m.stats()
    return features, stats


def remux(sources: list[Path], target: Path) -> list[float]:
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


def tasks_table(tasks: list[str]) -> pa.Table:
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


__all__ = ["ASSEMBLED", "CARD", "PARTS", "Placed", "assemble", "full_rows", "place", "remux", "tasks_table"]
