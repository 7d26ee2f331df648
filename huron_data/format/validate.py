"""``huron-data validate``: check a dataset against its manifest, its inventories and the declared schemas.

Every file of an episode is in an inventory: ``episode.json`` → ``files`` (what convert
wrote), ``outputs.json`` (the tables processors wrote later); ``episode.json`` itself must
equal the manifest's entry, and ``derived/`` has its own ``outputs.json``. A file that is
missing, of another size, failing its checksum, unreadable, of the wrong schema or row
count, or in no inventory at all, is one problem. Every problem is collected and reported
at once, one line each, naming the file and what to do; nothing that a damaged file makes
a library raise escapes as a traceback.

A dataset on object storage (``validate_dataset("s3://bucket/ds", storage_options=...)``) is
checked the same way through what it can read: the manifest and ``episodes.parquet``, each
episode's ``episode.json`` and ``outputs.json`` against the manifest, a listing of its
directory for missing, resized and unlisted objects, table footers, schemas and rows,
frames and camera models, and with ``checksums`` every object read whole; every problem
names the object's URL. Not there: the MCAP message index of each frame (read from local
files), the per-frame length and JPEG checks of an image object whose checksum matched
(its bytes are the ones written), and the writer and layout checks of the dataset's top
(on object storage the manifest alone says what belongs to the dataset).
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DatasetError, HuronError
from huron_data.format.images import file_checksum, file_hasher, message_data_offsets
from huron_data.format.layout import (
    DERIVED_DIR,
    EPISODE_META,
    EPISODES_DIR,
    EPISODES_TABLE,
    MANIFEST,
    episode_rel_dir,
)
from huron_data.format.manifest import (
    active_writer,
    committed_episode,
    counts_differences,
    dataset_read_lock,
    episodes_table,
    episodes_table_bytes,
    foreign_entry,
)
from huron_data.format.meta import (
    CHECKSUM_NAME,
    CameraMeta,
    ChainSummary,
    DerivedEntry,
    EpisodeMeta,
    GraphEpisodeResult,
    Manifest,
    PedestriansEpisodeResult,
    Record,
    ResultStamp,
    TagsEpisodeResult,
)
from huron_data.format.outputs import OUTPUTS, OutputEntry, OutputInventory
from huron_data.format.schema import schema_problems, table_spec
from huron_data.format.versions import DATASET
from huron_data.storage.access import StorageError, list_objects, read_object
from huron_data.storage.location import Location, resolve
from huron_data.storage.ranged import CHUNK, SMALL_OBJECT, RemoteFile

# the per-episode tables of each processor's manifest entry (``derived.<stage>.episodes`` lists the episodes done)
STAGE_TABLES = {
    "pedestrians": ("pedestrians", "detections"),
    "graph": ("graph_nodes", "graph_edges", "graph_tags"),
    "tags": ("tag_detections",),
}
# the command that rewrites a processor table
_COMMAND_OF = {
    **{t: stage for stage, tables in STAGE_TABLES.items() for t in tables},
    "chain_anchors": "chain",
    "chain_matches": "chain",
    "chain_pairs": "chain",
}
# manifest-entry fields that may differ from episode.json (a later failed attempt is noted in the manifest only)
_NOT_COMPARED = ("last_failure",)
# what the top of a dataset holds (hidden names besides: .staging, the locks, temporary files of atomic writes)
_TOP_LEVEL = (MANIFEST, EPISODES_TABLE, EPISODES_DIR, DERIVED_DIR)
# per stage, the record of its result for an episode (derived.<stage>.episodes.<id>), which says the rows of each
# of its tables (Record.TABLE_ROWS)
_RESULT_TYPES: dict[str, type[Record]] = {
    "pedestrians": PedestriansEpisodeResult,
    "graph": GraphEpisodeResult,
    "tags": TagsEpisodeResult,
}
# the created_by of a Parquet file pyarrow wrote (episodes.parquet is compared byte for byte only with one's own)
_PYARROW_WRITER = re.compile(r"parquet-cpp-arrow version [0-9A-Za-z.+-]+")

Versions = list[tuple[int, str]]


def episode_differences(meta: EpisodeMeta, entry: EpisodeMeta) -> list[str]:
    """The fields (``cameras.fisheye.fx``, ``start_ns``) in which ``episode.json`` differs from the manifest's entry."""
    a, b = meta.to_json(), entry.to_json()
    for key in _NOT_COMPARED:
        a.pop(key, None)
        b.pop(key, None)
    return _differences(a, b, "")


def _differences(a: Any, b: Any, where: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b), key=str):
            path = f"{where}.{k}" if where else str(k)
            out.extend(_differences(a[k], b[k], path) if k in a and k in b else [path])
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{where}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    return [] if a == b and type(a) is type(b) else [where or "(document)"]


def validate_dataset(
    root: Path | str | Location,
    checksums: bool = True,
    progress: Callable[[str], None] | None = None,
    storage_options: Mapping[str, str] | None = None,
) -> list[str]:
    """All problems found in the dataset at ``root`` (a directory, or a URL on object storage with its
    ``storage_options``), one line each (empty when it is sound).

    The manifest and ``episodes.parquet`` are read together under the dataset's shared lock, so they come from
    one commit even while a writer runs (and so are the names in the dataset's top and in ``episodes/``). When
    problems are found while a writer holds the dataset, the check is repeated if the writer committed
    meanwhile; problems that remain are preceded by one line naming the writer.
    """
    location = resolve(root, storage_options)
    if not location.is_local:
        return _validate_remote(location, checksums, progress)
    root = Path(location.path if isinstance(root, Location) else root)
    problems: list[str] = []
    for _attempt in range(3):
        try:
            with dataset_read_lock(root):
                manifest_bytes = _read_or_none(root / MANIFEST)
                manifest = Manifest.load(root)
                episodes_bytes = _read_or_none(root / EPISODES_TABLE)
                top, present = _names(root), _names(root / EPISODES_DIR)
        except DatasetError as err:
            return [str(err)]
        problems = []
        raw = _raw_episodes(manifest_bytes)
        for entry in manifest.iter_complete():
            tree = _LocalTree(root / episode_rel_dir(entry.episode_id, entry.dir))
            problems.extend(_check_episode(tree, entry, manifest, checksums, raw.get(entry.episode_id)))
            if progress is not None:
                progress(entry.episode_id)
        problems.extend(_check_episodes_table(manifest, episodes_bytes))
        problems.extend(_check_derived(_LocalTree(root / DERIVED_DIR), manifest, checksums))
        layout, taken_in = _check_layout(root, manifest, top, present)
        problems.extend(_check_manifest_doc(manifest, taken_in))
        problems.extend(layout)
        if not problems:
            return []
        writer = active_writer(root)
        if writer is None:
            return problems
        if _read_or_none(root / MANIFEST) == manifest_bytes:
            return [
                f"{root} is being written by {writer.describe()}: the problems below may be its work in progress; "
                "validate again when it finishes",
                *problems,
            ]
    return problems


