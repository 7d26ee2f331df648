"""The dataset lock and read-modify-write of the typed :class:`~huron_data.format.meta.Manifest`.

An episode is part of the dataset only once its directory is fully written and
the manifest lists it as complete. The manifest is replaced atomically under an
advisory lock, so concurrent processors never lose each other's updates.
"""

from __future__ import annotations

import contextlib
import fcntl
from collections.abc import Iterator
from pathlib import Path

from huron_data.format.meta import Manifest

LOCK_FILE = ".lock"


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


__all__ = ["LOCK_FILE", "Manifest", "dataset_lock", "manifest_transaction"]
