"""Typed metadata of a dataset: the manifest and each episode's ``episode.json``.

Every key of these documents is owned by one class here; the rest of huron-data
reads attributes (``meta.counts.frames["spherical"]``), never ``.get`` chains.
Each class converts to and from its JSON object (``to_json`` / ``from_json``);
:meth:`Manifest.load` checks the file against the declared JSON schema
(``schemas/manifest.schema.json``) and the format-version policy
(:data:`huron_data.format.versions.DATASET`) before building the objects, and
:meth:`Manifest.write` replaces the file atomically.

::

    m = Manifest.load(root)
    m.complete_ids                      # sorted ids of complete episodes
    meta = m.episodes["episode_000"]    # EpisodeMeta (or FailedEpisode)
    meta.counts.rows("scan"), meta.counts.frames, meta.cameras["fisheye"].fx
    peds = m.derived["pedestrians"]     # DerivedEntry: what the pedestrians stage recorded
    peds.summary_as(PedestriansSummary).metrics.box_area_px2, peds.result("episode_000", PedestriansEpisodeResult)

The processors' results and summaries under ``derived`` are :class:`Record` classes too (one per stage
result, declared here with the other keys of the manifest; each stage names its own as its result and
summary types), read from the entry's JSON when asked for, so an entry this version does not know is kept.
"""

from __future__ import annotations

import json
import time
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import MISSING, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal, TypeVar

from huron_data import __version__
from huron_data.errors import DatasetError
from huron_data.format.io import json_text, write_bytes_atomic, write_json_atomic
from huron_data.format.layout import MANIFEST
from huron_data.format.versions import DATASET
from huron_data.storage.location import Location, is_url, resolve

if TYPE_CHECKING:
    from huron_data.cameras.models import CameraModel

TOOL_NAME = "huron-data"
CHECKSUM_NAME = "xxh3_128"


# --------------------------------------------------------------------------- pieces


@dataclass
class SourceDigest:
    """One source file (or ROS 2 bag directory) of an episode: where, how big, and its digests."""

    path: str
    name: str
    size: int
    mtime_ns: int
    xxh3_128: str
    sha256: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "path": self.path,
            "name": self.name,
            "size": self.size,
            "mtime_ns": self.mtime_ns,
            CHECKSUM_NAME: self.xxh3_128,
        }
        if self.sha256 is not None:
            out["sha256"] = self.sha256
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> SourceDigest:
        return cls(
            str(d["path"]),
            str(d["name"]),
            int(d["size"]),
            int(d.get("mtime_ns", 0)),
            str(d[CHECKSUM_NAME]),
            d.get("sha256"),
        )


@dataclass
class FileEntry:
    """Size and checksum of one file of an episode directory (the ``validate`` inventory)."""

    size: int
    xxh3_128: str

    def to_json(self) -> dict[str, Any]:
        return {"size": self.size, CHECKSUM_NAME: self.xxh3_128}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> FileEntry:
        return cls(int(d["size"]), str(d[CHECKSUM_NAME]))


@dataclass
class RoleMeta:
    """Which topic filled a role, of which type, and how it was found (``name``, ``type``, ``override``)."""

    topic: str
    msgtype: str
    how: str

    def to_json(self) -> dict[str, Any]:
        return {"topic": self.topic, "msgtype": self.msgtype, "how": self.how}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> RoleMeta:
        return cls(str(d["topic"]), str(d["msgtype"]), str(d["how"]))


