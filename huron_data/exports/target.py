"""The export stage: one shape for every export format, beside :func:`~huron_data.stage.run_episode_stage`.

An export writes its own directory ``OUT`` and only reads the dataset. A format is an :class:`ExportTarget`
and supplies only what is its own:

- ``plan(ds, options, report)``: check the inputs, choose the episodes, compute everything the writing needs
  (every usage error comes here, before the output is touched); one :class:`EpisodeWork` per episode, with the
  key of what the episode's files are made from (``source_key``) and the pieces that write them;
- ``write(out, *piece.args)``: a module-level function that writes one piece (an episode, or a GNM segment) into
  ``OUT/.staging`` and renames it into place; run through :func:`~huron_data.runner.run_tasks`, so
  ``--workers`` and ``--executor ray`` work;
- ``finish(Finish)``: the files made from every exported episode (GNM's splits and ``data_config.yaml``,
  LeRobot's ``meta/`` with the global indices, Foxglove's ``layout.json``) and the format's keys of the marker.

:func:`run_export` does the rest, the same way for every format:

- **one output check** (:func:`check_export_output`): ``OUT`` new, empty, or an earlier export of the same format
  (replaced, or resumed episode by episode); a file, another format's export, any other non-empty directory and a
  directory inside the dataset are one :class:`~huron_data.errors.UsageError` naming the path and what to do;
- **the writer lock** of ``OUT`` for the whole run (a second export into it is refused at once), and under it the
  removal of what a killed export left (temporary files of atomic writes, ``OUT/.staging``); workers commit only
  while their export holds the lock (:func:`run_piece`);
- **the marker** (:class:`ExportMarker`, ``huron_export.json``): ``incomplete`` first, each episode listed once its
  files are in place and durable, ``complete`` last, after ``finish``; nothing half-written is listed;
- **skip if unchanged**: an episode whose source key and options key equal its marker entry (written by this
  huron-data version), and whose files are there (``present``), is not rewritten: a ``skipped`` result, reason
  :data:`UNCHANGED`;
- **one failure rule**: a failed episode is a ``failed`` :class:`~huron_data.stage.EpisodeResult`, the others go
  on, the export is finished with what was exported and the marker stays ``incomplete`` (the command line then
  exits non-zero naming the first failure, :meth:`~huron_data.stage.StageReport.raise_for_failures`); a
  :class:`~huron_data.errors.DiskFullError` stops the export at once, keeping what finished.

A format is then one module with its options, its report, its :class:`ExportTarget` and a
``run_export_<format>`` that calls :func:`run_export`, and one line in :data:`~huron_data.exports.registry.FORMATS`
(docs/ARCHITECTURE.md, "Adding an export format").
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, Protocol, TypeVar

from huron_data import __version__
from huron_data.errors import DiskFullError, ProcessingError, UsageError
from huron_data.format.io import (
    commit_guard,
    disk_full_as_error,
    is_durable,
    is_leftover_temp,
    remove_leftover_temps,
    remove_tree,
    write_json_atomic,
)
from huron_data.format.layout import MANIFEST, STAGING_DIR
from huron_data.format.manifest import LOCK_FILE, WRITER_LOCK_FILE, check_writer, writer_lock
from huron_data.format.paths import check_output_dir
from huron_data.format.versions import EXPORT
from huron_data.runner import Executor, Outcome, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, StageReport

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
    from huron_data.stage import DatasetLike

MARKER = "huron_export.json"
CACHE_DIR = ".cache"  # OUT/.cache/<episode>: per-episode pieces a format keeps between runs (LeRobot's)
UNCHANGED = "unchanged"  # the reason of an episode not rewritten: its source and options are those of its files
TOOL = "huron-data"
OURS = (LOCK_FILE, WRITER_LOCK_FILE, STAGING_DIR, CACHE_DIR)  # what an export holds besides its visible files

MarkerStatus = Literal["incomplete", "complete"]


# --------------------------------------------------------------------------- the marker


@dataclass(frozen=True)
class EpisodeEntry:
    """One exported episode in the marker: the keys a rerun compares, what its writer returned (``value``: its
    file, bytes, segments, counts, ...), the warnings its writing gave and how long it took."""

    source_key: str
    options_key: str
    value: Mapping[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()

    _KEYS: ClassVar[tuple[str, ...]] = ("options_key", "source_key", "seconds", "warnings")

    def to_json(self) -> dict[str, Any]:
        out = {**self.value, "options_key": self.options_key, "source_key": self.source_key, "seconds": self.seconds}
        if self.warnings:
            out["warnings"] = list(self.warnings)
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> EpisodeEntry:
        warnings = d.get("warnings")
        return cls(
            source_key=str(d.get("source_key", "")),
            options_key=str(d.get("options_key", "")),
            value={k: v for k, v in d.items() if k not in cls._KEYS},
            seconds=float(d.get("seconds") or 0.0),
            warnings=tuple(str(w) for w in warnings) if isinstance(warnings, list) else (),
        )


@dataclass(frozen=True)
class ExportMarker:
    """``huron_export.json``: what an export directory holds, made by which tool from which dataset and options.

    ``episodes`` lists every episode whose files are in place (an :class:`EpisodeEntry` each); ``status`` is
    ``complete`` only when the run that wrote it exported every planned episode and finished; ``failed`` names the
    episodes that failed and why; ``extra`` holds the format's own keys (GNM: ``segments``, ``splits``,
    ``counts``, ``images``; LeRobot: ``counts``; Foxglove: ``layout``). The document is stamped
    ``{"format": "huron-export", "format_version": 1}``; markers written before this class (without ``episodes``
    for GNM and LeRobot, without ``options_key``) read as exports of their format with no episode to reuse.
    """

    export_format: str
    dataset: str
    source_episodes: tuple[str, ...] = ()
    options: Mapping[str, Any] = field(default_factory=dict)
    options_key: str = ""
    command: str = ""
    status: MarkerStatus = "incomplete"
    episodes: Mapping[str, EpisodeEntry] = field(default_factory=dict)
    failed: Mapping[str, str] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict)
    tool_version: str = __version__
    created_ns: int = 0
    finished_ns: int | None = None

    _KEYS: ClassVar[frozenset[str]] = frozenset(
        {
            "format",
            "format_version",
            "export_format",
            "status",
            "tool",
            "created_ns",
            "finished_ns",
            "source",
            "options",
            "options_key",
            "command",
            "episodes",
            "failed",
            "warnings",
        }
    )

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            **EXPORT.stamp(),
            "export_format": self.export_format,
            "status": self.status,
            "tool": {"name": TOOL, "version": self.tool_version},
            "created_ns": self.created_ns,
        }
        if self.finished_ns is not None:
            doc["finished_ns"] = self.finished_ns
        doc["source"] = {"dataset": self.dataset, "episodes": list(self.source_episodes)}
        doc["options"] = dict(self.options)
        doc["options_key"] = self.options_key
        if self.command:
            doc["command"] = self.command
        doc["episodes"] = {eid: entry.to_json() for eid, entry in self.episodes.items()}
        doc["failed"] = dict(self.failed)
        doc["warnings"] = list(self.warnings)
        for key, value in self.extra.items():
            doc.setdefault(key, value)
        return doc

    @classmethod
    def from_json(cls, doc: Any, where: Path | str) -> ExportMarker:
        """The marker in ``doc`` (a parsed ``huron_export.json``); a version this huron-data cannot read, or a
        document that is not a marker, is one :class:`~huron_data.errors.DatasetError` naming ``where``."""
        EXPORT.check(doc, where)
        source = _mapping(doc.get("source"))
        tool = _mapping(doc.get("tool"))
        finished = doc.get("finished_ns")
        return cls(
            export_format=str(doc.get("export_format", "")),
            dataset=str(source.get("dataset", "")),
            source_episodes=tuple(str(e) for e in source.get("episodes") or ()),
            options=_mapping(doc.get("options")),
            options_key=str(doc.get("options_key", "")),
            command=str(doc.get("command", "")),
            status="complete" if doc.get("status") == "complete" else "incomplete",
            episodes={
                str(eid): EpisodeEntry.from_json(entry)
                for eid, entry in _mapping(doc.get("episodes")).items()
                if isinstance(entry, Mapping)
            },
            failed={str(k): str(v) for k, v in _mapping(doc.get("failed")).items()},
            warnings=tuple(str(w) for w in doc.get("warnings") or ()),
            extra={k: v for k, v in doc.items() if k not in cls._KEYS},
            tool_version=str(tool.get("version", "")),
            created_ns=int(doc.get("created_ns") or 0),
            finished_ns=int(finished) if isinstance(finished, int) else None,
        )

    def write(self, out: Path) -> None:
        """Replace ``out/huron_export.json`` atomically (fsynced)."""
        write_json_atomic(out / MARKER, self.to_json())


def _mapping(value: Any) -> dict[str, Any]:
    return dict(value) if isinstance(value, Mapping) else {}


# --------------------------------------------------------------------------- the one output check


def check_export_output(out: Path | str, export_format: str, dataset: Path | str | None = None) -> ExportMarker | None:
    """The marker of an earlier ``export_format`` export at ``out``, or None when ``out`` is new or empty (what a
    killed export leaves besides its files, locks, staging and temporary files, counts as empty).

    Everything else is one :class:`~huron_data.errors.UsageError` naming ``out`` and what to do: ``out`` that
    cannot be made or written (:func:`~huron_data.format.paths.check_output_dir`: under a file, ``/proc``, not
    writable; a file in the way), ``out`` inside ``dataset``, another format's export, a directory that holds
    anything else, an unreadable marker. A marker of a newer format version is a
    :class:`~huron_data.errors.DatasetError` that says to upgrade. Nothing is written.
    """
    out = check_output_dir(out)
    if dataset is not None:
        root, where = Path(dataset).resolve(), out.resolve()
        if where == root or root in where.parents:
            raise UsageError(f"output {out} lies inside the dataset {dataset}; choose a directory outside it")
    if not out.is_dir():
        return None
    entries = sorted(p.name for p in out.iterdir() if p.name not in OURS and not is_leftover_temp(p.name))
    if not entries:
        return None
    path = out / MARKER
    if path.is_file():
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise UsageError(
                f"output {out}: {MARKER} is unreadable ({err}); remove {out} or choose another directory"
            ) from err
        if isinstance(doc, dict) and doc.get("format") == EXPORT.name:
            marker = ExportMarker.from_json(doc, path)
            if marker.export_format != export_format:
                raise UsageError(
                    f"output {out} holds a {marker.export_format!r} export, not {export_format}; "
                    "choose another directory"
                )
            return marker
    shown = ", ".join(entries[:5]) + (" ..." if len(entries) > 5 else "")
    raise UsageError(
        f"output {out} is not empty and not a huron-data export (no {MARKER}; holds {shown}); "
        "choose a new or empty directory"
    )


def remove_leftovers(out: Path) -> None:
    """What a killed export left in ``out``: temporary files of atomic writes and everything under ``.staging``.
    Call it only while holding ``out``'s writer lock (a live export's files look the same)."""
    remove_leftover_temps(out)
    remove_tree(out / STAGING_DIR)


# --------------------------------------------------------------------------- what a format supplies


class ExportOptions(Protocol):
    """What the export stage reads of every format's options (a frozen :class:`~huron_data.stage.StageOptions`)."""

    @property
    def out(self) -> Path: ...

    @property
    def workers(self) -> int: ...