def _validate_remote(root: Location, checksums: bool, progress: Callable[[str], None] | None) -> list[str]:
    """:func:`validate_dataset` of a dataset on object storage (see the module's docstring for what it reads)."""
    try:
        where = root.join(MANIFEST)
        manifest_bytes = read_object(where)
        manifest = (
            Manifest.parse(manifest_bytes, where.url, root.url) if manifest_bytes is not None else Manifest.load(root)
        )
        episodes_bytes = read_object(root.join(EPISODES_TABLE))
        problems: list[str] = []
        raw = _raw_episodes(manifest_bytes)
        for entry in manifest.iter_complete():
            with _RemoteTree(root.join(episode_rel_dir(entry.episode_id, entry.dir))) as tree:
                problems.extend(_check_episode(tree, entry, manifest, checksums, raw.get(entry.episode_id)))
            if progress is not None:
                progress(entry.episode_id)
        problems.extend(_check_episodes_table(manifest, episodes_bytes))
        with _RemoteTree(root.join(DERIVED_DIR)) as tree:
            problems.extend(_check_derived(tree, manifest, checksums))
        problems.extend(_check_manifest_doc(manifest, set()))
    except DatasetError as err:  # the store cannot be reached, refuses access, or holds no dataset there
        return [str(err)]
    return problems


