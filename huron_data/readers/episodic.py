"""Episode datasets (RLDS / TFDS, LeRobot) read as recordings: one source episode is one recording.

These datasets hold many episodes per directory and steps instead of topics. Convert addresses one
episode as ``DIR#SELECTOR`` (RLDS ``DIR#train:17``, LeRobot ``DIR#17``), and the episode opens as a
:class:`~huron_data.readers.recording.Recording` whose messages are synthesized from its steps, so
the role writers of convert work on them unchanged:

=========  =====================================  ==========================================
as         topic (default ``/<feature>``)           message (ROS 1 encoding)
=========  =====================================  ==========================================
image      a camera role                           sensor_msgs/CompressedImage (JPEG / PNG)
pose2d     odometry                                nav_msgs/Odometry (x, y, yaw; twist NaN)
action     ``/actions`` (all action features)      std_msgs/Float64MultiArray, one dim per feature
task       (none)                                  the episode's label ``task``
=========  =====================================  ==========================================

What each feature becomes, and the step rate, are the ``steps`` section of the profile
(``schemas/profiles/oxe_sac_son.yaml``); the copies carry no time stamps, so ``t_ns`` is the step
index over the rate (LeRobot: its per-frame ``timestamp``) and the episode records
``times_derived_hz``.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from huron_data.errors import ReaderError
from huron_data.format.ros1_image import Ros1CompressedImage
from huron_data.readers.sources import Conn, Source, _KeyCounter

AS_KINDS = ("image", "pose2d", "action", "task")
ACTIONS_TOPIC = "/actions"
ODOM_FRAME, BASE_FRAME = "odom", "base_link"
IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
ACTIONS_TYPE = "std_msgs/msg/Float64MultiArray"
_ADDRESS = re.compile(r"^(?P<dir>.+)#(?P<selector>[A-Za-z0-9_.:-]+)$")


# --------------------------------------------------------------------------- the profile's steps section


@dataclass(frozen=True, slots=True)
class FeatureRole:
    """What one feature of an episode dataset becomes (the profile's ``steps.features.<name>``)."""

    name: str
    kind: str  # image | pose2d | action | task
    topic: str
    fields: tuple[str, ...] = ()  # pose2d: the element names of the vector, in order (x, y, yaw among them)


@dataclass(frozen=True, slots=True)
class StepsSpec:
    """The profile's ``steps`` section: the step rate and what each feature becomes."""

    rate_hz: float | None
    features: dict[str, FeatureRole] = field(default_factory=dict)

    @property
    def period_ns(self) -> int:
        if not self.rate_hz:
            raise ReaderError("the profile's steps section states no rate_hz; add it (steps per second)")
        return int(round(1e9 / self.rate_hz))


def check_steps(raw: Any, problems: list[str]) -> StepsSpec | None:
    """Validate a profile's ``steps`` section (``None`` when absent), appending every problem to ``problems``."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        problems.append("steps must be a mapping {rate_hz, features}")
        return None
    for key in sorted(set(raw) - {"rate_hz", "features", "description"}):
        problems.append(f"steps.{key} is not a known key (known: description, features, rate_hz)")
    rate = raw.get("rate_hz")
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0):
        problems.append(f"steps.rate_hz must be a positive number of steps per second, got {rate!r}")
        rate = None
    features: dict[str, FeatureRole] = {}
    raw_features = raw.get("features")
    if not isinstance(raw_features, dict) or not raw_features:
        problems.append("steps.features must be a non-empty mapping feature -> {as, topic, fields}")
        raw_features = {}
    for name, spec in raw_features.items():
        where = f"steps.features.{name}"
        if not isinstance(spec, dict):
            problems.append(f"{where} must be a mapping such as {{as: image}}")
            continue
        for key in sorted(set(spec) - {"as", "topic", "fields"}):
            problems.append(f"{where}.{key} is not a known key (known: as, fields, topic)")
        kind = spec.get("as")
        if kind not in AS_KINDS:
            problems.append(f"{where}.as is {kind!r}; expected one of {', '.join(AS_KINDS)}")
            continue
        topic = spec.get("topic", ACTIONS_TOPIC if kind == "action" else f"/{name}")
        if not isinstance(topic, str) or not topic.startswith("/"):
            problems.append(f"{where}.topic must be a topic name starting with '/', got {topic!r}")
            continue
        fields = spec.get("fields", [])
        if kind == "pose2d":
            if not isinstance(fields, list) or not {"x", "y", "yaw"} <= set(fields):
                problems.append(f"{where}.fields must name the vector's elements in order, x, y and yaw among them")
                continue
        elif fields:
            problems.append(f"{where}.fields applies to pose2d features only")
        features[str(name)] = FeatureRole(str(name), kind, topic, tuple(str(f) for f in fields))
    return StepsSpec(float(rate) if rate is not None else None, features)


# --------------------------------------------------------------------------- untrusted metadata

WHOLE_DATASET = "metadata"  # the selector of the one failing episode that stands for a dataset with bad metadata


class MetadataError(ReaderError):
    """An episode dataset's metadata is damaged, hostile or disagrees with its files (a count, a type, a path that
    leaves the directory). The dataset is then listed as one episode, ``DIR#metadata``, whose conversion fails with
    this message: the dataset fails as one input, and the other inputs of the same convert still convert."""


def inside(root: Path, path: Path) -> bool:
    """Whether ``path`` resolves, symlinks followed, to ``root`` (resolved) or below it."""
    try:
        Path(path).resolve().relative_to(root)
    except (ValueError, OSError, RuntimeError):  # outside, unreadable, a symlink loop
        return False
    return True


def one_line(err: BaseException | str) -> str:
    """A foreign library's message on one line (some span several)."""
    return " ".join(str(err).split())