@dataclass
class ExportReport(StageReport):
    """Base of the export reports: ``results`` per episode are ``done`` (written by this run), ``skipped`` (reason
    :data:`UNCHANGED`: its files were already there; any other reason: the plan left it out) or ``failed``."""

    out: Path = field(default_factory=Path)
    seconds: float = 0.0

    @property
    def unchanged(self) -> list[EpisodeResult]:
        """The episodes not rewritten: their files were made from the same source with the same options."""
        return [r for r in self.skipped if r.reason == UNCHANGED]

    @property
    def exported(self) -> list[EpisodeResult]:
        """The episodes the export holds after this run: written now or unchanged."""
        return [r for r in self.results if r.status == "done" or (r.status == "skipped" and r.reason == UNCHANGED)]

    @property
    def left_out(self) -> dict[str, str]:
        """Episode -> why the plan did not export it (no such camera, no pose, ...)."""
        return {r.episode_id: r.reason for r in self.skipped if r.reason != UNCHANGED}


OptionsT = TypeVar("OptionsT", bound=ExportOptions)
ReportT = TypeVar("ReportT", bound=ExportReport)
StateT = TypeVar("StateT")


@dataclass(frozen=True)
class Piece:
    """One task of an episode's writing: ``write(out, *args)``, counting ``weight`` on the progress bar."""

    args: tuple[Any, ...]
    weight: float = 1.0


