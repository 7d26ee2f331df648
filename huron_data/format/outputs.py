"""The inventory of what processors add to a dataset after conversion: ``outputs.json``.

Convert lists every file of an episode in ``episode.json`` → ``files``. Tables that
processors write later through :meth:`huron_data.Dataset.write_table` (``pedestrians``,
``detections`` and ``graph_*`` in an episode directory, ``chain_*`` under ``derived/``)
are listed in an ``outputs.json`` in the same directory, with their size, xxh3-128
checksum and row count, so ``validate`` and the readers check them as they check
the converted files::

    {"format": "huron-dataset", "format_version": 2,
     "files": {"pedestrians.parquet": {"table": "pedestrians", "size": 5120, "xxh3_128": "...", "rows": 42,
                                       "written_ns": ...}},
     "pending": {}}

A table is replaced in three atomic steps, under an exclusive ``flock`` of its
directory: the new file's entry is recorded under ``pending``, the file is renamed
into place, and the entry moves to ``files``. At every instant the file on disk
matches ``files`` or ``pending``, so a writer killed at any point leaves a dataset
that still validates (with the old table or the new one).

A stage writes several tables for one result (``pedestrians`` and ``detections`` of an
episode; the three chain tables). Written inside :func:`stage_run`, each entry records
the stage and its run (``"stage": "pedestrians", "run": "<token>"``); the stage lists the
result in the manifest's ``derived.<stage>`` with the same run only once every table is
written. A table whose run the manifest does not list is part of an unfinished result:
:class:`huron_data.Dataset` refuses it and ``validate`` names the command that redoes it,
so no reader ever gets one new table beside an old one.
"""

from __future__ import annotations

import contextlib
import contextvars
import fcntl
import json
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DatasetError
from huron_data.format.images import file_hasher
from huron_data.format.io import commit_rename, disk_full_as_error, fsync_dir, is_durable, write_json_atomic
from huron_data.format.meta import CHECKSUM_NAME
from huron_data.format.versions import DATASET

OUTPUTS = "outputs.json"
COMMAND_OF_STAGE = {"chains": "chain"}  # a ``derived`` key that is not its command's name


@dataclass(frozen=True)
class OutputEntry:
    """One table a processor wrote: which declared table, its size, checksum, rows, and when; ``stage`` and
    ``run`` when a stage wrote it as part of one result (:func:`stage_run`)."""

    table: str
    size: int
    xxh3_128: str
    rows: int
    written_ns: int = 0
    stage: str = ""
    run: str = ""

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "table": self.table,
            "size": self.size,
            CHECKSUM_NAME: self.xxh3_128,
            "rows": self.rows,
            "written_ns": self.written_ns,
        }
        if self.run:
            out.update(stage=self.stage, run=self.run)
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> OutputEntry:
        return cls(
            str(d["table"]),
            int(d["size"]),
            str(d[CHECKSUM_NAME]),
            int(d["rows"]),
            int(d.get("written_ns", 0)),
            str(d.get("stage", "")),
            str(d.get("run", "")),
        )


_RUN: contextvars.ContextVar[tuple[str, str] | None] = contextvars.ContextVar("huron_stage_run", default=None)


@contextlib.contextmanager
def stage_run(stage: str, run: str) -> Iterator[None]:
    """Within the block, the tables written are listed as part of run ``run`` of ``stage``."""
    token = _RUN.set((stage, run))
    try:
        yield
    finally:
        _RUN.reset(token)


def unfinished_result(entry: OutputEntry, derived: Mapping[str, Any], episode: str | None) -> str | None:
    """Why the table of ``entry`` is part of an unfinished result (None when it is not): the manifest's
    ``derived`` (stage name -> DerivedEntry) must list ``episode`` (or, for a dataset-level table, the stage)
    with the entry's run."""
    if not entry.run:
        return None
    d = derived.get(entry.stage)
    if d is None:
        command = COMMAND_OF_STAGE.get(entry.stage, entry.stage)
        return f"`huron-data {command}` wrote it in a run that did not finish (the manifest lists no result)"
    listed = d.run_of(episode)
    command = COMMAND_OF_STAGE.get(entry.stage, entry.stage)
    if listed == entry.run:
        return None
    if listed is None:
        return f"`huron-data {command}` wrote it in a run that did not finish with this episode"
    return f"`huron-data {command}` wrote it in another run than the result the manifest lists"


