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

The reader never returns wrong data silently. Always, at little cost: ``episode.json``
must equal the manifest's entry; a file's size must match the inventory (``episode.json``
→ ``files``, ``outputs.json``) when it is first opened in a process; tables are read
with their page checksums and must have the rows the inventory says; an image file
must begin and end with the MCAP magic, and every image read must find its own length
prefix and, for JPEG, complete markers; a table the episode says has rows must exist;
an episode re-converted since the Dataset was opened (in any worker process) is noticed.
With ``verify=True`` every file is also checked against its xxh3-128 checksum as it is
first read. Each problem is a :class:`~huron_data.errors.DatasetError` naming the file.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DatasetError, HuronError, UsageError
from huron_data.format.images import file_hasher
from huron_data.format.layout import EPISODE_META, EPISODES_DIR, MANIFEST, episode_dir, table_path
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
from huron_data.format.validate import STAGE_TABLES, episode_differences, one_line

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_LENGTH = struct.Struct("<I")


@dataclass(frozen=True)
class _Expected:
    """What the inventory says of a file: the (size, checksum) it may have, its rows, and which inventory says so."""

    versions: tuple[tuple[int, str], ...]
    rows: tuple[int, ...]
    listed_in: str
    entries: tuple[OutputEntry, ...] = ()  # the outputs.json entries (processor tables)


