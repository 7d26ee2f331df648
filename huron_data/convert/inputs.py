"""From the ``inputs`` of a convert run to recordings: files, directories, globs, split bags, label sidecars."""

from __future__ import annotations

import glob
import re
import stat
from collections.abc import Iterable
from pathlib import Path

import yaml

from huron_data.errors import HuronError, UsageError
from huron_data.readers.episodic import episode_addresses, episode_mtime_ns, episode_name, episode_size, parse_address

RECORDING_SUFFIXES = {".bag", ".mcap", ".db3"}
SPLIT_GAP_NS = 2_000_000_000  # split bags that follow each other within this gap are one recording
_SPLIT = re.compile(r"^(?P<prefix>.+)_(?P<index>\d+)\.bag$")


def _is_ros2_dir(path: Path) -> bool:
    return path.is_dir() and (
        (path / "metadata.yaml").is_file() or any(p.suffix in (".db3", ".mcap") for p in path.iterdir() if p.is_file())
    )


def find_recordings(inputs: Iterable[str | Path], group_splits: bool = True) -> list[list[Path]]:
    """Expand files, directories and globs into recordings (each a list of files).

    A ROS 2 bag directory is one recording; an RLDS or LeRobot dataset directory is one recording
    per episode (addressed ``DIR#SELECTOR``, see :mod:`huron_data.readers.episodic`). Other directories are searched
    recursively. ROS 1 bags named ``<prefix>_<N>.bag`` that follow each other in
    time (rosbag record --split) are grouped into one recording.
    """
    paths: list[Path] = []
    for item in map(str, inputs):
        matches = sorted(glob.glob(item)) if any(ch in item for ch in "*?[") else [item]
        if not matches:
            raise UsageError(f"input {item!r} matches no file")
        for m in matches:
            p = Path(m)
            episodes = [p] if parse_address(p) else episode_addresses(p)
            if episodes is not None:  # an RLDS / LeRobot dataset: one recording per episode
                paths.extend(episodes)
                continue
            if not p.exists():
                raise UsageError(f"input {p} does not exist")
            if not (p.is_file() or p.is_dir()):
                raise UsageError(
                    f"input {p} is {_kind_of(p)}, not a recording file or directory; give files or directories"
                )
            if p.is_dir() and not _is_ros2_dir(p):
                found = sorted(
                    q
                    for q in p.rglob("*")
                    if (q.is_file() and q.suffix in RECORDING_SUFFIXES and not _is_ros2_dir(q.parent))
                    or _is_ros2_dir(q)
                )
                if not found:
                    raise UsageError(
                        f"directory {p} holds no recording (.bag, .mcap, .db3 or a ROS 2 bag directory) and is not an "
                        "episode dataset (RLDS: dataset_info.json + features.json; LeRobot: meta/info.json)"
                    )
                paths.extend(found)
            else:
                paths.append(p)
    seen: set[Path] = set()
    unique = []
    for p in paths:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(p)
    if not group_splits:
        return [[p] for p in unique]
    return _group_splits(unique)


def _group_splits(paths: list[Path]) -> list[list[Path]]:
    groups: dict[tuple[Path, str], list[tuple[int, Path]]] = {}
    order: list[Path | tuple[Path, str]] = []
    for p in paths:
        m = _SPLIT.match(p.name) if p.is_file() else None
        if m:
            key = (p.parent.resolve(), m.group("prefix"))
            if key not in groups:
                groups[key] = []
                order.append(key)
            groups[key].append((int(m.group("index")), p))
        else:
            order.append(p)
    out: list[list[Path]] = []
    for item in order:
        if isinstance(item, Path):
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


def recording_name(files: list[Path]) -> str:
    """The name an episode id is made from: the split prefix, the directory name or the file stem."""
    first = files[0]
    address = parse_address(first)
    if address is not None:
        return episode_name(address)
    if len(files) > 1:
        m = _SPLIT.match(first.name)
        return m.group("prefix") if m else first.stem
    return first.name if first.is_dir() else first.stem


def sidecar_labels(files: list[Path]) -> dict[str, str]:
    """Labels from ``<recording>.labels.yaml`` (or ``.yml`` / ``.json``) beside the recording, if any."""
    first = files[0]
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


def source_size(files: Iterable[Path | str]) -> int:
    """Bytes of a recording's files (every file of a ROS 2 bag directory)."""
    total = 0
    for p in map(Path, files):
        address = parse_address(p)
        if address is not None:
            total += episode_size(address)
            continue
        total += sum(q.stat().st_size for q in p.rglob("*") if q.is_file()) if p.is_dir() else p.stat().st_size
    return total


def source_mtime_ns(path: Path) -> int:
    """Modification time of a source: the file or directory, or the files an episode-dataset episode is read from."""
    address = parse_address(path)
    return episode_mtime_ns(address) if address is not None else Path(path).stat().st_mtime_ns


__all__ = ["find_recordings", "recording_name", "sidecar_labels", "source_mtime_ns", "source_size"]
