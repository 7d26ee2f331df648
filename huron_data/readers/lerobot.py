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
import re
import string
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from huron_data.errors import ReaderError
from huron_data.format.images import file_hasher
from huron_data.readers.episodic import (
    ACTIONS_TOPIC,
    ACTIONS_TYPE,
    ODOMETRY_TYPE,
    RAW_IMAGE_TYPE,
    WHOLE_DATASET,
    EpisodeAddress,
    EpisodeReader,
    EpisodeSource,
    EpisodeSteps,
    MetadataError,
    StepsSpec,
    inside,
    newest_mtime_ns,
    one_line,
    pose_indices,
    show,
)
from huron_data.readers.sources import _KeyCounter
from huron_data.readers.values import Actions, Pose, Rgb, Value

VERSIONS = ("v2.1", "v3.0")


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
    warnings: tuple[str, ...] = ()  # where the metadata disagrees with itself (each episode says so)
    spans: dict[Path, float] = field(default_factory=dict)  # v3.0: a video file's duration, by its episodes

    def names(self, feature: str) -> list[str] | None:
        names = self.features.get(feature, {}).get("names")
        return [str(n) for n in names] if isinstance(names, list) else None


# Bounds on what the metadata may declare; beyond them it is hostile or damaged.
MAX_METADATA_BYTES = 64 << 20
MIN_FPS, MAX_FPS = 0.1, 1000.0
MAX_INDEX = (1 << 31) - 1  # episode, chunk and file indices, frames per episode
MAX_SECONDS = 1e8  # a timestamp (about three years): nanoseconds stay far inside int64
MAX_TEMPLATE_CHARS = 1000
MAX_WIDTH = 20  # {episode_index:06d}: the widest zero padding a path template may ask for
_SPEC = re.compile(r"^0?(?P<width>\d{1,2})?d$")
_TEMPLATE_KEYS = {
    "v2.1": {
        "data_path": ("episode_chunk", "episode_index"),
        "video_path": ("episode_chunk", "episode_index", "video_key"),
    },
    "v3.0": {"data_path": ("chunk_index", "file_index"), "video_path": ("chunk_index", "file_index", "video_key")},
}
_RESTORE = "restore it from the dataset's source"


def _read(path: Path, root: Path, error: type[ReaderError]) -> bytes:
    """A metadata file's bytes: a regular file inside ``root``, of bounded size (the directory is not trusted)."""
    if not inside(root, path):
        raise error(f"{path} resolves to {path.resolve()}, outside the dataset directory {root}; copy it there")
    if not path.is_file():
        raise error(f"{path} is missing or not a regular file; {_RESTORE}")
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_METADATA_BYTES + 1)
    except OSError as err:
        raise error(f"{path} could not be read ({err.strerror}); {_RESTORE}") from err
    if len(raw) > MAX_METADATA_BYTES:
        raise error(f"{path} is larger than {MAX_METADATA_BYTES >> 20} MiB: not LeRobot metadata; {_RESTORE}")
    return raw


def _json(path: Path, root: Path) -> Any:
    try:
        return json.loads(_read(path, root, ReaderError))
    except (ValueError, RecursionError) as err:
        raise ReaderError(f"{path} could not be read as JSON ({one_line(err)}); {_RESTORE}") from err