@dataclass
class Counts:
    """Rows per stream table (``odometry``, ``scan``, ...) and frames per camera of one episode or a dataset."""

    tables: dict[str, int] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=dict)

    def rows(self, table: str) -> int:
        """Rows of stream table ``table`` (0 when the recording had no such stream)."""
        return self.tables.get(table, 0)

    def add(self, other: Counts) -> None:
        for k, v in other.tables.items():
            self.tables[k] = self.tables.get(k, 0) + v
        for k, v in other.frames.items():
            self.frames[k] = self.frames.get(k, 0) + v

    def to_json(self) -> dict[str, Any]:
        return {"tables": dict(self.tables), "frames": dict(self.frames)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Counts:
        return cls(
            {str(k): int(v) for k, v in d.get("tables", {}).items()},
            {str(k): int(v) for k, v in d.get("frames", {}).items()},
        )


@dataclass
class CameraMeta:
    """A camera of an episode: its model (from the profile), its topic and image files.

    ``model`` is one of :data:`huron_data.cameras.models.MODELS`: ``dual_fisheye`` (the raw image of
    a two-lens 360 degree camera, ``lenses`` and ``occlusions`` in fractions of the image),
    ``equirectangular`` (columns are bearings), ``equidistant`` (fisheye, r = f * theta, with
    ``fx``/``fy``/``cx``/``cy`` and ``fov_deg``) or ``pinhole``. ``width``/``height`` are the recorded
    images' size. :meth:`geometry` gives the pixel <-> ray model at that size or a copy's.
    Profile keys this class does not know are kept in ``extra``.
    """

    model: str
    width: int
    height: int
    frame_id: str
    topic: str = ""
    file: str = ""
    small_size: tuple[int, int] | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    fov_deg: float | None = None
    mount_height_m: float | None = None
    lenses: list[dict[str, Any]] | None = None
    occlusions: list[dict[str, Any]] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    _NUMBERS: ClassVar[tuple[str, ...]] = ("fx", "fy", "cx", "cy", "fov_deg", "mount_height_m")

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            **self.extra,
            "model": self.model,
            "width": self.width,
            "height": self.height,
            "frame_id": self.frame_id,
        }
        for k in self._NUMBERS:
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        if self.lenses is not None:
            out["lenses"] = [dict(x) for x in self.lenses]
        if self.occlusions is not None:
            out["occlusions"] = [dict(x) for x in self.occlusions]
        out.update(topic=self.topic, file=self.file, small_size=list(self.small_size) if self.small_size else None)
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> CameraMeta:
        known = {f.name for f in fields(cls)}
        small = d.get("small_size")
        lenses, occ = d.get("lenses"), d.get("occlusions")
        return cls(
            model=str(d["model"]),
            width=int(d["width"]),
            height=int(d["height"]),
            frame_id=str(d.get("frame_id", "")),
            topic=str(d.get("topic", "")),
            file=str(d.get("file", "")),
            small_size=(int(small[0]), int(small[1])) if small else None,
            **{k: (float(d[k]) if d.get(k) is not None else None) for k in cls._NUMBERS},
            lenses=[dict(x) for x in lenses] if lenses is not None else None,
            occlusions=[dict(x) for x in occ] if occ is not None else None,
            extra={k: v for k, v in d.items() if k not in known},
        )

    def geometry(self, width: int | None = None, height: int | None = None) -> CameraModel:
        """The camera's pixel <-> ray model for its images (or a copy of ``width`` x ``height``).

        Raises :class:`huron_data.cameras.CameraModelError` (a ``ValueError``) naming the key at fault.
        """
        from huron_data.cameras.models import model_from_params

        return model_from_params(self.to_json(), width, height)


@dataclass
class Extrinsics:
    """The episode's static transforms: from ``/tf_static`` or the profile; edges ``{parent, child, xyz, quat}``."""

    source: str
    base_frame: str
    edges: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"source": self.source, "base_frame": self.base_frame, "edges": list(self.edges)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Extrinsics:
        return cls(str(d["source"]), str(d.get("base_frame", "base_link")), list(d.get("edges", [])))


# --------------------------------------------------------------------------- episodes


