"""One episode of a Foxglove export, the task of the runner: its scene drawn from the dataset, written by the
foxglove-sdk MCAP writer under ``OUT/.staging``, fsynced and renamed to ``OUT/<episode>.mcap``. The SDK reports a
failed write only through its log and an "I/O error" at the end: a full disk is found there
(:class:`_SdkLogWatch`) and is one :class:`~huron_data.errors.DiskFullError` line."""

from __future__ import annotations

import errno
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

from huron_data.errors import HuronError, ProcessingError
from huron_data.exports.foxglove.options import FoxgloveExportOptions
from huron_data.exports.foxglove.writer import write_episode
from huron_data.format.io import (
    caused_by_disk_full,
    commit_rename,
    disk_full_error,
    fsync_dir,
    fsync_file,
    mentions_disk_full,
    nearly_full,
)
from huron_data.format.layout import STAGING_DIR
from huron_data.format.reader import Dataset
from huron_data.viewers.scene import EpisodeScene


def episode_file(out: Path | str, episode: str) -> Path:
    """Where an episode's MCAP lies in the export."""
    return Path(out) / f"{episode}.mcap"


def episode_scene(ds: Dataset, episode: str, options: FoxgloveExportOptions) -> EpisodeScene:
    """What of ``episode`` the export draws: its window, images, trails, panoramas, and the chained pair when it
    is one of the pair's episodes."""
    return EpisodeScene(
        ds,
        episode,
        start_s=options.start_s,
        end_s=options.end_s,
        chain=options.chain if in_chain(ds, options.chain, episode) else None,
        size=options.images,
        trail_s=options.trail_s,
        panorama=options.panorama,
    )


def write_episode_file(
    out: str,
    root: str,
    episode: str,
    options: FoxgloveExportOptions,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Write ``episode`` under staging, make it durable, rename it to ``OUT/<episode>.mcap`` (a task of the
    runner, reporting its progress in image bytes); returns its ``file``, ``bytes``, ``messages`` per topic,
    ``image_bytes`` and the scene's ``warnings``."""
    scene = episode_scene(Dataset(root), episode, options)
    dst = episode_file(out, episode)
    tmp = Path(out) / STAGING_DIR / f"{episode}.mcap.{os.getpid()}.partial"
    tmp.parent.mkdir(parents=True, exist_ok=True)
    with _sdk_log_watch() as watch:

        def step(n: float) -> None:
            if watch.disk_full:  # the SDK goes on after a failed write: stop at the first
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))
            if progress is not None:
                progress(n)

        try:
            result = write_episode(scene, tmp, compression=options.compression, progress=step)
            fsync_file(tmp)
            commit_rename(tmp, dst)
            fsync_dir(dst.parent)
        except Exception as err:
            _failed(err, watch, scene, tmp, dst)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return {"file": dst.name, "bytes": dst.stat().st_size, **result, "warnings": scene.warnings}


def _failed(err: Exception, watch: _SdkLogWatch, scene: EpisodeScene, tmp: Path, dst: Path) -> NoReturn:
    """Remove what a failed write left and raise the error it is: a full disk, a failed write, or ``err``."""
    # the SDK's error says only "I/O error": its log, the error's causes or the disk tell whether it was full
    full = not isinstance(err, HuronError) and (
        watch.disk_full or caused_by_disk_full(err) or (isinstance(err, RuntimeError) and nearly_full(tmp))
    )
    written = tmp.stat().st_size if tmp.exists() else 0
    tmp.unlink(missing_ok=True)  # before the free space is measured
    if full:
        # the images are most of a file (about 1.3 times their bytes with the rest of the episode)
        images = int(1.3 * sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras))
        what = f"episode {scene.episode!r} of the foxglove export"
        raise disk_full_error(dst, max(written, images), what=what) from err
    if isinstance(err, OSError):
        raise ProcessingError(f"episode {scene.episode!r}: writing {dst} failed: {err}") from err
    raise err


class _SdkLogWatch(logging.Handler):
    """The foxglove SDK's log records while one episode is written: it logs every message it could not write
    (``error logging message: McapError(Io(Os { code: 28, kind: StorageFull, ... }))``, through Python's
    ``logging``) and raises only at the end, with "I/O error". A full disk is noted here, not printed (the export
    says it in one line); any other record goes on to the handlers it would have reached."""

    def __init__(self) -> None:
        super().__init__()
        self.disk_full = False

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
        except (TypeError, ValueError):  # a record whose arguments do not fit its format
            text = str(record.msg)
        if mentions_disk_full(text):
            self.disk_full = True
            return
        logging.getLogger().handle(record)  # where it would have propagated to ("foxglove" is a top logger)


@contextmanager
def _sdk_log_watch() -> Iterator[_SdkLogWatch]:
    logger = logging.getLogger("foxglove")
    watch = _SdkLogWatch()
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(watch)
    try:
        yield watch
    finally:
        logger.removeHandler(watch)
        logger.propagate = propagate


def in_chain(ds: Dataset, chain: int | None, episode: str) -> bool:
    if chain is None:
        return False
    from huron_data.viewers.scene import chain_pair

    pr = chain_pair(ds, chain)
    return episode in (pr["current_episode_id"], pr["goal_episode_id"])


__all__ = ["episode_file", "episode_scene", "in_chain", "write_episode_file"]
