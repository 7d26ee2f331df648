"""``huron-data convert``: raw recordings into the indexed MCAP + Parquet dataset.

Each recording becomes one episode through an independent :class:`EpisodeTask`
(source bytes + options -> episode directory). This module finds the
recordings, skips the ones already converted from the same bytes, runs the
rest (in parallel with ``workers``), and records each outcome in the manifest
as soon as it is known, so an interrupted run loses nothing that finished.
"""

from __future__ import annotations

import glob
import json
import multiprocessing
import re
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import yaml

from huron_data.convert.episode import ConvertOptions, EpisodeTask, file_digest, run_episode_task
from huron_data.errors import HuronError, UsageError
from huron_data.format.io import remove_tree, write_parquet_atomic
from huron_data.format.layout import EPISODES_DIR, EPISODES_TABLE, MANIFEST, STAGING_DIR, sanitize_episode_id
from huron_data.format.manifest import manifest_lock, new_manifest, read_manifest, write_manifest
from huron_data.format.schema import check_table, table_spec

__all__ = ["convert", "ConvertOptions", "EpisodeTask", "run_episode_task", "find_recordings", "ConvertReport"]

_RECORDING_SUFFIXES = {".bag", ".mcap", ".db3"}
_SPLIT = re.compile(r"^(?P<prefix>.+)_(?P<index>\d+)\.bag$")


@dataclass
class EpisodeOutcome:
    episode_id: str
    sources: list[str]
    status: str  # converted | skipped | failed
    reason: str = ""
    seconds: float = 0.0
    bytes: int = 0
    warnings: list[str] = field(default_factory=list)


@dataclass
class ConvertReport:
    dataset: Path
    outcomes: list[EpisodeOutcome]

    @property
    def failed(self) -> list[EpisodeOutcome]:
        return [o for o in self.outcomes if o.status == "failed"]

    @property
    def ok(self) -> bool:
        return not self.failed


def _is_ros2_dir(path: Path) -> bool:
    return path.is_dir() and (
        (path / "metadata.yaml").is_file() or any(p.suffix in (".db3", ".mcap") for p in path.iterdir() if p.is_file())
    )


def find_recordings(inputs, group_splits: bool = True) -> list[list[Path]]:
    """Expand files, directories and globs into recordings (each a list of files).

    A ROS 2 bag directory is one recording. Other directories are searched
    recursively. ROS 1 bags named ``<prefix>_<N>.bag`` that follow each other in
    time (rosbag record --split) are grouped into one recording.
    """
    paths: list[Path] = []
    for item in inputs:
        item = str(item)
        matches = sorted(glob.glob(item)) if any(ch in item for ch in "*?[") else [item]
        if not matches:
            raise UsageError(f"input {item!r} matches no file")
        for m in matches:
            p = Path(m)
            if not p.exists():
                raise UsageError(f"input {p} does not exist")
            if p.is_dir() and not _is_ros2_dir(p):
                found = sorted(
                    q for q in p.rglob("*")
                    if (q.is_file() and q.suffix in _RECORDING_SUFFIXES and not _is_ros2_dir(q.parent)) or _is_ros2_dir(q)
                )
                if not found:
                    raise UsageError(f"directory {p} holds no recording (.bag, .mcap, .db3 or a ROS 2 bag directory)")
                paths.extend(found)
            else:
                paths.append(p)
    seen: set[Path] = set()
    unique = []
    for p in paths:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(p)
    if not group_splits:
        return [[p] for p in unique]
    return _group_splits(unique)


def _group_splits(paths: list[Path]) -> list[list[Path]]:
    groups: dict[tuple[Path, str], list[tuple[int, Path]]] = {}
    order: list[object] = []
    for p in paths:
        m = _SPLIT.match(p.name) if p.is_file() else None
        if m:
            key = (p.parent.resolve(), m.group("prefix"))
            if key not in groups:
                groups[key] = []
                order.append(key)
            groups[key].append((int(m.group("index")), p))
        else:
            order.append(p)
    out: list[list[Path]] = []
    for item in order:
        if isinstance(item, Path):
            out.append([item])
            continue
        members = [p for _, p in sorted(groups[item])]
        out.extend(_contiguous_runs(members))
    return out