def _read_or_none(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except OSError:
        return None


def _names(directory: Path) -> list[str]:
    try:
        return sorted(os.listdir(directory))
    except OSError:
        return []


# --------------------------------------------------------------------------- what the manifest does not list


def _check_layout(root: Path, manifest: Manifest, top: list[str], present: list[str]) -> tuple[list[str], set[str]]:
    """What lies in the dataset's top and in ``episodes/`` (the names ``top``, ``present``) without being part of
    it; and the unlisted complete episode directories the next writer takes in (:func:`heal_dataset`)."""
    problems: list[str] = []
    for name in top:
        if name.startswith(".") or name in _TOP_LEVEL:
            continue
        kind = "a directory" if (root / name).is_dir() else "a file"
        problems.append(
            f"{name}: {kind} that is not part of the dataset (huron-data writes no {name} there; added by hand?); "
            f"move it out of {root}"
        )
    episodes_dir = root / EPISODES_DIR
    taken_in: set[str] = set()
    # the directories complete episodes live in when their entries name one (dir: episodes/<name>[/...])
    named = {e.dir.split("/")[1] for e in manifest.complete.values() if e.dir is not None}
    for name in present:
        if name.startswith(".") or name in manifest.complete or name in named:
            continue
        path, rel = episodes_dir / name, f"{EPISODES_DIR}/{name}"
        why = foreign_entry(path)
        listed = "lists as failed" if name in manifest.failed else "does not list"
        if why is not None:
            problems.append(
                f"{rel}: not written by huron-data ({why}); move it out of {episodes_dir}: huron-data never deletes "
                "it, and every writing command refuses the dataset while it is there"
            )
        elif committed_episode(path, name) is not None:
            taken_in.add(name)
            problems.append(
                f"{rel}: a complete episode that {MANIFEST} {listed} (a convert killed before it updated {MANIFEST}, "
                "or its entry removed by hand), so readers leave it out; re-run `huron-data convert` on the "
                "dataset's inputs to take it in (any writing command does), or delete it"
            )
        else:
            state = "an empty directory" if not any(path.iterdir()) else "an episode directory that never finished"
            problems.append(
                f"{rel}: {state} that {MANIFEST} {listed}; re-run `huron-data convert` on the dataset's inputs to "
                "remove it (any writing command does), or delete it"
            )
    return problems, taken_in


# --------------------------------------------------------------------------- the manifest against itself


def _raw_episodes(data: bytes | None) -> dict[str, Any]:
    """The manifest's episode entries as its document (its bytes ``data``) holds them, before huron-data reads them."""
    try:
        doc = json.loads(data or b"")
    except ValueError:
        return {}  # Manifest.load read it: it changed since (a writer), and is checked again then
    episodes = doc.get("episodes") if isinstance(doc, dict) else None
    return episodes if isinstance(episodes, dict) else {}


_REWRITE_MANIFEST = f"re-run `huron-data convert` on the dataset's inputs to rewrite {MANIFEST}"


def _check_manifest_doc(manifest: Manifest, taken_in: set[str]) -> list[str]:
    """The manifest against what huron-data derives: ``counts`` as its episodes sum up, and ``derived`` results
    only of complete episodes (or of ``taken_in`` ones, which the next writer lists), made with its options."""
    rewrite = _REWRITE_MANIFEST
    problems: list[str] = []
    # (an episode to take in changes the counts: taking it in recomputes them)
    for where, (said, derived) in counts_differences(manifest).items() if not taken_in else ():
        problems.append(
            f"{MANIFEST}: {where} says {said!r}, but its complete episodes give {derived!r} (edited?); {rewrite}"
        )
    for stage, d in manifest.derived.items():
        stale = sorted(eid for eid in d.episodes if eid not in manifest.complete and eid not in taken_in)
        if stale:
            shown = ", ".join(stale[:5]) + (f" (and {len(stale) - 5} more)" if len(stale) > 5 else "")
            problems.append(
                f"{MANIFEST}: derived.{stage} lists results of {shown}, not a complete episode of the dataset "
                "(edited, or its entry removed); re-run `huron-data convert` on the dataset's inputs to drop them "
                "(any writing command does)"
            )
        command = _STAGE_COMMAND.get(stage, stage)
        for eid in sorted(d.episodes):
            stamp = _stamp(d, eid)
            key = stamp.options_key if stamp is not None else None
            if key is not None and d.options_key and key != d.options_key:
                problems.append(
                    f"{MANIFEST}: derived.{stage} lists episode {eid} as made with options_key {key}, the entry's "
                    f"options are {d.options_key} (edited?); re-run `huron-data {command} --force`"
                )
    return problems


# fields of an entry that huron-data derives from others, and what they are derived from
_GIVEN_BY = {"duration_s": "its start_ns and end_ns give"}
_STAGE_COMMAND = {"chains": "chain"}


def _not_as_written(raw: Any, canonical: Any) -> list[str]:
    """Where the document ``raw`` holds another value than ``canonical`` (the same document as huron-data reads and
    writes it back), each as ``says duration_s 99.0, but its start_ns and end_ns give 2.95 (edited?)``."""
    if raw is None:
        return []
    canonical = json.loads(json.dumps(canonical, default=str))  # tuples as lists, as in the file
    return [
        f"says {at} {said!r}, but {_GIVEN_BY.get(at, 'huron-data reads it as')} {derived!r} (edited?)"
        for at, said, derived in _values_differ(raw, canonical, "")
    ]


def _values_differ(raw: Any, canonical: Any, where: str) -> list[tuple[str, Any, Any]]:
    """(path, raw value, canonical value) where they differ; keys of both only, so a key a newer huron-data adds,
    or an older one wrote, is no difference."""
    if isinstance(raw, dict) and isinstance(canonical, dict):
        return [
            d
            for k in sorted(set(raw) & set(canonical), key=str)
            for d in _values_differ(raw[k], canonical[k], f"{where}.{k}" if where else str(k))
        ]
    if isinstance(raw, list) and isinstance(canonical, list) and len(raw) == len(canonical):
        return [d for i, (x, y) in enumerate(zip(raw, canonical)) for d in _values_differ(x, y, f"{where}[{i}]")]
    if isinstance(raw, float) and isinstance(canonical, float) and math.isnan(raw) and math.isnan(canonical):
        return []
    return [] if raw == canonical else [(where or "(document)", raw, canonical)]


# --------------------------------------------------------------------------- files against inventories


class _Tree(ABC):
    """The files of one directory of a dataset (an episode's, ``derived/``) as validate reads them: on a local disk
    (:class:`_LocalTree`) or on object storage (:class:`_RemoteTree`). ``shown`` names it in problems."""

    shown: str
    remote: bool = False

    @abstractmethod
    def exists(self) -> bool:
        """Whether the directory is there (on object storage: holds any object)."""

    @abstractmethod
    def size(self, rel: str) -> int | None:
        """The size of file ``rel`` (None: there is none)."""

    @abstractmethod
    def files(self) -> list[str]:
        """Every file below the directory, relative and ``/``-separated, sorted."""

    @abstractmethod
    def read(self, rel: str) -> bytes | None:
        """File ``rel`` whole (None: there is none)."""

    @abstractmethod
    def load_meta(self) -> EpisodeMeta:
        """``episode.json``; a :class:`DatasetError` whose cause says why it cannot be read."""

    @abstractmethod
    def outputs(self) -> OutputInventory:
        """``outputs.json`` (empty when there is none); a :class:`DatasetError` when it is damaged."""

    @abstractmethod
    def parquet(self, rel: str) -> Any:
        """What ``pyarrow.parquet`` opens file ``rel`` from."""

    @abstractmethod
    def read_table(self, rel: str, columns: list[str] | None = None, pages: bool = False) -> pa.Table:
        """Table ``rel`` (``pages``: with the page checksums verified)."""

    @abstractmethod
    def checksum(self, rel: str) -> str:
        """The xxh3-128 of file ``rel``."""

    @abstractmethod
    def open(self, rel: str) -> BinaryIO:
        """File ``rel`` for ``seek`` and ``read``."""

    @abstractmethod
    def read_range(self, rel: str, offset: int, n: int) -> bytes:
        """``n`` bytes of file ``rel`` at ``offset``."""

    @abstractmethod
    def message_offsets(self, rel: str) -> list[int] | None:
        """The message data offsets of an image file's one channel from its MCAP indexes (None: not read here)."""


class _LocalTree(_Tree):
    def __init__(self, path: Path) -> None:
        self.path = path
        self.shown = str(path)

    def exists(self) -> bool:
        return self.path.is_dir()

    def size(self, rel: str) -> int | None:
        p = self.path / rel
        return p.stat().st_size if p.is_file() else None

    def files(self) -> list[str]:
        return [p.relative_to(self.path).as_posix() for p in sorted(self.path.rglob("*")) if p.is_file()]

    def read(self, rel: str) -> bytes | None:
        return _read_or_none(self.path / rel)

    def load_meta(self) -> EpisodeMeta:
        return EpisodeMeta.load(self.path / EPISODE_META)

    def outputs(self) -> OutputInventory:
        return OutputInventory.load(self.path)

    def parquet(self, rel: str) -> Any:
        return self.path / rel

    def read_table(self, rel: str, columns: list[str] | None = None, pages: bool = False) -> pa.Table:
        return pq.read_table(self.path / rel, columns=columns, page_checksum_verification=pages)

    def checksum(self, rel: str) -> str:
        return file_checksum(self.path / rel)

    def open(self, rel: str) -> BinaryIO:
        return open(self.path / rel, "rb")

    def read_range(self, rel: str, offset: int, n: int) -> bytes:
        with open(self.path / rel, "rb") as f:
            f.seek(offset)
            return f.read(n)

    def message_offsets(self, rel: str) -> list[int] | None:
        return message_data_offsets(self.path / rel, 1)


class _RemoteTree(_Tree):
    """A directory on object storage: one listing gives what is there and every size; reads are ranged GETs (a
    whole object's, for a checksum, in :data:`~huron_data.storage.ranged.CHUNK` pieces)."""

    remote = True

    def __init__(self, location: Location) -> None:
        self.location = location
        self.shown = location.url
        self._listing: dict[str, int] | None = None
        self._open: dict[str, RemoteFile] = {}

    @property
    def listing(self) -> dict[str, int]:
        if self._listing is None:
            self._listing = list_objects(self.location)
        return self._listing

    def _file(self, rel: str) -> RemoteFile:
        remote = self._open.get(rel)
        if remote is None:
            remote = self._open[rel] = RemoteFile(self.location.join(rel), self.listing.get(rel))
        return remote

    def exists(self) -> bool:
        return bool(self.listing)

    def size(self, rel: str) -> int | None:
        return self.listing.get(rel)

    def files(self) -> list[str]:
        return sorted(self.listing)

    def read(self, rel: str) -> bytes | None:
        return read_object(self.location.join(rel)) if rel in self.listing else None

    def load_meta(self) -> EpisodeMeta:
        where = self.location.join(EPISODE_META)
        data = self.read(EPISODE_META)
        if data is None:
            raise DatasetError(f"{where.url} is missing") from FileNotFoundError(f"no object {where.url}")
        return EpisodeMeta.parse(data, where.url)

    def outputs(self) -> OutputInventory:
        return parse_inventory(self.read(OUTPUTS), self.location.join(OUTPUTS).url)

    def parquet(self, rel: str) -> Any:
        remote = self._file(rel)
        return pa.BufferReader(remote.read_all()) if remote.size <= SMALL_OBJECT else remote.as_file()

    def read_table(self, rel: str, columns: list[str] | None = None, pages: bool = False) -> pa.Table:
        return pq.ParquetFile(self.parquet(rel), page_checksum_verification=pages).read(columns=columns)

    def checksum(self, rel: str) -> str:
        h = file_hasher()
        for chunk in self._file(rel).iter_chunks():
            h.update(chunk)
        return h.hexdigest()

    def open(self, rel: str) -> BinaryIO:
        return io.BufferedReader(self._file(rel).as_file(), buffer_size=CHUNK)

    def read_range(self, rel: str, offset: int, n: int) -> bytes:
        return self._file(rel).pread(n, offset)

    def message_offsets(self, rel: str) -> list[int] | None:
        return None  # read from a local file only (huron_data.format.images)

    def __enter__(self) -> _RemoteTree:
        return self

    def __exit__(self, *exc: object) -> None:
        for remote in self._open.values():
            remote.close()
        self._open.clear()


def _why(err: BaseException) -> str:
    """What went wrong reading a file, shortly (an OSError's strerror, else the message on one line)."""
    return err.strerror if isinstance(err, OSError) and err.strerror else one_line(err)


class _Files:
    """Checks files of one directory against inventory entries; remembers the ones found broken, and those whose
    checksum matched (``verified``: their bytes are the ones written)."""

    def __init__(self, tree: _Tree, where: str, checksums: bool, problems: list[str]) -> None:
        self.tree = tree
        self.where = where
        self.checksums = checksums
        self.problems = problems
        self.broken: set[str] = set()  # reported: missing, of another size, failing its checksum
        self.missing: set[str] = set()
        self.verified: set[str] = set()

    def check(self, rel: str, versions: Versions, listed: str, remedy: str) -> None:
        try:
            size = self.tree.size(rel)
            if size is None:
                self.missing.add(rel)
                self._broken(rel, f"{rel} is missing ({listed} lists it); {remedy}")
            elif size not in {s for s, _ in versions}:
                expected = " or ".join(str(s) for s, _ in versions)
                self._broken(rel, f"file {rel} has {size} bytes, expected {expected} (truncated or modified); {remedy}")
            elif self.checksums:
                if self.tree.checksum(rel) not in {c for _, c in versions}:
                    self._broken(
                        rel, f"file {rel} fails its {CHECKSUM_NAME} checksum (corrupted or modified); {remedy}"
                    )
                else:
                    self.verified.add(rel)
        except (OSError, StorageError) as err:
            self._broken(rel, f"file {rel} cannot be read ({_why(err)}); {remedy}")

    def _broken(self, rel: str, problem: str) -> None:
        self.broken.add(rel)
        self.problems.append(f"{self.where}: {problem}")

    def unlisted(self, listed: set[str]) -> list[str]:
        """Every file below the directory that no inventory lists (hidden temp files of a writer excepted)."""
        return [
            rel
            for rel in self.tree.files()
            if rel not in listed and not any(part.startswith(".") for part in Path(rel).parts)
        ]


def parse_inventory(data: bytes | None, where: str) -> OutputInventory:
    """An ``outputs.json`` from its bytes (read from an object at ``where``; None: there is none), checked as
    :meth:`OutputInventory.load` checks a file."""
    if data is None:
        return OutputInventory()
    try:
        doc = json.loads(data)
        DATASET.check(doc, where)
        return OutputInventory(
            {str(k): OutputEntry.from_json(v) for k, v in doc["files"].items()},
            {str(k): OutputEntry.from_json(v) for k, v in doc.get("pending", {}).items()},
        )
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise DatasetError(
            f"{where} is damaged ({type(err).__name__}: {err}); re-run the processors whose tables it lists "
            "with --force"
        ) from err


def _load_outputs(tree: _Tree, where: str, problems: list[str]) -> OutputInventory:
    try:
        return tree.outputs()
    except DatasetError as err:
        problems.append(f"{where}: {err}")
        return OutputInventory()


def _rerun(table: str) -> str:
    command = _COMMAND_OF.get(table)
    return f"re-run `huron-data {command} --force`" if command else "re-run the processor that writes it with --force"


def _check_table_file(
    tree: _Tree,
    rel: str,
    name: str,
    rows: set[int] | None,
    where: str,
    listed: str,
    remedy: str,
    reported: bool,
    deep: bool,
) -> list[str]:
    """Footer, schema and row count of one Parquet file, and with ``deep`` its data pages (their CRCs).

    ``reported``: the file was found damaged already, so an unreadable one is not reported again.
    """
    try:
        table_spec(name)
        pf = pq.ParquetFile(tree.parquet(rel), page_checksum_verification=True)
        problems = schema_problems(pf.schema_arrow, name, where)
        n = pf.metadata.num_rows
        if deep:
            pf.read()
    except (OSError, ValueError, pa.ArrowException, HuronError) as err:
        shown = Path(rel).name
        return [] if reported else [f"{where}: {shown} cannot be read as table {name} ({one_line(err)}); {remedy}"]
    if rows is not None and n not in rows:
        shown = " or ".join(map(str, sorted(rows)))
        problems.append(f"{where}: {name} has {n} rows, {listed} says {shown}; {remedy}")
    return problems


def one_line(err: BaseException) -> str:
    """A library's message as one printable line of at most 200 characters."""
    text = " ".join("".join(ch if ch.isprintable() else " " for ch in str(err)).split())
    return text if len(text) <= 200 else text[:197] + "..."


# --------------------------------------------------------------------------- episodes


def _check_episode(
    tree: _Tree, entry: EpisodeMeta, manifest: Manifest, checksums: bool, raw_entry: Any = None
) -> list[str]:
    """One complete episode: its ``episode.json`` against the manifest's entry (and both, as their documents hold
    them, ``raw_entry`` for the manifest's, against what huron-data reads: ``duration_s`` is derived), its files
    against their inventories, its tables, image files, cameras and processor results."""
    eid = entry.episode_id
    edir = tree.shown
    where = f"episode {eid} at {edir}" if tree.remote else f"episode {eid}"
    reconvert = (
        f"re-convert it on the local copy (delete the episode's directory there, re-run `huron-data convert`) "
        f"and upload it to {edir} again"
        if tree.remote
        else f"delete {edir} and re-run `huron-data convert` on its sources"
    )
    deep = not checksums  # without checksums, read the tables' data pages (their CRCs) instead
    if not tree.exists():
        return [f"{where}: listed complete but {edir} is missing; re-run `huron-data convert`"]
    problems: list[str] = []
    meta: EpisodeMeta | None = None
    try:
        meta = tree.load_meta()
    except DatasetError as err:
        cause = err.__cause__ or err
        problems.append(
            f"{where}: {EPISODE_META} missing or unreadable ({type(cause).__name__}: {one_line(cause)}); {reconvert}"
        )
    else:
        if meta.task_key != entry.task_key:
            problems.append(
                f"{where}: {EPISODE_META} does not belong to the manifest's conversion (task_key differs); {reconvert}"
            )
        else:
            differs = episode_differences(meta, entry)
            if differs:
                shown = ", ".join(differs[:5]) + (f" (and {len(differs) - 5} more)" if len(differs) > 5 else "")
                problems.append(
                    f"{where}: {EPISODE_META} differs from its entry in {MANIFEST} at {shown} (edited or damaged); "
                    f"restore it, or {reconvert}"
                )
            else:  # the same as read: a field huron-data derives (duration_s) may still be edited in either
                problems.extend(
                    f"{where}: {EPISODE_META} {said}; restore it, or {reconvert}"
                    for said in _not_as_written(_json_or_none(tree.read(EPISODE_META)), meta.to_json())
                )
                problems.extend(
                    f"{MANIFEST}: the entry of episode {eid} {said}; {_REWRITE_MANIFEST}"
                    for said in _not_as_written(raw_entry, entry.to_json())
                )
    # the manifest's entry is the authority on what the episode holds
    files = _Files(tree, where, checksums, problems)
    for rel, info in entry.files.items():
        files.check(rel, [(info.size, info.xxh3_128)], EPISODE_META, reconvert)
    try:
        outputs, unreadable = tree.outputs(), None
    except DatasetError as err:
        outputs, unreadable = OutputInventory(), err
    for rel in sorted(set(outputs.files) | set(outputs.pending)):
        versions = outputs.entries(rel)
        files.check(rel, [(e.size, e.xxh3_128) for e in versions], OUTPUTS, _rerun(versions[0].table))
    problems.extend(_check_inventoried(tree, where, entry, manifest, outputs, unreadable, files))
    if unreadable is None:
        problems.extend(_check_results(where, eid, manifest, outputs))
    for table in entry.tables:
        rel = f"{table}.parquet"
        if rel not in entry.files:
            problems.append(f"{where}: {EPISODE_META} lists table {table} but not its file {rel}; {reconvert}")
        elif rel not in files.missing:
            expected = sum(entry.counts.frames.values()) if table == "frames" else entry.counts.rows(table)
            reported = rel in files.broken
            problems.extend(_check_table_file(tree, rel, table, {expected}, where, MANIFEST, reconvert, reported, deep))
    for rel in sorted(set(outputs.files) | set(outputs.pending)):
        versions = outputs.entries(rel)
        if rel not in files.missing:
            rows = {e.rows for e in versions}
            remedy = _rerun(versions[0].table)
            reported = rel in files.broken
            problems.extend(
                _check_table_file(tree, rel, versions[0].table, rows, where, OUTPUTS, remedy, reported, deep)
            )
    if "frames.parquet" in entry.files and "frames.parquet" not in files.missing:
        problems.extend(_check_frames(tree, entry, where, files, reconvert))
    problems.extend(_check_cameras(tree, entry, meta, where, files))
    return problems


# --------------------------------------------------------------------------- camera models

# models declared in fractions of the image or per column: convert stores the recorded images' size
SCALE_FREE_MODELS = ("dual_fisheye", "equirectangular")
UNKNOWN_MODEL = "unknown"  # a camera the profile declares no model for (convert's placeholder)
LENS_OVERFLOW = 0.05  # a lens circle may run past the image edge by this share of its radius (it is clipped)
MASK_WIDTH = 320  # the validity mask is checked at this width (the model is the same at any size)
_FIX_PROFILE = (
    "correct cameras.{cam} in the profile (docs/CAMERAS.md) and re-convert: delete {edir} and re-run "
    "`huron-data convert --profile FILE` on its sources"
)


def _check_cameras(tree: _Tree, entry: EpisodeMeta, meta: EpisodeMeta | None, where: str, files: _Files) -> list[str]:
    """Every camera's model, in the manifest's entry (the authority) and, where it differs, in ``episode.json``:
    it builds, its lens circles lie in the image, its validity mask is not empty, its frame is in the extrinsics,
    and its stored size is the first frame's."""
    firsts = _first_frames(tree, files)
    problems: list[str] = []
    for cam, cm in entry.cameras.items():
        problems.extend(_camera_problems(tree, cam, cm, entry, f"{where}: camera {cam}", firsts.get(cam)))
    if meta is not None:
        for cam, cm in meta.cameras.items():
            if cam in entry.cameras and cm.to_json() != entry.cameras[cam].to_json():
                problems.extend(_camera_problems(tree, cam, cm, meta, f"{where}: camera {cam} ({EPISODE_META})", None))
    return problems


def _camera_problems(
    tree: _Tree,
    cam: str,
    cm: CameraMeta,
    meta: EpisodeMeta,
    where: str,
    first: dict[str, tuple[str, int, int]] | None,
) -> list[str]:
    from huron_data.cameras.models import CameraModelError, DualFisheye
    from huron_data.format.extrinsics import TransformTree

    edir = tree.shown
    fix = _FIX_PROFILE.format(cam=cam, edir=edir)
    out: list[str] = []
    if cm.model != UNKNOWN_MODEL:
        try:
            model = cm.geometry()
        except CameraModelError as err:
            return [f"{where}: model {cm.model!r} cannot be built: {one_line(err)} (cameras.{cam}); {fix}"]
        if isinstance(model, DualFisheye):
            for i, lens in enumerate(model.lenses):
                key = f"cameras.{cam}.lenses[{i}]"
                slack_x, slack_y = LENS_OVERFLOW * lens.rx, LENS_OVERFLOW * lens.ry
                if not (
                    lens.cx - lens.rx >= -slack_x
                    and lens.cx + lens.rx <= 1 + slack_x
                    and lens.cy - lens.ry >= -slack_y
                    and lens.cy + lens.ry <= 1 + slack_y
                ):
                    out.append(
                        f"{where}: lens {lens.name!r} ({key}: cx {lens.cx:g}, cy {lens.cy:g}, rx {lens.rx:g}, "
                        f"ry {lens.ry:g}, fractions of the image) runs outside the image; {fix}"
                    )
        w = min(MASK_WIDTH, cm.width)
        small = model.resized(w, max(1, round(cm.height * w / cm.width)))
        mask = small.valid_mask()
        if not mask.any():
            out.append(f"{where}: the validity mask is empty (no pixel sees the scene; cameras.{cam}); {fix}")
        elif isinstance(small, DualFisheye):
            u, v = np.meshgrid(np.arange(small.width) + 0.5, np.arange(small.height) + 0.5)
            lens_of, _ = small.lens_of(u, v)
            for i, lens in enumerate(small.lenses):
                if not (mask & (lens_of == i)).any():
                    out.append(
                        f"{where}: lens {lens.name!r} sees nothing (its circle lies outside the image or under "
                        f"occlusions; cameras.{cam}.lenses[{i}]); {fix}"
                    )
        ext = meta.extrinsics
        if TransformTree(ext.edges).lookup(ext.base_frame, cm.frame_id) is None:
            out.append(
                f"{where}: its frame {cm.frame_id!r} (cameras.{cam}.frame_id) is not connected to "
                f"{ext.base_frame!r} by the episode's extrinsics ({ext.source}); add the transform to the profile's "
                f"extrinsics, or set frame_id, and re-convert: delete {edir} and re-run `huron-data convert`"
            )
    if first is not None:
        out.extend(_size_problems(tree, cam, cm, where, first, fix))
    return out


def _size_problems(
    tree: _Tree, cam: str, cm: CameraMeta, where: str, first: dict[str, tuple[str, int, int]], fix: str
) -> list[str]:
    """The stored size against the first frame (decoded: one per camera), and the copies' size against theirs."""
    import cv2

    edir = tree.shown
    out: list[str] = []
    for kind, size in (("image", (cm.width, cm.height)), ("small", cm.small_size)):
        loc = first.get(kind)
        if loc is None or size is None:
            continue
        w0, h0 = size
        rel, offset, length = loc
        try:
            data = tree.read_range(rel, offset, length)
        except (OSError, StorageError):
            continue  # the image file's own check says what is wrong with it
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED) if len(data) == length else None
        if img is None:
            out.append(
                f"{where}: its first {'frame' if kind == 'image' else 'training-size copy'} in {rel} "
                f"cannot be decoded; delete {edir} and re-run `huron-data convert` on its sources"
            )
            continue
        h, w = int(img.shape[0]), int(img.shape[1])
        if kind == "small":
            if (w, h) != (w0, h0):
                out.append(
                    f"{where}: small_size says {w0}x{h0}, the first training-size copy is {w}x{h}; "
                    f"delete {edir} and re-run `huron-data convert` on its sources"
                )
        elif cm.model in SCALE_FREE_MODELS or cm.model == UNKNOWN_MODEL:
            if (w, h) != (w0, h0):
                out.append(
                    f"{where}: stored size {w0}x{h0} (cameras.{cam}.width/height) is not the first frame's "
                    f"{w}x{h}; delete {edir} and re-run `huron-data convert` on its sources"
                )
        elif abs(w / h - w0 / h0) > 0.01 * (w0 / h0):
            # intrinsics in pixels are declared at a calibration size and scaled to the frames: same aspect only
            out.append(
                f"{where}: declared at {w0}x{h0} (cameras.{cam}.width/height, the intrinsics' size) but the first "
                f"frame is {w}x{h}, another aspect ratio: the intrinsics do not scale to it; {fix}"
            )
    return out


