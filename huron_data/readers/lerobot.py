"""LeRobot datasets, v3.0 and v2.1 (``meta/info.json`` ``codebase_version`` decides): Parquet frames + MP4 videos.

v3.0 keeps many episodes per file: ``meta/episodes/chunk-*/file-*.parquet`` says, per episode, which data
file and which rows (``dataset_from_index`` .. ``dataset_to_index``) hold its frames and, per video key,
which video file and from which time (``videos/<key>/from_timestamp``) its frames lie. v2.1 keeps one
Parquet and one MP4 per episode and camera, listed in ``meta/episodes.jsonl``. In both, a frame's image
is the video frame at the frame's ``timestamp`` (plus the episode's offset in the file), as LeRobot
addresses it; videos are decoded with PyAV, one frame at a time.

Episodes are addressed ``DIR#<episode_index>``.
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import ReaderError
from huron_data.format.images import file_hasher
from huron_data.readers.episodic import (
    ACTIONS_TOPIC,
    ACTIONS_TYPE,
    ODOMETRY_TYPE,
    EpisodeAddress,
    EpisodeSource,
    EpisodeSteps,
    StepsSpec,
    actions_message,
    odometry_message,
    pose_indices,
)
from huron_data.readers.sources import _KeyCounter

RAW_IMAGE_TYPE = "sensor_msgs/msg/Image"
VERSIONS = ("v2.1", "v3.0")
_U32 = struct.Struct("<I")
_HEADER = struct.Struct("<III")


def _av() -> Any:
    try:
        import av
    except ImportError as err:
        raise ReaderError(
            "reading LeRobot videos needs PyAV: pip install 'huron-data[lerobot]' (or pip install av)"
        ) from err
    return av


@dataclass(frozen=True)
class Episode:
    """Where one episode's frames lie: its data file and rows, and per video key its file and time offset."""

    index: int
    length: int
    tasks: tuple[str, ...]
    data_file: Path
    rows: tuple[int, int] | None  # v3.0: [from, to) of the dataset index; v2.1: the whole file
    videos: dict[str, tuple[Path, float, float]] = field(default_factory=dict)  # key -> (file, from_s, to_s)


@dataclass(frozen=True)
class LeRobotDataset:
    """A LeRobot dataset directory: version, fps, features, episodes."""

    root: Path
    version: str
    fps: float
    features: dict[str, dict[str, Any]]
    episodes: dict[int, Episode]

    def names(self, feature: str) -> list[str] | None:
        names = self.features.get(feature, {}).get("names")
        return [str(n) for n in names] if isinstance(names, list) else None


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReaderError(f"{path} could not be read as JSON ({err}); restore it from the dataset's source") from err


def _jsonl(path: Path) -> list[dict[str, Any]]:
    try:
        return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    except (OSError, ValueError) as err:
        raise ReaderError(f"{path} could not be read as JSON lines ({err})") from err


def _video_keys(features: dict[str, dict[str, Any]]) -> list[str]:
    return [k for k, f in features.items() if f.get("dtype") == "video"]


def _episodes_v30(root: Path, info: dict[str, Any]) -> dict[int, Episode]:
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise ReaderError(
            f"{root}/meta/episodes holds no chunk-*/file-*.parquet; the LeRobot v3.0 dataset is incomplete"
        )
    data_path, video_path = str(info.get("data_path")), str(info.get("video_path") or "")
    keys = _video_keys(info["features"])
    out = {}
    for f in files:
        try:
            rows = pq.read_table(f, columns=None).to_pylist()
        except (OSError, pa.ArrowException) as err:
            raise ReaderError(f"{f} could not be read as Parquet ({err})") from err
        for r in rows:
            try:
                index = int(r["episode_index"])
                data_file = root / data_path.format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
                videos = {
                    k: (
                        root
                        / video_path.format(
                            video_key=k,
                            chunk_index=r[f"videos/{k}/chunk_index"],
                            file_index=r[f"videos/{k}/file_index"],
                        ),
                        float(r[f"videos/{k}/from_timestamp"]),
                        float(r[f"videos/{k}/to_timestamp"]),
                    )
                    for k in keys
                }
                out[index] = Episode(
                    index,
                    int(r["length"]),
                    tuple(r.get("tasks") or ()),
                    data_file,
                    (int(r["dataset_from_index"]), int(r["dataset_to_index"])),
                    videos,
                )
            except (KeyError, TypeError, ValueError) as err:
                raise ReaderError(f"{f}: an episode row lacks {err} (not LeRobot v3.0 episode metadata)") from err
    return out


