"""Episode datasets (RLDS / TFDS, LeRobot) read as recordings: one source episode is one recording.

These datasets hold many episodes per directory and steps instead of topics. Convert addresses one
episode as ``DIR#SELECTOR`` (RLDS ``DIR#train:17``, LeRobot ``DIR#17``), and the episode opens as a
:class:`~huron_data.readers.recording.Recording` whose topics are made from its steps. Its source hands
the role writers of convert decoded values (:mod:`huron_data.readers.values`), not serialized messages:

=========  =====================================  ==========================================
as         topic (default ``/<feature>``)           value (the message type it stands for)
=========  =====================================  ==========================================
image      a camera role                           Encoded (CompressedImage) or Rgb (Image)
pose2d     odometry                                Pose (nav_msgs/Odometry: x, y, yaw; twist NaN)
action     ``/actions`` (all action features)      Actions (std_msgs/Float64MultiArray)
task       (none)                                  the episode's label ``task``
=========  =====================================  ==========================================

What each feature becomes, and the step rate, are the ``steps`` section of the profile
(``schemas/profiles/oxe_sac_son.yaml``); the copies carry no time stamps, so ``t_ns`` is the step
index over the rate (LeRobot: its per-frame ``timestamp``) and the episode records
``times_derived_hz``.

The formats are a table (:data:`EPISODE_FORMATS`): kind -> the reader class (``module:Class``, imported
when a dataset of that kind is read) and the files that identify its directory. A third format is one
:class:`EpisodeReader` subclass and one line there.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import import_module
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from huron_data.errors import Hint, Message, Placeholder, ReaderError, UsageError
from huron_data.readers.sources import Conn, Source, _KeyCounter
from huron_data.readers.values import Value

AS_KINDS = ("image", "pose2d", "action", "task")
ACTIONS_TOPIC = "/actions"
IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
RAW_IMAGE_TYPE = "sensor_msgs/msg/Image"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
ACTIONS_TYPE = "std_msgs/msg/Float64MultiArray"
DECODED = "decoded"  # the encoding of an episode source's connections: its data are values, not bytes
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
    kind: str  # a key of EPISODE_FORMATS: rlds | lerobot
    selector: str

    def __str__(self) -> str:
        return f"{self.directory}#{self.selector}"

    @property
    def reader(self) -> EpisodeReader:
        return episode_reader(self.kind)


# --------------------------------------------------------------------------- the formats


@dataclass(frozen=True)
class EpisodeFormat:
    """An episode dataset format: its reader (``module:Class``, imported when a dataset of it is read) and the
    files, relative to a dataset directory, that together identify one (found without importing the reader)."""

    reader: str
    markers: tuple[str, ...]
    nested: bool = False  # also found up to two levels below a directory (TFDS's DATA_DIR/<name>/<version>)


EPISODE_FORMATS: dict[str, EpisodeFormat] = {
    "rlds": EpisodeFormat("huron_data.readers.rlds:RldsReader", ("dataset_info.json", "features.json"), nested=True),
    "lerobot": EpisodeFormat("huron_data.readers.lerobot:LeRobotReader", ("meta/info.json",)),
}
"""Episode dataset kind -> its format, tried in this order. A format is one :class:`EpisodeReader` and one line."""


class EpisodeReader(ABC):
    """What convert needs of an episode dataset format: its episodes, what identifies each (name, size,
    modification time, digests) and each episode opened as a source of decoded values."""

    kind: ClassVar[str]  # its key in EPISODE_FORMATS
    title: ClassVar[str]  # "an RLDS dataset": how messages name a dataset of this kind
    builtin_profile: ClassVar[str]  # the shipped profile with a steps section for it

    @abstractmethod
    def load(self, directory: Path) -> object:
        """The dataset's metadata, checked (a :class:`MetadataError` when it is damaged or hostile)."""

    @abstractmethod
    def addresses(self, root: Path) -> list[EpisodeAddress]:
        """Every episode, in the dataset's order; a dataset with bad metadata is one episode ``DIR#metadata``."""

    @abstractmethod
    def dataset_name(self, directory: Path) -> str:
        """The dataset's own name (what a profile's ``datasets.names`` lists), from its metadata or directory."""

    @abstractmethod
    def episode_name(self, address: EpisodeAddress) -> str:
        """The name an episode id is made from (``berkeley_gnm_sac_son_train_000017``)."""

    @abstractmethod
    def episode_size(self, address: EpisodeAddress) -> int:
        """The episode's bytes (never raises: a damaged episode fails when it is read)."""

    @abstractmethod
    def episode_mtime_ns(self, address: EpisodeAddress) -> int:
        """The newest modification time of the files the episode is read from."""

    @abstractmethod
    def episode_digest(self, address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
        """(size, mtime_ns, xxh3-128, sha256) of the episode's own bytes."""

    @abstractmethod
    def open_episode(self, address: EpisodeAddress, steps: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
        """The episode as a source of decoded values, as the profile's ``steps`` section maps its features."""


@cache
def episode_reader(kind: str) -> EpisodeReader:
    """The reader of episode datasets of ``kind`` (its module imported on first use)."""
    found = EPISODE_FORMATS.get(kind)
    if found is None:
        raise UsageError(f"unknown episode dataset kind {kind!r}; kinds: {', '.join(EPISODE_FORMATS)}")
    module, _, name = found.reader.partition(":")
    reader: EpisodeReader = getattr(import_module(module), name)()
    return reader


def dataset_kind(directory: Path) -> str | None:
    """The kind of the episode dataset at ``directory`` (a key of :data:`EPISODE_FORMATS`), else None."""
    directory = Path(directory)
    if not directory.is_dir():
        return None
    for kind, fmt in EPISODE_FORMATS.items():
        if all((directory / marker).is_file() for marker in fmt.markers):
            return kind
    return None


def dataset_root(directory: Path) -> Path | None:
    """The episode dataset at ``directory``, or the one dataset of a nested format below it as TFDS lays out its
    data directory (``DATA_DIR/berkeley_gnm_sac_son/0.1.0``, up to two levels down)."""
    directory = Path(directory)
    if dataset_kind(directory):
        return directory
    nested = {kind for kind, fmt in EPISODE_FORMATS.items() if fmt.nested}
    level = [directory]
    for _ in range(2):
        level = [p for d in level if d.is_dir() for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")]
        found = [p for p in level if dataset_kind(p) in nested]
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


def episode_addresses(directory: Path) -> list[EpisodeAddress] | None:
    """Every episode of the episode dataset at (or, TFDS's layout, below) ``directory``; None: not such a dataset."""
    root = dataset_root(directory)
    kind = dataset_kind(root) if root is not None else None
    if root is None or kind is None:
        return None
    return episode_reader(kind).addresses(root)


# --------------------------------------------------------------------------- an episode as a source


@dataclass
class EpisodeSteps:
    """What a reader makes of one source episode: per-topic values at derived times, labels, warnings."""

    times_ns: np.ndarray  # int64, one per step
    rate_hz: float
    topics: dict[str, str]  # topic -> the message type its values stand for
    values: Iterator[tuple[int, str, Value]]  # (t_ns, topic, value), in time order
    labels: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


class EpisodeSource(Source):
    """A :class:`~huron_data.readers.sources.Source` over one episode's steps: it yields decoded values
    (:meth:`iter_values`), its connections have the encoding ``decoded``."""

    def __init__(self, path: Path, keys: _KeyCounter, steps: EpisodeSteps) -> None:
        self.path = path
        self.warnings = list(steps.warnings)
        self.labels = dict(steps.labels)
        self.rate_hz = steps.rate_hz
        steps_n = len(steps.times_ns)
        self.conns = [
            Conn(keys.take(), topic, msgtype, steps_n, "none", "", DECODED, None)
            for topic, msgtype in steps.topics.items()
        ]
        times = steps.times_ns
        self.start_ns = int(times[0]) if len(times) else None
        self.end_ns = int(times[-1]) if len(times) else None
        self.message_count = sum(c.count for c in self.conns)
        self._values: Iterator[tuple[int, str, Value]] | None = steps.values

    def iter_values(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, Value]]:
        """(t_ns, connection key, value) of ``conns``, in time order; once per opening."""
        if self._values is None:
            raise ReaderError(f"{self.path}: an episode's steps are read once per opening; open it again")
        values, self._values = self._values, None
        keys = {c.topic: c.key for c in conns}
        for t_ns, topic, value in values:
            key = keys.get(topic)
            if key is not None:
                yield t_ns, key, value

    def iter_raw(self, conns: Sequence[Conn]) -> Iterator[tuple[int, int, bytes | memoryview]]:
        raise ReaderError(
            f"{self.path}: an episode's steps are decoded values, not serialized messages; read them with "
            "Recording.iter_messages (each message's value) or Recording.deserialize"
        )

    def close(self) -> None:
        self._values = None


def open_episode(address: EpisodeAddress, steps: StepsSpec | None, keys: _KeyCounter) -> EpisodeSource:
    """The episode at ``address`` as a source; ``steps`` is the profile's steps section (required)."""
    reader = address.reader
    if address.selector == WHOLE_DATASET:  # a dataset with bad metadata: its error, whatever the profile
        reader.load(address.directory)
        raise ReaderError(
            f"{address}: the dataset's metadata reads now; convert {address.directory} itself to list its episodes"
        )
    if steps is None:
        raise ReaderError(
            Message(
                f"{address.directory} is {reader.title}: its episodes have steps, not topics, and carry no time "
                "stamps, so convert needs a profile with a steps section that maps its features to roles and states "
                f"the step rate: use the built-in profile {reader.builtin_profile!r} or your own (docs/INTEROP.md): "
                "pass ",
                Hint("profile", Placeholder("FILE")),
            )
        )
    return reader.open_episode(address, steps, keys)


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
    "ACTIONS_TOPIC",
    "ACTIONS_TYPE",
    "DECODED",
    "EPISODE_FORMATS",
    "IMAGE_TYPE",
    "ODOMETRY_TYPE",
    "RAW_IMAGE_TYPE",
    "WHOLE_DATASET",
    "EpisodeAddress",
    "EpisodeFormat",
    "EpisodeReader",
    "EpisodeSource",
    "EpisodeSteps",
    "FeatureRole",
    "MetadataError",
    "StepsSpec",
    "check_steps",
    "dataset_kind",
    "dataset_root",
    "episode_addresses",
    "episode_reader",
    "inside",
    "newest_mtime_ns",
    "one_line",
    "open_episode",
    "parse_address",
    "pose_indices",
    "show",
]