@dataclass(frozen=True)
class EpisodeWork:
    """One planned episode: what its files are made from (``source_key``: a hash of its inputs as the plan read
    them), the pieces that write it (none: an episode exported without files), and ``value``, what the plan knows
    of it for the marker entry (GNM: its sampling counts)."""

    episode_id: str
    source_key: str
    pieces: tuple[Piece, ...] = ()
    value: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class ExportPlan(Generic[StateT]):
    """What a format's ``plan`` gives: the episodes in export order, the key of the options that decide an
    episode's files (``options_key``), the options and the equivalent command for the marker, and ``state``,
    whatever its ``finish`` needs (the format's own type)."""

    episodes: list[EpisodeWork]
    options_key: str
    options: dict[str, Any]
    state: StateT
    command: str = ""


@dataclass
class Finish(Generic[OptionsT, ReportT, StateT]):
    """What a format's ``finish`` gets: ``exported`` is every episode the export holds now (written by this run or
    unchanged), in plan order, with its marker entry."""

    ds: Dataset
    out: Path
    options: OptionsT
    plan: ExportPlan[StateT]
    report: ReportT
    exported: dict[str, EpisodeEntry]

    @property
    def state(self) -> StateT:
        return self.plan.state


def _always_present(out: Path, episode_id: str, entry: EpisodeEntry) -> bool:
    return True