def _jsonl(path: Path, root: Path) -> list[tuple[int, Any]]:
    """(line number, value) of every non-empty line."""
    try:
        lines = _read(path, root, MetadataError).decode("utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise MetadataError(f"{path} is not UTF-8 text ({err.reason}); {_RESTORE}") from err
    out = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append((number, json.loads(line)))
        except (ValueError, RecursionError) as err:
            raise MetadataError(f"{path} line {number} is not JSON ({one_line(err)}); {_RESTORE}") from err
    return out


def _video_keys(features: dict[str, dict[str, Any]]) -> list[str]:
    return [k for k, f in features.items() if f.get("dtype") == "video"]


def _int(row: dict[str, Any], key: str, where: str, low: int = 0, high: int = MAX_INDEX) -> int:
    if key not in row:
        raise MetadataError(f"{where} lacks {key}; {_RESTORE}")
    value = row[key]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise MetadataError(f"{where}: {key} is {show(value)}, not a whole number in {low}..{high}; {_RESTORE}")
    return value


def _seconds(row: dict[str, Any], key: str, where: str) -> float:
    value = row.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= MAX_SECONDS:
        raise MetadataError(f"{where}: {key} is {show(value)}, not a time in 0..{MAX_SECONDS:g} s; {_RESTORE}")
    return float(value)


def _tasks(row: dict[str, Any], where: str) -> tuple[str, ...]:
    tasks = row.get("tasks")
    if tasks is None:
        return ()
    if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
        raise MetadataError(f"{where}: tasks is {show(tasks)}, not a list of texts; {_RESTORE}")
    return tuple(tasks)


def _template(info: dict[str, Any], key: str, version: str, info_path: Path, required: bool) -> str:
    """``data_path`` / ``video_path`` of info.json, checked: a string of bounded length whose fields are the
    ones its version formats, integers padded to at most ``MAX_WIDTH`` digits (no attribute or index access)."""
    template = info.get(key)
    if template is None and not required:
        return ""
    allowed = _TEMPLATE_KEYS[version][key]
    if not isinstance(template, str) or not template or len(template) > MAX_TEMPLATE_CHARS:
        raise MetadataError(
            f"{info_path}: {key} is {show(template, 200)}, not a path template of up to {MAX_TEMPLATE_CHARS} "
            f"characters; {_RESTORE}"
        )
    try:
        parts = list(string.Formatter().parse(template))
    except ValueError as err:
        raise MetadataError(
            f"{info_path}: {key} {show(template, 200)} is not a path template ({err}); {_RESTORE}"
        ) from err
    for _, name, spec, conversion in parts:
        if name is None:
            continue
        if name not in allowed or conversion is not None:
            raise MetadataError(
                f"{info_path}: {key} {show(template, 200)} uses {{{name}{'!' + conversion if conversion else ''}}}; a "
                f"LeRobot {version} {key} formats only {', '.join('{' + a + '}' for a in allowed)}; {_RESTORE}"
            )
        m = _SPEC.match(spec or "d")
        if spec and (name == "video_key" or m is None or int(m["width"] or 0) > MAX_WIDTH):
            raise MetadataError(
                f"{info_path}: {key} {show(template, 200)} formats {{{name}:{spec}}}; only a zero padding of up to "
                f"{MAX_WIDTH} digits of an index ({{{name}:06d}}) is read; {_RESTORE}"
            )
    return template


def _path(root: Path, template: str, values: dict[str, Any], key: str, info_path: Path, where: str) -> Path:
    """``root / template.format(**values)`` (a checked template), refused unless it resolves inside ``root``."""
    name = template.format(**values)
    path = root / name
    if "\0" in name or Path(name).is_absolute() or not inside(root, path):
        raise MetadataError(
            f"{info_path}: {key} {show(template, 200)} names {show(name, 200)} for {where}, which resolves outside the "
            f"dataset directory {root}: its files must lie in it; {_RESTORE}"
        )
    return path


def _episodes_v30(root: Path, info: dict[str, Any], info_path: Path) -> dict[int, Episode]:
    meta = root / "meta" / "episodes"
    files = sorted(meta.glob("chunk-*/file-*.parquet")) if inside(root, meta) else []
    if not files:
        raise MetadataError(
            f"{root}/meta/episodes holds no chunk-*/file-*.parquet; the LeRobot v3.0 dataset is incomplete"
        )
    data_path = _template(info, "data_path", "v3.0", info_path, True)
    keys = _video_keys(info["features"])
    video_path = _template(info, "video_path", "v3.0", info_path, bool(keys))
    columns = ["episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index"]
    columns += ["dataset_to_index"]
    for k in keys:
        columns += [f"videos/{k}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")]
    out: dict[int, Episode] = {}
    for f in files:
        if not inside(root, f) or not f.is_file():
            raise MetadataError(f"{f} resolves outside the dataset directory {root} or is not a file; {_RESTORE}")
        try:
            names = set(pq.read_schema(f).names)
            lacking = [c for c in columns if c not in names]
            if lacking:
                raise MetadataError(
                    f"{f} lacks column {lacking[0]}: not LeRobot v3.0 episode metadata (for the features of "
                    f"{info_path}); {_RESTORE}"
                )
            rows = pq.read_table(f, columns=columns + (["tasks"] if "tasks" in names else [])).to_pylist()
        except (OSError, ValueError, pa.ArrowException) as err:
            raise MetadataError(f"{f} could not be read as Parquet ({one_line(err)}); {_RESTORE}") from err
        for number, r in enumerate(rows):
            where = f"{f} row {number}"
            index = _int(r, "episode_index", where)
            where = f"{where} (episode {index})"
            if index in out:
                raise MetadataError(f"{where}: episode_index {index} is listed twice; {_RESTORE}")
            length = _int(r, "length", where, 1)
            first, stop = _int(r, "dataset_from_index", where), _int(r, "dataset_to_index", where)
            if stop - first != length:
                raise MetadataError(
                    f"{where}: dataset_from_index {first} .. dataset_to_index {stop} is {stop - first} frames, its "
                    f"length says {length}; {_RESTORE}"
                )
            chunk, file = _int(r, "data/chunk_index", where), _int(r, "data/file_index", where)
            data_file = _path(
                root, data_path, {"chunk_index": chunk, "file_index": file}, "data_path", info_path, f"episode {index}"
            )
            videos = {}
            for k in keys:
                values = {
                    "video_key": k,
                    "chunk_index": _int(r, f"videos/{k}/chunk_index", where),
                    "file_index": _int(r, f"videos/{k}/file_index", where),
                }
                start, end = (
                    _seconds(r, f"videos/{k}/from_timestamp", where),
                    _seconds(r, f"videos/{k}/to_timestamp", where),
                )
                if end < start:
                    raise MetadataError(f"{where}: videos/{k}/to_timestamp {end:g} is before from_timestamp {start:g}")
                video = _path(root, video_path, values, "video_path", info_path, f"episode {index} {k}")
                videos[k] = (video, start, end)
            out[index] = Episode(index, length, _tasks(r, where), data_file, (first, stop), videos)
    return out