def _contiguous_runs(members: list[Path]) -> list[list[Path]]:
    """Split candidates into runs of bags that follow each other in time (gap < 2 s, no overlap)."""
    if len(members) == 1:
        return [members]
    from huron_data.readers import open_recording

    spans = []
    for p in members:
        try:
            with open_recording(p) as rec:
                spans.append((rec.start_ns, rec.end_ns))
        except HuronError:
            spans.append(None)
    runs: list[list[Path]] = [[members[0]]]
    for prev, cur, p in zip(spans, spans[1:], members[1:]):
        if prev is not None and cur is not None and 0 <= cur[0] - prev[1] < 2_000_000_000:
            runs[-1].append(p)
        else:
            runs.append([p])
    return runs


def _recording_name(files: list[Path]) -> str:
    first = files[0]
    if len(files) > 1:
        m = _SPLIT.match(first.name)
        return m.group("prefix") if m else first.stem
    return first.name if first.is_dir() else first.stem


def _sidecar_labels(files: list[Path]) -> dict[str, str]:
    first = files[0]
    base = first if first.is_dir() else first.with_suffix("")
    for suffix in (".labels.yaml", ".labels.yml", ".labels.json"):
        side = base.parent / (base.name + suffix)
        if side.is_file():
            try:
                data = yaml.safe_load(side.read_text()) or {}
            except yaml.YAMLError as err:
                raise UsageError(f"label sidecar {side} is not valid YAML/JSON: {err}") from err
            if not isinstance(data, dict):
                raise UsageError(f"label sidecar {side} must hold a mapping KEY: VALUE")
            return {str(k): str(v) for k, v in data.items()}
    return {}


def prepare_output(root: Path) -> dict:
    """Open or create the dataset at ``root``; refuse a directory that holds something else."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise UsageError(f"output {root} exists and is not a directory; choose a new or empty directory")
    if root.is_dir() and not (root / MANIFEST).exists():
        foreign = sorted(p.name for p in root.iterdir() if p.name not in (".lock", STAGING_DIR))
        if foreign:
            shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
            raise UsageError(
                f"output {root} is not a huron-data dataset and not empty (holds {shown}); choose a new or empty directory"
            )
    root.mkdir(parents=True, exist_ok=True)
    with manifest_lock(root):
        if (root / MANIFEST).exists():
            manifest = read_manifest(root)
        else:
            manifest = new_manifest()
            write_manifest(root, manifest)
        # leftovers of an interrupted run are never part of the dataset
        remove_tree(root / STAGING_DIR)
        listed = {eid for eid, e in manifest["episodes"].items() if e.get("status") == "complete"}
        episodes_dir = root / EPISODES_DIR
        if episodes_dir.is_dir():
            for d in episodes_dir.iterdir():
                if d.name not in listed:
                    remove_tree(d)
    return manifest


def _assign_ids(recordings: list[list[Path]], manifest: dict) -> list[str]:
    by_source = {}
    for eid, entry in manifest["episodes"].items():
        key = tuple(s.get("path") for s in entry.get("sources", []))
        by_source[key] = eid
    taken = set(manifest["episodes"])
    ids = []
    used: set[str] = set()
    for files in recordings:
        key = tuple(str(p.resolve()) for p in files)
        if key in by_source:
            eid = by_source[key]
        else:
            eid = sanitize_episode_id(_recording_name(files))
            if eid in taken or eid in used:
                import hashlib

                eid = f"{eid}-{hashlib.sha256('|'.join(key).encode()).hexdigest()[:8]}"
        used.add(eid)
        ids.append(eid)
    return ids


def rebuild_episodes_table(root: Path, manifest: dict) -> pa.Table:
    """Rewrite ``episodes.parquet`` from the manifest's complete episodes."""
    rows = []
    for eid in sorted(manifest["episodes"]):
        e = manifest["episodes"][eid]
        if e.get("status") != "complete":
            continue
        c = e.get("counts", {})
        labels = e.get("labels", {}) or {}
        rows.append(
            {
                "episode_id": eid,
                "sources": [s["name"] for s in e.get("sources", [])],
                "start_ns": e["start_ns"], "end_ns": e["end_ns"], "duration_s": e["duration_s"], "distance_m": e["distance_m"],
                "n_odometry": c.get("odometry", 0), "n_scan": c.get("scan", 0), "n_bumper": c.get("bumper", 0),
                "n_ar_markers": c.get("ar_markers", 0), "n_cmd_vel": c.get("cmd_vel", 0),
                "n_frames_spherical": c.get("frames_spherical", 0), "n_frames_fisheye": c.get("frames_fisheye", 0),
                "environment": labels.get("environment"), "subset": labels.get("subset"),
                "labels_json": json.dumps(labels, sort_keys=True),
            }
        )
    schema = table_spec("episodes").arrow_schema()
    table = pa.Table.from_pylist(rows, schema=schema) if rows else schema.empty_table()
    check_table(table, "episodes")
    write_parquet_atomic(Path(root) / EPISODES_TABLE, table)
    return table


