"""The commit protocol of a dataset: the writer lock, healing after a killed run, and the manifest's
read-modify-write.

``manifest.json`` is the authority: an episode is part of the dataset once the
manifest lists it as complete, a processor's output once ``derived.<name>`` lists
it. Every writing stage holds :func:`writer_lock` for its whole run, so there is
one writer at a time (readers never lock); the manifest itself is replaced
atomically under a short lock (:func:`dataset_lock`, ``.lock``) by the writer's
driver process. ``episodes.parquet`` is derived from the manifest
(:func:`episodes_table`) and rewritten with it. Whatever a killed writer left,
:func:`heal_dataset` (run by the next writer, under the lock) completes or
removes: see "Commits, the writer lock and healing" in ``docs/FORMAT.md``.
"""

from __future__ import annotations

import contextlib
import copy
import fcntl
import json
import math
import os
import re
import socket
import time
import uuid
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DatasetBusyError, DatasetError
from huron_data.format.io import (
    commit_rename,
    disk_full_as_error,
    remove_leftover_temps,
    remove_tree,
    write_bytes_atomic,
)
from huron_data.format.layout import DERIVED_DIR, EPISODE_META, EPISODES_DIR, EPISODES_TABLE, MANIFEST, STAGING_DIR
from huron_data.format.meta import EpisodeMeta, Manifest

LOCK_FILE = ".lock"
WRITER_LOCK_FILE = ".writer.lock"
# a staged name ``<id>.aside.<ns>``: an episode directory moved out of the way by a non-atomic replace
ASIDE = "aside"