def _one_piece(values: list[dict[str, Any]]) -> dict[str, Any]:
    return dict(values[0]) if values else {}


@dataclass(frozen=True)
class ExportTarget(Generic[OptionsT, ReportT, StateT]):
    """An export format as :func:`run_export` drives it.

    ``plan(ds, options, report)`` returns the :class:`ExportPlan` (and may add warnings, and ``skipped`` results
    for episodes it leaves out, to ``report``); ``write(out, *piece.args)`` is a module-level function that writes
    one piece and returns a JSON object (``warnings`` in it go to the report; with ``reports_progress`` it is also
    given ``progress=``); ``combine(values)`` makes the episode's marker value of its pieces' values (in piece
    order); ``present(out, episode_id, entry)`` says whether an episode's files are there as ``entry`` lists them;
    ``finish(Finish)`` writes the files made from all episodes, removes what the export no longer holds, sets the
    report's summary and returns the format's keys of the marker.

    ``durable``: ``write`` makes its files durable itself, and each episode is listed in the marker as soon as it
    is done. Else (GNM: no fsync per image) finished episodes are listed after one flush of the file system
    whenever what they wrote since the last (their values' ``bytes``) reaches ``flush_bytes``, and the rest in the
    final marker: ``finish`` makes them durable before it returns. So episodes of a few megabytes do not cost a
    flush each, and a killed run loses at most ``flush_bytes`` of written work.
    """

    name: str
    plan: Callable[[Dataset, OptionsT, ReportT], ExportPlan[StateT]]
    write: Callable[..., dict[str, Any]]
    finish: Callable[[Finish[OptionsT, ReportT, StateT]], dict[str, Any]]
    present: Callable[[Path, str, EpisodeEntry], bool] = _always_present
    combine: Callable[[list[dict[str, Any]]], dict[str, Any]] = _one_piece
    unit: str = "episode"
    unit_scale: bool = False
    reports_progress: bool = False
    durable: bool = True
    flush_bytes: int = 64 << 20

    @property
    def stage(self) -> str:
        """The stage name (``export_<name>``): the writer lock's holder, the report's stage."""
        return f"export_{self.name}"


# --------------------------------------------------------------------------- the stage


