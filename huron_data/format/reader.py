"""Reading a converted dataset.

::

    ds = Dataset("out")                  # Dataset("out", verify=True) also checks checksums as it reads
    ds.episode_ids                       # complete episodes only
    ds.table("odometry", "episode_000")  # an Arrow table (empty, declared schema, when the stream was not recorded)
    ds.frames("episode_000", "spherical")
    ds.image("episode_000", "spherical", 42)               # JPEG bytes: one seek, one read
    ds.image("episode_000", "spherical", 42, decode=True)  # RGB uint8 array
    ds.image(..., size="small")                            # the training-size copy

The on-disk layout is drawn in :mod:`huron_data.format.layout` and
``docs/FORMAT.md``. File handles are opened lazily per process, so a Dataset
can be handed to forked or spawned data-loader workers.

A dataset on object storage reads the same way (``Dataset("s3://bucket/huron_ds")``, with
``storage_options`` for the endpoint or credentials, the environment's otherwise): the
manifest and each ``episode.json`` are read once, tables through ``pyarrow.parquet`` with
only the columns (and row groups, ``rows=``) asked for, and every frame is one ranged GET
of its length prefix and bytes (:mod:`huron_data.storage.ranged`); each process opens its
own filesystem and objects. ``cache_dir`` keeps what was fetched in a bounded local cache,
so a second epoch makes no request. Local paths keep their own code path (``os.pread``).

The reader never returns wrong data silently. Always, at little cost: ``episode.json``
must equal the manifest's entry; a file's size must match the inventory (``episode.json``
→ ``files``, ``outputs.json``) when it is first opened in a process; tables are read
with their page checksums and must have the rows the inventory says; an image file
must begin and end with the MCAP magic, and every image read must find its own length
prefix and, for JPEG, complete markers; a table the episode says has rows must exist;
an episode re-converted since the Dataset was opened (in any worker process) is noticed.
With ``verify=True`` every file is also checked against its xxh3-128 checksum as it is
first read. Each problem is a :class:`~huron_data.errors.DatasetError` naming the file.
On object storage the same checks run, but for the MCAP magic at both ends of an image
file (two more requests per file and process): its size against the inventory (one HEAD
on open) and every frame's length prefix and JPEG markers still guard each read.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal, cast, overload

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DatasetError, HuronError, UsageError
from huron_data.format.images import file_hasher
from huron_data.format.layout import DERIVED_DIR, EPISODE_META, EPISODES_DIR, MANIFEST, episode_rel_dir
from huron_data.format.manifest import active_writer, committed_episode, episodes_table, manifest_transaction
from huron_data.format.meta import CHECKSUM_NAME, CameraMeta, EpisodeMeta, Extrinsics, Manifest
from huron_data.format.outputs import (
    COMMAND_OF_STAGE,
    OUTPUTS,
    OutputEntry,
    OutputInventory,
    unfinished_result,
    write_output_table,
)
from huron_data.format.schema import check_table, empty_table, schema_problems, table_spec
from huron_data.format.validate import STAGE_TABLES, episode_differences, one_line, parse_inventory
from huron_data.storage.access import read_object
from huron_data.storage.location import Location, resolve
from huron_data.storage.ranged import SMALL_OBJECT, MissingObject, ObjectChanged, RangeCache, RemoteFile

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_LENGTH = struct.Struct("<I")

DEFAULT_CACHE_BYTES = 4 * 1024**3
"""The bound of the local cache of a dataset on object storage when ``cache_dir`` is given (4 GiB)."""
DEFAULT_FETCH_THREADS = 16
"""Ranged GETs in flight at once when a batch's frames are fetched from object storage (:meth:`Dataset.prefetched`)."""

Where = Path | Location
"""A file or directory of a dataset: a path on a local disk, a location on object storage."""


@dataclass(frozen=True)
class _Expected:
    """What the inventory says of a file: the (size, checksum) it may have, its rows, and which inventory says so."""

    versions: tuple[tuple[int, str], ...]
    rows: tuple[int, ...]
    listed_in: str
    entries: tuple[OutputEntry, ...] = ()  # the outputs.json entries (processor tables)


@dataclass(frozen=True)
class _Frames:
    """Where the encoded frames of one camera stream are: the files (local paths or URLs), each frame's file (an
    index into them), offset and length, whether it is JPEG, and the files relative to the episode directory."""

    files: list[str]
    file_index: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray
    jpeg: np.ndarray
    rels: list[str]
    wheres: list[Where]


