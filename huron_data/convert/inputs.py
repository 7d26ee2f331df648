"""From the ``inputs`` of a convert run to recordings: files, directories, globs, split bags, label sidecars.

:func:`find_recordings` turns the inputs into :class:`RecordingRef` objects once: each knows its kind, its
files with their sizes and modification times, the name its episode id is made from, how to digest its bytes
and how to open itself. Nothing downstream parses a path again.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import os
import re
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from huron_data.errors import HuronError, UsageError
from huron_data.format.images import file_hasher
from huron_data.format.meta import SourceDigest
from huron_data.readers.episodic import EpisodeAddress, episode_addresses, parse_address

if TYPE_CHECKING:
    from huron_data.readers.profile import Profile
    from huron_data.readers.recording import Recording

RECORDING_SUFFIXES = {".bag", ".mcap", ".db3"}
SPLIT_GAP_NS = 2_000_000_000  # split bags that follow each other within this gap are one recording
_SPLIT = re.compile(r"^(?P<prefix>.+)_(?P<index>\d+)\.bag$")
_MAGIC = {b"#ROSBAG V2.0\n": "ros1", b"\x89MCAP0\r\n": "mcap", b"SQLite format 3\x00": "ros2-sqlite3"}
_DIGEST_BLOCK = 4 * 1024 * 1024


@dataclass(frozen=True)
class SourceFile:
    """One source of a recording as found: its path (a file, a ROS 2 bag directory or an episode address), its
    bytes (every file of a directory; an episode's own share) and its modification time."""

    path: Path
    size: int
    mtime_ns: int


@dataclass(frozen=True)
class RecordingRef:
    """One recording of the inputs, discovered once (:func:`find_recordings`).

    ``kind`` says what it is: ``ros1`` (a bag), ``ros1-split`` (bags recorded with ``--split``, read as one),
    ``ros2`` (a bag directory), ``ros2-sqlite3`` (a bare ``.db3``), ``mcap`` (a bare ``.mcap``),
    ``<format>-episode`` (an episode of an RLDS or LeRobot dataset, ``episode`` its address), or ``unknown`` (a
    file of no known kind: opening it says why). ``name`` is what its episode id is made from.
    """

    kind: str
    sources: tuple[SourceFile, ...]
    name: str
    episode: EpisodeAddress | None = None

    @property
    def files(self) -> tuple[Path, ...]:
        return tuple(s.path for s in self.sources)

    @property
    def paths(self) -> list[str]:
        """The sources as the report and the messages name them."""
        return [str(s.path) for s in self.sources]

    @property
    def size(self) -> int:
        """The bytes of all its sources."""
        return sum(s.size for s in self.sources)

    @property
    def mtime_ns(self) -> int:
        """The newest modification time of its sources."""
        return max(s.mtime_ns for s in self.sources)

    def digest(self, sha256: bool = True) -> list[SourceDigest]:
        """Size, mtime, xxh3-128 and (by default) sha256 of each source (of every file of a ROS 2 bag directory;
        of an episode's own bytes). xxh3-128 identifies the bytes for resuming (it costs nothing next to
        reading); sha256 is the provenance digest people publish and compare."""
        if self.episode is not None:
            size, mtime_ns, xxh3, sha = self.episode.reader.episode_digest(self.episode, sha256)
            path = self.sources[0].path
            return [SourceDigest(str(path.resolve()), path.name, size, mtime_ns, xxh3, sha)]
        return [_file_digest(s.path, sha256) for s in self.sources]

    def open(self, *, recover: bool = False, profile: Profile | None = None) -> Recording:
        """The recording, opened (``profile``'s steps section reads an episode dataset's steps)."""
        from huron_data.readers.recording import open_episode_recording, open_recording

        if self.episode is not None:
            return open_episode_recording(self.episode, profile)
        return open_recording(list(self.files), recover=recover, profile=profile)


def _file_digest(path: Path, sha256: bool) -> SourceDigest:
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    fast = file_hasher()
    slow = hashlib.sha256() if sha256 else None
    size = 0
    buf = bytearray(_DIGEST_BLOCK)  # one buffer, refilled: no fresh 8 MB allocation (page faults) per read
    view = memoryview(buf)
    for p in files:
        with open(p, "rb", buffering=0) as f:
            with contextlib.suppress(AttributeError, OSError):  # a hint only (not on every platform)
                os.posix_fadvise(f.fileno(), 0, 0, os.POSIX_FADV_SEQUENTIAL)
            while n := f.readinto(buf):
                part = view[:n]
                fast.update(part)
                if slow is not None:
                    slow.update(part)
                size += n
    return SourceDigest(
        str(path.resolve()),
        path.name,
        size,
        path.stat().st_mtime_ns,
        fast.hexdigest(),
        slow.hexdigest() if slow is not None else None,
    )


def _is_ros2_dir(path: Path) -> bool:
    return path.is_dir() and (
        (path / "metadata.yaml").is_file() or any(p.suffix in (".db3", ".mcap") for p in path.iterdir() if p.is_file())
    )


def find_recordings(inputs: Iterable[str | Path], group_splits: bool = True) -> list[RecordingRef]:
    """Expand files, directories and globs into recordings.

    A ROS 2 bag directory is one recording; an RLDS or LeRobot dataset directory is one recording
    per episode (addressed ``DIR#SELECTOR``, see :mod:`huron_data.readers.episodic`). Other directories are searched
    recursively. ROS 1 bags named ``<prefix>_<N>.bag`` that follow each other in
    time (rosbag record --split) are grouped into one recording.
    """
    found: list[Path | EpisodeAddress] = []
    for item in map(str, inputs):
        matches = sorted(glob.glob(item)) if any(ch in item for ch in "*?[") else [item]
        if not matches:
            raise UsageError(f"input {item!r} matches no file")
        for m in matches:
            p = Path(m)
            address = parse_address(p)
            episodes = [address] if address is not None else episode_addresses(p)
            if episodes is not None:  # an RLDS / LeRobot dataset: one recording per episode
                found.extend(episodes)
                continue
            if not p.exists():
                raise UsageError(f"input {p} does not exist")
            if not (p.is_file() or p.is_dir()):
                raise UsageError(
                    f"input {p} is {_kind_of(p)}, not a recording file or directory; give files or directories"
                )
            if p.is_dir() and not _is_ros2_dir(p):
                below = sorted(
                    q
                    for q in p.rglob("*")
                    if (q.is_file() and q.suffix in RECORDING_SUFFIXES and not _is_ros2_dir(q.parent))
                    or _is_ros2_dir(q)
                )
                if not below:
                    raise UsageError(
                        f"directory {p} holds no recording (.bag, .mcap, .db3 or a ROS 2 bag directory) and is not an "
                        "episode dataset (RLDS: dataset_info.json + features.json; LeRobot: meta/info.json)"
                    )
                found.extend(below)
            else:
                found.append(p)
    seen: set[Path | EpisodeAddress] = set()
    unique: list[Path | EpisodeAddress] = []
    for f in found:
        key = f.resolve() if isinstance(f, Path) else EpisodeAddress(f.directory.resolve(), f.kind, f.selector)
        if key not in seen:
            seen.add(key)
            unique.append(f)
    groups = _group_splits(unique) if group_splits else [f if isinstance(f, EpisodeAddress) else [f] for f in unique]
    return [_episode_ref(g) if isinstance(g, EpisodeAddress) else _file_ref(g) for g in groups]


def _episode_ref(address: EpisodeAddress) -> RecordingRef:
    reader = address.reader
    source = SourceFile(Path(str(address)), reader.episode_size(address), reader.episode_mtime_ns(address))
    return RecordingRef(f"{address.kind}-episode", (source,), reader.episode_name(address), address)


def _file_ref(files: list[Path]) -> RecordingRef:
    """A recording of files (one, a ROS 2 directory, or split bags), each stat'ed once."""
    sources = tuple(_source_file(p) for p in files)
    first = files[0]
    if len(files) > 1:
        m = _SPLIT.match(first.name)
        return RecordingRef("ros1-split", sources, m.group("prefix") if m else first.stem)
    if first.is_dir():
        return RecordingRef("ros2", sources, first.name)
    return RecordingRef(_file_kind(first), sources, first.stem)


def _source_file(path: Path) -> SourceFile:
    st = path.stat()
    return SourceFile(path, _tree_size(path) if stat.S_ISDIR(st.st_mode) else st.st_size, st.st_mtime_ns)


def _file_kind(path: Path) -> str:
    """``ros1`` | ``mcap`` | ``ros2-sqlite3`` from a file's first bytes; ``unknown`` (opening it says why)."""
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError:
        return "unknown"
    return next((kind for magic, kind in _MAGIC.items() if head.startswith(magic)), "unknown")


def _tree_size(path: Path) -> int:
    return sum(q.stat().st_size for q in path.rglob("*") if q.is_file())


def _group_splits(items: list[Path | EpisodeAddress]) -> list[list[Path] | EpisodeAddress]:
    """Split bags that follow each other grouped, each group where its first bag was; the rest as they are."""
    groups: dict[tuple[Path, str], list[tuple[int, Path]]] = {}
    order: list[Path | EpisodeAddress | tuple[Path, str]] = []
    for p in items:
        m = _SPLIT.match(p.name) if isinstance(p, Path) and p.is_file() else None
        if isinstance(p, Path) and m:
            key = (p.parent.resolve(), m.group("prefix"))
            if key not in groups:
                groups[key] = []
                order.append(key)
            groups[key].append((int(m.group("index")), p))
        else:
            order.append(p)
    out: list[list[Path] | EpisodeAddress] = []
    for item in order:
        if isinstance(item, EpisodeAddress):
            out.append(item)
        elif isinstance(item, Path):
            out.append([item])
        else:
            out.extend(_contiguous_runs([p for _, p in sorted(groups[item])]))
    return out


def _contiguous_runs(members: list[Path]) -> list[list[Path]]:
    """Split candidates into runs of bags that follow each other in time (gap < 2 s, no overlap)."""
    if len(members) == 1:
        return [members]
    from huron_data.readers import open_recording

    spans: list[tuple[int, int] | None] = []
    for p in members:
        try:
            with open_recording(p) as rec:
                spans.append((rec.start_ns, rec.end_ns))
        except HuronError:
            spans.append(None)
    runs: list[list[Path]] = [[members[0]]]
    for prev, cur, p in zip(spans, spans[1:], members[1:]):
        if prev is not None and cur is not None and 0 <= cur[0] - prev[1] < SPLIT_GAP_NS:
            runs[-1].append(p)
        else:
            runs.append([p])
    return runs


def _kind_of(path: Path) -> str:
    """What a path that is neither a regular file nor a directory is (opening a FIFO would wait forever)."""
    mode = path.stat().st_mode
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device")):
        if test(mode):
            return name
    return "a block device" if stat.S_ISBLK(mode) else "not a regular file"


def sidecar_labels(recording: RecordingRef) -> dict[str, str]:
    """Labels from ``<recording>.labels.yaml`` (or ``.yml`` / ``.json``) beside the recording, if any."""
    first = recording.files[0]
    base = first if first.is_dir() else first.with_suffix("")
    for suffix in (".labels.yaml", ".labels.yml", ".labels.json"):
        side = base.parent / (base.name + suffix)
        if side.is_file():
            try:
                data = yaml.safe_load(side.read_text()) or {}
            except yaml.YAMLError as err:
                raise UsageError(f"label sidecar {side} is not valid YAML/JSON: {err}") from err
            if not isinstance(data, dict):
                raise UsageError(f"label sidecar {side} must hold a mapping KEY: VALUE")
            return {str(k): str(v) for k, v in data.items()}
    return {}


__all__ = ["RecordingRef", "SourceFile", "find_recordings", "sidecar_labels"]