def _episodes_v21(root: Path, info: dict[str, Any]) -> dict[int, Episode]:
    rows = _jsonl(root / "meta" / "episodes.jsonl")
    data_path, video_path = str(info.get("data_path")), str(info.get("video_path") or "")
    chunks = int(info.get("chunks_size") or 1000)
    keys = _video_keys(info["features"])
    out = {}
    for r in rows:
        index = int(r["episode_index"])
        chunk = index // chunks
        videos = {
            k: (root / video_path.format(video_key=k, episode_chunk=chunk, episode_index=index), 0.0, float("inf"))
            for k in keys
        }
        out[index] = Episode(
            index,
            int(r.get("length", 0)),
            tuple(r.get("tasks") or ()),
            root / data_path.format(episode_chunk=chunk, episode_index=index),
            None,
            videos,
        )
    return out


@lru_cache(maxsize=16)
def _load(root: Path, _mtime_ns: int) -> LeRobotDataset:
    info = _json(root / "meta" / "info.json")
    version = str(info.get("codebase_version", "")) if isinstance(info, dict) else ""
    if version not in VERSIONS:
        raise ReaderError(
            f"{root}/meta/info.json: LeRobot codebase_version {version or '(none)'} is not read; "
            f"huron-data reads {' and '.join(VERSIONS)} (convert older datasets with LeRobot's own scripts first)"
        )
    if not isinstance(info.get("features"), dict) or not info.get("fps"):
        raise ReaderError(f"{root}/meta/info.json lacks features or fps; it is not a LeRobot dataset")
    episodes = _episodes_v30(root, info) if version == "v3.0" else _episodes_v21(root, info)
    return LeRobotDataset(root, version, float(info["fps"]), dict(info["features"]), episodes)


def load(root: Path) -> LeRobotDataset:
    """The dataset at ``root`` (cached per modification time of meta/info.json)."""
    root = Path(root)
    try:
        mtime = (root / "meta" / "info.json").stat().st_mtime_ns
    except OSError as err:
        raise ReaderError(f"{root}/meta/info.json could not be read ({err.strerror})") from err
    return _load(root.resolve(), mtime)


def addresses(root: Path) -> list[EpisodeAddress]:
    return [EpisodeAddress(Path(root), "lerobot", str(i)) for i in sorted(load(root).episodes)]


def _episode(address: EpisodeAddress) -> tuple[LeRobotDataset, Episode]:
    ds = load(address.directory)
    if not address.selector.isdigit() or int(address.selector) not in ds.episodes:
        raise ReaderError(f"{address}: {address.directory} has no episode {address.selector!r} (DIR#<episode_index>)")
    return ds, ds.episodes[int(address.selector)]


def episode_name(address: EpisodeAddress) -> str:
    return f"{Path(address.directory).resolve().name}_{int(address.selector):06d}"


def _files(ep: Episode) -> list[Path]:
    return [ep.data_file, *(v[0] for v in ep.videos.values())]


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError as err:
        raise ReaderError(f"{path} could not be read ({err.strerror}); the LeRobot dataset is incomplete") from err


def episode_size(address: EpisodeAddress) -> int:
    """v2.1: its files; v3.0: its share of the files it lies in (rows of the data file, time of each video)."""
    ds, ep = _episode(address)
    if ep.rows is None:
        return sum(_size(p) for p in _files(ep))
    total = 0.0
    rows = pq.read_metadata(ep.data_file).num_rows if ep.data_file.is_file() else 0
    total += _size(ep.data_file) * (ep.rows[1] - ep.rows[0]) / max(1, rows)
    for key, (path, start, stop) in ep.videos.items():
        span = max(e.videos[key][2] for e in ds.episodes.values() if e.videos.get(key, (None,))[0] == path)
        total += _size(path) * (stop - start) / max(span, 1e-9)
    return int(round(total))


def episode_mtime_ns(address: EpisodeAddress) -> int:
    _, ep = _episode(address)
    return max(p.stat().st_mtime_ns for p in _files(ep))