def _summarize_counts(manifest: dict) -> None:
    complete = [e for e in manifest["episodes"].values() if e.get("status") == "complete"]
    frames: dict[str, int] = {}
    for e in complete:
        for k, v in e.get("counts", {}).items():
            if k.startswith("frames_"):
                frames[k[len("frames_"):]] = frames.get(k[len("frames_"):], 0) + v
    manifest["counts"] = {
        "episodes": len(complete),
        "failed": sum(1 for e in manifest["episodes"].values() if e.get("status") == "failed"),
        "hours": sum(e["duration_s"] for e in complete) / 3600.0,
        "km": sum(e["distance_m"] for e in complete) / 1000.0,
        "frames": frames,
    }


def _record(root: Path, entry: dict) -> None:
    with manifest_lock(root):
        manifest = read_manifest(root)
        manifest["episodes"][entry["episode_id"]] = entry
        _summarize_counts(manifest)
        write_manifest(root, manifest)
        rebuild_episodes_table(root, manifest)


def convert(
    inputs,
    output,
    *,
    profile: str = "huron",
    topics: dict[str, str] | None = None,
    labels: dict[str, str] | None = None,
    options: ConvertOptions | None = None,
    workers: int = 1,
    keep_going: bool = False,
    group_splits: bool = True,
    progress: bool = True,
) -> ConvertReport:
    """Convert recordings into the dataset at ``output``; see the module docstring."""
    from huron_data.readers import load_profile

    root = Path(output)
    options = options or ConvertOptions()
    load_profile(profile)  # a bad profile fails before any work starts
    recordings = find_recordings(inputs, group_splits=group_splits)
    manifest = prepare_output(root)
    ids = _assign_ids(recordings, manifest)
    with manifest_lock(root):
        manifest = read_manifest(root)
        manifest["profile"] = profile
        manifest["options"] = {**options.to_json(), "topics": dict(topics or {})}
        write_manifest(root, manifest)

    tasks: list[EpisodeTask] = []
    outcomes: list[EpisodeOutcome] = []
    bar = _progress_bar(progress, total=sum(_size(files) for files in recordings))
    try:
        for eid, files in zip(ids, recordings):
            task = EpisodeTask(
                episode_id=eid,
                sources=[str(p) for p in files],
                dataset_root=str(root),
                profile=profile,
                topic_overrides=dict(topics or {}),
                labels={**_sidecar_labels(files), **(labels or {})},
                options=options,
            )
            existing = manifest["episodes"].get(eid)
            if _may_be_unchanged(existing, files) and (root / EPISODES_DIR / eid).is_dir():
                # same paths, sizes and mtimes: hash to be sure the bytes are the same
                task.source_digests = [file_digest(p, sha256=False) for p in files]
                if existing.get("task_key") == task.key():
                    outcomes.append(EpisodeOutcome(eid, task.sources, "skipped", "already converted from the same bytes"))
                    bar.update(_size(files))
                    continue
            # otherwise the task hashes its sources itself, alongside the conversion
            tasks.append(task)
        outcomes.extend(_run_tasks(root, tasks, workers, keep_going, bar))
    finally:
        bar.close()
    return ConvertReport(root, outcomes)


