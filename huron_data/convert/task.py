"""One unit of convert work: :class:`EpisodeTask` (source bytes + options -> episode directory).

A task is self-contained (its recording's reference, options, the loaded profile), so it
runs in this process, a worker process or elsewhere. It writes the episode into its own
directory under the dataset's ``.staging/`` and returns it there
(:class:`StagedEpisode`); the writer's driver, which holds the writer lock, commits
it (:func:`huron_data.convert.run.commit_episode`), so a worker left running by a
killed writer can never change the dataset.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import struct
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from huron_data.convert.episode import FractionFn, write_episode
from huron_data.convert.inputs import RecordingRef
from huron_data.convert.options import ConvertOptions
from huron_data.errors import ConvertError, DiskFullError, HuronError
from huron_data.format.images import file_checksum
from huron_data.format.io import disk_full_error, durability, fsync_dir, is_disk_full, remove_tree
from huron_data.format.layout import EPISODE_META, IMAGES_DIR, STAGING_DIR
from huron_data.format.manifest import check_writer, staged_name
from huron_data.format.meta import EpisodeMeta, FileEntry, SourceDigest
from huron_data.format.versions import DATASET
from huron_data.readers.profile import Profile
from huron_data.runner import ProgressFn

# what a bad input may raise from deep inside the readers or decoders: reported as a ConvertError naming the sources
_INPUT_ERRORS = (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError, struct.error)


@dataclass
class EpisodeTask:
    """Convert ``recording`` into episode ``episode_id`` of the dataset at ``dataset_root``, read with ``profile``
    (loaded once by the run's plan)."""

    episode_id: str
    recording: RecordingRef
    dataset_root: str
    options: ConvertOptions
    profile: Profile
    labels: dict[str, str] = field(default_factory=dict)  # the run's labels over the recording's sidecar
    source_digests: list[SourceDigest] = field(default_factory=list)
    writer_token: str = ""  # the writer lock this task works for (checked before it writes anything)

    @property
    def sources(self) -> list[str]:
        """The recording's sources, as the report and the messages name them."""
        return self.recording.paths

    def key(self) -> str:
        """Identity of the work: source bytes, episode options, profile, topic overrides, labels, format version.

        Not the run's other inputs, nor how it runs (workers, keep_going, fsync): adding
        inputs to a rerun still skips the episodes already converted.
        """
        payload = {
            "sources": [d.xxh3_128 for d in self.source_digests],
            "options": self.options.episode_options(),
            "profile": self.profile.sha256,
            "overrides": dict(sorted(self.options.topics.items())),
            "labels": dict(sorted(self.labels.items())),
            "format_version": DATASET.current,
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()

    def digest_sources(self, sha256: bool) -> list[SourceDigest]:
        return self.recording.digest(sha256)


def inventory(directory: Path, known: dict[str, str] | None = None) -> dict[str, FileEntry]:
    """Size and checksum (xxh3-128) of every file below ``directory`` (relative paths), for ``validate``.

    ``known`` gives checksums already computed while writing (the image files).
    """
    known = known or {}
    out = {}
    for p in sorted(q for q in Path(directory).rglob("*") if q.is_file() and q.name != EPISODE_META):
        rel = p.relative_to(directory).as_posix()
        out[rel] = FileEntry(p.stat().st_size, known.get(rel) or file_checksum(p))
    return out


@dataclass
class StagedEpisode:
    """A finished episode, not yet part of the dataset: its metadata (also its ``episode.json``) and the
    staging directory that holds it."""

    meta: EpisodeMeta
    staging: str


def run_episode_task(task: EpisodeTask, progress: ProgressFn | None = None) -> StagedEpisode:
    """Convert one recording into a staging directory of the dataset; returns it for the writer to commit.

    ``progress`` is given increments in bytes of the sources. Raises :class:`HuronError`
    subclasses for bad input (:class:`DiskFullError` for a full disk); the staging
    directory is removed on any failure.
    """
    with durability(task.options.fsync), _short_gil_turns():
        return _run(task, _byte_progress(progress, task.recording.size))


# How long a thread may hold the GIL while another waits for it, during a conversion (Python's default is 5 ms).
# The reading thread runs Python almost all the time; the source hasher, the image writers and their syncers each
# need the GIL for a moment between two long calls that release it (a 4 MB sha256, a writev). At 5 ms a turn they
# spent most of a conversion waiting for it, and the source digest finished long after the rest: on the 1 GB
# benchmark bag the durable convert took 2.6 s, 1.8 s with 0.5 ms turns (as fast as without the sha256).
GIL_TURN_S = 0.0005


@contextlib.contextmanager
def _short_gil_turns() -> Iterator[None]:
    """:data:`GIL_TURN_S` for the duration (the interpreter's setting, restored after)."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(min(before, GIL_TURN_S))
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def _byte_progress(progress: ProgressFn | None, size_bytes: int) -> FractionFn | None:
    if progress is None:
        return None
    size = size_bytes
    reported = 0

    def fraction(frac: float) -> None:
        nonlocal reported
        step = int(frac * size) - reported
        if step > 0:
            progress(step)
            reported += step

    return fraction


def _run(task: EpisodeTask, progress: FractionFn | None) -> StagedEpisode:
    from huron_data.readers import resolve_roles

    read = [0.0]  # how far through the sources: sizes a full disk's message

    def tracked(frac: float) -> None:
        read[0] = frac
        if progress is not None:
            progress(frac)

    root = Path(task.dataset_root)
    if task.writer_token:
        check_writer(root, task.writer_token)
    staging = root / STAGING_DIR / staged_name(task.episode_id, str(os.getpid()))
    started = time.perf_counter()
    hashing = None
    if not task.source_digests:
        # hash the sources on the other core while converting (hashing releases the GIL)
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="source-digest")
        hashing = pool.submit(task.digest_sources, task.options.source_sha256)
        pool.shutdown(wait=False)
    try:
        staging.mkdir(parents=True)
        (staging / IMAGES_DIR).mkdir()
        profile = task.profile
        with task.recording.open(recover=task.options.recover, profile=profile) as rec:
            bindings = resolve_roles(rec, profile, dict(task.options.topics) or None)
            meta, checksums = write_episode(
                staging, task.episode_id, rec, profile, bindings, task.options, task.labels, tracked
            )
        if hashing is not None:
            task.source_digests = hashing.result()
        meta.sources = task.source_digests
        meta.task_key = task.key()
        meta.files = inventory(staging, checksums)
        meta.seconds = round(time.perf_counter() - started, 3)
        meta.write(staging / EPISODE_META)
        fsync_dir(staging)
        return StagedEpisode(meta, str(staging))
    except DiskFullError as err:
        raise _disk_full(task, staging, read[0]) from err
    except OSError as err:
        if is_disk_full(err):
            raise _disk_full(task, staging, read[0]) from err
        remove_tree(staging)
        raise ConvertError(f"{', '.join(task.sources)}: conversion failed: {type(err).__name__}: {err}") from err
    except HuronError:
        remove_tree(staging)
        raise
    except _INPUT_ERRORS as err:
        remove_tree(staging)
        raise ConvertError(f"{', '.join(task.sources)}: conversion failed: {type(err).__name__}: {err}") from err
    except BaseException:
        remove_tree(staging)
        raise


def _disk_full(task: EpisodeTask, staging: Path, read: float) -> DiskFullError:
    """The full-disk error of a task, after its staging directory is gone: the episode needs about its
    sources' size (images are copied byte for byte), or more when what it wrote for the part of the
    sources it had read says so (with a tenth to spare)."""
    written = _tree_size(staging)
    remove_tree(staging)
    needed = max(task.recording.size, int(written / max(read, 0.01))) * 11 // 10
    return disk_full_error(task.dataset_root, needed, what=f"episode {task.episode_id}")


def _tree_size(path: Path) -> int:
    try:
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    except OSError:
        return 0


__all__ = ["EpisodeTask", "StagedEpisode", "inventory", "run_episode_task"]