def _data_rows(ds: LeRobotDataset, ep: Episode) -> pa.Table:
    try:
        table = pq.read_table(ep.data_file)
    except (OSError, pa.ArrowException) as err:
        raise ReaderError(f"{ep.data_file} could not be read as Parquet ({err})") from err
    if ep.rows is not None:
        mask = np.asarray(table["episode_index"].to_numpy(zero_copy_only=False)) == ep.index
        table = table.filter(pa.array(mask))
    if table.num_rows != ep.length and ep.length:
        raise ReaderError(
            f"{ep.data_file}: episode {ep.index} has {table.num_rows} frames, its metadata says {ep.length}"
        )
    return table


def _packets(path: Path, start: float, stop: float) -> Iterator[bytes]:
    """The encoded packets of ``path``'s video stream with times in [start, stop)."""
    av = _av()
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            tb = float(stream.time_base)
            if start > 0:
                container.seek(int(start / tb), stream=stream, backward=True, any_frame=False)
            for packet in container.demux(stream):
                if packet.pts is None:
                    continue
                t = packet.pts * tb
                if t >= stop - 1e-6:
                    break
                if t >= start - 1e-6:
                    yield bytes(packet)
    except (av.error.FFmpegError, OSError) as err:
        raise ReaderError(f"{path} could not be read as a video ({err})") from err


def episode_digest(address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
    """Digests of the episode's own bytes: its files (v2.1), or its data rows and video packets (v3.0)."""
    ds, ep = _episode(address)
    fast = file_hasher()
    slow = hashlib.sha256() if sha256 else None

    def update(chunk: bytes) -> None:
        fast.update(chunk)
        if slow is not None:
            slow.update(chunk)

    if ep.rows is None:
        for path in _files(ep):
            with path.open("rb") as f:
                while chunk := f.read(8 << 20):
                    update(chunk)
    else:
        sink = io.BytesIO()
        table = _data_rows(ds, ep)
        with pa.ipc.new_stream(sink, table.schema) as writer:
            writer.write_table(table)
        update(sink.getvalue())
        for path, start, stop in ep.videos.values():
            for packet in _packets(path, start, stop):
                update(packet)
    return episode_size(address), episode_mtime_ns(address), fast.hexdigest(), slow.hexdigest() if slow else None


# --------------------------------------------------------------------------- decoding an episode


def raw_image_message(seq: int, t_ns: int, frame_id: str, rgb: np.ndarray) -> bytes:
    """A ROS 1 ``sensor_msgs/Image`` (rgb8)."""
    h, w = rgb.shape[:2]
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    fid, enc = frame_id.encode(), b"rgb8"
    data = np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()
    return b"".join(
        [
            _HEADER.pack(seq & 0xFFFFFFFF, sec, nsec),
            _U32.pack(len(fid)),
            fid,
            _U32.pack(h),
            _U32.pack(w),
            _U32.pack(len(enc)),
            enc,
            b"\x00",
            _U32.pack(3 * w),
            _U32.pack(len(data)),
            data,
        ]
    )


def iter_video_frames(path: Path, times_s: np.ndarray, offset_s: float, tolerance_s: float) -> Iterator[np.ndarray]:
    """RGB frames of ``path`` at ``offset_s + times_s`` (non-decreasing), each the decoded frame nearest in time.

    A frame more than ``tolerance_s`` from the time asked for is a :class:`ReaderError` naming both times.
    """
    av = _av()
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as err:
        raise ReaderError(f"{path} could not be opened as a video ({err})") from err
    with container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        tb = float(stream.time_base)
        if len(times_s) == 0:
            return
        first = offset_s + float(times_s[0])
        if first > tolerance_s:
            container.seek(max(0, int((first - tolerance_s) / tb)), stream=stream, backward=True, any_frame=False)
        frames = (
            (f.pts * tb if f.pts is not None else f.time, f) for f in container.decode(stream)
        )  # presentation order
        try:
            current = next(frames)
            upcoming = next(frames, None)
            for t in times_s:
                want = offset_s + float(t)
                while upcoming is not None and abs(upcoming[0] - want) <= abs(current[0] - want):
                    current, upcoming = upcoming, next(frames, None)
                if abs(current[0] - want) > tolerance_s:
                    raise ReaderError(
                        f"{path}: no video frame at {want:.4f} s (nearest at {current[0]:.4f} s, tolerance "
                        f"{tolerance_s:.4f} s); the video and the data's timestamps disagree"
                    )
                yield current[1].to_ndarray(format="rgb24")
        except StopIteration:
            raise ReaderError(f"{path}: the video has no frames from {first:.4f} s on") from None
        except av.error.FFmpegError as err:
            raise ReaderError(f"{path}: the video could not be decoded ({err})") from err


def _column(table: pa.Table, name: str) -> np.ndarray:
    col = table[name].combine_chunks()
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        return np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=np.float64).reshape(len(col), -1)
    return np.asarray(col.to_numpy(zero_copy_only=False))