def _first_frames(tree: _Tree, files: _Files) -> dict[str, dict[str, tuple[str, int, int]]]:
    """Per camera, where its first frame's bytes are (``image``, and ``small`` for the training copy), leaving out
    files found broken (reported already)."""
    if "frames.parquet" in files.broken or "frames.parquet" in files.missing:
        return {}
    cols = ["camera", "frame_index", "image_file", "image_offset", "image_length"]
    cols += ["small_file", "small_offset", "small_length"]
    try:
        t = tree.read_table("frames.parquet", columns=cols)
    except (OSError, ValueError, pa.ArrowException, StorageError):
        return {}  # reported by the table check
    out: dict[str, dict[str, tuple[str, int, int]]] = {}
    for row in sorted(t.to_pylist(), key=lambda r: (r["camera"], r["frame_index"])):
        if row["camera"] in out:
            continue
        found: dict[str, tuple[str, int, int]] = {}
        for kind in ("image", "small"):
            rel = row[f"{kind}_file"]
            if rel is not None and rel not in files.broken and rel not in files.missing:
                found[kind] = (rel, int(row[f"{kind}_offset"]), int(row[f"{kind}_length"]))
        out[row["camera"]] = found
    return out


def _json_or_none(data: bytes | None) -> Any:
    try:
        return json.loads(data) if data is not None else None
    except ValueError:
        return None


