"""The dataset manifest: the single authority on which episodes are complete.

An episode is part of the dataset only once its directory is fully written and
the manifest lists it with ``status: complete``. The manifest is replaced
atomically under an advisory lock, so concurrent processors never lose updates.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import time
from pathlib import Path

from huron_data import __version__
from huron_data.errors import DatasetError
from huron_data.format.io import write_json_atomic
from huron_data.format.layout import FORMAT_NAME, FORMAT_VERSION, MANIFEST


def new_manifest() -> dict:
    now = time.time_ns()
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "tool": {"name": "huron-data", "version": __version__},
        "created_ns": now,
        "updated_ns": now,
        "profile": None,
        "options": {},
        "episodes": {},
        "counts": {},
        "derived": {},
    }


def read_manifest(root: Path) -> dict:
    """Load and check ``root/manifest.json``; errors say what the directory is and what to do."""
    root = Path(root)
    path = root / MANIFEST
    if not root.exists():
        raise DatasetError(f"dataset {root} does not exist; create it with `huron-data convert INPUT... -o {root}`")
    if not path.is_file():
        raise DatasetError(
            f"{root} is not a huron-data dataset (no {MANIFEST}); convert recordings into it with `huron-data convert`"
        )
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} is unreadable or not JSON ({err}); restore it or re-run `huron-data convert`") from err
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path} is not a huron-data manifest (field 'format' is not {FORMAT_NAME!r})")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION:
        if isinstance(version, int) and version > FORMAT_VERSION:
            raise DatasetError(
                f"{root} uses dataset format v{version}, newer than this huron-data {__version__} reads (v{FORMAT_VERSION}); "
                "upgrade with `pip install -U huron-data`"
            )
        raise DatasetError(f"{root} has unsupported format_version {version!r}; re-convert it with `huron-data convert`")
    for key in ("episodes", "derived"):
        if not isinstance(manifest.get(key), dict):
            raise DatasetError(f"{path}: field {key!r} is missing or not an object; re-run `huron-data convert`")
    return manifest


def write_manifest(root: Path, manifest: dict) -> None:
    manifest["updated_ns"] = time.time_ns()
    manifest["tool"] = {"name": "huron-data", "version": __version__}
    write_json_atomic(Path(root) / MANIFEST, manifest)


@contextlib.contextmanager
def manifest_lock(root: Path):
    """An exclusive advisory lock on the dataset (``.lock``), held while the manifest is updated."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


@contextlib.contextmanager
def manifest_transaction(root: Path):
    """Read-modify-write of the manifest under the lock; the new manifest is written on success only."""
    with manifest_lock(root):
        manifest = read_manifest(root)
        yield manifest
        write_manifest(root, manifest)