def run_export(
    target: ExportTarget[OptionsT, ReportT, StateT],
    dataset: DatasetLike,
    options: OptionsT,
    report: ReportT,
    *,
    executor: Executor | None = None,
    progress: bool = True,
) -> ReportT:
    """Export ``dataset`` (a path or a :class:`~huron_data.Dataset`) with ``target`` into ``options.out``; fills
    and returns ``report``. See the module docstring for what every format shares."""
    from huron_data.format.reader import Dataset

    started = time.perf_counter()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    root = Path(ds.root)
    out = Path(options.out)
    report.dataset, report.out = root, out
    check_export_output(out, target.name, root)  # before any work: a bad output is the first error
    if not ds.episode_ids:
        raise UsageError(f"dataset {root} has no complete episode; run `huron-data convert` first")
    plan = target.plan(ds, options, report)  # every usage error before the output is touched
    if not plan.episodes:
        raise ProcessingError(f"dataset {root}: no episode to export with these options")
    what = f"the {target.name} export"
    with writer_lock(out, target.stage, heal=False) as writer, disk_full_as_error(out, what=what):
        previous = check_export_output(out, target.name, root)  # again, now that no other export writes it
        remove_leftovers(out)
        run = _ExportRun(target, ds, out, options, plan, report, writer.token, previous)
        try:
            run.run(executor, progress)
        except DiskFullError:
            remove_tree(out / STAGING_DIR)  # nothing half-written stays; the episodes the marker lists are whole
            raise
    rank = {eid: i for i, eid in enumerate(ds.episode_ids)}
    report.results.sort(key=lambda r: rank.get(r.episode_id, len(rank)))
    report.seconds = time.perf_counter() - started
    return report


class _ExportRun(Generic[OptionsT, ReportT, StateT]):
    """The writing part of one export, under its writer lock: keep the unchanged episodes, write the others,
    list each in the marker as it is done, finish, mark complete."""

    def __init__(
        self,
        target: ExportTarget[OptionsT, ReportT, StateT],
        ds: Dataset,
        out: Path,
        options: OptionsT,
        plan: ExportPlan[StateT],
        report: ReportT,
        token: str,
        previous: ExportMarker | None,
    ) -> None:
        self.target, self.ds, self.out, self.options = target, ds, out, options
        self.plan, self.report, self.token, self.previous = plan, report, token, previous
        self.entries: dict[str, EpisodeEntry] = {}  # what the marker lists
        self.pending: dict[str, EpisodeEntry] = {}  # done, not yet durable (a target that is not durable)
        self.unflushed = 0
        self.failed: dict[str, str] = {}
        self.values: dict[str, list[dict[str, Any] | None]] = {}
        self.seconds: dict[str, float] = {}
        self.created_ns = time.time_ns()

    def run(self, executor: Executor | None, progress: bool) -> None:
        todo = self._keep_unchanged()
        self._write_marker()
        self._write(todo, executor, progress)
        self._finish()

    def _keep_unchanged(self) -> list[EpisodeWork]:
        previous = self.previous
        # what another huron-data version wrote is written again: its writers may have written other bytes
        before = previous.episodes if previous is not None and previous.tool_version == __version__ else {}
        todo = []
        for work in self.plan.episodes:
            entry = before.get(work.episode_id)
            if (
                entry is not None
                and entry.options_key == self.plan.options_key
                and entry.source_key == work.source_key
                and self.target.present(self.out, work.episode_id, entry)
            ):
                self.entries[work.episode_id] = entry
                result = EpisodeResult(work.episode_id, "skipped", UNCHANGED, value=dict(entry.value))
                self.report.results.append(result)
            else:
                todo.append(work)
        return todo

    def _write(self, todo: list[EpisodeWork], executor: Executor | None, progress: bool) -> None:
        tasks: list[Task] = []
        where: dict[str, tuple[EpisodeWork, int]] = {}
        for work in todo:
            eid = work.episode_id
            self.values[eid], self.seconds[eid] = [None] * len(work.pieces), 0.0
            if not work.pieces:
                self._done(work)
                continue
            for k, piece in enumerate(work.pieces):
                key = eid if len(work.pieces) == 1 else f"{eid}#{k}"
                where[key] = (work, k)
                args = (self.token, self.target.write, str(self.out), *piece.args)
                task = Task(key, run_piece, args, weight=piece.weight, reports_progress=self.target.reports_progress)
                tasks.append(task)
        if not tasks:
            return
        runs = run_tasks(
            tasks,
            executor or make_executor("local", self.options.workers),
            desc=f"export {self.target.name}",
            unit=self.target.unit,
            unit_scale=self.target.unit_scale,
            progress=progress,
            reads=[Path(self.ds.root) / MANIFEST],
            writes=[self.out],
        )
        with closing(runs):  # leaving the loop (a full disk) cancels what has not started
            for outcome in runs:
                self._outcome(outcome, *where[outcome.key])

    def _outcome(self, outcome: Outcome, work: EpisodeWork, k: int) -> None:
        if isinstance(outcome.error, DiskFullError):
            raise outcome.error  # one line; what finished is listed in the marker (incomplete) and kept
        eid = work.episode_id
        self.seconds[eid] += outcome.seconds
        if outcome.error is not None:
            if eid not in self.failed:
                self.failed[eid] = str(outcome.error)
                self.report.results.append(EpisodeResult(eid, "failed", str(outcome.error), outcome.seconds))
            return
        values = self.values[eid]
        values[k] = outcome.value
        if eid not in self.failed and all(v is not None for v in values):
            self._done(work)

    def _done(self, work: EpisodeWork) -> None:
        eid = work.episode_id
        value = {**work.value, **self.target.combine([v for v in self.values[eid] if v is not None])}
        warnings = tuple(value.pop("warnings", ()))
        seconds = self.seconds[eid]
        entry = EpisodeEntry(work.source_key, self.plan.options_key, value, seconds, warnings)
        self.report.results.append(EpisodeResult(eid, "done", seconds=seconds, value=value))
        if self.target.durable:
            self.entries[eid] = entry
            self._write_marker()  # a finished episode survives an interrupted run
            return
        self.pending[eid] = entry
        self.unflushed += int(value.get("bytes", 0))
        if self.unflushed >= self.target.flush_bytes:
            if is_durable():
                os.sync()  # their files were written without an fsync each: durable before the marker lists them
            self.entries.update(self.pending)
            self.pending, self.unflushed = {}, 0
            self._write_marker()

    def _exported(self) -> dict[str, EpisodeEntry]:
        return {w.episode_id: self.entries[w.episode_id] for w in self.plan.episodes if w.episode_id in self.entries}

    def _marker(self, **final: Any) -> ExportMarker:
        return ExportMarker(
            export_format=self.target.name,
            dataset=str(Path(self.ds.root).resolve()),
            source_episodes=tuple(w.episode_id for w in self.plan.episodes),
            options=self.plan.options,
            options_key=self.plan.options_key,
            command=self.plan.command,
            episodes=self._exported(),
            failed=dict(self.failed),
            created_ns=self.created_ns,
            **final,
        )

    def _write_marker(self) -> None:
        self._marker(warnings=tuple(self.report.warnings)).write(self.out)

    def _finish(self) -> None:
        self.entries.update(self.pending)  # listed by the final marker, once the finish made them durable
        self.pending = {}
        exported = self._exported()
        for entry in exported.values():  # in plan order, whichever finished first
            self.report.warnings.extend(entry.warnings)
        extra: dict[str, Any] = {}
        if exported:
            finish = Finish(self.ds, self.out, self.options, self.plan, self.report, exported)
            extra = self.target.finish(finish)
        complete = not self.failed
        self._marker(
            status="complete" if complete else "incomplete",
            finished_ns=time.time_ns(),
            warnings=tuple(self.report.warnings),
            extra=extra,
        ).write(self.out)
        remove_tree(self.out / STAGING_DIR)