def _stamp(entry: DerivedEntry, episode: str) -> ResultStamp | None:
    """The options key and run recorded with a result (None when they cannot be read: reported elsewhere)."""
    try:
        return entry.stamp(episode)
    except DatasetError:
        return None


def _rows_differ(
    result: Record, outputs: OutputInventory, run: str | None, prefix: str = ""
) -> list[tuple[str, str, int, list[int]]]:
    """(table, the keys that count its rows, what they say, the rows it has) for each table of ``result``'s
    ``TABLE_ROWS`` whose inventory entries written by ``run`` list other rows than the record says (a table no
    entry of that run lists is not that result's, and not compared)."""
    out = []
    for table, said in result.table_rows().items():
        rows = sorted({e.rows for e in _same_run(outputs.entries(f"{table}.parquet"), run)})
        if rows and said not in rows:
            out.append((table, " + ".join(prefix + k for k in result.TABLE_ROWS[table]), said, rows))
    return out


def _same_run(entries: list[OutputEntry], run: Any) -> list[OutputEntry]:
    """The inventory entries written by the run ``run`` of a stage (the one whose result the manifest lists)."""
    return [e for e in entries if isinstance(run, str) and run and getattr(e, "run", "") == run]


def _check_results(where: str, eid: str, manifest: Manifest, outputs: OutputInventory) -> list[str]:
    """The numbers each processor's result for the episode records (``derived.graph`` ``nodes``) against the rows
    ``outputs.json`` lists for the tables of the same run (a table written by another run, or outside a stage, is
    not that result's)."""
    problems: list[str] = []
    for stage, kind in _RESULT_TYPES.items():
        d = manifest.derived.get(stage)
        if d is None or eid not in d.episodes:
            continue
        try:
            result = d.result(eid, kind)
            stamp = d.stamp(eid)
        except DatasetError as err:
            problems.append(f"{where}: {MANIFEST} derived.{stage}.{err} (edited?); re-run `huron-data {stage} --force`")
            continue
        if result is None:
            continue
        run = stamp.run if stamp is not None else None
        for table, keys, said, counted in _rows_differ(result, outputs, run):
            problems.append(
                f"{where}: {MANIFEST} derived.{stage} says {keys} {said}, but {table}.parquet has "
                f"{' or '.join(map(str, counted))} rows ({OUTPUTS}; edited?); re-run `huron-data {stage} --force`"
            )
    return problems


