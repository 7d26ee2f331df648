"""The convert stage: raw recordings into the indexed MCAP + Parquet dataset.

Each recording becomes one episode through an independent
:class:`~huron_data.convert.task.EpisodeTask`. :func:`run_convert` plans the run
(:func:`~huron_data.convert.plan.plan_convert`: the recordings found once, the profile
loaded once and the options checked against it, before anything is written), skips the
recordings already converted from the same bytes with the same options, runs the rest on
the one runner (:mod:`huron_data.runner`), and records each outcome in the manifest as soon
as it is known, so an interrupted run loses nothing that finished.
"""

from __future__ import annotations

import hashlib
import time
from contextlib import closing
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

from huron_data.convert.inputs import RecordingRef, sidecar_labels
from huron_data.convert.options import ConvertOptions, Inputs, as_inputs
from huron_data.convert.plan import ConvertPlan, plan_convert
from huron_data.convert.task import EpisodeTask, StagedEpisode, run_episode_task
from huron_data.errors import DatasetBusyError, DatasetError, DiskFullError, UsageError, message_of
from huron_data.format.io import (
    commit_rename,
    disk_full_as_error,
    fsync_dir,
    install_dir,
    is_leftover_temp,
    remove_tree,
)
from huron_data.format.layout import EPISODES_DIR, MANIFEST, STAGING_DIR, sanitize_episode_id
from huron_data.format.manifest import (
    ASIDE,
    LOCK_FILE,
    WRITER_LOCK_FILE,
    dataset_lock,
    foreign_entry,
    foreign_message,
    staged_name,
    sync_episodes_table,
    take_in,
    writer_lock,
)
from huron_data.format.meta import EpisodeMeta, FailedEpisode, Manifest, SourceDigest
from huron_data.format.paths import check_output_dir
from huron_data.format.reader import Dataset
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, StageReport


@dataclass
class ConvertReport(StageReport):
    """One result per recording: ``done`` (converted), ``skipped`` (same bytes and options) or ``failed``.

    A result's ``value`` holds ``sources`` (paths), ``bytes`` and, when done, the episode's ``warnings``;
    ``summary`` is the manifest's ``counts`` after the run.
    """

    stage: ClassVar[str] = "convert"


def convert(
    inputs: Inputs,
    output: Path | str,
    *,
    progress: bool = True,
    executor: Executor | None = None,
    **option_fields: Any,
) -> ConvertReport:
    """``run_convert(output, ConvertOptions(inputs=inputs, **option_fields))`` in one call, for the tests and
    one-line scripts; programs build the options (the stage signature every stage has, docs/ARCHITECTURE.md)."""
    return run_convert(
        output, ConvertOptions(inputs=as_inputs(inputs), **option_fields), executor=executor, progress=progress
    )


def run_convert(
    dataset: Path | str | Dataset, options: ConvertOptions, *, executor: Executor | None = None, progress: bool = True
) -> ConvertReport:
    """Convert ``options.inputs`` into the dataset directory ``dataset`` (created, or resumed).

    The run holds the dataset's writer lock throughout (a second writer is refused at once);
    each episode is committed by this process as its task finishes (:func:`commit_episode`).
    """
    root = dataset.root if isinstance(dataset, Dataset) else Path(dataset)
    plan = plan_convert(options)
    check_output(root)
    with writer_lock(root, "convert") as writer:
        report = _convert(root, plan, writer.token, executor, progress)
    report.warnings[:0] = plan.notes
    return report


