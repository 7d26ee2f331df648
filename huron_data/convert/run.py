"""The convert stage: raw recordings into the indexed MCAP + Parquet dataset.

Each recording becomes one episode through an independent
:class:`~huron_data.convert.task.EpisodeTask`. :func:`run_convert` finds the
recordings, skips the ones already converted from the same bytes with the same
options, runs the rest on the one runner (:mod:`huron_data.runner`), and records
each outcome in the manifest as soon as it is known, so an interrupted run loses
nothing that finished.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from huron_data.convert.episodes_table import rebuild_episodes_table
from huron_data.convert.inputs import find_recordings, recording_name, sidecar_labels, source_size
from huron_data.convert.options import ConvertOptions, Inputs, as_inputs
from huron_data.convert.task import EpisodeTask, file_digest, run_episode_task
from huron_data.errors import UsageError
from huron_data.format.io import remove_tree
from huron_data.format.layout import EPISODES_DIR, MANIFEST, STAGING_DIR, sanitize_episode_id
from huron_data.format.manifest import LOCK_FILE, dataset_lock
from huron_data.format.meta import EpisodeMeta, FailedEpisode, Manifest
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
    """Convert recordings into the dataset ``output``: ``run_convert(output, ConvertOptions(inputs=inputs, ...))``."""
    return run_convert(
        output, ConvertOptions(inputs=as_inputs(inputs), **option_fields), executor=executor, progress=progress
    )


def run_convert(
    dataset: Path | str | Dataset, options: ConvertOptions, *, executor: Executor | None = None, progress: bool = True
) -> ConvertReport:
    """Convert ``options.inputs`` into the dataset directory ``dataset`` (created, or resumed)."""
    root = dataset.root if isinstance(dataset, Dataset) else Path(dataset)
    recordings = find_recordings(options.inputs, group_splits=options.group_splits)
    manifest = prepare_output(root)
    ids = _assign_ids(recordings, manifest)
    with dataset_lock(root):
        current = Manifest.load(root)
        current.profile = options.profile
        current.options = {**options.episode_options(), "topics": dict(options.topics)}
        current.write(root)

    report = ConvertReport(root)
    tasks: dict[str, EpisodeTask] = {}
    for eid, files in zip(ids, recordings):
        task = EpisodeTask(
            eid, [str(p) for p in files], str(root), options, {**sidecar_labels(files), **options.labels}
        )
        existing = manifest.episodes.get(eid)
        if (
            isinstance(existing, EpisodeMeta)
            and _may_be_unchanged(existing, files)
            and (root / EPISODES_DIR / eid).is_dir()
        ):
            # same paths, sizes and mtimes: hash to be sure the bytes are the same
            task.source_digests = task.digest_sources(sha256=False)
            if existing.task_key == task.key():
                report.results.append(
                    EpisodeResult(
                        eid,
                        "skipped",
                        "already converted from the same bytes",
                        value={"sources": task.sources, "bytes": source_size(files)},
                    )
                )
                continue
        # otherwise the task hashes its sources itself, alongside the conversion
        tasks[eid] = task

    runner_tasks = [
        Task(eid, run_episode_task, (t,), weight=source_size(t.sources), reports_progress=True)
        for eid, t in tasks.items()
    ]
    executor = executor or make_executor("local", options.workers)
    # breaking out of the loop closes the runner's iterator, which cancels what has not started
    for out in run_tasks(runner_tasks, executor, desc="convert", unit="B", unit_scale=True, progress=progress):
        task = tasks[out.key]
        value: dict[str, Any] = {"sources": task.sources, "bytes": source_size(task.sources)}
        if out.error is None:
            meta: EpisodeMeta = out.value
            _record(root, meta)
            done = {**value, "warnings": list(meta.warnings)}
            report.results.append(EpisodeResult(out.key, "done", seconds=out.seconds, value=done))
        else:
            _record_failure(root, task, str(out.error))
            report.results.append(EpisodeResult(out.key, "failed", str(out.error), out.seconds, value))
            if not options.keep_going:
                break
    report.summary = Manifest.load(root).counts.to_json()
    return report


def prepare_output(root: Path) -> Manifest:
    """Open or create the dataset at ``root``; refuse a directory that holds something else.

    Leftovers of an interrupted run (``.staging/``, episode directories the
    manifest does not list) are removed: they were never part of the dataset.
    """
    if root.exists() and not root.is_dir():
        raise UsageError(f"output {root} exists and is not a directory; choose a new or empty directory")
    if root.is_dir() and not (root / MANIFEST).exists():
        foreign = sorted(p.name for p in root.iterdir() if p.name not in (LOCK_FILE, STAGING_DIR))
        if foreign:
            shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
            raise UsageError(
                f"output {root} is not a huron-data dataset and not empty (holds {shown}); "
                "choose a new or empty directory"
            )
    root.mkdir(parents=True, exist_ok=True)
    with dataset_lock(root):
        if (root / MANIFEST).exists():
            manifest = Manifest.load(root)
        else:
            manifest = Manifest()
            manifest.write(root)
        remove_tree(root / STAGING_DIR)
        episodes_dir = root / EPISODES_DIR
        if episodes_dir.is_dir():
            for d in episodes_dir.iterdir():
                if d.name not in manifest.complete:
                    remove_tree(d)
    return manifest


def _assign_ids(recordings: list[list[Path]], manifest: Manifest) -> list[str]:
    """A recording keeps the id it had (same source paths); a new one gets its name, made unique."""
    by_source = {tuple(s.path for s in entry.sources): eid for eid, entry in manifest.episodes.items()}
    taken = set(manifest.episodes)
    ids = []
    used: set[str] = set()
    for files in recordings:
        key = tuple(str(p.resolve()) for p in files)
        if key in by_source:
            eid = by_source[key]
        else:
            eid = sanitize_episode_id(recording_name(files))
            if eid in taken or eid in used:
                eid = f"{eid}-{hashlib.sha256('|'.join(key).encode()).hexdigest()[:8]}"
        used.add(eid)
        ids.append(eid)
    return ids


def _may_be_unchanged(entry: EpisodeMeta, files: list[Path]) -> bool:
    if len(entry.sources) != len(files):
        return False
    for rec, p in zip(entry.sources, files):
        if rec.path != str(p.resolve()) or rec.size != source_size([p]) or rec.mtime_ns != p.stat().st_mtime_ns:
            return False
    return True


def _record(root: Path, meta: EpisodeMeta) -> None:
    with dataset_lock(root):
        manifest = Manifest.load(root)
        manifest.episodes[meta.episode_id] = meta
        manifest.summarize()
        manifest.write(root)
        rebuild_episodes_table(root, manifest)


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
        rebuild_episodes_table(root, manifest)


def _failed_episode(task: EpisodeTask, reason: str) -> FailedEpisode:
    if not task.source_digests:
        try:
            task.source_digests = [file_digest(Path(p), sha256=False) for p in task.sources]
        except OSError:
            task.source_digests = []
    return FailedEpisode(task.episode_id, reason, task.source_digests, task.key(), time.time_ns())


__all__ = ["ConvertReport", "convert", "prepare_output", "run_convert"]
