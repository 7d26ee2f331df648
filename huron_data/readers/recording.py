"""Open any supported robot recording as one time-ordered message stream.

``open_recording`` detects each input by its magic bytes, opens one source per storage
file (see :mod:`huron_data.readers.sources`), builds the type stores that decode its
messages, and merges the sources of a split recording.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path, PurePath
from typing import TYPE_CHECKING

import yaml
from rosbags.rosbag1 import ReaderError as Rosbag1ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError

from huron_data.errors import Hint, Placeholder, ReaderError, UsageError
from huron_data.errors import Message as Text
from huron_data.readers import ros1scan
from huron_data.readers.episodic import DECODED, EpisodeAddress, EpisodeSource, open_episode, parse_address
from huron_data.readers.sources import (
    LIBRARY_ERRORS,
    Conn,
    McapSource,
    Ros1IndexedSource,
    Ros1ScannedSource,
    Source,
    SqliteSource,
    _KeyCounter,
    mcap_profile,
)
from huron_data.readers.typestores import TypeResolver, ros2_store_for, types_from_embedded

if TYPE_CHECKING:
    from huron_data.readers.profile import Profile
    from huron_data.readers.values import Value

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
_EXPECTED = "expected a ROS 1 bag, a ROS 2 bag directory, .db3 or .mcap"


@dataclass(slots=True, frozen=True)
class Message:
    """One raw message: topic, type (``pkg/msg/Type``), log time, serialized bytes and their encoding."""

    topic: str
    msgtype: str
    t_ns: int
    rawdata: bytes | memoryview
    encoding: str  # "ros1" | "cdr" | "decoded" (a DecodedMessage)


@dataclass(slots=True, frozen=True)
class DecodedMessage(Message):
    """A message of a source that has values, not bytes (an episode dataset's step): ``value`` is what
    :meth:`Recording.deserialize` gives (:mod:`huron_data.readers.values`); ``rawdata`` is empty."""

    value: Value | None = None


@dataclass(slots=True, frozen=True)
class TopicInfo:
    """A topic of a recording; ``definition_source`` is embedded | shipped | typestore | unknown, or decoded for
    a source that hands over values (an episode dataset's steps)."""

    name: str
    msgtype: str
    count: int
    definition_source: str


def detect_file(path: Path) -> str:
    """``ros1`` | ``mcap`` | ``sqlite`` from the first bytes of a file."""
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as err:
        raise ReaderError(f"{path} could not be read ({err.strerror}); check the path and its permissions") from err
    if not head:
        raise ReaderError(f"{path} is empty (0 bytes): the recording was never written; record it again or drop it")
    if head.startswith(ros1scan.ROS1_MAGIC):
        return "ros1"
    if head.startswith(b"#ROSBAG V"):
        version = head[9:].split(b"\n")[0].decode("ascii", "replace")
        raise ReaderError(
            f"{path} is a ROS 1 bag of format {version}; only 2.0 is supported: migrate it with `rosbag fix` first"
        )
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(SQLITE_MAGIC):
        return "sqlite"
    for magic in (ros1scan.ROS1_MAGIC, MCAP_MAGIC, SQLITE_MAGIC):
        if len(head) < len(magic) and magic.startswith(head):
            raise ReaderError(
                f"{path} is only {len(head)} bytes long and cut off inside its magic bytes; it holds no data"
            )
    raise ReaderError(f"{path} is not a recording ({_EXPECTED})")


def _read_metadata(directory: Path) -> dict:
    meta_path = directory / "metadata.yaml"
    try:
        doc = yaml.load(meta_path.read_text(encoding="utf-8"), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ReaderError(
            f"{meta_path} could not be read as YAML ({err}); restore it or pass the storage files directly"
        ) from err
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise ReaderError(
            f"{meta_path} has no 'rosbag2_bagfile_information' mapping; pass the .db3/.mcap files directly"
        )
    return info


class Recording:
    """An opened recording: its files, topics, time span, and a time-ordered message stream."""

    def __init__(
        self,
        paths: list[Path],
        kind: str,
        sources: list[Source],
        stack: ExitStack,
        ros2_store: Stores,
        msg_paths: Sequence[Path],
        warnings: list[str],
    ) -> None:
        self.paths = paths
        self.kind = kind
        self.warnings = warnings
        self._sources = sources
        self._stack = stack
        self._closed = False
        self._conns: dict[int, Conn] = {c.key: c for s in sources for c in s.conns}
        self._resolvers = {
            "ros1": TypeResolver(Stores.ROS1_NOETIC, tuple(msg_paths)),
            "cdr": TypeResolver(ros2_store, tuple(msg_paths)),
        }
        self._embedded_ok: set[int] = set()
        self._decodable: dict[tuple[str, str], bool] = {}
        for source in sources:
            self.warnings.extend(source.warnings)
            for conn in source.conns:
                resolver = self._resolvers.get(conn.encoding)
                if resolver is None or conn.definition_format == "none" or not conn.definition.strip():
                    continue
                try:
                    typs = types_from_embedded(
                        conn.definition_format, conn.definition, conn.msgtype, f"{source.path} topic {conn.topic}"
                    )
                except ReaderError as err:
                    self.warnings.append(
                        Text(
                            f"{err}; it was ignored: the type comes from the shipped .msg files or the ROS type store "
                            "(if neither has it, pass its .msg with ",
                            Hint("msg_paths", [Placeholder("DIR")]),
                            ")",
                        )
                    )
                    continue
                if conn.msgtype in typs:
                    resolver.add_embedded(typs, f"{source.path} topic {conn.topic}")
                    self._embedded_ok.add(conn.key)
        for encoding, resolver in self._resolvers.items():
            try:
                resolver.build({c.msgtype for c in self._conns.values() if c.encoding == encoding})
            except (TypesysError, ValueError, KeyError) as err:
                raise ReaderError(
                    f"{', '.join(map(str, paths))}: message definitions could not be combined ({err})"
                ) from err
            self.warnings.extend(resolver.conflicts)
        self.topics = self._summarize_topics()
        starts = [s.start_ns for s in sources if s.start_ns is not None]
        ends = [s.end_ns for s in sources if s.end_ns is not None]
        self.start_ns = min(starts) if starts else 0
        self.end_ns = max(ends) if ends else 0
        self.message_count = sum(s.message_count for s in sources)
        self.labels: dict[str, str] = {}  # labels the recording itself carries (episode datasets: task, source)
        self.times_derived_hz: float | None = None  # episode datasets: times are step index / this rate
        # episode datasets: the messages are DecodedMessage values (no bytes, never duplicates of each other)
        self.decoded = any(isinstance(s, EpisodeSource) for s in sources)

    def _summarize_topics(self) -> dict[str, TopicInfo]:
        by_topic: dict[str, list[Conn]] = {}
        for conn in self._conns.values():
            by_topic.setdefault(conn.topic, []).append(conn)
        topics = {}
        for name in sorted(by_topic):
            conns = by_topic[name]
            msgtype = conns[0].msgtype
            others = sorted({c.msgtype for c in conns} - {msgtype})
            if others:
                self.warnings.append(
                    f"topic {name} carries several message types ({msgtype}, {', '.join(others)}); "
                    f"it is listed as {msgtype}"
                )
            resolver = self._resolvers.get(conns[0].encoding)
            if conns[0].encoding == DECODED:
                source = DECODED
            elif resolver is None:
                source = "unknown"
            else:
                source = resolver.source_of(msgtype, embedded=any(c.key in self._embedded_ok for c in conns))
            topics[name] = TopicInfo(name, msgtype, sum(c.count for c in conns), source)
        return topics

    def __repr__(self) -> str:
        files = ", ".join(str(p) for p in self.paths)
        return (
            f"Recording(kind={self.kind!r}, files=[{files}], topics={len(self.topics)}, messages={self.message_count})"
        )

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close every file of the recording (idempotent)."""
        if not self._closed:
            self._closed = True
            self._stack.close()

    def _check_open(self) -> None:
        if self._closed:
            raise UsageError(f"recording {self.paths[0]} is closed; open it again with open_recording()")

    def iter_messages(self, topics: Iterable[str] | None = None) -> Iterator[Message]:
        """Raw messages of the given topics (all if None), in non-decreasing ``t_ns`` across files and topics;
        for a decoded recording, :class:`DecodedMessage` values."""
        wanted = self._wanted(topics)
        if self.decoded:
            return (
                DecodedMessage(topic, self.topics[topic].msgtype, t_ns, b"", DECODED, value)
                for t_ns, topic, value in self._iter_values(wanted)
            )
        return self._iter(wanted)

    def iter_values(self, topics: Iterable[str] | None = None) -> Iterator[tuple[int, str, Value]]:
        """(t_ns, topic, value) of a decoded recording (:attr:`decoded`: an episode dataset's steps) for the given
        topics (all if None), in time order; the values are those of :mod:`huron_data.readers.values`."""
        if not self.decoded:
            raise UsageError(
                f"recording {self.paths[0]} holds serialized messages: read them with iter_messages and deserialize"
            )
        return self._iter_values(self._wanted(topics))

    def _wanted(self, topics: Iterable[str] | None) -> list[Conn]:
        self._check_open()
        if topics is None:
            return list(self._conns.values())
        names = list(topics)
        unknown = sorted(set(names) - set(self.topics))
        if unknown:
            raise UsageError(
                f"topics {', '.join(unknown)} are not in {self.paths[0]}; it has: {', '.join(self.topics)}"
            )
        keep = set(names)
        return [c for c in self._conns.values() if c.topic in keep]

    def _iter(self, wanted: list[Conn]) -> Iterator[Message]:
        streams = []
        keys = {c.key for c in wanted}
        for source in self._sources:
            mine = [c for c in source.conns if c.key in keys]
            if mine:
                streams.append(source.iter_raw(mine))
        if not streams:
            return
        merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=itemgetter(0))
        conns = self._conns
        noted = [len(s.warnings) for s in self._sources]
        for t_ns, key, data in merged:
            conn = conns[key]
            yield Message(conn.topic, conn.msgtype, t_ns, data, conn.encoding)
        for source, n in zip(self._sources, noted):
            self.warnings.extend(source.warnings[n:])

    def _iter_values(self, wanted: list[Conn]) -> Iterator[tuple[int, str, Value]]:
        keys = {c.key for c in wanted}
        conns = self._conns
        for source in self._sources:  # an episode recording has one source: no merge
            mine = [c for c in source.conns if c.key in keys]
            if mine and isinstance(source, EpisodeSource):
                noted = len(source.warnings)
                for t_ns, key, value in source.iter_values(mine):
                    yield t_ns, conns[key].topic, value
                self.warnings.extend(source.warnings[noted:])

    def deserialize(self, msg: Message) -> object:
        """The rosbags message object (dataclass; numeric arrays as numpy) of a raw message; a
        :class:`DecodedMessage`'s value."""
        resolver = self._resolvers.get(msg.encoding)
        if resolver is None:
            if isinstance(msg, DecodedMessage):
                return msg.value
            raise ReaderError(
                f"topic {msg.topic} in {self.paths[0]} uses encoding {msg.encoding!r}; only ros1 and cdr can be decoded"
            )
        key = (msg.encoding, msg.topic)
        known = self._decodable.get(key)
        if known is None:
            decodable = resolver.source_of(msg.msgtype, embedded=False) != "unknown"
            known = self._decodable[key] = decodable or self._embedded(msg.topic)
        if not known:
            package, name = msg.msgtype.split("/")[0], msg.msgtype.split("/")[-1]
            raise ReaderError(
                f"topic {msg.topic} in {self.paths[0]} has type {msg.msgtype}, whose definition is neither in the "
                f"recording, nor in the shipped schemas/msg, nor in the ROS type store; pass its .msg with "
                f"open_recording(..., msg_paths=[DIR]) laid out as DIR/{package}/{name}.msg"
            )
        # a view into a source's chunk becomes bytes of its own: the decoded arrays (np.frombuffer) keep their
        # buffer alive, and a role writer that holds them must not keep whole chunks of images with them
        raw = bytes(msg.rawdata) if isinstance(msg.rawdata, memoryview) else msg.rawdata
        try:
            if msg.encoding == "ros1":
                return resolver.store.deserialize_ros1(raw, msg.msgtype)
            return resolver.store.deserialize_cdr(raw, msg.msgtype)
        except (SerdeError, TypesysError, *LIBRARY_ERRORS) as err:
            raise ReaderError(
                f"message on topic {msg.topic} at t={msg.t_ns} in {self.paths[0]} could not be decoded as "
                f"{msg.msgtype} ({err}); the message or its definition is corrupt"
            ) from err

    def _embedded(self, topic: str) -> bool:
        info = self.topics.get(topic)
        return info is not None and info.definition_source == "embedded"


def _as_paths(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    if isinstance(paths, (str, PurePath)):
        items = [paths]
    else:
        items = list(paths)
    if not items:
        raise UsageError("open_recording() needs at least one path (a .bag, a ROS 2 bag directory, a .db3 or a .mcap)")
    out = []
    for item in items:
        if not isinstance(item, (str, PurePath)):
            raise UsageError(f"open_recording() takes paths, got {type(item).__name__}: {item!r}")
        path = Path(item)
        if path.name == "metadata.yaml" and path.is_file():
            path = path.parent
        if not path.exists():
            raise UsageError(f"recording {path} does not exist; check the path")
        if not (path.is_file() or path.is_dir()):
            raise UsageError(
                f"recording {path} is not a regular file or a directory (a FIFO, socket or device?); "
                "give the recording's file"
            )
        out.append(path)
    return out


def _open_ros1(path: Path, keys: _KeyCounter, recover: bool) -> Source:
    with path.open("rb") as f:
        size = f.seek(0, 2)
        header = ros1scan.read_bag_header(f, path, size)
    if header.index_pos == 0 or header.index_pos >= size:
        return Ros1ScannedSource(path, keys, "was cut off (it has no index: the recorder did not close it)")
    try:
        source = Ros1IndexedSource(path, keys, recover)
    except Rosbag1ReaderError as err:
        return Ros1ScannedSource(path, keys, f"has a damaged index ({err}); it was read by scanning the chunks")
    except LIBRARY_ERRORS as err:
        if not recover:
            raise ReaderError(
                Text(
                    f"{path} has a non-standard index that rosbags cannot read ({type(err).__name__} in the index "
                    "data); pass ",
                    Hint("recover", True),
                    " to read it by scanning the chunks instead",
                )
            ) from err
        return Ros1ScannedSource(
            path, keys, f"has a non-standard index ({type(err).__name__}); it was read by scanning the chunks instead"
        )
    problem = source.index_problem
    if problem is None:
        return source
    source.close()
    if not recover:
        raise ReaderError(
            Text(
                f"{path} has an index that does not match its chunks ({problem}); reading it through the index would "
                "drop or repeat messages: pass ",
                Hint("recover", True),
                " to read it by scanning the chunks instead",
            )
        )
    return Ros1ScannedSource(
        path, keys, f"has an index that does not match its chunks ({problem}); it was read by scanning the chunks"
    )


def _open_storage_file(path: Path, keys: _KeyCounter, recover: bool) -> tuple[str, Source]:
    found = detect_file(path)
    if found == "ros1":
        return "ros1", _open_ros1(path, keys, recover)
    if found == "sqlite":
        return "ros2-sqlite3", SqliteSource(path, keys)
    kind = "ros2-mcap" if mcap_profile(path) == "ros2" else "mcap"
    return kind, McapSource(path, keys, recover)


def _directory_files(directory: Path) -> tuple[list[Path], Stores]:
    meta_path = directory / "metadata.yaml"
    if not meta_path.is_file():
        storage = sorted(p.name for p in directory.iterdir() if p.suffix in {".db3", ".mcap", ".bag"})
        hint = f"; it holds {', '.join(storage)}: pass those files directly" if storage else ""
        raise ReaderError(f"directory {directory} has no metadata.yaml, so it is not a ROS 2 bag directory{hint}")
    info = _read_metadata(directory)
    mode = str(info.get("compression_mode", "") or "").lower()
    if mode and mode != "none":
        raise ReaderError(
            f"{meta_path}: rosbag2 compression ({info.get('compression_format')}, {mode} mode) is not supported; "
            "decompress the bag first (ros2 bag convert, or rosbags-convert)"
        )
    rel = info.get("relative_file_paths")
    if not isinstance(rel, list) or not rel:
        raise ReaderError(f"{meta_path} lists no relative_file_paths; restore it or pass the storage files directly")
    files = []
    for item in rel:
        candidate = directory / PurePath(str(item)).name
        if not candidate.is_file():
            raise ReaderError(
                f"{meta_path} lists {item}, which is not in {directory}; restore the file or fix metadata.yaml"
            )
        files.append(candidate)
    version = info.get("version")
    store = ros2_store_for(info.get("ros_distro"), version if isinstance(version, int) else None)
    return files, store


def open_recording(
    paths: str | Path | Sequence[str | Path],
    *,
    recover: bool = False,
    msg_paths: Sequence[str | Path] = (),
    profile: Profile | None = None,
) -> Recording:
    """Open a ROS 1 bag (or several, read as one), a ROS 2 bag directory, a bare .db3 or a .mcap.

    ``recover`` reads ROS 1 bags whose index rosbags cannot parse by scanning their chunks.
    ``msg_paths`` adds directories of ``.msg`` files (``DIR/pkg/Type.msg``) for custom types.
    An episode of an RLDS or LeRobot dataset (``DIR#SELECTOR``, see :mod:`huron_data.readers.episodic`)
    opens with its messages made from its steps as ``profile``'s ``steps`` section says.
    """
    items = [paths] if isinstance(paths, (str, PurePath)) else list(paths)
    episode = parse_address(items[0]) if len(items) == 1 and isinstance(items[0], (str, PurePath)) else None
    if episode is not None:
        return open_episode_recording(episode, profile)
    inputs = _as_paths(paths)
    extra = [Path(p) for p in msg_paths]
    stack = ExitStack()
    try:
        keys = _KeyCounter()
        sources: list[Source] = []
        kinds: list[str] = []
        ros2_store = Stores.LATEST
        files: list[Path] = []
        for path in inputs:
            if path.is_dir():
                dir_files, ros2_store = _directory_files(path)
                for file in dir_files:
                    kind, source = _open_storage_file(file, keys, recover)
                    stack.callback(source.close)
                    sources.append(source)
                    kinds.append("ros2-mcap" if kind == "mcap" else kind)
                    files.append(file)
            else:
                kind, source = _open_storage_file(path, keys, recover)
                stack.callback(source.close)
                sources.append(source)
                kinds.append(kind)
                files.append(path)
        if len(set(kinds)) > 1:
            listing = ", ".join(f"{f} ({k})" for f, k in zip(files, kinds))
            raise UsageError(f"the files of one recording must all be of one kind; got {listing}")
        return Recording(files, kinds[0], sources, stack, ros2_store, extra, [])
    except BaseException:
        stack.close()
        raise


def open_episode_recording(address: EpisodeAddress, profile: Profile | None) -> Recording:
    """One episode of an episode dataset as a recording of decoded values, made from its steps as ``profile``'s
    ``steps`` section says (required: the error says so)."""
    keys = _KeyCounter()
    source = open_episode(address, profile.steps if profile is not None else None, keys)
    stack = ExitStack()
    stack.callback(source.close)
    rec = Recording([Path(str(address))], address.kind, [source], stack, Stores.LATEST, (), [])
    rec.labels = dict(source.labels)
    rec.times_derived_hz = source.rate_hz
    return rec