class Dataset:
    """A converted huron-data dataset (format v2), read-only except for processor outputs.

    ``root`` is a directory or a URL (``s3://bucket/prefix``, ``gs://...``, any filesystem ``pyarrow.fs`` knows);
    ``storage_options`` set what the environment does not (``endpoint_url``, credentials: see
    :mod:`huron_data.storage.location`). ``cache_dir`` (object storage only) keeps the byte ranges fetched
    (frames, table bytes) in a local directory of at most ``cache_bytes``, shared by the processes that read;
    ``fetch_threads`` is how many frames :meth:`prefetched` fetches at once (a data loader's batch).
    A dataset on object storage is read-only: writing to buckets comes with the write side of issue 23.

    ``verify=True`` checks each file's xxh3-128 checksum against the inventory the first
    time it is read in a process (a whole image file on its first frame); the cheap
    checks of the module docstring run regardless.
    """

    def __init__(
        self,
        root: Path | str | Location,
        *,
        verify: bool = False,
        storage_options: dict[str, str] | None = None,
        cache_dir: Path | str | None = None,
        cache_bytes: int = DEFAULT_CACHE_BYTES,
        fetch_threads: int = DEFAULT_FETCH_THREADS,
    ) -> None:
        self.location = resolve(root, storage_options)
        self.remote = not self.location.is_local
        self.verify = bool(verify)
        if cache_dir is not None and not self.remote:
            raise UsageError(
                f"cache_dir keeps what is read from object storage; dataset {root} is on a local disk, whose files "
                "are read directly: leave cache_dir out"
            )
        if not cache_bytes > 0:
            raise UsageError(f"cache_bytes must be a positive number of bytes, got {cache_bytes}")
        if not fetch_threads >= 1:
            raise UsageError(f"fetch_threads must be at least 1, got {fetch_threads}")
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.cache_bytes = int(cache_bytes)
        self.fetch_threads = int(fetch_threads)
        if self.remote:
            # for code that prints or joins ``root`` (``root / name``): the location, printed as its URL; used as a
            # local path (os.fspath, Path()) it is a UsageError naming the URL
            self.root = cast(Path, self.location)
            self.manifest = Manifest.load(self.location)
        else:
            self.root = Path(self.location.path if isinstance(root, Location) else root)
            self.manifest = Manifest.load(self.root)
        self._handles: dict[tuple[int, str], Any] = {}
        self._meta: dict[str, EpisodeMeta] = {}
        self._current: set[tuple[int, str]] = set()  # (pid, episode): episode.json on disk checked in that process
        self._outputs: dict[Path, tuple[tuple[int, int, int], OutputInventory]] = {}
        # object storage, per process: open objects, the cache, inventories, Parquet footers (objects are immutable)
        self._remote_files: dict[tuple[int, str], RemoteFile] = {}
        self._caches: dict[int, RangeCache] = {}
        self._remote_outputs: dict[str, OutputInventory] = {}
        self._footers: dict[str, Any] = {}
        self._pools: dict[int, ThreadPoolExecutor] = {}
        self._prefetched: dict[tuple[str, str, int, str], bytes] = {}

    # ------------------------------------------------------------------ episodes
    @property
    def format_version(self) -> int:
        return self.manifest.format_version

    @property
    def episode_ids(self) -> list[str]:
        """The complete episodes the manifest lists. The first time, a complete episode directory it does not list
        (a convert killed before its manifest write, an entry removed by hand) is one warning naming it and the
        command that takes it in: the manifest is the authority, so it is left out until then."""
        if not self.__dict__.get("_unlisted_checked"):
            self._unlisted_checked = True
            self._warn_unlisted()
        return self.manifest.complete_ids

    def _warn_unlisted(self) -> None:
        if self.remote:
            return  # on object storage the manifest alone says what is part of the dataset (no listing is made)
        episodes = self.root / EPISODES_DIR
        try:
            names = os.listdir(episodes)
        except OSError:
            return
        complete = self.manifest.complete
        unlisted = [n for n in sorted(names) if not n.startswith(".") and n not in complete]
        unlisted = [n for n in unlisted if committed_episode(episodes / n, n) is not None]
        if not unlisted or active_writer(self.root) is not None:
            return  # a writer that runs lists what it commits (and took in what a killed one left)
        try:
            now = Manifest.load(self.root).complete
        except DatasetError:
            return
        unlisted = [n for n in unlisted if n not in now]  # committed since this Dataset read the manifest
        if unlisted:
            shown = ", ".join(f"{EPISODES_DIR}/{n}" for n in unlisted[:5]) + (" ..." if len(unlisted) > 5 else "")
            warnings.warn(
                f"{self.root}: {shown} holds a complete episode that {MANIFEST} does not list (a convert killed "
                "before it updated the manifest, or its entry removed by hand), so Dataset.episode_ids leaves it "
                "out; re-run `huron-data convert` on the dataset's inputs to take it in (any writing command does)",
                UserWarning,
                stacklevel=3,
            )

    @property
    def failed_episodes(self) -> dict[str, str]:
        return {eid: e.reason for eid, e in self.manifest.failed.items()}

    @cached_property
    def episodes(self) -> pa.Table:
        """One row per complete episode, as ``episodes.parquet`` holds them, built from the manifest: the file is
        a copy for other tools that a writer killed between the two can leave one commit behind."""
        return episodes_table(self.manifest)

    def _entry(self, episode: str) -> EpisodeMeta:
        entry = self.manifest.episodes.get(episode)
        if not isinstance(entry, EpisodeMeta):
            shown = ", ".join(self.episode_ids[:10]) or "none"
            raise UsageError(f"dataset {self.root} has no complete episode {episode!r}; episodes: {shown}")
        return entry

    def episode_location(self, episode: str) -> Location:
        """Where the episode's files are: the directory its manifest entry names (``dir``, written by a
        re-conversion on object storage), else ``episodes/<episode>``. Every file of an episode is found here."""
        entry = self._entry(episode)
        return self.location.join(episode_rel_dir(episode, entry.dir))

    def episode_dir(self, episode: str) -> Path:
        """The episode's directory on the local disk (:meth:`episode_location` for a dataset on object storage)."""
        if self.remote:
            raise UsageError(
                f"episode {episode!r} of {self.location.url} is on object storage, not in a local directory; read it "
                "through the Dataset (table, image), or copy the dataset to a local disk"
            )
        return cast(Path, self._where(episode))  # a Path for a local dataset

    def _where(self, episode: str) -> Where:
        """The episode's directory: a Path for a local dataset, a Location on object storage."""
        if self.remote:
            return self.episode_location(episode)
        return self.root / episode_rel_dir(episode, self._entry(episode).dir)

    def _table_where(self, name: str, episode: str | None) -> Where:
        """Where table ``name`` of an episode lives (``episode=None``: a dataset-level table under ``derived/``)."""
        if episode is not None:
            return self._where(episode) / f"{name}.parquet"
        base: Where = self.location.join(DERIVED_DIR) if self.remote else self.root / DERIVED_DIR
        return base / f"{name}.parquet"

    def _load_manifest(self) -> Manifest:
        return Manifest.load(self.location if self.remote else self.root)

    def episode_meta(self, episode: str) -> EpisodeMeta:
        """The episode's ``episode.json`` (sources, counts, roles, cameras, extrinsics, warnings).

        It must equal the episode's entry in the manifest: an edited or damaged file, or one
        re-converted since this Dataset was opened, is a :class:`DatasetError`.
        """
        meta = self._meta.get(episode)
        if meta is None:
            entry = self._entry(episode)
            path = self._where(episode) / EPISODE_META
            if isinstance(path, Location):
                data = read_object(path)  # one GET
                if data is None:
                    raise self._gone(episode, path)
                meta = EpisodeMeta.parse(data, path.url)
            else:
                if not path.is_file():
                    raise self._gone(episode, path)
                meta = EpisodeMeta.load(path)
            if meta.task_key != entry.task_key:
                raise self._changed(episode, path)
            differs = episode_differences(meta, entry)
            if differs:
                raise DatasetError(
                    f"{path} differs from the manifest's entry for episode {episode!r} at {', '.join(differs[:5])}: "
                    f"it was edited or damaged; restore it, or delete {path.parent} and re-run `huron-data convert` "
                    "on its sources"
                )
            self._meta[episode] = meta
            self._current.add((os.getpid(), episode))
        return meta

    def iter_episodes(self) -> Iterator[EpisodeMeta]:
        """The metadata of every complete episode, in id order."""
        for eid in self.episode_ids:
            yield self.episode_meta(eid)

    def cameras(self, episode: str | None = None) -> list[str]:
        """Camera roles recorded in ``episode`` (or in any episode)."""
        eps = [episode] if episode else self.episode_ids
        found = []
        for eid in eps:
            for cam in self.episode_meta(eid).cameras:
                if cam not in found:
                    found.append(cam)
        return found

    def camera_model(self, episode: str, camera: str) -> CameraMeta:
        cams = self.episode_meta(episode).cameras
        if camera not in cams:
            raise UsageError(f"episode {episode!r} has no camera {camera!r}; it has: {', '.join(cams) or 'none'}")
        return cams[camera]

    # ------------------------------------------------------------------ is the episode still the one we opened?
    def _check_current(self, episode: str) -> None:
        """Once per process and episode: the episode on disk is still the conversion this Dataset opened."""
        key = (os.getpid(), episode)
        if key in self._current:
            return
        if episode not in self._meta:
            self.episode_meta(episode)  # the full comparison with the manifest's entry
            return
        if self.remote:  # objects are never replaced in place there: a re-conversion writes another directory
            self._current.add(key)
            return
        path = self._where(episode) / EPISODE_META
        task_key = self._task_key_on_disk(path)
        if task_key is None:
            raise self._gone(episode, path)
        if task_key != self._entry(episode).task_key:
            raise self._changed(episode, path)
        self._current.add(key)

    @staticmethod
    def _task_key_on_disk(path: Where) -> str | None:
        try:
            if isinstance(path, Location):
                data = read_object(path)
                if data is None:
                    return None
                doc = json.loads(data)
            else:
                doc = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as err:
            raise DatasetError(f"{path} is unreadable ({err}); run `huron-data validate` on the dataset") from err
        return str(doc.get("task_key", "")) if isinstance(doc, dict) else ""

    def _gone(self, episode: str, path: Where) -> DatasetError:
        if self.remote:
            try:
                now = self._load_manifest().episodes.get(episode)
            except DatasetError:
                now = None
            entry = self.manifest.episodes.get(episode)
            if isinstance(now, EpisodeMeta) and isinstance(entry, EpisodeMeta) and now.dir != entry.dir:
                return DatasetError(
                    f"episode {episode!r} of {self.root} was re-converted after this Dataset was opened ({path} is "
                    "gone); open the dataset again (and rebuild any TorchDataset)"
                )
        return DatasetError(
            f"episode {episode!r} of {self.root} is gone ({path} is missing): it was removed, or is being "
            "re-converted, since this Dataset was opened; open the dataset again (and rebuild any TorchDataset)"
        )

    def _changed(self, episode: str, path: Where) -> DatasetError:
        try:
            now = self._load_manifest().episodes.get(episode)
        except DatasetError:
            now = None
        if isinstance(now, EpisodeMeta) and now.task_key == self._task_key_on_disk(path):
            return DatasetError(
                f"episode {episode!r} of {self.root} was re-converted after this Dataset was opened "
                f"({path} has another task_key); open the dataset again (and rebuild any TorchDataset)"
            )
        return DatasetError(
            f"{path} does not belong to the conversion that {self.root / MANIFEST} lists (task_key differs); "
            f"run `huron-data validate {self.root}`"
        )

    def _damaged(self, episode: str | None, path: Where, problem: str, remedy: str | None = None) -> DatasetError:
        """A file that does not match its inventory: re-converted since we opened, or damaged."""
        if episode is not None:
            meta_path = self._where(episode) / EPISODE_META
            task_key = self._task_key_on_disk(meta_path)
            if task_key is None:
                return self._gone(episode, meta_path)
            if task_key != self._entry(episode).task_key:
                return self._changed(episode, meta_path)
        return DatasetError(f"{path}: {problem}; {remedy or f'run `huron-data validate {self.root}`'}")

    # ------------------------------------------------------------------ inventories
    def _inventory(self, directory: Where) -> OutputInventory:
        """``outputs.json`` of ``directory``, re-read whenever the file changes (processors write while we read);
        on object storage read once (one GET), as nothing writes there while we read."""
        if isinstance(directory, Location):
            inventory = self._remote_outputs.get(directory.url)
            if inventory is None:
                where = directory.join(OUTPUTS)
                inventory = self._remote_outputs[directory.url] = parse_inventory(read_object(where), where.url)
            return inventory
        try:
            st = os.stat(directory / OUTPUTS)
        except FileNotFoundError:
            return OutputInventory()
        stamp = (st.st_ino, st.st_size, st.st_mtime_ns)
        cached = self._outputs.get(directory)
        if cached is None or cached[0] != stamp:
            cached = self._outputs[directory] = (stamp, OutputInventory.load(directory))
        return cached[1]

    def _expected(self, name: str, episode: str | None) -> _Expected | None:
        rel = f"{name}.parquet"
        if episode is not None:
            entry = self._entry(episode)
            info = entry.files.get(rel)
            if info is not None:
                rows = sum(entry.counts.frames.values()) if name == "frames" else entry.counts.rows(name)
                return _Expected(((info.size, info.xxh3_128),), (rows,), EPISODE_META)
        path = self._table_where(name, episode)
        listed = self._inventory(path.parent).entries(rel)
        if listed:
            where = OUTPUTS if episode is not None else f"derived/{OUTPUTS}"
            return _Expected(
                tuple((e.size, e.xxh3_128) for e in listed), tuple(e.rows for e in listed), where, tuple(listed)
            )
        return None

    def _read_table(
        self,
        path: Where,
        name: str,
        episode: str | None,
        expected: _Expected | None,
        columns: list[str] | None,
        rows: tuple[int, int] | None = None,
    ) -> pa.Table:
        if isinstance(path, Location):
            t, n = self._read_remote_table(path, episode, expected, columns, rows)
        else:
            t, n = self._read_local_table(path, episode, expected, columns, rows)
        if expected is not None and n not in expected.rows:
            said = " or ".join(str(r) for r in expected.rows)
            raise self._damaged(episode, path, f"has {n} rows, {expected.listed_in} says {said}")
        if columns is None and expected is not None and _declared(name):
            # the footer has no checksum: a damaged schema shows here
            try:
                problems = schema_problems(t.schema, name)
            except ValueError as err:
                problems = [one_line(err)]
            if problems:
                raise self._damaged(episode, path, f"does not match its declared schema ({problems[0]})")
        return t

    def _read_local_table(
        self,
        path: Path,
        episode: str | None,
        expected: _Expected | None,
        columns: list[str] | None,
        rows: tuple[int, int] | None,
    ) -> tuple[pa.Table, int]:
        """The table (``rows``: those rows only, from the row groups that hold them) and the file's row count."""
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            raise self._damaged(episode, path, "the file is missing") from None
        if expected is not None and size not in {s for s, _ in expected.versions}:
            sizes = " or ".join(str(s) for s, _ in expected.versions)
            raise self._damaged(
                episode, path, f"has {size} bytes, {expected.listed_in} lists {sizes}: it was modified or damaged"
            )
        if expected is not None and expected.entries:
            self._check_finished(path, episode, [e for e in expected.entries if e.size == size])
        try:
            source: Any = path
            if self.verify and expected is not None:
                data = path.read_bytes()
                self._check_checksum(data, path, episode, expected)
                source = pa.BufferReader(data)
            if rows is None:
                t = pq.read_table(source, columns=columns, page_checksum_verification=True)
                return t, t.num_rows
            return _read_parquet(pq.ParquetFile(source, page_checksum_verification=True), columns, rows)
        except (OSError, ValueError, pa.ArrowException) as err:
            if columns:
                self._check_columns(path, _schema_names(path), columns)
            raise self._damaged(episode, path, f"cannot be read as Parquet ({one_line(err)})") from err

    def _read_remote_table(
        self,
        where: Location,
        episode: str | None,
        expected: _Expected | None,
        columns: list[str] | None,
        rows: tuple[int, int] | None,
    ) -> tuple[pa.Table, int]:
        """A table on object storage: its footer (once per process) and the column chunks asked for, each one
        ranged GET through the cache; a small one in one GET. Sizes and checksums as on a local disk."""
        sizes = {s for s, _ in expected.versions} if expected is not None else set()
        listed = expected.listed_in if expected is not None else ""
        try:
            remote = self._remote_file(where, next(iter(sizes)) if len(sizes) == 1 else None)
        except ObjectChanged as err:
            raise self._damaged(
                episode, where, f"has {err.found} bytes, {listed} lists {err.expected}: it was modified or damaged"
            ) from None
        if expected is not None and remote.size not in sizes:
            shown = " or ".join(str(s) for s in sorted(sizes))
            raise self._damaged(
                episode, where, f"has {remote.size} bytes, {listed} lists {shown}: it was modified or damaged"
            )
        if expected is not None and expected.entries:
            self._check_finished(where, episode, [e for e in expected.entries if e.size == remote.size])
        pf = None
        try:
            footer = self._footers.get(where.url)
            if self.verify and expected is not None:
                data = remote.read_all()
                self._check_checksum(data, where, episode, expected)
                pf = pq.ParquetFile(pa.BufferReader(data), page_checksum_verification=True)
            elif remote.size <= SMALL_OBJECT and footer is None:
                pf = pq.ParquetFile(pa.BufferReader(remote.read_all()), page_checksum_verification=True)
            else:
                pf = pq.ParquetFile(remote.as_file(), metadata=footer, page_checksum_verification=True)
                self._footers[where.url] = pf.metadata
            return _read_parquet(pf, columns, rows)
        except ObjectChanged as err:
            raise self._damaged(
                episode, where, f"has {err.found} bytes, {listed} lists {err.expected}: it was modified or damaged"
            ) from None
        except (OSError, ValueError, pa.ArrowException) as err:
            if columns and pf is not None:
                self._check_columns(where, pf.schema_arrow.names, columns)
            raise self._damaged(episode, where, f"cannot be read as Parquet ({one_line(err)})") from err

    def _check_checksum(self, data: bytes, path: Where, episode: str | None, expected: _Expected) -> None:
        h = file_hasher()
        h.update(data)
        if h.hexdigest() not in {c for _, c in expected.versions}:
            raise self._damaged(
                episode, path, f"fails its {CHECKSUM_NAME} checksum ({expected.listed_in}): it is damaged"
            )

    def _cache(self) -> RangeCache | None:
        """This process's view of the local cache (None without ``cache_dir``)."""
        if self.cache_dir is None:
            return None
        cache = self._caches.get(os.getpid())
        if cache is None:
            cache = self._caches[os.getpid()] = RangeCache(self.cache_dir, self.cache_bytes)
        return cache

    def _remote_file(self, where: Location, size: int | None) -> RemoteFile:
        """The object at ``where``, opened once per process (one HEAD; with the cache and a known size, only at
        the first read the cache cannot serve). A missing object is a :class:`MissingObject`, one of another size
        than ``size`` an :class:`ObjectChanged`."""
        key = (os.getpid(), where.url)
        remote = self._remote_files.get(key)
        if remote is None:
            cache = self._cache()
            remote = RemoteFile(where, size, cache, defer=cache is not None and size is not None)
            self._remote_files[key] = remote
        return remote

    def _check_finished(self, path: Where, episode: str | None, entries: list[OutputEntry]) -> None:
        """Refuse a processor table that is part of a result its stage has not finished (a run killed between
        two of its tables, or one running now): the manifest must list the run that wrote it."""
        for attempt in range(2):
            reasons = [unfinished_result(e, self.manifest.derived, episode) for e in entries]
            if not entries or any(r is None for r in reasons):
                return
            if attempt == 0:
                self.manifest = self._load_manifest()  # the stage may have finished since we opened
        command = COMMAND_OF_STAGE.get(entries[0].stage, entries[0].stage)
        raise DatasetError(
            f"{path}: part of an unfinished result ({reasons[0]}), so the other tables of that result may be "
            f"older; re-run `huron-data {command}` to finish it"
        )

    @staticmethod
    def _check_columns(path: Where, names: list[str] | None, columns: list[str]) -> None:
        """A :class:`UsageError` when ``columns`` asks for one the table (its column ``names``) does not have."""
        unknown = [c for c in columns if names is not None and c not in names]
        if unknown and names is not None:
            raise UsageError(f"{path} has no column {unknown[0]!r}; its columns: {', '.join(names)}")

    # ------------------------------------------------------------------ tables
    def has_table(self, name: str, episode: str | None = None) -> bool:
        """Whether table ``name``'s file is there (on object storage with a cache, a table an inventory lists is
        taken to be there without a request: a read then says if it is missing)."""
        where = self._table_where(name, episode)
        return self._exists(where, self._expected(name, episode) if isinstance(where, Location) else None)

    def _exists(self, where: Where, expected: _Expected | None) -> bool:
        """Whether the file is there (on object storage: a HEAD, none when the object is open already, or when the
        cache will serve it; a listed object that turns out missing then is reported as missing by the read)."""
        if isinstance(where, Path):
            return where.is_file()
        sizes = {s for s, _ in expected.versions} if expected is not None else set()
        try:
            self._remote_file(where, next(iter(sizes)) if len(sizes) == 1 else None)
        except MissingObject:
            return False
        except ObjectChanged:
            return True  # there, but not as listed: the read says so
        return True

    def table_written(self, name: str, episode: str | None = None) -> bool:
        """Whether table ``name`` was written: its file is there, or an inventory (``outputs.json``, the episode's
        metadata) or the manifest's ``derived.<stage>`` lists it. :meth:`table` then reads it, or says what
        happened to it; False means the table was never made (a stage that has not run)."""
        if self._expected(name, episode) is not None or self.has_table(name, episode):
            return True
        if episode is None:
            return False
        return any(
            name in tables and (d := self.manifest.derived.get(stage)) is not None and episode in d.episodes
            for stage, tables in STAGE_TABLES.items()
        )

    def table(
        self,
        name: str,
        episode: str | None = None,
        columns: list[str] | None = None,
        rows: tuple[int, int] | None = None,
    ) -> pa.Table:
        """Table ``name`` of one episode; ``episode=None`` concatenates all episodes with an ``episode_id`` column.

        ``columns``: only these are read (on object storage only their column chunks are fetched); ``rows``:
        ``(start, stop)``, only those rows, read from the row groups that hold them.

        A stream the recording did not have (or a processor table not written yet) reads as an empty
        table with the declared schema; a table the episode says it has, but which is missing or
        does not match its inventory, is a :class:`DatasetError`.
        """
        if rows is not None:
            rows = _row_range(rows)
        if episode is None:
            if rows is not None:
                raise UsageError("rows= selects rows of one episode's table; give the episode")
            parts = []
            for eid in self.episode_ids:
                t = self.table(name, eid, columns)
                parts.append(t.append_column("episode_id", pa.array([eid] * t.num_rows, pa.string())))
            if not parts:
                return empty_table(name).append_column("episode_id", pa.array([], pa.string()))
            return pa.concat_tables(parts, promote_options="permissive")
        entry = self._entry(episode)
        self._check_current(episode)
        path = self._table_where(name, episode)
        expected = self._expected(name, episode)
        if self._exists(path, expected):
            try:
                return self._read_table(path, name, episode, expected, columns, rows)
            except MissingObject:  # listed, cached as there, and gone since
                pass
        if expected is not None or name in entry.tables or entry.counts.rows(name) > 0:
            n = expected.rows[0] if expected is not None else entry.counts.rows(name)
            listed = expected.listed_in if expected is not None else EPISODE_META
            raise self._damaged(episode, path, f"the file is missing, but {listed} lists it with {n} rows")
        for stage, tables in STAGE_TABLES.items():
            derived = self.manifest.derived.get(stage)
            if name in tables and derived is not None and episode in derived.episodes:
                raise self._damaged(
                    episode,
                    path,
                    f"the file is missing, but derived.{stage} of {MANIFEST} lists the episode as processed",
                    f"re-run `huron-data {stage} --force`",
                )
        t = empty_table(name)
        return t.select(columns) if columns else t

    def derived_table(self, name: str) -> pa.Table:
        """A dataset-level processor output (``derived/<name>.parquet``)."""
        path = self._table_where(name, None)
        expected = self._expected(name, None)
        if self._exists(path, expected):
            try:
                return self._read_table(path, name, None, expected, None)
            except MissingObject:
                pass
        if expected is not None:
            raise self._damaged(
                None, path, f"the file is missing, but {expected.listed_in} lists it; re-run the processor"
            )
        raise DatasetError(f"dataset {self.root} has no {name!r} table yet; run the processor that makes it")

    def frames(self, episode: str, camera: str | None = None) -> pa.Table:
        t = self.table("frames", episode)
        if camera is not None:
            if camera not in self.episode_meta(episode).cameras:
                raise UsageError(
                    f"episode {episode!r} has no camera {camera!r}; "
                    f"it has: {', '.join(self.cameras(episode)) or 'none'}"
                )
            import pyarrow.compute as pc  # here: 60 ms to import, which opening a dataset does not need

            t = t.filter(pc.equal(t["camera"], camera))
        return t

    # ------------------------------------------------------------------ images
    def _fd(self, path: str, episode: str, rel: str) -> int:
        """A read-only descriptor per file and per process (data-loader workers reopen theirs).

        On first open in a process: the episode is still the one opened, the size matches
        the inventory, the file begins and ends with the MCAP magic (and with ``verify``,
        its checksum matches).
        """
        key = (os.getpid(), path)
        f = self._handles.get(key)
        if f is not None:
            return f.fileno()
        self._check_current(episode)
        info = self._entry(episode).files.get(rel)
        try:
            f = open(path, "rb")
        except FileNotFoundError:
            raise self._damaged(episode, Path(path), "the image file is missing") from None
        try:
            size = os.fstat(f.fileno()).st_size
            if info is not None and size != info.size:
                raise self._damaged(
                    episode, Path(path), f"has {size} bytes, {EPISODE_META} lists {info.size}: it was modified"
                )
            if (
                size < 16
                or os.pread(f.fileno(), 8, 0) != _MCAP_MAGIC
                or os.pread(f.fileno(), 8, size - 8) != (_MCAP_MAGIC)
            ):
                raise self._damaged(episode, Path(path), "does not begin and end with the MCAP magic: it is damaged")
            if self.verify and info is not None and _fd_checksum(f.fileno()) != info.xxh3_128:
                raise self._damaged(episode, Path(path), f"fails its {CHECKSUM_NAME} checksum: it is damaged")
        except BaseException:
            f.close()
            raise
        self._handles[key] = f
        return f.fileno()

    def _locations(self, episode: str, camera: str, size: str) -> _Frames:
        """Where the encoded frames of one camera stream are (the frames table's image columns), cached."""
        key = (episode, camera, size)
        cache: dict[tuple[str, str, str], _Frames] = self.__dict__.setdefault("_loc_cache", {})
        loc = cache.get(key)
        if loc is not None:
            return loc
        if size not in ("full", "small"):
            raise UsageError(f"size must be 'full' or 'small', not {size!r}")
        prefix = "image" if size == "full" else "small"
        t = self.frames(episode, camera).select(
            [f"{prefix}_file", f"{prefix}_offset", f"{prefix}_length", "image_format"]
        )
        rel = t[f"{prefix}_file"].to_pylist()
        if size == "small" and (not rel or rel[0] is None):
            raise UsageError(
                f"episode {episode!r} camera {camera!r} has no training-size copies; "
                f"convert with `huron-data convert --image-size {camera}=WxH`"
            )
        edir = self._where(episode)
        files = sorted(set(rel))
        index = {f: i for i, f in enumerate(files)}
        jpeg = (
            np.ones(t.num_rows, dtype=bool)
            if size == "small"
            else t["image_format"].to_numpy(zero_copy_only=False) == "jpeg"
        )
        loc = _Frames(
            [str(edir / f) for f in files],
            np.array([index[f] for f in rel], dtype=np.int32),
            t[f"{prefix}_offset"].to_numpy(zero_copy_only=False).astype(np.int64),
            t[f"{prefix}_length"].to_numpy(zero_copy_only=False).astype(np.int64),
            jpeg,
            files,
            [edir / f for f in files],
        )
        cache[key] = loc
        return loc

    def image_location(self, episode: str, camera: str, frame_index: int, size: str = "full") -> tuple[Where, int, int]:
        """(file, offset, length) of one frame's encoded bytes (the file a Location on object storage)."""
        loc = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(loc.offsets):
            raise UsageError(
                f"episode {episode!r} camera {camera!r} has {len(loc.offsets)} frames; no frame {frame_index}"
            )
        rel = loc.rels[loc.file_index[frame_index]]
        return self._where(episode) / rel, int(loc.offsets[frame_index]), int(loc.lengths[frame_index])

    @overload
    def image(
        self, episode: str, camera: str, frame_index: int, *, size: str = ..., decode: Literal[False] = ...
    ) -> bytes: ...

    @overload
    def image(
        self, episode: str, camera: str, frame_index: int, *, size: str = ..., decode: Literal[True]
    ) -> np.ndarray: ...

    @overload
    def image(
        self, episode: str, camera: str, frame_index: int, *, size: str = ..., decode: bool
    ) -> bytes | np.ndarray: ...

    def image(
        self, episode: str, camera: str, frame_index: int, *, size: str = "full", decode: bool = False
    ) -> bytes | np.ndarray:
        """The encoded bytes of one frame, or with ``decode=True`` an RGB ``uint8`` array [H, W, 3].

        Each read checks the serialized length that precedes the bytes in the MCAP file and, for
        JPEG, its start and end markers: a damaged file or frames table is a :class:`DatasetError`.
        On a local disk that is two ``pread`` calls; on object storage one ranged GET of the length and
        the bytes together (none when the cache has them).
        """
        loc = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(loc.offsets):
            raise UsageError(
                f"episode {episode!r} camera {camera!r} has {len(loc.offsets)} frames; no frame {frame_index}"
            )
        if self._prefetched:
            got = self._prefetched.get((episode, camera, frame_index, size))
            if got is not None:
                return decode_image(got, where=f"{episode}/{camera}/{frame_index}") if decode else got
        k = loc.file_index[frame_index]
        path = loc.files[k]
        length = int(loc.lengths[frame_index])
        offset = int(loc.offsets[frame_index])
        if self.remote:
            where = cast(Location, loc.wheres[k])
            head = self._remote_image(where, episode, loc.rels[k], length + 4, offset - 4) if offset >= 4 else b""
            prefix, data = head[:4], head[4:]
        else:
            fd = self._fd(path, episode, loc.rels[k])
            prefix = os.pread(fd, 4, offset - 4) if offset >= 4 else b""
            data = os.pread(fd, length, offset)
        if len(data) != length or len(prefix) != 4 or _LENGTH.unpack(prefix)[0] != length:
            raise self._damaged(
                episode,
                loc.wheres[k],
                f"frame {frame_index} of {camera} ({length} bytes at byte {offset}) does not match the MCAP message "
                "there: the file or frames.parquet is damaged",
            )
        if loc.jpeg[frame_index] and (data[:2] != b"\xff\xd8" or data[-2:] != b"\xff\xd9"):
            raise self._damaged(
                episode,
                loc.wheres[k],
                f"frame {frame_index} of {camera} at byte {offset} is not a complete JPEG",
            )
        if not decode:
            return data
        return decode_image(data, where=f"{episode}/{camera}/{frame_index}")

    def _remote_image(self, where: Location, episode: str, rel: str, n: int, offset: int) -> bytes:
        """``n`` bytes at ``offset`` of an image file on object storage: one ranged GET (none from the cache).

        The file is opened once per process (one HEAD, its size against the inventory; with ``verify``, its
        checksum over the whole object); the MCAP magic is not read there (two more requests per file).
        """
        key = (os.getpid(), where.url)
        remote = self._remote_files.get(key)
        info = self._entry(episode).files.get(rel)
        try:
            if remote is None:
                self._check_current(episode)
                remote = self._remote_file(where, info.size if info is not None else None)
                if self.verify and info is not None:
                    h = file_hasher()
                    for chunk in remote.iter_chunks():
                        h.update(chunk)
                    if h.hexdigest() != info.xxh3_128:
                        self._remote_files.pop(key, None)
                        raise self._damaged(episode, where, f"fails its {CHECKSUM_NAME} checksum: it is damaged")
            return remote.pread(n, offset)
        except MissingObject:
            self._remote_files.pop(key, None)
            raise self._damaged(episode, where, "the image file is missing") from None
        except ObjectChanged as err:
            self._remote_files.pop(key, None)
            raise self._damaged(
                episode, where, f"has {err.found} bytes, {EPISODE_META} lists {err.expected}: it was modified"
            ) from None

    @contextmanager
    def prefetched(self, frames: Iterable[tuple[str, str, int, str]]) -> Iterator[None]:
        """Within the block, :meth:`image` of these frames ((episode, camera, frame, size) each) is served from
        memory: on object storage they are fetched first, ``fetch_threads`` ranged GETs in flight at once (each
        checked as :meth:`image` checks it), which hides the store's latency from a data loader's batch. On a local
        disk it does nothing: a ``pread`` costs less than handing it to a thread."""
        wanted = list(dict.fromkeys(frames)) if self.remote else []
        if len(wanted) < 2 or self.fetch_threads < 2:
            yield
            return
        for episode, camera, frame, size in wanted:  # open what the threads read (frames index, files) here
            self._open_image_file(episode, camera, frame, size)
        pool = self._pools.get(os.getpid())
        if pool is None:
            pool = self._pools[os.getpid()] = ThreadPoolExecutor(self.fetch_threads, thread_name_prefix="huron-fetch")
        got = pool.map(lambda f: self.image(f[0], f[1], f[2], size=f[3]), wanted)
        self._prefetched = dict(zip(wanted, got))
        try:
            yield
        finally:
            self._prefetched = {}

    def _open_image_file(self, episode: str, camera: str, frame: int, size: str) -> None:
        """The frames index of the camera stream and the object of ``frame``, opened in this thread (once)."""
        loc = self._locations(episode, camera, size)
        if 0 <= frame < len(loc.offsets):
            k = loc.file_index[frame]
            self._remote_image(cast(Location, loc.wheres[k]), episode, loc.rels[k], 0, 0)

    def close(self) -> None:
        for pool in self._pools.values():
            pool.shutdown(wait=False)
        self._pools.clear()
        for f in self._handles.values():
            f.close()
        self._handles.clear()
        for remote in self._remote_files.values():
            remote.close()
        self._remote_files.clear()

    def __getstate__(self) -> dict[str, Any]:
        """What a data-loader worker gets: no open files, objects or cache (each process opens its own)."""
        state = self.__dict__.copy()
        state["_handles"] = {}
        state["_remote_files"] = {}
        state["_caches"] = {}
        state["_footers"] = {}
        state["_pools"] = {}
        state["_prefetched"] = {}
        return state

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ extrinsics
    def extrinsics(self, episode: str) -> Extrinsics:
        return self.episode_meta(episode).extrinsics

    def transform(self, episode: str, parent: str, child: str) -> np.ndarray:
        """T_parent_child (4x4) from the episode's static transforms."""
        from huron_data.format.extrinsics import TransformTree

        t = TransformTree(self.extrinsics(episode).edges).lookup(parent, child)
        if t is None:
            raise DatasetError(f"episode {episode!r} has no static transform between {parent!r} and {child!r}")
        return t

    # ------------------------------------------------------------------ processor outputs
    def write_table(self, name: str, table: pa.Table, episode: str | None = None) -> Path:
        """Atomically write a processor's declared table for one episode (or dataset-level), and list its
        size, checksum and rows in that directory's ``outputs.json`` (see :mod:`huron_data.format.outputs`)."""
        self._refuse_writes("write_table")
        if episode is not None:
            self._entry(episode)
        check_table(table, name, where=episode or str(self.root))
        path = cast(Path, self._table_where(name, episode))  # on a local disk: object storage was refused above
        write_output_table(path, name, table)
        return path

    @contextmanager
    def manifest_transaction(self) -> Iterator[Manifest]:
        """Update the manifest (e.g. ``m.derived["pedestrians"] = DerivedEntry(...)``) under the dataset lock."""
        self._refuse_writes("manifest_transaction")
        with manifest_transaction(self.root) as m:
            yield m
        self.manifest = m

    def _refuse_writes(self, what: str) -> None:
        if self.remote:
            raise UsageError(
                f"{what}: {self.location.url} is on object storage, which this huron-data reads but does not write "
                "yet (no rename there: the commit protocol for buckets is still to come); write to a local copy of "
                "the dataset and upload it"
            )

    def __repr__(self) -> str:
        c = self.manifest.counts
        frames = ", ".join(f"{k}={v}" for k, v in c.frames.items()) or "none"
        return (
            f"Dataset(root={str(self.root)!r}, format=v{self.format_version}, episodes={len(self.episode_ids)}, "
            f"hours={c.hours:.3f}, km={c.km:.3f}, frames: {frames})"
        )