def _check_inventoried(
    tree: _Tree,
    where: str,
    entry: EpisodeMeta,
    manifest: Manifest,
    outputs: OutputInventory,
    unreadable: DatasetError | None,
    files: _Files,
) -> list[str]:
    """Files no inventory lists, and processor tables the manifest says were written but no inventory lists.

    Without a readable ``outputs.json`` (missing, or ``unreadable``), that is one line saying what to re-run.
    """
    unlisted = files.unlisted({*entry.files, *outputs.files, *outputs.pending, EPISODE_META, OUTPUTS})
    missing: dict[str, list[str]] = {}
    for stage, tables in STAGE_TABLES.items():
        derived = manifest.derived.get(stage)
        if derived is not None and entry.episode_id in derived.episodes:
            absent = [t for t in tables if not outputs.entries(f"{t}.parquet")]
            if absent:
                missing[stage] = absent
    processor_files = [rel for rel in unlisted if Path(rel).stem in _COMMAND_OF]
    if unreadable is not None or (tree.size(OUTPUTS) is None and (processor_files or missing)):
        stages = sorted({*missing, *(_COMMAND_OF[Path(rel).stem] for rel in processor_files)})
        found = ", ".join(processor_files) or "none of them"
        commands = " and ".join(f"`huron-data {stage} --force`" for stage in stages) or "the processors"
        state = f"is damaged ({one_line(unreadable.__cause__ or unreadable)})" if unreadable else "is missing"
        problems = [
            f"{where}: {OUTPUTS} {state}, so the processor tables cannot be checked (found: {found}); re-run {commands}"
        ]
        unlisted = [rel for rel in unlisted if rel not in processor_files]
    else:
        problems = [
            f"{where}: derived.{stage} lists the episode as processed, but {OUTPUTS} lists no "
            f"{', '.join(tables)}; re-run `huron-data {stage} --force`"
            for stage, tables in missing.items()
        ]
    problems.extend(
        f"{where}: {rel} is in no inventory (added by hand?); {_rerun(Path(rel).stem)} to record it, or remove it"
        for rel in unlisted
    )
    return problems


