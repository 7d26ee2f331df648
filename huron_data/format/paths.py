"""Where outputs may go: checked before anything is written, so a bad ``-o`` is one clear line.

An output directory (or the directory of an output file) must lie on a real file system
(not ``/proc``, ``/sys`` or ``/dev``), below directories only (not under an existing
file), and be creatable: its nearest existing ancestor must be a writable directory.
"""

from __future__ import annotations

import os
from pathlib import Path

from huron_data.errors import UsageError

_VIRTUAL = ("/proc", "/sys", "/dev")
_ALLOWED = (Path("/dev/shm"),)  # tmpfs, a real place for scratch outputs


def check_output_dir(path: Path | str, what: str = "output") -> Path:
    """A :class:`UsageError` naming ``path`` when directory ``path`` cannot be created or written; nothing is made."""
    path = Path(path)
    resolved = Path(os.path.abspath(path))
    allowed = any(resolved == a or a in resolved.parents for a in _ALLOWED)
    for top in () if allowed else _VIRTUAL:
        if resolved == Path(top) or Path(top) in resolved.parents:
            raise UsageError(f"{what} {path} is under {top}, a virtual file system; choose a directory on a disk")
    if resolved.exists():
        if not resolved.is_dir():
            raise UsageError(f"{what} {path} exists and is not a directory; choose a new or empty directory")
        if not os.access(resolved, os.W_OK | os.X_OK):
            raise UsageError(f"{what} {path} is not writable; choose another directory")
        return path
    for parent in resolved.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{what} {path} lies under {parent}, which is a file; choose another directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise UsageError(f"{what} {path} cannot be created: {parent} is not writable; choose another directory")
            break
    return path


def check_output_file(path: Path | str, what: str = "output") -> Path:
    """A :class:`UsageError` naming ``path`` when file ``path`` cannot be written (its directory may not exist yet)."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{what} {path} is a directory; give a file name")
    try:
        check_output_dir(path.parent, "directory")
    except UsageError as err:
        raise UsageError(f"{what} {path}: {err}") from None
    return path


__all__ = ["check_output_dir", "check_output_file"]