class Dataset:
    """A converted huron-data dataset (format v2), read-only except for processor outputs.

    ``verify=True`` checks each file's xxh3-128 checksum against the inventory the first
    time it is read in a process (a whole image file on its first frame); the cheap
    checks of the module docstring run regardless.
    """

    def __init__(self, root: Path | str, *, verify: bool = False) -> None:
        self.root = Path(root)
        self.verify = bool(verify)
        self.manifest = Manifest.load(self.root)
        self._handles: dict[tuple[int, str], Any] = {}
        self._meta: dict[str, EpisodeMeta] = {}
        self._current: set[tuple[int, str]] = set()  # (pid, episode): episode.json on disk checked in that process
        self._outputs: dict[Path, tuple[tuple[int, int, int], OutputInventory]] = {}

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

    def episode_dir(self, episode: str) -> Path:
        self._entry(episode)
        return episode_dir(self.root, episode)

    def episode_meta(self, episode: str) -> EpisodeMeta:
        """The episode's ``episode.json`` (sources, counts, roles, cameras, extrinsics, warnings).

        It must equal the episode's entry in the manifest: an edited or damaged file, or one
        re-converted since this Dataset was opened, is a :class:`DatasetError`.
        """
        meta = self._meta.get(episode)
        if meta is None:
            entry = self._entry(episode)
            path = episode_dir(self.root, episode) / EPISODE_META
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
        path = episode_dir(self.root, episode) / EPISODE_META
        task_key = self._task_key_on_disk(path)
        if task_key is None:
            raise self._gone(episode, path)
        if task_key != self._entry(episode).task_key:
            raise self._changed(episode, path)
        self._current.add(key)

    @staticmethod
    def _task_key_on_disk(path: Path) -> str | None:
        try:
            doc = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as err:
            raise DatasetError(f"{path} is unreadable ({err}); run `huron-data validate` on the dataset") from err
        return str(doc.get("task_key", "")) if isinstance(doc, dict) else ""

    def _gone(self, episode: str, path: Path) -> DatasetError:
        return DatasetError(
            f"episode {episode!r} of {self.root} is gone ({path} is missing): it was removed, or is being "
            "re-converted, since this Dataset was opened; open the dataset again (and rebuild any TorchDataset)"
        )

    def _changed(self, episode: str, path: Path) -> DatasetError:
        try:
            now = Manifest.load(self.root).episodes.get(episode)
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

    def _damaged(self, episode: str | None, path: Path, problem: str, remedy: str | None = None) -> DatasetError:
        """A file that does not match its inventory: re-converted since we opened, or damaged."""
        if episode is not None:
            meta_path = episode_dir(self.root, episode) / EPISODE_META
            task_key = self._task_key_on_disk(meta_path)
            if task_key is None:
                return self._gone(episode, meta_path)
            if task_key != self._entry(episode).task_key:
                return self._changed(episode, meta_path)
        return DatasetError(f"{path}: {problem}; {remedy or f'run `huron-data validate {self.root}`'}")

    # ------------------------------------------------------------------ inventories
    def _inventory(self, directory: Path) -> OutputInventory:
        """``outputs.json`` of ``directory``, re-read whenever the file changes (processors write while we read)."""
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
        path = table_path(self.root, name, episode)
        listed = self._inventory(path.parent).entries(rel)
        if listed:
            where = OUTPUTS if episode is not None else f"derived/{OUTPUTS}"
            return _Expected(
                tuple((e.size, e.xxh3_128) for e in listed), tuple(e.rows for e in listed), where, tuple(listed)
            )
        return None

    def _read_table(
        self, path: Path, name: str, episode: str | None, expected: _Expected | None, columns: list[str] | None
    ) -> pa.Table:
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
            if self.verify and expected is not None:
                data = path.read_bytes()
                h = file_hasher()
                h.update(data)
                if h.hexdigest() not in {c for _, c in expected.versions}:
                    raise self._damaged(
                        episode, path, f"fails its {CHECKSUM_NAME} checksum ({expected.listed_in}): it is damaged"
                    )
                t = pq.read_table(pa.BufferReader(data), columns=columns, page_checksum_verification=True)
            else:
                t = pq.read_table(path, columns=columns, page_checksum_verification=True)
        except (OSError, ValueError, pa.ArrowException) as err:
            if columns:
                self._check_columns(path, columns)
            raise self._damaged(episode, path, f"cannot be read as Parquet ({one_line(err)})") from err
        if expected is not None and t.num_rows not in expected.rows:
            rows = " or ".join(str(r) for r in expected.rows)
            raise self._damaged(episode, path, f"has {t.num_rows} rows, {expected.listed_in} says {rows}")
        if columns is None and expected is not None and _declared(name):
            # the footer has no checksum: a damaged schema shows here
            try:
                problems = schema_problems(t.schema, name)
            except ValueError as err:
                problems = [one_line(err)]
            if problems:
                raise self._damaged(episode, path, f"does not match its declared schema ({problems[0]})")
        return t

    def _check_finished(self, path: Path, episode: str | None, entries: list[OutputEntry]) -> None:
        """Refuse a processor table that is part of a result its stage has not finished (a run killed between
        two of its tables, or one running now): the manifest must list the run that wrote it."""
        for attempt in range(2):
            reasons = [unfinished_result(e, self.manifest.derived, episode) for e in entries]
            if not entries or any(r is None for r in reasons):
                return
            if attempt == 0:
                self.manifest = Manifest.load(self.root)  # the stage may have finished since we opened
        command = COMMAND_OF_STAGE.get(entries[0].stage, entries[0].stage)
        raise DatasetError(
            f"{path}: part of an unfinished result ({reasons[0]}), so the other tables of that result may be "
            f"older; re-run `huron-data {command}` to finish it"
        )

    @staticmethod
    def _check_columns(path: Path, columns: list[str]) -> None:
        try:
            names = pq.read_schema(path).names
        except (OSError, ValueError, pa.ArrowException):
            return
        unknown = [c for c in columns if c not in names]
        if unknown:
            raise UsageError(f"{path} has no column {unknown[0]!r}; its columns: {', '.join(names)}")

    # ------------------------------------------------------------------ tables
    def has_table(self, name: str, episode: str | None = None) -> bool:
        return table_path(self.root, name, episode).is_file()

    def table_written(self, name: str, episode: str | None = None) -> bool:
        """Whether table ``name`` was written: its file is there, or an inventory (``outputs.json``, the episode's
        metadata) or the manifest's ``derived.<stage>`` lists it. :meth:`table` then reads it, or says what
        happened to it; False means the table was never made (a stage that has not run)."""
        if self.has_table(name, episode) or self._expected(name, episode) is not None:
            return True
        if episode is None:
            return False
        return any(
            name in tables and (d := self.manifest.derived.get(stage)) is not None and episode in d.episodes
            for stage, tables in STAGE_TABLES.items()
        )

    def table(self, name: str, episode: str | None = None, columns: list[str] | None = None) -> pa.Table:
        """Table ``name`` of one episode; ``episode=None`` concatenates all episodes with an ``episode_id`` column.

        A stream the recording did not have (or a processor table not written yet) reads as an empty
        table with the declared schema; a table the episode says it has, but which is missing or
        does not match its inventory, is a :class:`DatasetError`.
        """
        if episode is None:
            parts = []
            for eid in self.episode_ids:
                t = self.table(name, eid, columns)
                parts.append(t.append_column("episode_id", pa.array([eid] * t.num_rows, pa.string())))
            if not parts:
                return empty_table(name).append_column("episode_id", pa.array([], pa.string()))
            return pa.concat_tables(parts, promote_options="permissive")
        entry = self._entry(episode)
        self._check_current(episode)
        path = table_path(self.root, name, episode)
        expected = self._expected(name, episode)
        if not path.is_file():
            if expected is not None or name in entry.tables or entry.counts.rows(name) > 0:
                rows = expected.rows[0] if expected is not None else entry.counts.rows(name)
                listed = expected.listed_in if expected is not None else EPISODE_META
                raise self._damaged(episode, path, f"the file is missing, but {listed} lists it with {rows} rows")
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
        return self._read_table(path, name, episode, expected, columns)

    def derived_table(self, name: str) -> pa.Table:
        """A dataset-level processor output (``derived/<name>.parquet``)."""
        path = table_path(self.root, name, None)
        expected = self._expected(name, None)
        if not path.is_file():
            if expected is not None:
                raise self._damaged(
                    None, path, f"the file is missing, but {expected.listed_in} lists it; re-run the processor"
                )
            raise DatasetError(f"dataset {self.root} has no {name!r} table yet; run the processor that makes it")
        return self._read_table(path, name, None, expected, None)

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

    def _locations(self, episode: str, camera: str, size: str):
        """(files, file index per frame, offsets, lengths, is-JPEG per frame) of one camera stream, cached."""
        key = (episode, camera, size)
        cache = self.__dict__.setdefault("_loc_cache", {})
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
        edir = episode_dir(self.root, episode)
        files = sorted(set(rel))
        index = {f: i for i, f in enumerate(files)}
        jpeg = (
            np.ones(t.num_rows, dtype=bool)
            if size == "small"
            else t["image_format"].to_numpy(zero_copy_only=False) == "jpeg"
        )
        loc = (
            [str(edir / f) for f in files],
            np.array([index[f] for f in rel], dtype=np.int32),
            t[f"{prefix}_offset"].to_numpy(zero_copy_only=False).astype(np.int64),
            t[f"{prefix}_length"].to_numpy(zero_copy_only=False).astype(np.int64),
            jpeg,
            files,
        )
        cache[key] = loc
        return loc

    def image_location(self, episode: str, camera: str, frame_index: int, size: str = "full") -> tuple[Path, int, int]:
        """(file, offset, length) of one frame's encoded bytes."""
        files, file_idx, offsets, lengths, _, _ = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(offsets):
            raise UsageError(f"episode {episode!r} camera {camera!r} has {len(offsets)} frames; no frame {frame_index}")
        return Path(files[file_idx[frame_index]]), int(offsets[frame_index]), int(lengths[frame_index])

    def image(self, episode: str, camera: str, frame_index: int, *, size: str = "full", decode: bool = False):
        """The encoded bytes of one frame, or with ``decode=True`` an RGB ``uint8`` array [H, W, 3].

        Each read checks the serialized length that precedes the bytes in the MCAP file and, for
        JPEG, its start and end markers: a damaged file or frames table is a :class:`DatasetError`.
        """
        files, file_idx, offsets, lengths, jpeg, rels = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(offsets):
            raise UsageError(f"episode {episode!r} camera {camera!r} has {len(offsets)} frames; no frame {frame_index}")
        k = file_idx[frame_index]
        path = files[k]
        fd = self._fd(path, episode, rels[k])
        length = int(lengths[frame_index])
        offset = int(offsets[frame_index])
        prefix = os.pread(fd, 4, offset - 4) if offset >= 4 else b""
        data = os.pread(fd, length, offset)
        if len(data) != length or len(prefix) != 4 or _LENGTH.unpack(prefix)[0] != length:
            raise self._damaged(
                episode,
                Path(path),
                f"frame {frame_index} of {camera} ({length} bytes at byte {offset}) does not match the MCAP message "
                "there: the file or frames.parquet is damaged",
            )
        if jpeg[frame_index] and (data[:2] != b"\xff\xd8" or data[-2:] != b"\xff\xd9"):
            raise self._damaged(
                episode, Path(path), f"frame {frame_index} of {camera} at byte {offset} is not a complete JPEG"
            )
        if not decode:
            return data
        return decode_image(data, where=f"{episode}/{camera}/{frame_index}")

    def close(self) -> None:
        for f in self._handles.values():
            f.close()
        self._handles.clear()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_handles"] = {}
        return state

    def __enter__(self):
        return self

    def __exit__(self, *exc):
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
        if episode is not None:
            self._entry(episode)
        check_table(table, name, where=episode or str(self.root))
        path = table_path(self.root, name, episode)
        write_output_table(path, name, table)
        return path

    @contextmanager
    def manifest_transaction(self) -> Iterator[Manifest]:
        """Update the manifest (e.g. ``m.derived["pedestrians"] = DerivedEntry(...)``) under the dataset lock."""
        with manifest_transaction(self.root) as m:
            yield m
        self.manifest = m

    def __repr__(self) -> str:
        c = self.manifest.counts
        frames = ", ".join(f"{k}={v}" for k, v in c.frames.items()) or "none"
        return (
            f"Dataset(root={str(self.root)!r}, format=v{self.format_version}, episodes={len(self.episode_ids)}, "
            f"hours={c.hours:.3f}, km={c.km:.3f}, frames: {frames})"
        )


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