def _convert(root: Path, plan: ConvertPlan, token: str, executor: Executor | None, progress: bool) -> ConvertReport:
    options = plan.options
    with dataset_lock(root):
        manifest = Manifest.load(root) if (root / MANIFEST).is_file() else Manifest()
        manifest.profile = str(options.profile)
        manifest.options = {**options.episode_options(), "topics": dict(options.topics)}
        manifest.write(root)
    ids = _assign_ids(plan.recordings, manifest)

    report = ConvertReport(root)
    tasks: dict[str, EpisodeTask] = {}
    for eid, recording in zip(ids, plan.recordings):
        task = EpisodeTask(
            eid,
            recording,
            str(root),
            options,
            plan.profile,
            {**sidecar_labels(recording), **options.labels},
            writer_token=token,
        )
        existing = manifest.episodes.get(eid)
        if (
            isinstance(existing, EpisodeMeta)
            and _may_be_unchanged(existing, recording)
            and (root / EPISODES_DIR / eid).is_dir()
        ):
            # same paths, sizes and mtimes: hash to be sure the bytes are the same
            digests = task.digest_sources(sha256=False)
            task.source_digests = digests
            if existing.task_key == task.key():
                report.results.append(
                    EpisodeResult(
                        eid,
                        "skipped",
                        "already converted from the same bytes",
                        value={"sources": task.sources, "bytes": recording.size},
                    )
                )
                continue
            # the same bytes with other options: their sha256 is known already
            task.source_digests = _with_known_sha256(digests, existing, options.source_sha256)
        # otherwise the task hashes its sources itself, alongside the conversion
        tasks[eid] = task

    runner_tasks = [
        Task(eid, run_episode_task, (t,), weight=t.recording.size, reports_progress=True) for eid, t in tasks.items()
    ]
    executor = executor or make_executor("local", options.workers)
    # leaving the loop (a break, or an error raised here) closes the runner's iterator, which cancels
    # what has not started
    runs = run_tasks(
        runner_tasks,
        executor,
        desc="convert",
        unit="B",
        unit_scale=True,
        progress=progress,
        reads=[source for t in tasks.values() for source in t.sources],
        writes=[root],
    )
    with closing(runs) as it:
        for out in it:
            task = tasks[out.key]
            value: dict[str, Any] = {"sources": task.sources, "bytes": task.recording.size}
            if out.error is None:
                staged: StagedEpisode = out.value
                commit_episode(root, staged)
                done = {**value, "warnings": list(staged.meta.warnings)}
                report.results.append(EpisodeResult(out.key, "done", seconds=out.seconds, value=done))
            elif isinstance(out.error, (DiskFullError, DatasetBusyError)):
                raise out.error  # not the recording's fault: stop, and record nothing against it
            else:
                reason = message_of(out.error)
                _record_failure(root, task, reason)
                report.results.append(EpisodeResult(out.key, "failed", reason, out.seconds, value))
                if not options.keep_going:
                    break
    report.summary = Manifest.load(root).counts.to_json()
    return report


def check_output(root: Path) -> None:
    """Refuse an output that is a file, or a non-empty directory that is neither a dataset nor what a killed
    convert into it left (the writer lock, staging, temporary files of atomic writes)."""
    check_output_dir(root)  # under a file, /proc or /sys, not writable: one clear line before anything is made
    if root.exists() and not root.is_dir():
        raise UsageError(f"output {root} exists and is not a directory; choose a new or empty directory")
    if root.is_dir() and not (root / MANIFEST).exists():
        ours = (LOCK_FILE, WRITER_LOCK_FILE, STAGING_DIR)
        foreign = sorted(p.name for p in root.iterdir() if p.name not in ours and not is_leftover_temp(p.name))
        if foreign:
            shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
            raise UsageError(
                f"output {root} is not a huron-data dataset and not empty (holds {shown}); "
                "choose a new or empty directory"
            )


def commit_episode(root: Path, staged: StagedEpisode) -> None:
    """Make a staged episode part of the dataset (the caller holds the writer lock).

    The directory goes into ``episodes/`` first (an older one is exchanged for it atomically), then
    the manifest lists it and ``episodes.parquet`` follows. Killed between the two, the directory is
    complete and the next writer takes it into the manifest (:func:`heal_dataset`): at every instant
    the episode is the old conversion or the new one.
    """
    meta = staged.meta
    eid = meta.episode_id
    staging = Path(staged.staging)
    final = root / EPISODES_DIR / eid
    with disk_full_as_error(root, lambda: _tree_size(staging), what=f"episode {eid}"):
        final.parent.mkdir(parents=True, exist_ok=True)
    aside = root / STAGING_DIR / staged_name(eid, ASIDE)
    with dataset_lock(root):
        _refuse_foreign(root, final)  # what install_dir would swap out lies where it is removed below
        old = install_dir(staging, final, aside)
        try:
            fsync_dir(final.parent)
            manifest = Manifest.load(root)
            take_in(manifest, meta)
            manifest.summarize()
            manifest.write(root)
        except BaseException:  # a full disk, an interrupt: put the old state back unless the manifest made it
            if not _listed(root, meta):
                _uninstall(staging, final, aside, old)
            raise
        sync_episodes_table(root, manifest)
    if old is not None:
        remove_tree(old)