def show(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters: a hostile value does not make a message long."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


# --------------------------------------------------------------------------- addresses


@dataclass(frozen=True, slots=True)
class EpisodeAddress:
    """One episode of an episode dataset: its directory, the dataset's kind and the episode's selector."""

    directory: Path
    kind: str  # rlds | lerobot
    selector: str

    def __str__(self) -> str:
        return f"{self.directory}#{self.selector}"


def dataset_kind(directory: Path) -> str | None:
    """``rlds`` | ``lerobot`` for an episode dataset directory, else None."""
    directory = Path(directory)
    if not directory.is_dir():
        return None
    if (directory / "dataset_info.json").is_file() and (directory / "features.json").is_file():
        return "rlds"
    if (directory / "meta" / "info.json").is_file():
        return "lerobot"
    return None


def dataset_root(directory: Path) -> Path | None:
    """The episode dataset at ``directory``, or the one RLDS dataset below it as TFDS lays out its data
    directory (``DATA_DIR/berkeley_gnm_sac_son/0.1.0``, up to two levels down)."""
    directory = Path(directory)
    if dataset_kind(directory):
        return directory
    level = [directory]
    for _ in range(2):
        level = [p for d in level if d.is_dir() for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")]
        found = [p for p in level if dataset_kind(p) == "rlds"]
        if len(found) == 1:
            return found[0]
        if found:
            return None
    return None


def parse_address(path: str | Path) -> EpisodeAddress | None:
    """The episode address ``DIR#SELECTOR`` in ``path``, or None for any other path."""
    text = str(path)
    m = _ADDRESS.match(text)
    if m is None or Path(text).exists():
        return None
    directory = Path(m["dir"])
    kind = dataset_kind(directory)
    return EpisodeAddress(directory, kind, m["selector"]) if kind else None


def _reader(kind: str) -> Any:
    if kind == "rlds":
        from huron_data.readers import rlds

        return rlds
    from huron_data.readers import lerobot

    return lerobot


def episode_addresses(directory: Path) -> list[Path] | None:
    """Every episode of the episode dataset at ``directory`` as an address path (None: not such a dataset)."""
    root = dataset_root(directory)
    if root is None:
        return None
    kind = dataset_kind(root)
    if kind is None:
        return None
    return [Path(str(a)) for a in _reader(kind).addresses(root)]


def episode_name(address: EpisodeAddress) -> str:
    """The name an episode id is made from (``berkeley_gnm_sac_son_train_000017``)."""
    return str(_reader(address.kind).episode_name(address))


def episode_size(address: EpisodeAddress) -> int:
    """The bytes of the episode (RLDS: its record; LeRobot: its share of the data and video files)."""
    return int(_reader(address.kind).episode_size(address))


def episode_mtime_ns(address: EpisodeAddress) -> int:
    """The newest modification time of the files the episode is read from."""
    return int(_reader(address.kind).episode_mtime_ns(address))


def episode_digest(address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
    """(size, mtime_ns, xxh3-128, sha256) of the episode's own bytes."""
    return _reader(address.kind).episode_digest(address, sha256)


# --------------------------------------------------------------------------- synthetic ROS 1 messages

_U32 = struct.Struct("<I")
_HEADER = struct.Struct("<III")
_POSE = struct.Struct("<7d")
_COV = struct.Struct("<36d").pack(*([0.0] * 36))
_TWIST_NAN = struct.Struct("<6d").pack(*([math.nan] * 6))


def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def _header(seq: int, t_ns: int, frame_id: str) -> bytes:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return _HEADER.pack(seq & 0xFFFFFFFF, sec, nsec) + _string(frame_id)


def odometry_message(seq: int, t_ns: int, x: float, y: float, yaw: float) -> bytes:
    """A ROS 1 ``nav_msgs/Odometry``: the planar pose; the twist is NaN (it was not measured)."""
    pose = _POSE.pack(float(x), float(y), 0.0, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    return _header(seq, t_ns, ODOM_FRAME) + _string(BASE_FRAME) + pose + _COV + _TWIST_NAN + _COV


def image_message(seq: int, t_ns: int, frame_id: str, fmt: str, data: bytes | memoryview) -> bytes:
    """A ROS 1 ``sensor_msgs/CompressedImage``."""
    return Ros1CompressedImage.write(t_ns, frame_id, fmt, data, seq)[0]


def actions_message(parts: Sequence[tuple[str, np.ndarray]]) -> bytes:
    """A ROS 1 ``std_msgs/Float64MultiArray``: the action features concatenated, one labelled dim each."""
    dims = b"".join(_string(name) + _U32.pack(len(v)) + _U32.pack(len(v)) for name, v in parts)
    data = np.concatenate([np.asarray(v, dtype="<f8").ravel() for _, v in parts]) if parts else np.zeros(0)
    return _U32.pack(len(parts)) + dims + _U32.pack(0) + _U32.pack(len(data)) + data.astype("<f8").tobytes()


@dataclass
class EpisodeSteps:
    """What a reader makes of one source episode: per-topic messages at derived times, labels, warnings."""

    times_ns: np.ndarray  # int64, one per step
    rate_hz: float
    topics: dict[str, str]  # topic -> msgtype
    messages: Iterator[tuple[int, str, bytes]]  # (t_ns, topic, ros1 bytes), in time order
    labels: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


class EpisodeSource(Source):
    """A :class:`~huron_data.readers.sources.Source` over one episode's synthesized messages."""

    def __init__(self, path: Path, keys: _KeyCounter, steps: EpisodeSteps, counts: dict[str, int]) -> None:
        self.path = path
        self.warnings = list(steps.warnings)
        self.labels = dict(steps.labels)
        self.rate_hz = steps.rate_hz
        self.conns = [
            Conn(keys.take(), topic, msgtype, counts.get(topic, 0), "none", "", "ros1", None)
            for topic, msgtype in steps.topics.items()
        ]
        times = steps.times_ns
        self.start_ns = int(times[0]) if len(times) else None
        self.end_ns = int(times[-1]) if len(times) else None
        self.message_count = sum(c.count for c in self.conns)
        self._messages: Iterator[tuple[int, str, bytes]] | None = steps.messages

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes]]:
        if self._messages is None:
            raise ReaderError(f"{self.path}: an episode's steps are read once per opening; open it again")
        messages, self._messages = self._messages, None
        keys = {c.topic: c.key for c in conns}
        for t_ns, topic, raw in messages:
            key = keys.get(topic)
            if key is not None:
                yield t_ns, key, raw

    def close(self) -> None:
        self._messages = None


def open_episode(address: EpisodeAddress, steps: StepsSpec | None, keys: _KeyCounter) -> EpisodeSource:
    """The episode at ``address`` as a source; ``steps`` is the profile's steps section (required)."""
    if address.selector == WHOLE_DATASET:  # a dataset with bad metadata: its error, whatever the profile
        _reader(address.kind).load(address.directory)
        raise ReaderError(
            f"{address}: the dataset's metadata reads now; convert {address.directory} itself to list its episodes"
        )
    if steps is None:
        dataset = "an RLDS dataset" if address.kind == "rlds" else "a LeRobot dataset"
        builtin = "oxe_sac_son" if address.kind == "rlds" else "lerobot_sac_son"
        raise ReaderError(
            f"{address.directory} is {dataset}: its episodes have steps, not topics, and carry no time stamps, so "
            f"convert needs a profile with a steps section that maps its features to roles and states the step "
            f"rate: use the built-in profile {builtin!r} or your own (docs/INTEROP.md): pass profile=FILE"
        )
    return _reader(address.kind).open_episode(address, steps, keys)


def pose_indices(role: FeatureRole, names: Sequence[str] | None = None) -> tuple[int, int, int]:
    """Where x, y and yaw lie in a pose2d vector: by the source's element names when it has them, else by
    the profile's ``fields``."""
    order = list(names) if names and {"x", "y", "yaw"} <= set(names) else list(role.fields)
    return order.index("x"), order.index("y"), order.index("yaw")


def newest_mtime_ns(paths: Iterable[Path]) -> int:
    """The newest modification time of ``paths`` (0 when none can be read): a source's mtime never raises."""
    stamps = [0]
    for path in paths:
        try:
            stamps.append(path.stat().st_mtime_ns)
        except OSError:
            pass
    return max(stamps)


__all__ = [
    "newest_mtime_ns",
    "ACTIONS_TOPIC",
    "WHOLE_DATASET",
    "EpisodeAddress",
    "EpisodeSource",
    "EpisodeSteps",
    "FeatureRole",
    "MetadataError",
    "StepsSpec",
    "actions_message",
    "check_steps",
    "dataset_kind",
    "dataset_root",
    "episode_addresses",
    "episode_digest",
    "episode_mtime_ns",
    "episode_name",
    "episode_size",
    "image_message",
    "inside",
    "odometry_message",
    "one_line",
    "open_episode",
    "parse_address",
    "pose_indices",
    "show",
]