def _may_be_unchanged(entry: dict | None, files: list[Path]) -> bool:
    if not entry or entry.get("status") != "complete":
        return False
    recorded = entry.get("sources", [])
    if len(recorded) != len(files):
        return False
    for rec, p in zip(recorded, files):
        st = p.stat()
        size = _size([p])
        if rec.get("path") != str(p.resolve()) or rec.get("size") != size or rec.get("mtime_ns") != st.st_mtime_ns:
            return False
    return True


def _size(files: list[Path]) -> int:
    total = 0
    for p in files:
        total += sum(q.stat().st_size for q in p.rglob("*") if q.is_file()) if p.is_dir() else p.stat().st_size
    return total


def _progress_bar(enabled: bool, total: int):
    from tqdm import tqdm

    return tqdm(total=total, unit="B", unit_scale=True, unit_divisor=1024, desc="convert", disable=not enabled, leave=True)


def _failure_entry(task: EpisodeTask, reason: str) -> dict:
    if not task.source_digests:
        try:
            task.source_digests = [file_digest(Path(p), sha256=False) for p in task.sources]
        except OSError:
            task.source_digests = []
    return {
        "episode_id": task.episode_id,
        "status": "failed",
        "sources": task.source_digests,
        "task_key": task.key(),
        "reason": reason,
        "failed_ns": time.time_ns(),
    }


def _run_tasks(root: Path, tasks: list[EpisodeTask], workers: int, keep_going: bool, bar) -> list[EpisodeOutcome]:
    outcomes: list[EpisodeOutcome] = []

    def done(task: EpisodeTask, meta: dict | None, err: HuronError | None, seconds: float) -> None:
        size = _size([Path(p) for p in task.sources])
        if err is None:
            _record(root, meta)
            outcomes.append(EpisodeOutcome(task.episode_id, task.sources, "converted", seconds=seconds, bytes=size, warnings=meta.get("warnings", [])))
        else:
            _record_failure(root, task, str(err))
            outcomes.append(EpisodeOutcome(task.episode_id, task.sources, "failed", reason=str(err), seconds=seconds, bytes=size))

    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            size = _size([Path(p) for p in task.sources])
            reported = [0]

            def progress(frac, size=size, reported=reported):
                step = int(frac * size) - reported[0]
                if step > 0:
                    bar.update(step)
                    reported[0] += step

            t0 = time.perf_counter()
            try:
                meta = run_episode_task(task, progress=progress)
                done(task, meta, None, time.perf_counter() - t0)
            except HuronError as err:
                done(task, None, err, time.perf_counter() - t0)
                if not keep_going:
                    bar.update(size - reported[0])
                    break
            bar.update(size - reported[0])
        return outcomes

    # spawn, not fork: a forked child of a process that already used OpenCV's thread pool can deadlock
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        pending = {}
        queue = list(tasks)
        stop = False
        while queue or pending:
            while queue and len(pending) < workers and not stop:
                task = queue.pop(0)
                pending[pool.submit(run_episode_task, task)] = (task, time.perf_counter())
            if not pending:
                break
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                task, t0 = pending.pop(fut)
                try:
                    done(task, fut.result(), None, time.perf_counter() - t0)
                except HuronError as err:
                    done(task, None, err, time.perf_counter() - t0)
                    if not keep_going:
                        stop = True
                        queue.clear()
                bar.update(_size([Path(p) for p in task.sources]))
    return outcomes


def _record_failure(root: Path, task: EpisodeTask, reason: str) -> None:
    with manifest_lock(root):
        manifest = read_manifest(root)
        previous = manifest["episodes"].get(task.episode_id)
        if previous and previous.get("status") == "complete" and (root / EPISODES_DIR / task.episode_id).is_dir():
            # the earlier, complete conversion stays; the failure is noted beside it
            previous["last_failure"] = reason
        else:
            manifest["episodes"][task.episode_id] = _failure_entry(task, reason)
        _summarize_counts(manifest)
        write_manifest(root, manifest)
        rebuild_episodes_table(root, manifest)