def open_episode(address: EpisodeAddress, spec: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
    """One LeRobot episode as a source of synthesized messages (see :mod:`huron_data.readers.episodic`)."""
    ds, ep = _episode(address)
    table = _data_rows(ds, ep)
    where = f"{address.directory} episode {ep.index}"
    if "timestamp" not in table.column_names:
        raise ReaderError(f"{ep.data_file}: no timestamp column; it is not LeRobot data")
    if "frame_index" in table.column_names:
        table = table.take(pa.array(np.argsort(_column(table, "frame_index"), kind="stable")))
    stamps = _column(table, "timestamp").astype(np.float64)
    times = np.round(stamps * 1e9).astype(np.int64)
    if "frame_index" in table.column_names:
        index = _column(table, "frame_index").astype(np.int64)
        if len(index) and np.all(np.abs(stamps - index / ds.fps) < 1e-4):  # the usual frame_index / fps
            times = np.round(index * (1e9 / ds.fps)).astype(np.int64)
    n = len(times)
    labels = {"source_episode": f"{Path(address.directory).resolve().name}:{ep.index}"}
    warnings: list[str] = []
    if spec.rate_hz is not None and abs(spec.rate_hz - ds.fps) > 1e-6:
        warnings.append(
            f"the profile's steps.rate_hz {spec.rate_hz:g} differs from the dataset's fps {ds.fps:g}; fps is used"
        )
    topics: dict[str, str] = {}
    videos: list[tuple[str, Iterator[np.ndarray]]] = []
    poses, actions = [], []
    tolerance = 0.5 / ds.fps
    for name, role in spec.features.items():
        if role.kind == "task":
            if ep.tasks:
                labels["task"] = ep.tasks[0]
            continue
        if name not in ds.features:
            continue
        dtype = ds.features[name].get("dtype")
        if role.kind == "image":
            if dtype != "video" or name not in ep.videos:
                raise ReaderError(
                    f"{where}: profile maps {name} as an image, but it is stored as {dtype} (not a video)"
                )
            path, start, _ = ep.videos[name]
            videos.append((role.topic, iter_video_frames(path, stamps, start, tolerance)))
            topics[role.topic] = RAW_IMAGE_TYPE
        elif role.kind == "pose2d":
            arr = _column(table, name)
            ix, iy, iyaw = pose_indices(role, ds.names(name))
            poses.append((role.topic, arr[:, ix], arr[:, iy], arr[:, iyaw]))
            topics[role.topic] = ODOMETRY_TYPE
        elif role.kind == "action":
            actions.append((name, _column(table, name).reshape(n, -1)))
            topics[ACTIONS_TOPIC] = ACTIONS_TYPE

    def messages() -> Iterator[tuple[int, str, bytes]]:
        for k in range(n):
            t = int(times[k])
            for topic, frames in videos:
                yield t, topic, raw_image_message(k, t, topic.strip("/"), next(frames))
            for topic, xs, ys, yaws in poses:
                yield t, topic, odometry_message(k, t, xs[k], ys[k], yaws[k])
            if actions:
                yield t, ACTIONS_TOPIC, actions_message([(name, v[k]) for name, v in actions])

    return EpisodeSource(
        Path(str(address)),
        keys,
        EpisodeSteps(times, ds.fps, topics, messages(), labels, warnings),
        dict.fromkeys(topics, n),
    )


__all__ = ["LeRobotDataset", "addresses", "iter_video_frames", "load", "open_episode", "raw_image_message"]
