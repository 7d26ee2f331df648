"""Atomic, durable file writes: nothing half-written is ever taken for complete."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

_UMASK = os.umask(0)
os.umask(_UMASK)


def _public(tmp: str) -> None:
    """mkstemp creates 0600 files; datasets are shared, so use the usual umask-derived mode."""
    os.chmod(tmp, 0o666 & ~_UMASK)


_DURABLE = True


@contextlib.contextmanager
def durability(enabled: bool) -> Iterator[None]:
    """Within the block, fsync (enabled, the default) or not. Without fsync, renames still
    make every write atomic against a crash of the process, but not against power loss."""
    global _DURABLE
    previous, _DURABLE = _DURABLE, bool(enabled)
    try:
        yield
    finally:
        _DURABLE = previous


def is_durable() -> bool:
    """Whether writes in this block fsync (see :func:`durability`)."""
    return _DURABLE


def fsync_dir(path: Path) -> None:
    if not _DURABLE:
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(path: Path) -> None:
    if not _DURABLE:
        return
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to a temp file in the same directory, fsync, and rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    _public(tmp)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=False, default=_json_default)
            f.write("\n")
            f.flush()
            if _DURABLE:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_parquet_atomic(path: Path, table: pa.Table, **kwargs: Any) -> None:
    """Write a Parquet file via a temp file and rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    _public(tmp)
    try:
        pq.write_table(table, tmp, **kwargs)
        fsync_file(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def replace_dir(staging: Path, final: Path, trash: Path) -> None:
    """Move a finished directory into place; an older ``final`` is swapped out to
    ``trash`` first, so readers see either the old or the new directory, never a mix."""
    if final.exists():
        os.replace(final, trash)
        os.replace(staging, final)
        remove_tree(trash)
    else:
        os.replace(staging, final)


def remove_tree(path: Path) -> None:
    """Remove a directory tree if it exists (leftovers of an interrupted run)."""
    shutil.rmtree(path, ignore_errors=True)


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