@dataclass
class EpisodeMeta:
    """A complete episode: ``episodes/<id>/episode.json``, and its entry in the manifest."""

    episode_id: str
    kind: str
    start_ns: int
    end_ns: int
    distance_m: float
    roles: dict[str, RoleMeta]
    counts: Counts
    cameras: dict[str, CameraMeta]
    tables: list[str]
    extrinsics: Extrinsics
    options: dict[str, Any]
    labels: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    sources: list[SourceDigest] = field(default_factory=list)
    task_key: str = ""
    files: dict[str, FileEntry] = field(default_factory=dict)
    seconds: float = 0.0
    tool_version: str = __version__
    last_failure: str | None = None  # a later failed attempt at this episode (the complete one stays)
    # set when the source had no time stamps (RLDS, LeRobot copies): times are derived, step index / this rate
    times_derived_hz: float | None = None
    # the episode's directory relative to the dataset root, when it is not ``episodes/<episode_id>``: on object
    # storage (no rename) a re-conversion is written beside the old one and the manifest switched to it
    dir: str | None = None

    status: ClassVar[Literal["complete"]] = "complete"

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "episode_id": self.episode_id,
            "status": self.status,
            "tool_version": self.tool_version,
            "kind": self.kind,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "roles": {k: v.to_json() for k, v in self.roles.items()},
            "counts": self.counts.to_json(),
            "cameras": {k: v.to_json() for k, v in self.cameras.items()},
            "tables": list(self.tables),
            "extrinsics": self.extrinsics.to_json(),
            "labels": dict(self.labels),
            "options": dict(self.options),
            "warnings": list(self.warnings),
            "sources": [s.to_json() for s in self.sources],
            "task_key": self.task_key,
            "files": {k: v.to_json() for k, v in self.files.items()},
            "seconds": self.seconds,
        }
        if self.last_failure is not None:
            out["last_failure"] = self.last_failure
        if self.times_derived_hz is not None:
            out["times_derived_hz"] = self.times_derived_hz
        if self.dir is not None:
            out["dir"] = self.dir
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> EpisodeMeta:
        return cls(
            episode_id=str(d["episode_id"]),
            kind=str(d["kind"]),
            start_ns=int(d["start_ns"]),
            end_ns=int(d["end_ns"]),
            distance_m=float(d["distance_m"]),
            roles={k: RoleMeta.from_json(v) for k, v in d.get("roles", {}).items()},
            counts=Counts.from_json(d.get("counts", {})),
            cameras={k: CameraMeta.from_json(v) for k, v in d.get("cameras", {}).items()},
            tables=list(d.get("tables", [])),
            extrinsics=Extrinsics.from_json(d["extrinsics"]),
            options=dict(d.get("options", {})),
            labels={str(k): str(v) for k, v in d.get("labels", {}).items()},
            warnings=list(d.get("warnings", [])),
            sources=[SourceDigest.from_json(s) for s in d.get("sources", [])],
            task_key=str(d.get("task_key", "")),
            files={k: FileEntry.from_json(v) for k, v in d.get("files", {}).items()},
            seconds=float(d.get("seconds", 0.0)),
            tool_version=str(d.get("tool_version", "")),
            last_failure=d.get("last_failure"),
            times_derived_hz=float(d["times_derived_hz"]) if d.get("times_derived_hz") is not None else None,
            dir=str(d["dir"]) if d.get("dir") is not None else None,
        )

    @classmethod
    def load(cls, path: Path | Location) -> EpisodeMeta:
        """Read an ``episode.json`` (a file, or an object on object storage: one GET); a missing or malformed one
        is a :class:`DatasetError` naming it."""
        if isinstance(path, Location) and not path.is_local:
            from huron_data.storage.access import read_object

            data = read_object(path)
            if data is None:
                raise cls._unreadable(path.url, FileNotFoundError(f"no object {path.url}"))
            return cls.parse(data, path.url)
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as err:
            raise cls._unreadable(path, err) from err
        return cls.parse(text, path)

    @classmethod
    def parse(cls, text: str | bytes, where: Path | str) -> EpisodeMeta:
        """An ``episode.json`` from its bytes (read from a file or an object at ``where``, which errors name)."""
        try:
            return cls.from_json(json.loads(text))
        except (ValueError, KeyError, TypeError) as err:
            raise cls._unreadable(where, err) from err

    @staticmethod
    def _unreadable(where: Path | str, err: Exception) -> DatasetError:
        return DatasetError(
            f"{where} is missing or unreadable ({type(err).__name__}: {err}); run `huron-data validate` on the dataset"
        )

    def write(self, path: Path) -> None:
        write_json_atomic(path, self.to_json())


