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
import fcntl
import json
import os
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
    write_parquet_atomic,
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
    (its ``episode.json`` and every file of its inventory are there), else removed; and
    ``episodes.parquet`` is rewritten when it does not match the manifest. With
    ``interrupted`` (the previous writer died, or left staging behind) every listed episode's
    ``episode.json`` is compared with the manifest too, and their temporary files removed.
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
            listed = manifest.episodes.get(eid)
            if isinstance(listed, EpisodeMeta) and not full:
                continue
            edir = episodes_dir / eid
            if full:
                done += [f"removed {EPISODES_DIR}/{eid}/{n}" for n in remove_leftover_temps(edir)]
            meta = committed_episode(edir, eid)
            if isinstance(listed, EpisodeMeta) and (meta is None or meta.task_key == listed.task_key):
                continue
            if meta is None:
                remove_tree(edir)
                done.append(f"removed {EPISODES_DIR}/{eid} (never committed)")
                continue
            take_in(manifest, meta)
            changed = True
            done.append(f"took in episode {eid}, committed by a run killed before it updated {MANIFEST}")
        if full:
            done += [f"removed {DERIVED_DIR}/{n}" for n in remove_leftover_temps(root / DERIVED_DIR)]
        if changed:
            manifest.summarize()
            manifest.write(root)
        if sync_episodes_table(root, manifest):
            done.append(f"rewrote {EPISODES_TABLE} from {MANIFEST}")
    return done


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


def sync_episodes_table(root: Path | str, manifest: Manifest) -> bool:
    """Rewrite ``episodes.parquet`` when it is missing or differs from the manifest; returns whether it did."""
    path = Path(root) / EPISODES_TABLE
    want = episodes_table(manifest)
    try:
        if pq.read_table(path).to_pylist() == want.to_pylist():
            return False
    except (OSError, ValueError, pa.ArrowException):
        pass
    write_parquet_atomic(path, want)
    return True


__all__ = [
    "ASIDE",
    "LOCK_FILE",
    "WRITER_LOCK_FILE",
    "Manifest",
    "WriterRecord",
    "check_writer",
    "committed_episode",
    "dataset_lock",
    "episodes_table",
    "heal_dataset",
    "manifest_transaction",
    "staged_name",
    "sync_episodes_table",
    "take_in",
    "writer_lock",
]