def _episodes_v21(root: Path, info: dict[str, Any], info_path: Path) -> dict[int, Episode]:
    path = root / "meta" / "episodes.jsonl"
    rows = _jsonl(path, root)
    data_path = _template(info, "data_path", "v2.1", info_path, True)
    keys = _video_keys(info["features"])
    video_path = _template(info, "video_path", "v2.1", info_path, bool(keys))
    chunks = info.get("chunks_size", 1000)
    if isinstance(chunks, bool) or not isinstance(chunks, int) or not 1 <= chunks <= MAX_INDEX:
        raise MetadataError(f"{info_path}: chunks_size is {show(chunks)}, not a whole number >= 1; {_RESTORE}")
    out: dict[int, Episode] = {}
    for number, r in rows:
        where = f"{path} line {number}"
        if not isinstance(r, dict):
            raise MetadataError(f"{where} is {show(r)}, not an episode (a JSON object); {_RESTORE}")
        index = _int(r, "episode_index", where)
        where = f"{where} (episode {index})"
        if index in out:
            raise MetadataError(f"{where}: episode_index {index} is listed twice; {_RESTORE}")
        values: dict[str, Any] = {"episode_chunk": index // chunks, "episode_index": index}
        videos = {
            k: (
                _path(root, video_path, {**values, "video_key": k}, "video_path", info_path, f"episode {index} {k}"),
                0.0,
                float("inf"),
            )
            for k in keys
        }
        data_file = _path(root, data_path, values, "data_path", info_path, f"episode {index}")
        out[index] = Episode(index, _int(r, "length", where, 1), _tasks(r, where), data_file, None, videos)
    return out


def _check_info(root: Path, info: Any, info_path: Path) -> tuple[str, float]:
    """(version, fps) of info.json; what is not LeRobot is refused (ReaderError), what is damaged fails the
    dataset as one input (MetadataError)."""
    version = info.get("codebase_version", "") if isinstance(info, dict) else ""
    if not isinstance(info, dict) or version not in VERSIONS:
        raise ReaderError(
            f"{info_path}: LeRobot codebase_version {show(version) if version else '(none)'} is not read; "
            f"huron-data reads {' and '.join(VERSIONS)} (convert older datasets with LeRobot's own scripts first)"
        )
    if not isinstance(info.get("features"), dict) or not info.get("fps"):
        raise ReaderError(f"{info_path} lacks features or fps; it is not a LeRobot dataset")
    for key, feature in info["features"].items():
        if not isinstance(feature, dict):
            raise MetadataError(f"{info_path}: features.{key} is {show(feature)}, not a feature (a JSON object)")
    fps = info["fps"]
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not MIN_FPS <= fps <= MAX_FPS:
        raise MetadataError(
            f"{info_path}: fps is {show(fps)}, not a frame rate in {MIN_FPS:g}..{MAX_FPS:g} frames per second; "
            f"{_RESTORE}"
        )
    return str(version), float(fps)


def _totals(info: dict[str, Any], info_path: Path, episodes: dict[int, Episode], listing: Path) -> list[str]:
    """info.json's totals against the episodes listed: fewer listed is an error (an episode's metadata is lost),
    more listed, or other frame totals, a warning (each listed episode is checked against its own data)."""
    warnings = []
    total = info.get("total_episodes")
    if total is not None:
        if isinstance(total, bool) or not isinstance(total, int) or total < 0:
            raise MetadataError(f"{info_path}: total_episodes is {show(total)}, not a whole number; {_RESTORE}")
        if total > len(episodes):
            raise MetadataError(
                f"{info_path}: total_episodes is {total} but {listing} lists {len(episodes)}: the metadata of "
                f"{total - len(episodes)} episodes is missing; restore meta/ from the dataset's source"
            )
        if total < len(episodes):
            warnings.append(f"{info_path}: total_episodes is {total} but {listing} lists {len(episodes)}: all are read")
    frames = info.get("total_frames")
    listed = sum(e.length for e in episodes.values())
    if isinstance(frames, int) and not isinstance(frames, bool) and frames != listed:
        warnings.append(
            f"{info_path}: total_frames is {frames} but the episodes listed in {listing} hold {listed}: each episode "
            "is checked against its own data"
        )
    return warnings


@lru_cache(maxsize=16)
def _load(root: Path, _stamp: tuple[int, int]) -> LeRobotDataset:
    info_path = root / "meta" / "info.json"
    info = _json(info_path, root)
    version, fps = _check_info(root, info, info_path)
    if version == "v3.0":
        episodes, listing = _episodes_v30(root, info, info_path), root / "meta" / "episodes"
    else:
        episodes, listing = _episodes_v21(root, info, info_path), root / "meta" / "episodes.jsonl"
    if not episodes:
        raise MetadataError(f"{listing} lists no episode; there is nothing to convert ({_RESTORE})")
    warnings = _totals(info, info_path, episodes, listing)
    spans: dict[Path, float] = {}
    for ep in episodes.values():
        for path, _, stop in ep.videos.values():
            spans[path] = max(spans.get(path, 0.0), stop)
    return LeRobotDataset(root, version, fps, dict(info["features"]), episodes, tuple(warnings), spans)


def load(root: Path) -> LeRobotDataset:
    """The dataset at ``root`` (cached per modification time of meta/info.json). Every file it names lies inside
    ``root`` (symlinks resolved), every count, time and template is checked: metadata that is damaged or hostile
    is a :class:`~huron_data.readers.episodic.MetadataError`."""
    root = Path(root)
    try:
        st = (root / "meta" / "info.json").stat()
    except OSError as err:
        raise ReaderError(f"{root}/meta/info.json could not be read ({err.strerror})") from err
    return _load(root.resolve(), (st.st_mtime_ns, st.st_size))


def _trusted(address: EpisodeAddress) -> LeRobotDataset | None:
    """The dataset of ``address``; None for ``DIR#metadata`` or a dataset whose metadata cannot be trusted (its
    episode's size and digests then come from the metadata files; opening it raises the error)."""
    if address.selector == WHOLE_DATASET:
        return None
    try:
        return load(address.directory)
    except MetadataError:
        return None


def addresses(root: Path) -> list[EpisodeAddress]:
    """Every episode; a dataset with bad metadata is the one failing episode ``DIR#metadata``."""
    try:
        ds = load(root)
    except MetadataError:
        return [EpisodeAddress(Path(root), "lerobot", WHOLE_DATASET)]
    return [EpisodeAddress(Path(root), "lerobot", str(i)) for i in sorted(ds.episodes)]


def _index(address: EpisodeAddress) -> int:
    text = address.selector
    if not text.isascii() or not text.isdigit() or len(text) > 10:
        raise ReaderError(f"{address}: {address.directory} has no episode {text!r} (DIR#<episode_index>)")
    return int(text)


def _episode(address: EpisodeAddress) -> tuple[LeRobotDataset, Episode]:
    ds = load(address.directory)
    if address.selector == WHOLE_DATASET:
        raise ReaderError(
            f"{address}: the dataset's metadata reads now; convert {address.directory} itself to list its episodes"
        )
    index = _index(address)
    if index not in ds.episodes:
        raise ReaderError(f"{address}: {address.directory} has no episode {address.selector!r} (DIR#<episode_index>)")
    return ds, ds.episodes[index]


def episode_name(address: EpisodeAddress) -> str:
    name = Path(address.directory).resolve().name
    if address.selector == WHOLE_DATASET:
        return f"{name}_{WHOLE_DATASET}"
    return f"{name}_{_index(address):06d}"


def _metadata_files(address: EpisodeAddress) -> list[Path]:
    meta = Path(address.directory) / "meta"
    return [meta / "info.json", meta / "episodes.jsonl", *sorted(meta.glob("episodes/chunk-*/file-*.parquet"))]


def _files(address: EpisodeAddress) -> list[Path]:
    ds = _trusted(address)
    if ds is None:
        return _metadata_files(address)
    ep = ds.episodes.get(_index(address))
    return [] if ep is None else [ep.data_file, *(v[0] for v in ep.videos.values())]


def _size(path: Path) -> int:
    try:
        return path.stat().st_size if path.is_file() else 0
    except OSError:
        return 0


def _num_rows(path: Path) -> int:
    try:
        return int(pq.read_metadata(path).num_rows) if path.is_file() else 0
    except (OSError, ValueError, pa.ArrowException):
        return 0


def episode_size(address: EpisodeAddress) -> int:
    """v2.1: its files; v3.0: its share of the files it lies in (rows of the data file, time of each video). A
    file that is missing or damaged counts what it has: finding the episodes never fails, reading it does, in its
    own task, naming the file."""
    ds = _trusted(address)
    if ds is None or ds.episodes.get(_index(address)) is None:
        return sum(_size(p) for p in _files(address))
    ep = ds.episodes[_index(address)]
    if ep.rows is None:
        return sum(_size(p) for p in _files(address))
    total = _size(ep.data_file) * (ep.rows[1] - ep.rows[0]) / max(1, _num_rows(ep.data_file))
    for path, start, stop in ep.videos.values():
        total += _size(path) * (stop - start) / max(ds.spans.get(path, 0.0), 1e-9)
    return int(round(min(total, sum(_size(p) for p in _files(address)))))


def episode_mtime_ns(address: EpisodeAddress) -> int:
    return newest_mtime_ns(_files(address))


def _opened(path: Path, what: str) -> None:
    """Refuse a file that is missing or not regular (a FIFO would block the read forever)."""
    if not path.is_file():
        raise ReaderError(f"{path} ({what}) is missing or not a regular file; the LeRobot dataset is incomplete")


def _data_rows(ds: LeRobotDataset, ep: Episode) -> pa.Table:
    """The episode's rows of its data file: as many as its metadata's length, all of this episode."""
    _opened(ep.data_file, f"the data of episode {ep.index}")
    try:
        table = pq.read_table(ep.data_file)
    except (OSError, ValueError, pa.ArrowException) as err:
        raise ReaderError(
            f"{ep.data_file} could not be read as Parquet ({one_line(err)}); download the file again"
        ) from err
    if "episode_index" in table.column_names:
        try:
            column = table["episode_index"].to_numpy()
        except (ValueError, TypeError, pa.ArrowException) as err:
            raise ReaderError(f"{ep.data_file}: column episode_index is not whole numbers ({one_line(err)})") from err
        mine = column == ep.index
        if ep.rows is not None:
            table = table.filter(pa.array(mine))
        elif not mine.all():
            raise ReaderError(
                f"{ep.data_file}: {int((~mine).sum())} of its rows belong to other episodes than {ep.index} "
                "(column episode_index); download the file again"
            )
    elif ep.rows is not None:
        raise ReaderError(f"{ep.data_file} has no episode_index column; it is not LeRobot v3.0 data")
    if table.num_rows != ep.length:
        raise ReaderError(
            f"{ep.data_file}: episode {ep.index} has {table.num_rows} frames, its metadata says {ep.length} "
            f"(length in {ds.root}/meta); download the dataset's files again"
        )
    return table


def _video(av: Any, path: Path) -> tuple[Any, Any]:
    """(container, its first video stream); a file that is not a video is a :class:`ReaderError`."""
    _opened(path, "a video")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError, ValueError) as err:
        raise ReaderError(f"{path} could not be opened as a video ({one_line(err)}); download it again") from err
    if not container.streams.video:
        container.close()
        raise ReaderError(f"{path} holds no video stream; download it again")
    return container, container.streams.video[0]