def _row_range(rows: Any) -> tuple[int, int]:
    """``rows`` as ``(start, stop)``, 0 <= start <= stop; a :class:`UsageError` otherwise."""
    try:
        start, stop = (int(x) for x in rows)
    except (TypeError, ValueError):
        raise UsageError(f"rows must be (start, stop), got {rows!r}") from None
    if not 0 <= start <= stop:
        raise UsageError(f"rows must be (start, stop) with 0 <= start <= stop, got {rows!r}")
    return start, stop


def _read_parquet(pf: Any, columns: list[str] | None, rows: tuple[int, int] | None) -> tuple[pa.Table, int]:
    """The ``columns`` of an open Parquet file (all: None) and its row count; with ``rows`` only those rows, read
    from the row groups that hold them."""
    md = pf.metadata
    if rows is None:
        return pf.read(columns=columns), md.num_rows
    start, stop = min(rows[0], md.num_rows), min(rows[1], md.num_rows)
    groups: list[int] = []
    first = at = 0
    for g in range(md.num_row_groups):
        n = md.row_group(g).num_rows
        if at < stop and at + n > start:
            if not groups:
                first = at
            groups.append(g)
        at += n
    if not groups:
        empty = pf.schema_arrow.empty_table()
        return (empty.select(columns) if columns else empty), md.num_rows
    t = pf.read_row_groups(groups, columns=columns)
    return t.slice(start - first, stop - start), md.num_rows


def _schema_names(path: Path) -> list[str] | None:
    try:
        return list(pq.read_schema(path).names)
    except (OSError, ValueError, pa.ArrowException):
        return None


def _declared(name: str) -> bool:
    """Whether table ``name`` is declared in this process (an extension's table may not be registered here)."""
    try:
        table_spec(name)
    except HuronError:
        return False
    return True


def _fd_checksum(fd: int) -> str:
    h = file_hasher()
    offset = 0
    while chunk := os.pread(fd, 8 * 1024 * 1024, offset):
        h.update(chunk)
        offset += len(chunk)
    return h.hexdigest()


def decode_image(data: bytes, where: str = "") -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"image {where} could not be decoded")
    return np.ascontiguousarray(img[:, :, ::-1])