def run_piece(token: str, write: Callable[..., dict[str, Any]], out: str, *args: Any, **kwargs: Any) -> dict[str, Any]:
    """``write(out, *args, **kwargs)`` on behalf of the export holding ``out``'s writer lock with ``token`` (a task
    of the runner): refused, and every commit of it refused, once that export is gone (a worker a killed export
    left running never writes into an export a newer run holds)."""
    check_writer(out, token)
    with commit_guard(lambda: check_writer(out, token)):
        return write(out, *args, **kwargs)


def key_of(*parts: Any, arrays: Sequence[Any] = ()) -> str:
    """A short hash of JSON ``parts`` and the bytes of NumPy ``arrays``: a source or options key."""
    import hashlib

    import numpy as np

    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for arr in arrays:
        digest.update(np.ascontiguousarray(arr).tobytes())
    return digest.hexdigest()[:16]


__all__ = [
    "CACHE_DIR",
    "MARKER",
    "UNCHANGED",
    "EpisodeEntry",
    "EpisodeWork",
    "ExportMarker",
    "ExportOptions",
    "ExportPlan",
    "ExportReport",
    "ExportTarget",
    "Finish",
    "Piece",
    "check_export_output",
    "key_of",
    "remove_leftovers",
    "run_export",
    "run_piece",
]