@contextlib.contextmanager
def dataset_lock(root: Path | str) -> Iterator[None]:
    """An exclusive advisory lock on the dataset (``.lock``), held while the manifest is updated."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    with open(root / LOCK_FILE, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


@contextlib.contextmanager
def dataset_read_lock(root: Path | str) -> Iterator[None]:
    """A shared lock on the dataset's ``.lock`` (when there is one; nothing is created): writers hold it
    exclusively while they replace the manifest and ``episodes.parquet`` together, so a reader holding it
    reads both from one commit."""
    try:
        fd = os.open(Path(root) / LOCK_FILE, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def manifest_transaction(root: Path | str) -> Iterator[Manifest]:
    """Read-modify-write of the manifest under the lock; the new manifest is written on success only."""
    with dataset_lock(root):
        manifest = Manifest.load(root)
        yield manifest
        manifest.write(root)


# --------------------------------------------------------------------------- the writer lock


@dataclass(frozen=True)
class WriterRecord:
    """Who holds a writer lock: written into ``.writer.lock`` while held, cleared on release.

    A record still there when the next writer takes the lock was left by a writer that died.
    """

    pid: int
    host: str
    stage: str
    started_ns: int
    token: str

    def describe(self) -> str:
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.started_ns / 1e9))
        return f"{self.stage} (pid {self.pid} on host {self.host}, since {since})"

    @classmethod
    def read(cls, path: Path) -> WriterRecord | None:
        try:
            text = path.read_text()
        except OSError:
            return None
        if not text.strip():
            return None
        try:
            d = json.loads(text)
            return cls(int(d["pid"]), str(d["host"]), str(d["stage"]), int(d["started_ns"]), str(d["token"]))
        except (ValueError, KeyError, TypeError):
            return None


_HELD: dict[str, WriterRecord] = {}  # the writer locks this process holds, by real path


@contextlib.contextmanager
def writer_lock(root: Path | str, stage: str, *, heal: bool = True) -> Iterator[WriterRecord]:
    """Hold the writer lock of the dataset (or export directory) ``root`` for a whole run of ``stage``.

    Exclusive between processes and hosts sharing the file system (``flock`` on ``.writer.lock``,
    released by the kernel when the holder dies); re-entrant within a process. A second writer
    gets :class:`DatasetBusyError` at once, naming the holder's stage, pid and host. With ``heal``
    (the default) a dataset at ``root`` is first brought back to its last committed state
    (:func:`heal_dataset`): only a writer that holds the lock may remove what another left.
    """
    root = Path(root)
    key = os.path.realpath(root)
    held = _HELD.get(key)
    if held is not None:
        yield held
        return
    path = root / WRITER_LOCK_FILE
    try:
        with disk_full_as_error(path, 4096, what="the writer lock"):
            root.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError as err:
        raise DatasetError(
            f"cannot write into {root} ({err.strerror or err}); choose a directory you can write"
        ) from err
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetBusyError(_busy_message(root, path)) from None
        interrupted = WriterRecord.read(path)
        record = WriterRecord(os.getpid(), socket.gethostname(), stage, time.time_ns(), uuid.uuid4().hex)
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(asdict(record)) + "\n").encode(), 0)
        _HELD[key] = record
        try:
            if heal:
                heal_dataset(root, interrupted=interrupted is not None)
            yield record
        finally:
            del _HELD[key]
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)


def _busy_message(root: Path, path: Path) -> str:
    holder = None
    for _ in range(20):  # the holder writes its record right after taking the lock
        holder = WriterRecord.read(path)
        if holder is not None:
            break
        time.sleep(0.01)
    who = holder.describe() if holder is not None else "another process (its record is not readable)"
    return f"{root} is being written by {who}; wait until it finishes (or stop it), then re-run"


def active_writer(root: Path | str) -> WriterRecord | None:
    """The writer that holds ``root``'s writer lock now, as far as a reader can tell without taking it: the
    record a writer leaves while it runs, when its process is alive (a writer on another host counts as
    alive). None when no writer runs."""
    record = WriterRecord.read(Path(root) / WRITER_LOCK_FILE)
    if record is None:
        return None
    if record.host == socket.gethostname():
        try:
            os.kill(record.pid, 0)
        except ProcessLookupError:
            return None  # it died: the next writer heals what it left
        except PermissionError:
            pass  # alive, another user's
    return record


def check_writer(root: Path | str, token: str) -> None:
    """Raise :class:`DatasetBusyError` unless the writer with ``token`` still holds ``root``'s writer lock.

    Worker processes of a writer call it before they write, so a worker left running by a killed
    writer never writes into a dataset that a newer writer holds.
    """
    path = Path(root) / WRITER_LOCK_FILE
    holder = WriterRecord.read(path)
    if holder is None or holder.token != token:
        now = f"now held by {holder.describe()}" if holder is not None else "no longer held"
        raise DatasetBusyError(f"{root}: the writer this work belongs to is gone ({now}); nothing was written")
    if active_writer(root) is None:  # its record is there, but its process died (killed: no one cleared it)
        raise DatasetBusyError(
            f"{root}: the writer this work belongs to ({holder.describe()}) died; nothing was written"
        )


# --------------------------------------------------------------------------- healing


def staged_name(episode_id: str, kind: str) -> str:
    """A directory name under ``.staging/``: ``<id>.<kind>.<ns>``, ``kind`` a pid (work in progress) or ``aside``."""
    return f"{episode_id}.{kind}.{time.time_ns()}"


def heal_dataset(root: Path | str, *, interrupted: bool = False) -> list[str]:
    """Bring the dataset at ``root`` back to its last committed state; returns what was done (one line each).

    Call it only while holding :func:`writer_lock` (which does). Temporary files of killed
    atomic writes and staging directories are removed; an episode directory a killed
    non-atomic replace left aside is put back; an episode directory committed by a run that
    was killed before it wrote the manifest is taken into the manifest when it is complete
    (its ``episode.json`` and every file of its inventory are there), else removed (an
    empty one too); results ``derived`` lists for episodes that are not complete are dropped,
    ``counts`` recomputed when they are not the episodes' sums, and ``episodes.parquet``
    rewritten when it is not, byte for byte, the file the manifest gives. With
    ``interrupted`` (the previous writer died, or left staging behind) every listed episode's
    ``episode.json`` is compared with the manifest too, and their temporary files removed.

    Something in ``episodes/`` that huron-data did not write (:func:`foreign_entry`: a file,
    a directory without ``episode.json`` that is not empty, one whose ``episode.json`` is
    another episode's) is never removed: the dataset is refused with one
    :class:`DatasetError` line naming it, before anything is changed.
    """
    root = Path(root)
    done = [f"removed {name}" for name in remove_leftover_temps(root)]
    staging = root / STAGING_DIR
    staged = sorted(os.listdir(staging)) if staging.is_dir() else []
    if not (root / MANIFEST).is_file():
        remove_tree(staging)
        return done
    full = interrupted or bool(staged)
    episodes_dir = root / EPISODES_DIR
    with dataset_lock(root):
        manifest = Manifest.load(root)
        foreign = foreign_entries(root, manifest)
        if foreign:
            raise DatasetError(foreign_message(root, foreign))
        changed = False
        for name in staged:
            eid, kind, _ = (name.rsplit(".", 2) + ["", ""])[:3]
            # an episode a killed replace moved aside (huron-data 0.2 named it <id>.old.<ns>)
            if kind in (ASIDE, "old") and eid in manifest.complete and not (episodes_dir / eid).exists():
                commit_rename(staging / name, episodes_dir / eid)
                done.append(f"put episode {eid} back from {STAGING_DIR}/{name}")
        remove_tree(staging)
        present = sorted(os.listdir(episodes_dir)) if episodes_dir.is_dir() else []
        for eid in present:
            if eid.startswith("."):
                continue  # never an episode (huron-data writes none there); not ours to remove
            listed = manifest.episodes.get(eid)
            if isinstance(listed, EpisodeMeta) and not full:
                continue
            edir = episodes_dir / eid
            if not isinstance(listed, EpisodeMeta) and foreign_entry(edir) is not None:
                continue  # refused above; never removed, whatever put it there meanwhile
            if full:
                done += [f"removed {EPISODES_DIR}/{eid}/{n}" for n in remove_leftover_temps(edir)]
            meta = committed_episode(edir, eid)
            if isinstance(listed, EpisodeMeta) and (meta is None or meta.task_key == listed.task_key):
                continue
            if meta is None:
                empty = not any(edir.iterdir())
                remove_tree(edir)
                done.append(f"removed {EPISODES_DIR}/{eid} ({'empty' if empty else 'never committed'})")
                continue
            take_in(manifest, meta)
            changed = True
            done.append(f"took in episode {eid}, committed by a run killed before it updated {MANIFEST}")
        if full:
            done += [f"removed {DERIVED_DIR}/{n}" for n in remove_leftover_temps(root / DERIVED_DIR)]
        for stage, entry in manifest.derived.items():
            stale = sorted(eid for eid in entry.episodes if eid not in manifest.complete)
            for eid in stale:
                del entry.episodes[eid]
            if stale:
                changed = True
                done.append(f"dropped derived.{stage} results of {', '.join(stale)}: not complete episodes")
        if counts_differences(manifest):
            changed = True
            done.append(f"recomputed counts in {MANIFEST} from its episodes")
        if changed:
            manifest.summarize()
            manifest.write(root)
        if sync_episodes_table(root, manifest):
            done.append(f"rewrote {EPISODES_TABLE} from {MANIFEST}")
    return done


# a staging directory's name, ``<id>.<pid>.<ns>`` or ``<id>.aside.<ns>`` (huron-data 0.2: ``<id>.old.<ns>``)
_STAGED_NAME = re.compile(r".+\.(?:\d+|aside|old)\.\d+")


def foreign_entry(path: Path) -> str | None:
    """Why ``path``, an entry of ``episodes/`` that the manifest does not list as complete, was not written by
    huron-data (None when it may have been: healing completes or removes it).

    huron-data only ever puts a finished episode directory there, by one rename, under the id its
    ``episode.json`` names (or a staging name). So an entry is foreign when it is a file or a symbolic
    link, a directory that holds things but no ``episode.json``, or one whose ``episode.json`` names
    another episode (copied or renamed by hand). An empty directory holds nothing to lose.
    """
    if path.is_symlink():
        return "a symbolic link"
    if not path.is_dir():
        return "a file, not an episode directory" if path.exists() else None
    meta = path / EPISODE_META
    if meta.is_file():
        try:
            doc = json.loads(meta.read_text())
        except (OSError, ValueError):
            return None  # its own, damaged: an episode that never finished
        named = doc.get("episode_id") if isinstance(doc, dict) else None
        if isinstance(named, str) and named != path.name:
            return f"its {EPISODE_META} names episode {named}: copied or renamed by hand"
        return None
    if _STAGED_NAME.fullmatch(path.name):
        return None
    try:
        with os.scandir(path) as it:
            holds = any(True for _ in it)
    except OSError:
        holds = True
    return f"no {EPISODE_META}" if holds else None


def foreign_entries(root: Path | str, manifest: Manifest) -> dict[str, str]:
    """The entries of ``root/episodes/`` that huron-data did not write, with why (:func:`foreign_entry`);
    hidden names are left out (no episode has one)."""
    episodes_dir = Path(root) / EPISODES_DIR
    try:
        names = sorted(os.listdir(episodes_dir))
    except OSError:
        return {}
    out: dict[str, str] = {}
    for name in names:
        if name.startswith(".") or isinstance(manifest.episodes.get(name), EpisodeMeta):
            continue
        why = foreign_entry(episodes_dir / name)
        if why is not None:
            out[name] = why
    return out


def foreign_message(root: Path | str, foreign: dict[str, str]) -> str:
    """One line: what in ``episodes/`` huron-data did not write, and that it will not write until it is gone."""
    episodes_dir = Path(root) / EPISODES_DIR
    shown = "; ".join(f"{EPISODES_DIR}/{name} ({why})" for name, why in list(foreign.items())[:3])
    more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
    return (
        f"{root} holds what huron-data did not write: {shown}{more}; huron-data never deletes that and writes "
        f"nothing into the dataset while it is there: move it out of {episodes_dir}, then re-run"
    )


def counts_differences(manifest: Manifest) -> dict[str, tuple[Any, Any]]:
    """The fields of the manifest's ``counts`` that are not what its complete episodes give, each with
    (what the manifest says, what the episodes give): ``{"counts.hours": (5.0, 0.0016)}``."""
    fresh = copy.copy(manifest)
    fresh.summarize()
    want, have = fresh.counts.to_json(), manifest.counts.to_json()
    out: dict[str, tuple[Any, Any]] = {}
    for key, a in want.items():
        b = have.get(key)
        same = (
            math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)  # sums of floats: the last digit may differ
            if isinstance(a, float) and isinstance(b, (int, float))
            else a == b
        )
        if not same:
            out[f"counts.{key}"] = (b, a)
    return out


def committed_episode(edir: Path, episode_id: str) -> EpisodeMeta | None:
    """The metadata of the complete episode directory ``edir``, or None when it is not one.

    Complete: its ``episode.json`` reads, names ``episode_id``, and every file of its inventory is
    there with its size (an episode directory only ever appears by the rename of a finished one).
    """
    if not (edir / EPISODE_META).is_file():
        return None
    try:
        meta = EpisodeMeta.load(edir / EPISODE_META)
    except DatasetError:
        return None
    if meta.episode_id != episode_id:
        return None
    for rel, entry in meta.files.items():
        try:
            if (edir / rel).stat().st_size != entry.size:
                return None
        except OSError:
            return None
    return meta


def take_in(manifest: Manifest, meta: EpisodeMeta) -> None:
    """List ``meta`` as the complete episode of its id; results processors derived from an earlier
    conversion of it no longer hold, so they are dropped from ``derived`` (a rerun recomputes them)."""
    previous = manifest.episodes.get(meta.episode_id)
    if isinstance(previous, EpisodeMeta) and previous.task_key != meta.task_key:
        for entry in manifest.derived.values():
            entry.episodes.pop(meta.episode_id, None)
    manifest.episodes[meta.episode_id] = meta


# --------------------------------------------------------------------------- episodes.parquet


def episodes_table(manifest: Manifest) -> pa.Table:
    """``episodes.parquet`` as the manifest says it: one row per complete episode (``schemas/tables/episodes.yaml``).

    The ``n_<table>`` columns are the declared ones, each the episode's rows of ``<table>``;
    ``n_frames`` maps each camera to its frames.
    """
    from huron_data.format.schema import check_table, table_spec

    spec = table_spec("episodes")
    counts = [name for name in spec.names if name.startswith("n_") and name != "n_frames"]
    rows: list[dict[str, Any]] = []
    for meta in manifest.iter_complete():
        labels = meta.labels
        row: dict[str, Any] = {
            "episode_id": meta.episode_id,
            "sources": [s.name for s in meta.sources],
            "start_ns": meta.start_ns,
            "end_ns": meta.end_ns,
            "duration_s": meta.duration_s,
            "distance_m": meta.distance_m,
            "n_frames": dict(meta.counts.frames),
            "environment": labels.get("environment"),
            "subset": labels.get("subset"),
            "labels_json": json.dumps(labels, sort_keys=True),
        }
        row.update({column: meta.counts.rows(column[2:]) for column in counts})
        rows.append(row)
    schema = spec.arrow_schema()
    table = pa.Table.from_pylist(rows, schema=schema) if rows else schema.empty_table()
    check_table(table, "episodes")
    return table


def episodes_table_bytes(table: pa.Table) -> bytes:
    """``episodes.parquet`` as :func:`sync_episodes_table` writes ``table`` (the same settings, so the same bytes:
    Parquet output is deterministic for one pyarrow version)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return bytes(sink.getvalue().to_pybytes())


def sync_episodes_table(root: Path | str, manifest: Manifest) -> bool:
    """Rewrite ``episodes.parquet`` when it is missing or not, byte for byte, the file the manifest gives (a byte
    changed outside its data pages can leave its values as they were); returns whether it did."""
    path = Path(root) / EPISODES_TABLE
    want = episodes_table_bytes(episodes_table(manifest))
    try:
        if path.read_bytes() == want:
            return False
    except OSError:
        pass
    write_bytes_atomic(path, want)  # the bytes validate compares the file with
    return True


__all__ = [
    "ASIDE",
    "LOCK_FILE",
    "WRITER_LOCK_FILE",
    "Manifest",
    "WriterRecord",
    "check_writer",
    "committed_episode",
    "counts_differences",
    "dataset_lock",
    "episodes_table",
    "episodes_table_bytes",
    "foreign_entries",
    "foreign_entry",
    "foreign_message",
    "heal_dataset",
    "manifest_transaction",
    "staged_name",
    "sync_episodes_table",
    "active_writer",
    "dataset_read_lock",
    "take_in",
    "writer_lock",
]