def _refuse_foreign(root: Path, final: Path) -> None:
    """Refuse to replace (and then remove) ``final`` when huron-data did not write it: something put there by hand
    after the run healed the dataset (:func:`~huron_data.format.manifest.heal_dataset` refuses it before)."""
    if not (final.exists() or final.is_symlink()):
        return
    if isinstance(Manifest.load(root).episodes.get(final.name), EpisodeMeta):
        return  # the conversion it replaces
    why = foreign_entry(final)
    if why is not None:
        raise DatasetError(foreign_message(root, {final.name: why}))


def _listed(root: Path, meta: EpisodeMeta) -> bool:
    try:
        entry = Manifest.load(root).episodes.get(meta.episode_id)
    except DatasetError:
        return False
    return isinstance(entry, EpisodeMeta) and entry.task_key == meta.task_key


def _uninstall(staging: Path, final: Path, aside: Path, old: Path | None) -> None:
    """Undo :func:`install_dir`: the older directory back at ``final`` (or none), the new one removed."""
    if old is None:
        remove_tree(final)  # not listed: never part of the dataset
        return
    if old == staging:
        install_dir(staging, final, aside)  # exchanged back
    else:
        commit_rename(final, staging)
        commit_rename(aside, final)
    remove_tree(staging)


def _assign_ids(recordings: tuple[RecordingRef, ...], manifest: Manifest) -> list[str]:
    """A recording keeps the id it had (same source paths); a new one gets its name, made unique."""
    by_source = {tuple(s.path for s in entry.sources): eid for eid, entry in manifest.episodes.items()}
    taken = set(manifest.episodes)
    ids = []
    used: set[str] = set()
    for recording in recordings:
        key = tuple(str(p.resolve()) for p in recording.files)
        if key in by_source:
            eid = by_source[key]
        else:
            eid = sanitize_episode_id(recording.name)
            if eid in taken or eid in used:
                eid = f"{eid}-{hashlib.sha256('|'.join(key).encode()).hexdigest()[:8]}"
        used.add(eid)
        ids.append(eid)
    return ids


def _may_be_unchanged(entry: EpisodeMeta, recording: RecordingRef) -> bool:
    if len(entry.sources) != len(recording.sources):
        return False
    for rec, source in zip(entry.sources, recording.sources):
        if rec.path != str(source.path.resolve()) or rec.size != source.size or rec.mtime_ns != source.mtime_ns:
            return False
    return True


def _record_failure(root: Path, task: EpisodeTask, reason: str) -> None:
    with dataset_lock(root):
        manifest = Manifest.load(root)
        previous = manifest.episodes.get(task.episode_id)
        if isinstance(previous, EpisodeMeta) and (root / EPISODES_DIR / task.episode_id).is_dir():
            previous.last_failure = reason  # the earlier, complete conversion stays; the failure is noted beside it
        else:
            manifest.episodes[task.episode_id] = _failed_episode(task, reason)
        manifest.summarize()
        manifest.write(root)
        sync_episodes_table(root, manifest)


def _with_known_sha256(digests: list[SourceDigest], existing: EpisodeMeta, wanted: bool) -> list[SourceDigest]:
    """``digests`` (same bytes as ``existing``'s sources) with the sha256 ``existing`` recorded; empty when
    a sha256 is wanted and not known, so that the task computes every digest."""
    known = {(d.xxh3_128, d.size): d.sha256 for d in existing.sources if d.sha256}
    out = [replace(d, sha256=known.get((d.xxh3_128, d.size))) for d in digests]
    if wanted and any(d.sha256 is None for d in out):
        return []
    return out


def _tree_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _failed_episode(task: EpisodeTask, reason: str) -> FailedEpisode:
    if not task.source_digests:
        try:
            task.source_digests = task.digest_sources(sha256=False)
        except OSError:
            task.source_digests = []
    return FailedEpisode(task.episode_id, reason, task.source_digests, task.key(), time.time_ns())


__all__ = ["ConvertReport", "check_output", "commit_episode", "convert", "run_convert"]