def _packets(path: Path, start: float, stop: float) -> Iterator[bytes]:
    """The encoded packets of ``path``'s video stream with times in [start, stop)."""
    av = _av()
    container, stream = _video(av, path)
    try:
        with container:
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
    except (av.error.FFmpegError, OSError, ValueError, ZeroDivisionError) as err:
        raise ReaderError(f"{path} could not be read as a video ({one_line(err)})") from err


def _file_chunks(path: Path) -> Iterator[bytes]:
    try:
        if not path.is_file():
            return
        with path.open("rb") as f:
            while chunk := f.read(8 << 20):
                yield chunk
    except OSError:
        return


def episode_digest(address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
    """Digests of the episode's own bytes: its files (v2.1), or its data rows and video packets (v3.0); of the
    whole files when they cannot be read (or of the metadata, when it cannot be trusted), as the identity of a
    failure."""
    fast = file_hasher()
    slow = hashlib.sha256() if sha256 else None

    def update(chunk: bytes) -> None:
        fast.update(chunk)
        if slow is not None:
            slow.update(chunk)

    def whole_files() -> None:
        for path in _files(address):
            for chunk in _file_chunks(path):
                update(chunk)

    ds = _trusted(address)
    ep = ds.episodes.get(_index(address)) if ds is not None else None
    if ds is None or ep is None or ep.rows is None:
        whole_files()
    else:
        try:
            sink = io.BytesIO()
            table = _data_rows(ds, ep)
            with pa.ipc.new_stream(sink, table.schema) as writer:
                writer.write_table(table)
            chunks = [sink.getvalue()]
            for path, start, stop in ep.videos.values():
                chunks.extend(_packets(path, start, stop))
        except ReaderError:  # damaged: its conversion fails, naming the file; the whole files identify it
            whole_files()
        else:
            for chunk in chunks:
                update(chunk)
    return episode_size(address), episode_mtime_ns(address), fast.hexdigest(), slow.hexdigest() if slow else None


# --------------------------------------------------------------------------- decoding an episode


def iter_video_frames(path: Path, times_s: np.ndarray, offset_s: float, tolerance_s: float) -> Iterator[np.ndarray]:
    """RGB frames of ``path`` at ``offset_s + times_s`` (non-decreasing), each the decoded frame nearest in time.

    A frame more than ``tolerance_s`` from the time asked for is a :class:`ReaderError` naming both times, and so
    is a video that cannot be decoded: one frame per time, or an error.
    """
    av = _av()
    container, stream = _video(av, path)
    with container:
        if len(times_s) == 0:
            return
        first = offset_s + float(times_s[0])
        try:
            stream.thread_type = "AUTO"
            tb = float(stream.time_base)
            if first > tolerance_s:
                container.seek(max(0, int((first - tolerance_s) / tb)), stream=stream, backward=True, any_frame=False)
            frames = (
                (f.pts * tb if f.pts is not None else f.time, f)
                for f in container.decode(stream)
                if f.pts is not None or f.time is not None
            )  # presentation order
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
        except (av.error.FFmpegError, OSError, ValueError, ZeroDivisionError) as err:
            raise ReaderError(f"{path}: the video could not be decoded ({one_line(err)}); download it again") from err


def _column(table: pa.Table, name: str, where: Path) -> np.ndarray:
    """A column as numbers: (rows,) for a scalar, (rows, width) for a list of one width; nulls, ragged lists and
    values that are not numbers are a :class:`ReaderError`."""
    try:
        col = table[name].combine_chunks()
        if col.null_count:
            raise ReaderError(f"{where}: column {name} has {col.null_count} empty values; download the file again")
        if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            values = col.flatten()
            if len(col) and not pa.types.is_fixed_size_list(col.type):
                lengths = pc.list_value_length(col)
                if pc.min(lengths).as_py() != pc.max(lengths).as_py():
                    raise ReaderError(f"{where}: column {name} holds lists of different lengths; download it again")
            if values.null_count:
                raise ReaderError(f"{where}: column {name} has empty values in its lists; download it again")
            return np.asarray(values.to_numpy(zero_copy_only=False), dtype=np.float64).reshape(len(col), -1)
        arr = np.asarray(col.to_numpy(zero_copy_only=False))
        if arr.dtype.kind not in "biuf":
            raise ReaderError(f"{where}: column {name} holds {col.type}, not numbers; it is not LeRobot data")
        return arr
    except (KeyError, ValueError, TypeError, pa.ArrowException) as err:
        raise ReaderError(f"{where}: column {name} could not be read as numbers ({one_line(err)})") from err


def open_episode(address: EpisodeAddress, spec: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
    """One LeRobot episode as a source of decoded values (see :mod:`huron_data.readers.episodic`)."""
    ds, ep = _episode(address)
    table = _data_rows(ds, ep)
    where = f"{address.directory} episode {ep.index}"
    if "timestamp" not in table.column_names:
        raise ReaderError(f"{ep.data_file}: no timestamp column; it is not LeRobot data")
    if "frame_index" in table.column_names:
        table = table.take(pa.array(np.argsort(_column(table, "frame_index", ep.data_file), kind="stable")))
    stamps = _column(table, "timestamp", ep.data_file).astype(np.float64)
    if stamps.ndim != 1 or not np.all(np.isfinite(stamps)) or stamps.min() < 0 or stamps.max() > MAX_SECONDS:
        raise ReaderError(
            f"{ep.data_file}: episode {ep.index} has timestamps that are not times in 0..{MAX_SECONDS:g} s; "
            "download the file again"
        )
    if np.any(np.diff(stamps) < 0):
        raise ReaderError(
            f"{ep.data_file}: episode {ep.index}'s timestamps decrease (frame order by frame_index); "
            "download the file again"
        )
    times = np.round(stamps * 1e9).astype(np.int64)
    if "frame_index" in table.column_names:
        index = _column(table, "frame_index", ep.data_file).astype(np.int64)
        if len(index) and np.all(np.abs(stamps - index / ds.fps) < 1e-4):  # the usual frame_index / fps
            times = np.round(index * (1e9 / ds.fps)).astype(np.int64)
    n = len(times)
    labels = {"source_episode": f"{Path(address.directory).resolve().name}:{ep.index}"}
    warnings: list[str] = list(ds.warnings)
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
                    f"{where}: profile maps {name} as an image, but it is stored as {show(dtype)} (not a video)"
                )
            path, start, _ = ep.videos[name]
            videos.append((role.topic, iter_video_frames(path, stamps, start, tolerance)))
            topics[role.topic] = RAW_IMAGE_TYPE
        elif role.kind == "pose2d":
            arr = _column(table, name, ep.data_file)
            ix, iy, iyaw = pose_indices(role, ds.names(name))
            if arr.ndim != 2 or arr.shape[1] <= max(ix, iy, iyaw):
                raise ReaderError(
                    f"{ep.data_file}: column {name} has {arr.shape[1] if arr.ndim == 2 else 1} values per frame; "
                    f"the profile maps it as a pose [{', '.join(role.fields)}]"
                )
            poses.append((role.topic, arr[:, ix], arr[:, iy], arr[:, iyaw]))
            topics[role.topic] = ODOMETRY_TYPE
        elif role.kind == "action":
            actions.append((name, _column(table, name, ep.data_file).astype(np.float64).reshape(n, -1)))
            topics[ACTIONS_TOPIC] = ACTIONS_TYPE

    def step_values() -> Iterator[tuple[int, str, Value]]:
        cameras = [(topic, topic.strip("/"), frames) for topic, frames in videos]
        for k in range(n):
            t = int(times[k])
            for topic, frame_id, frames in cameras:
                yield t, topic, Rgb(t, frame_id, next(frames))
            for topic, xs, ys, yaws in poses:
                yield t, topic, Pose.planar(t, xs[k], ys[k], yaws[k])
            if actions:
                yield t, ACTIONS_TOPIC, Actions(tuple((name, v[k]) for name, v in actions))

    return EpisodeSource(Path(str(address)), keys, EpisodeSteps(times, ds.fps, topics, step_values(), labels, warnings))


def dataset_name(directory: Path) -> str:
    """The repo_id meta/info.json may carry (its last part), else the directory's name (the hub repository's)."""
    try:
        info = json.loads((Path(directory) / "meta" / "info.json").read_text())
    except (OSError, ValueError):
        info = {}
    repo = info.get("repo_id", "") if isinstance(info, dict) else ""  # the reader says what is wrong with the file
    return str(repo).rsplit("/", 1)[-1] or Path(directory).name


class LeRobotReader(EpisodeReader):
    """LeRobot datasets, v3.0 and v2.1 (the episode dataset kind ``lerobot``)."""

    kind = "lerobot"
    title = "a LeRobot dataset"
    builtin_profile = "lerobot_sac_son"

    def load(self, directory: Path) -> LeRobotDataset:
        return load(directory)

    def addresses(self, root: Path) -> list[EpisodeAddress]:
        return addresses(root)

    def dataset_name(self, directory: Path) -> str:
        return dataset_name(directory)

    def episode_name(self, address: EpisodeAddress) -> str:
        return episode_name(address)

    def episode_size(self, address: EpisodeAddress) -> int:
        return episode_size(address)

    def episode_mtime_ns(self, address: EpisodeAddress) -> int:
        return episode_mtime_ns(address)

    def episode_digest(self, address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
        return episode_digest(address, sha256)

    def open_episode(self, address: EpisodeAddress, steps: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
        return open_episode(address, steps, keys)


__all__ = [
    "LeRobotDataset",
    "LeRobotReader",
    "addresses",
    "dataset_name",
    "iter_video_frames",
    "load",
    "open_episode",
]