@dataclass
class FailedEpisode:
    """An episode whose conversion failed: recorded so that ``info`` shows it and a rerun retries it."""

    episode_id: str
    reason: str
    sources: list[SourceDigest] = field(default_factory=list)
    task_key: str = ""
    failed_ns: int = 0

    status: ClassVar[Literal["failed"]] = "failed"

    def to_json(self) -> dict[str, Any]:
        return {
            "episode_id": self.episode_id,
            "status": self.status,
            "sources": [s.to_json() for s in self.sources],
            "task_key": self.task_key,
            "reason": self.reason,
            "failed_ns": self.failed_ns,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> FailedEpisode:
        return cls(
            str(d["episode_id"]),
            str(d.get("reason", "")),
            [SourceDigest.from_json(s) for s in d.get("sources", [])],
            str(d.get("task_key", "")),
            int(d.get("failed_ns", 0)),
        )


EpisodeEntry = EpisodeMeta | FailedEpisode


# --------------------------------------------------------------------------- records: typed JSON objects


RecordT = TypeVar("RecordT", bound="Record")


@dataclass(frozen=True)
class Record:
    """A JSON object with declared keys: a frozen dataclass whose fields, in declaration order, are the keys
    (as mcap's record classes, the order is written once and both directions follow it).

    :meth:`to_json` writes every field (a nested record as its object, a tuple as a list, a
    :class:`~huron_data.options.Choice` as its value); :meth:`from_json` reads them back: a key the document
    lacks is the field's default (a document an older writer made), a key the class does not declare is
    ignored (a newer writer's, or the stage's ``options_key`` and ``run`` beside a result), and a value of
    another type is one :class:`DatasetError` naming the class and the key. A record whose keys depend on its
    values (:class:`ChainEpisodeResult`) overrides both.

    ``TABLE_ROWS`` says which keys of a stage's result count the rows of which of its tables
    (``{"detections": ("detections.camera", "detections.lidar")}``); :meth:`table_rows` adds them up, and
    ``huron-data validate`` holds them against the tables.
    """

    TABLE_ROWS: ClassVar[Mapping[str, tuple[str, ...]]] = {}

    def to_json(self) -> dict[str, Any]:
        return {f.name: _json_value(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_json(cls: type[RecordT], d: Any) -> RecordT:
        return _read_record(cls, d, cls.__name__)

    def table_rows(self) -> dict[str, int]:
        """Per table of :attr:`TABLE_ROWS`, the rows this record says it has."""
        out = {}
        for table, keys in self.TABLE_ROWS.items():
            total = 0
            for key in keys:
                value: Any = self
                for part in key.split("."):
                    value = getattr(value, part)
                total += int(value)
            out[table] = total
        return out


def _json_value(value: Any) -> Any:
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, str):
        return str(value)  # a Choice member as its value
    return value


_RECORD_TYPES: dict[type, dict[str, Any]] = {}


def _read_record(cls: type[RecordT], d: Any, where: str) -> RecordT:
    if not isinstance(d, Mapping):
        raise DatasetError(f"{where}: must be a JSON object, got {d!r}")
    if cls not in _RECORD_TYPES:
        _RECORD_TYPES[cls] = typing.get_type_hints(cls)
    hints = _RECORD_TYPES[cls]
    values: dict[str, Any] = {}
    for f in fields(cls):
        if f.name in d:
            values[f.name] = _read_value(hints[f.name], d[f.name], f"{where}.{f.name}")
        elif f.default is MISSING and f.default_factory is MISSING:
            raise DatasetError(f"{where}: the key {f.name!r} is missing")
    return cls(**values)


_KINDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def _read_value(tp: Any, value: Any, where: str) -> Any:
    """``value`` of a JSON document as the declared type ``tp`` (``int``, ``float | None``, ``tuple[str, ...]``,
    ``dict[str, int]``, a record); a value of another type is a :class:`DatasetError` naming ``where``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _read_value(inner[0], value, where) if len(inner) == 1 else value
    if isinstance(tp, type) and issubclass(tp, Record):
        return _read_record(tp, value, where)
    if origin in (tuple, list):
        if not isinstance(value, list):
            raise DatasetError(f"{where}: must be a list, got {value!r}")
        items = [_read_value(args[0], v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise DatasetError(f"{where}: must be a JSON object, got {value!r}")
        return {str(k): _read_value(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if tp in _KINDS:
        ok = isinstance(value, bool) if tp is bool else isinstance(value, str) if tp is str else None
        if ok is None:  # numbers: an integer is a float too, true and false are neither
            ok = not isinstance(value, bool) and isinstance(value, (int, float) if tp is float else int)
        if not ok:
            raise DatasetError(f"{where}: must be {_KINDS[tp]}, got {value!r}")
        return tp(value)
    return value


@dataclass(frozen=True)
class ResultStamp(Record):
    """What a per-episode stage writes beside each result: the options key it was made with and the run (the
    writer's token) whose tables hold it (:func:`huron_data.format.outputs.stage_run`)."""

    options_key: str | None = None
    run: str | None = None


# --------------------------------------------------------------------------- derived outputs


@dataclass
class DerivedEntry:
    """What a processor recorded: its options (and their key), per-episode results and a dataset summary.

    ``episodes`` maps an episode id to that episode's result and ``summary`` pools them, as the JSON objects
    the manifest holds (so an entry of a processor this version does not know, or a key a newer one added,
    is kept as it is); a processor declares their keys as :class:`Record` classes and reads them through
    :meth:`result`, :meth:`results` and :meth:`summary_as` (a value of another type is a :class:`DatasetError`
    naming its key in the entry: ``episodes.run0.rows: must be an integer, got 'x'``), writes them with
    :meth:`put` and :meth:`put_summary`. ``extra`` holds processor-specific fields (the chain's ``tables`` and ``run``,
    the graph's ``skipped``).
    """

    options: dict[str, Any] = field(default_factory=dict)
    options_key: str = ""
    episodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def result(self, episode: str, kind: type[RecordT]) -> RecordT | None:
        """The result recorded for ``episode`` as a ``kind`` (None when the entry lists no result of it)."""
        doc = self.episodes.get(episode)
        return None if doc is None else _read_record(kind, doc, f"episodes.{episode}")

    def results(self, kind: type[RecordT]) -> dict[str, RecordT]:
        """Every result, episode id -> ``kind``, in the entry's order."""
        return {eid: _read_record(kind, doc, f"episodes.{eid}") for eid, doc in self.episodes.items()}

    def stamp(self, episode: str) -> ResultStamp | None:
        """The options key and run recorded with ``episode``'s result (None when there is no result)."""
        return self.result(episode, ResultStamp)

    def summary_as(self, kind: type[RecordT]) -> RecordT:
        return _read_record(kind, self.summary, "summary")

    def run_of(self, episode: str | None) -> str | None:
        """The run whose tables hold the result of ``episode`` (None: the entry's own, for a dataset-level result
        such as the chain's); None when the entry names none."""
        if episode is None:
            run = self.extra.get("run")
            return run if isinstance(run, str) else None
        stamp = self.stamp(episode)
        return stamp.run if stamp is not None else None

    @property
    def tables(self) -> list[str]:
        """The dataset-level tables the entry lists (``extra["tables"]``, the chain's ``derived/*.parquet``)."""
        tables = self.extra.get("tables")
        return [str(t) for t in tables] if isinstance(tables, list) else []

    def put(self, episode: str, result: Record | Mapping[str, Any], stamp: ResultStamp | None = None) -> None:
        """Record ``result`` for ``episode`` (after the results already there), with ``stamp`` beside its keys."""
        doc = result.to_json() if isinstance(result, Record) else dict(result)
        self.episodes[episode] = {**doc, **(stamp.to_json() if stamp is not None else {})}

    def put_summary(self, summary: Record | Mapping[str, Any]) -> None:
        self.summary = summary.to_json() if isinstance(summary, Record) else dict(summary)

    def to_json(self) -> dict[str, Any]:
        return {
            **self.extra,
            "options": self.options,
            "options_key": self.options_key,
            "episodes": self.episodes,
            "summary": self.summary,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> DerivedEntry:
        own = {"options", "options_key", "episodes", "summary"}
        return cls(
            dict(d.get("options", {})),
            str(d.get("options_key", "")),
            dict(d.get("episodes", {})),
            dict(d.get("summary", {})),
            {k: v for k, v in d.items() if k not in own},
        )


# --------------------------------------------------------------------------- the processors' results
# (``derived.<stage>`` of the built-in processors; each stage declares them as its result and summary types)


@dataclass(frozen=True)
class DetectionCounts(Record):
    """Rows of an episode's ``detections`` table by sensor."""

    camera: int = 0
    lidar: int = 0


@dataclass(frozen=True)
class CameraFrames(Record):
    """What the image detector did with an episode's frames: seen, run on, left out by the LiDAR gate, and the
    network passes that took."""

    frames: int = 0
    detected: int = 0
    gated_out: int = 0
    passes: int = 0


@dataclass(frozen=True)
class PedestriansEpisodeResult(Record):
    """``derived.pedestrians.episodes.<id>``: the tracks, Table IV sums and counts (so episodes pool exactly)
    and means of one episode, what produced them and where."""

    tracks: int = 0
    track_seconds: float = 0.0
    rows: int = 0
    interactions: int = 0
    distance_sum: float = 0.0
    distance_n: int = 0
    area_sum: float = 0.0
    area_n: int = 0
    offset_sum: float = 0.0
    offset_n: int = 0
    mean_distance_m: float | None = None
    box_area_px2: float | None = None
    center_offset_px: float | None = None
    sources: tuple[str, ...] = ()
    detector: str = ""
    image_detector: str | None = None
    tracks_from: str = ""  # what produced the tracks, in words: "fused: hog + LiDAR legs"
    lidar_detector: bool = False
    frame: str = ""
    detections: DetectionCounts = field(default_factory=DetectionCounts)
    suppressed_static_tracks: int = 0
    camera_frames: CameraFrames = field(default_factory=CameraFrames)

    TABLE_ROWS: ClassVar[Mapping[str, tuple[str, ...]]] = {
        "pedestrians": ("rows",),
        "detections": ("detections.camera", "detections.lidar"),
    }


@dataclass(frozen=True)
class TableIVMetrics(Record):
    """The paper's Table IV interaction metrics (None where nothing was measured)."""

    mean_distance_m: float | None = None
    box_area_px2: float | None = None
    center_offset_px: float | None = None


@dataclass(frozen=True)
class PedestriansSummary(Record):
    """``derived.pedestrians.summary``: the episodes' results pooled."""

    interactions: int = 0
    tracks: int = 0
    track_seconds: float = 0.0
    metrics: TableIVMetrics = field(default_factory=TableIVMetrics)
    sources: tuple[str, ...] = ()
    tracks_from: dict[str, int] = field(default_factory=dict)  # what produced the tracks -> episodes
    episodes: int = 0


@dataclass(frozen=True)
class TagsEpisodeResult(Record):
    """``derived.tags.episodes.<id>``: the frames searched and the tags found, posed and written in one
    episode; ``unsized`` counts the detections of tags without a size by id, ``dropped`` those whose pose
    missed the corners; ``base_frame``: the camera's extrinsics put the tags in ``base_link`` too."""

    frames: int = 0
    detections: int = 0
    frames_with_tags: int = 0
    tags: tuple[int, ...] = ()
    second_pass: int = 0
    unsized: dict[str, int] = field(default_factory=dict)
    dropped: int = 0
    median_reprojection_px: float | None = None
    median_side_px: float | None = None
    base_frame: bool = False

    TABLE_ROWS: ClassVar[Mapping[str, tuple[str, ...]]] = {"tag_detections": ("detections",)}


@dataclass(frozen=True)
class TagsSummary(Record):
    """``derived.tags.summary``: the episodes' results pooled."""

    episodes: int = 0
    frames: int = 0
    detections: int = 0
    tags: tuple[int, ...] = ()
    second_pass: int = 0
    unsized: dict[str, int] = field(default_factory=dict)
    dropped: int = 0


@dataclass(frozen=True)
class GraphEpisodeResult(Record):
    """``derived.graph.episodes.<id>``: the rows of the episode's three graph tables."""

    nodes: int = 0
    edges: int = 0
    tags: int = 0

    TABLE_ROWS: ClassVar[Mapping[str, tuple[str, ...]]] = {
        "graph_nodes": ("nodes",),
        "graph_edges": ("edges",),
        "graph_tags": ("tags",),
    }


@dataclass(frozen=True)
class GraphSummary(Record):
    """``derived.graph.summary``: the episodes' results summed."""

    episodes: int = 0
    nodes: int = 0
    edges: int = 0
    tags: int = 0


@dataclass(frozen=True)
class ChainEpisodeResult(Record):
    """``derived.chains.episodes.<id>``: ``{"anchors": n}`` for an episode the chain used, ``{"skipped": why}``
    for one it could not (no tag detections, no such camera)."""

    anchors: int | None = None
    skipped: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"skipped": self.skipped} if self.skipped is not None else {"anchors": self.anchors}


@dataclass(frozen=True)
class ChainSummary(Record):
    """``derived.chains.summary``: the rows of the three chain tables and what the chaining left out; the
    options' ``detections`` and the tags stage's state (:func:`~huron_data.processors.tags.table.tags_state`)
    the anchors were made with."""

    episodes: int = 0
    anchors: int = 0
    matches: int = 0
    matches_with_pairs: int = 0
    dropped_matches: int = 0
    pairs_available: int = 0
    pairs: int = 0
    episodes_without_tags: tuple[str, ...] = ()
    episodes_without_camera: tuple[str, ...] = ()
    tags_in_one_episode: tuple[int, ...] = ()
    detections: str = ""
    tags_state: str = ""

    TABLE_ROWS: ClassVar[Mapping[str, tuple[str, ...]]] = {
        "chain_anchors": ("anchors",),
        "chain_matches": ("matches",),
        "chain_pairs": ("pairs",),
    }


@dataclass
class DatasetCounts:
    """Totals over the complete episodes (what ``info`` prints first)."""

    episodes: int = 0
    failed: int = 0
    hours: float = 0.0
    km: float = 0.0
    frames: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "episodes": self.episodes,
            "failed": self.failed,
            "hours": self.hours,
            "km": self.km,
            "frames": dict(self.frames),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> DatasetCounts:
        return cls(
            int(d.get("episodes", 0)),
            int(d.get("failed", 0)),
            float(d.get("hours", 0.0)),
            float(d.get("km", 0.0)),
            {str(k): int(v) for k, v in d.get("frames", {}).items()},
        )


# --------------------------------------------------------------------------- the manifest


@dataclass
class Manifest:
    """``manifest.json``: the single authority on which episodes are complete, and what processors recorded."""

    created_ns: int = field(default_factory=time.time_ns)
    updated_ns: int = 0
    profile: str | None = None
    options: dict[str, Any] = field(default_factory=dict)
    episodes: dict[str, EpisodeEntry] = field(default_factory=dict)
    counts: DatasetCounts = field(default_factory=DatasetCounts)
    derived: dict[str, DerivedEntry] = field(default_factory=dict)
    tool_version: str = __version__
    format_version: int = DATASET.current

    # ------------------------------------------------------------------ queries
    @property
    def complete(self) -> dict[str, EpisodeMeta]:
        return {k: v for k, v in self.episodes.items() if isinstance(v, EpisodeMeta)}

    @property
    def complete_ids(self) -> list[str]:
        return sorted(self.complete)

    @property
    def failed(self) -> dict[str, FailedEpisode]:
        return {k: v for k, v in self.episodes.items() if isinstance(v, FailedEpisode)}

    def iter_complete(self) -> Iterator[EpisodeMeta]:
        for eid in self.complete_ids:
            yield self.episodes[eid]  # type: ignore[misc]

    # ------------------------------------------------------------------ updates
    def summarize(self) -> None:
        """Recompute :attr:`counts` from the episodes."""
        complete = [e for _, e in sorted(self.complete.items())]  # sums that do not depend on the order of commits
        frames = Counts()
        for e in complete:
            frames.add(Counts(frames=e.counts.frames))
        self.counts = DatasetCounts(
            episodes=len(complete),
            failed=len(self.failed),
            hours=sum(e.duration_s for e in complete) / 3600.0,
            km=sum(e.distance_m for e in complete) / 1000.0,
            frames=frames.frames,
        )

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> dict[str, Any]:
        return {
            **DATASET.stamp(),
            "tool": {"name": TOOL_NAME, "version": self.tool_version},
            "created_ns": self.created_ns,
            "updated_ns": self.updated_ns,
            "profile": self.profile,
            "options": self.options,
            "episodes": {k: v.to_json() for k, v in sorted(self.episodes.items())},
            "counts": self.counts.to_json(),
            "derived": {k: v.to_json() for k, v in self.derived.items()},
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Manifest:
        episodes: dict[str, EpisodeEntry] = {}
        for eid, e in d["episodes"].items():
            episodes[eid] = EpisodeMeta.from_json(e) if e["status"] == "complete" else FailedEpisode.from_json(e)
        return cls(
            created_ns=int(d["created_ns"]),
            updated_ns=int(d["updated_ns"]),
            profile=d.get("profile"),
            options=dict(d.get("options", {})),
            episodes=episodes,
            counts=DatasetCounts.from_json(d.get("counts", {})),
            derived={k: DerivedEntry.from_json(v) for k, v in d.get("derived", {}).items()},
            tool_version=str(d["tool"]["version"]),
            format_version=int(d["format_version"]),
        )

    @classmethod
    def load(cls, root: Path | str | Location) -> Manifest:
        """Read and check ``root/manifest.json``; every error names the directory and says what to do.

        ``root`` may be a location on object storage (a :class:`~huron_data.storage.location.Location`, or its URL
        with the environment's credentials): one GET of the manifest; a bucket that does not exist, a prefix that
        holds no dataset, an endpoint that does not answer and refused credentials are each one line naming the
        URL (:class:`~huron_data.storage.access.StorageError`)."""
        if isinstance(root, Location) or is_url(root):
            where = resolve(root)
            if not where.is_local:
                return cls._load_remote(where)
            root = where.path
        root = Path(root)
        path = root / MANIFEST
        if not root.exists():
            raise DatasetError(f"dataset {root} does not exist; create it with `huron-data convert INPUT... -o {root}`")
        if not path.is_file():
            raise DatasetError(
                f"{root} is not a huron-data dataset (no {MANIFEST}); "
                "convert recordings into it with `huron-data convert`"
            )
        try:
            text = path.read_text()
        except OSError as err:
            raise _not_json(path, err) from err
        return cls.parse(text, path, root)

    @classmethod
    def _load_remote(cls, root: Location) -> Manifest:
        from huron_data.storage.access import StorageError, bucket_exists, missing_bucket, read_object

        where = root.join(MANIFEST)
        data = read_object(where)
        if data is None:
            if root.is_object_store and not bucket_exists(root):
                raise missing_bucket(root)
            raise StorageError(
                f"{root.url} is not a huron-data dataset (no {MANIFEST} there): check the URL; a dataset gets there "
                "by converting locally and uploading the directory (docs/CLUSTER.md)"
            )
        return cls.parse(data, where.url, root.url)

    @classmethod
    def parse(cls, text: str | bytes, where: Path | str, root: Path | str) -> Manifest:
        """A manifest from its text, read from ``where`` (a file, or an object's URL) of the dataset ``root``: the
        JSON, the format version and the schema are checked as :meth:`load` checks them."""
        try:
            text = text.decode() if isinstance(text, bytes) else text
            doc = json.loads(text)
        except ValueError as err:
            raise _not_json(where, err) from err
        DATASET.check(doc, root)
        problems = [] if _CHECKED.get(str(where)) == text else schema_problems(doc)
        if not problems:
            _CHECKED[str(where)] = text
        if problems:
            shown = "; ".join(problems[:3]) + (f" (and {len(problems) - 3} more)" if len(problems) > 3 else "")
            raise DatasetError(f"{where} does not match the manifest schema: {shown}; re-run `huron-data convert`")
        return cls.from_json(doc)

    def write(self, root: Path | str) -> None:
        """Replace ``root/manifest.json`` atomically (temp file, fsync, rename)."""
        self.updated_ns = time.time_ns()
        self.tool_version = __version__
        path = Path(root) / MANIFEST
        text = json_text(self.to_json())
        write_bytes_atomic(path, text.encode())
        _CHECKED[str(path)] = text


def _not_json(where: Path | str, err: Exception) -> DatasetError:
    return DatasetError(f"{where} is unreadable or not JSON ({err}); restore it or re-run `huron-data convert`")


# manifest path (or URL) -> the text last written or schema-checked there by this process: a load of the same bytes is
# not checked again (the check imports jsonschema and walks the whole document, on every commit of a convert);
# any other bytes, an edit by hand or another writer's manifest, are checked as before
_CHECKED: dict[str, str] = {}


@lru_cache(maxsize=1)
def _validator() -> Any:
    import jsonschema

    from huron_data.resources import manifest_schema_path

    schema = json.loads(manifest_schema_path().read_text())
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)


def schema_problems(doc: Any) -> list[str]:
    """Every mismatch of a manifest document with ``schemas/manifest.schema.json``, as ``path: message``."""
    out = []
    for err in sorted(_validator().iter_errors(doc), key=lambda e: list(map(str, e.absolute_path))):
        where = "/".join(str(p) for p in err.absolute_path) or "(top)"
        out.append(f"{where}: {err.message}")
    return out


__all__ = [
    "CameraFrames",
    "CameraMeta",
    "ChainEpisodeResult",
    "ChainSummary",
    "Counts",
    "DatasetCounts",
    "DerivedEntry",
    "DetectionCounts",
    "EpisodeEntry",
    "EpisodeMeta",
    "Extrinsics",
    "FailedEpisode",
    "FileEntry",
    "GraphEpisodeResult",
    "GraphSummary",
    "Manifest",
    "PedestriansEpisodeResult",
    "PedestriansSummary",
    "Record",
    "ResultStamp",
    "RoleMeta",
    "SourceDigest",
    "TableIVMetrics",
    "TagsEpisodeResult",
    "TagsSummary",
    "schema_problems",
]