@dataclass
class OutputInventory:
    """``outputs.json`` of one directory (an episode's, or ``derived/``); empty when the file does not exist."""

    files: dict[str, OutputEntry] = field(default_factory=dict)
    pending: dict[str, OutputEntry] = field(default_factory=dict)

    def entries(self, rel: str) -> list[OutputEntry]:
        """The entries a file ``rel`` may match: the committed one, and one being written."""
        return [e for e in (self.files.get(rel), self.pending.get(rel)) if e is not None]

    def to_json(self) -> dict[str, Any]:
        return {
            **DATASET.stamp(),
            "files": {k: v.to_json() for k, v in sorted(self.files.items())},
            "pending": {k: v.to_json() for k, v in sorted(self.pending.items())},
        }

    @classmethod
    def load(cls, directory: Path | str) -> OutputInventory:
        """Read ``directory/outputs.json``; a malformed file is a :class:`DatasetError` naming it."""
        path = Path(directory) / OUTPUTS
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return cls()
        except OSError as err:
            raise DatasetError(f"{path} could not be read ({err.strerror}); run `huron-data validate`") from err
        try:
            doc = json.loads(raw)
            DATASET.check(doc, path)
            return cls(
                {str(k): OutputEntry.from_json(v) for k, v in doc["files"].items()},
                {str(k): OutputEntry.from_json(v) for k, v in doc.get("pending", {}).items()},
            )
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise DatasetError(
                f"{path} is damaged ({type(err).__name__}: {err}); re-run the processors whose tables it lists "
                "with --force"
            ) from err

    def write(self, directory: Path | str) -> None:
        write_json_atomic(Path(directory) / OUTPUTS, self.to_json())


@contextlib.contextmanager
def directory_lock(directory: Path) -> Iterator[None]:
    """An exclusive ``flock`` of a directory: one writer of its ``outputs.json`` at a time."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def parquet_bytes(table: pa.Table) -> pa.Buffer:
    """A declared table as the Parquet bytes processors store: zstd, with page checksums (CRC32)."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd", write_page_checksum=True)
    return sink.getvalue()


def write_output_table(path: Path, name: str, table: pa.Table) -> OutputEntry:
    """Write ``table`` (declared table ``name``) to ``path`` and list it in that directory's ``outputs.json``."""
    data = parquet_bytes(table)
    h = file_hasher()
    h.update(memoryview(data))
    run = _RUN.get()
    entry = OutputEntry(name, data.size, h.hexdigest(), table.num_rows, time.time_ns(), *(run or ("", "")))
    directory = path.parent
    directory.mkdir(parents=True, exist_ok=True)
    with directory_lock(directory):
        inventory = OutputInventory.load(directory)
        inventory.pending[path.name] = entry
        inventory.write(directory)
        _replace_file(path, data)
        inventory.files[path.name] = entry
        del inventory.pending[path.name]
        inventory.write(directory)
    return entry


def _replace_file(path: Path, data: pa.Buffer) -> None:
    """Bytes to a temp file beside ``path`` (fsynced when durable), renamed over it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{time.time_ns()}.tmp")
    try:
        with disk_full_as_error(path, data.size, what=f"table {path.name}"), open(tmp, "xb") as f:
            f.write(memoryview(data))
            f.flush()
            if is_durable():
                os.fsync(f.fileno())
        commit_rename(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


__all__ = [
    "OUTPUTS",
    "OutputEntry",
    "OutputInventory",
    "directory_lock",
    "parquet_bytes",
    "stage_run",
    "unfinished_result",
    "write_output_table",
]