def _indexed_starts(tree: _Tree, rel: str, where: str, problems: list[str], remedy: str) -> list[int] | None:
    """Message data offsets of the image file's one channel, from its own MCAP indexes (None: not read)."""
    try:
        return tree.message_offsets(rel)
    except (DatasetError, OSError) as err:
        problems.append(f"{where}: {Path(rel).name}: MCAP indexes unreadable ({one_line(err)}); {remedy}")
        return None


def _check_frames(tree: _Tree, meta: EpisodeMeta, where: str, checked: _Files, remedy: str) -> list[str]:
    """Every frame row against its image file: it lies inside the file and inside its own MCAP message, is preceded
    by its serialized length and, for JPEG, is complete. On object storage a file whose checksum matched is not read
    again for it (its bytes are the ones written); others are read in :data:`CHUNK` pieces."""
    problems: list[str] = []
    broken = checked.broken
    try:
        frames = tree.read_table("frames.parquet", pages=True)
    except (OSError, ValueError, pa.ArrowException, StorageError):
        return problems  # reported by the table check
    cameras = frames["camera"].to_pylist()
    for cam in meta.cameras:
        n = sum(1 for c in cameras if c == cam)
        if n != meta.counts.frames.get(cam, 0):
            problems.append(f"{where}: frames has {n} rows for {cam}, manifest says {meta.counts.frames.get(cam, 0)}")
    sizes: dict[str, int] = {}
    handles: dict[str, BinaryIO] = {}
    indexed: dict[str, list[int] | None] = {}
    index_pos: dict[str, int] = {}
    try:
        for kind in ("image", "small"):
            files = frames[f"{kind}_file"].to_pylist()
            offs = frames[f"{kind}_offset"].to_pylist()
            lens = frames[f"{kind}_length"].to_pylist()
            fmts = frames["image_format"].to_pylist() if kind == "image" else ["jpeg"] * len(files)
            for i, (rel, off, ln, fmt) in enumerate(zip(files, offs, lens, fmts)):
                if rel is None or rel in broken:
                    continue
                if rel not in sizes:
                    size = tree.size(rel)
                    if size is None:
                        problems.append(f"{where}: image file {rel} is missing; {remedy}")
                        sizes[rel] = -1
                        continue
                    sizes[rel] = size
                    if not (tree.remote and rel in checked.verified):
                        handles[rel] = tree.open(rel)
                if sizes[rel] < 0:
                    continue
                if off < 0 or off + ln > sizes[rel]:
                    problems.append(f"{where}: frame row {i} points past the end of {rel}")
                    continue
                if rel not in indexed:
                    indexed[rel] = _indexed_starts(tree, rel, where, problems, remedy)
                starts = indexed[rel]
                k = index_pos.get(rel, 0)
                index_pos[rel] = k + 1
                if starts is not None and (
                    k >= len(starts) or not starts[k] < off or (k + 1 < len(starts) and off + ln > starts[k + 1])
                ):
                    problems.append(
                        f"{where}: frame row {i} does not lie in message {k} of {rel} per the MCAP message index"
                    )
                f = handles.get(rel)
                if f is None:
                    continue
                f.seek(off - 4)
                head = f.read(6)
                f.seek(off + ln - 2)
                tail = f.read(2)
                if len(head) != 6 or struct.unpack("<I", head[:4])[0] != ln:
                    problems.append(f"{where}: frame row {i} in {rel} at {off} is not the data of an image message")
                elif fmt == "jpeg" and (head[4:] != b"\xff\xd8" or tail != b"\xff\xd9"):
                    problems.append(f"{where}: frame row {i} in {rel} at {off} is not a complete JPEG")
    except (OSError, StorageError) as err:
        problems.append(f"{where}: image files cannot be read ({err}); {remedy}")
    finally:
        for f in handles.values():
            f.close()
    return problems


# --------------------------------------------------------------------------- dataset-level files


def _check_episodes_table(manifest: Manifest, data: bytes | None) -> list[str]:
    """``episodes.parquet`` (its bytes ``data``, read with the manifest) is derived from the manifest: it must be
    readable and agree with it, row by row."""
    complete = manifest.complete
    rewrite = "re-run `huron-data convert` on the dataset's inputs to rewrite it"
    if not complete:
        return []
    if data is None:
        return [f"{EPISODES_TABLE} is missing; {rewrite}"]
    try:
        t = pq.read_table(pa.BufferReader(data), page_checksum_verification=True)
    except (OSError, ValueError, pa.ArrowException) as err:
        return [f"{EPISODES_TABLE} cannot be read ({one_line(err)}); {rewrite}"]
    problems = schema_problems(t.schema, "episodes")
    if problems or "episode_id" not in t.column_names:
        return problems
    ids = t["episode_id"].to_pylist()
    if sorted(ids) != sorted(complete):
        return [f"{EPISODES_TABLE} lists {t.num_rows} episodes, the manifest {len(complete)} complete ones; {rewrite}"]
    table = episodes_table(manifest)
    want = {row["episode_id"]: row for row in table.to_pylist()}
    for row in t.to_pylist():
        wrong = sorted(k for k, v in want[row["episode_id"]].items() if row.get(k) != v)
        if wrong:
            problems.append(
                f"{EPISODES_TABLE}: the row of episode {row['episode_id']} differs from the manifest in "
                f"{', '.join(wrong)}; {rewrite}"
            )
    if not problems and not _written_as(data, episodes_table_bytes(table)):
        problems.append(
            f"{EPISODES_TABLE}: its values agree with {MANIFEST}, but it is not byte for byte the file huron-data "
            f"writes from it (damaged outside its data pages: its header, footer or page headers); {rewrite}"
        )
    return problems


def _written_as(data: bytes, canonical: bytes) -> bool:
    """Whether ``data`` is the file ``canonical`` (which this pyarrow wrote), or may be it as another pyarrow
    version wrote it: Parquet output is the same byte for byte for one version only, and the page checksums
    cover the data pages alone, so a byte changed in a file's header, footer or page headers shows here only."""
    if data == canonical:
        return True
    ours = pq.ParquetFile(pa.BufferReader(canonical)).metadata.created_by
    try:
        theirs = pq.ParquetFile(pa.BufferReader(data)).metadata.created_by
    except (OSError, ValueError, pa.ArrowException):
        return False
    return theirs != ours and isinstance(theirs, str) and _PYARROW_WRITER.fullmatch(theirs) is not None


def _check_derived(tree: _Tree, manifest: Manifest, checksums: bool) -> list[str]:
    """``derived/`` (the directory ``tree``): its tables against its ``outputs.json``, and the manifest's results."""
    problems: list[str] = []
    where = tree.shown if tree.remote else DERIVED_DIR
    deep = not checksums
    present = tree.exists()
    outputs = _load_outputs(tree, where, problems) if present else OutputInventory()
    files = _Files(tree, where, checksums, problems)
    for rel in sorted(set(outputs.files) | set(outputs.pending)):
        versions = outputs.entries(rel)
        files.check(
            rel, [(e.size, e.xxh3_128) for e in versions], f"{DERIVED_DIR}/{OUTPUTS}", _rerun(versions[0].table)
        )
        if rel not in files.missing:
            rows = {e.rows for e in versions}
            listed = f"{DERIVED_DIR}/{OUTPUTS}"
            remedy = _rerun(versions[0].table)
            reported = rel in files.broken
            problems.extend(
                _check_table_file(tree, rel, versions[0].table, rows, where, listed, remedy, reported, deep)
            )
    if present:
        problems.extend(
            f"{where}: {rel} is in no inventory (added by hand?); {_rerun(Path(rel).stem)} to record it, or remove it"
            for rel in files.unlisted({*outputs.files, *outputs.pending, OUTPUTS})
        )
    chains = manifest.derived.get("chains")
    if chains is not None:  # its summary counts the rows of the tables of its run
        try:
            summary = chains.summary_as(ChainSummary)
        except DatasetError as err:
            problems.append(f"{MANIFEST}: derived.chains.{err} (edited?); re-run `huron-data chain`")
        else:
            for table, keys, said, counted in _rows_differ(summary, outputs, chains.run_of(None), "summary."):
                problems.append(
                    f"{MANIFEST}: derived.chains says {keys} {said}, but {DERIVED_DIR}/{table}.parquet has "
                    f"{' or '.join(map(str, counted))} rows ({DERIVED_DIR}/{OUTPUTS}; edited?); "
                    "re-run `huron-data chain`"
                )
    for stage, entry in manifest.derived.items():
        for rel in entry.tables:
            name = Path(rel).name
            if Path(rel).parent.as_posix() == DERIVED_DIR and not outputs.entries(name):
                problems.append(
                    f"derived.{stage} lists {rel}, but {DERIVED_DIR}/{OUTPUTS} does not; re-run `huron-data "
                    f"{_COMMAND_OF.get(Path(name).stem, stage)}`"
                )
    return problems


__all__ = ["STAGE_TABLES", "episode_differences", "one_line", "parse_inventory", "validate_dataset"]
