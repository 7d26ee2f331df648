"""Atomic, durable file writes: nothing half-written is ever taken for complete.

Every file of a dataset or an export is written to a hidden temporary name beside
its final one (``.<name>.<random>.tmp``) or inside a staging directory, and then
moved into place by one rename: :func:`commit_rename`, or :func:`install_dir` for
a directory. Those renames are the commit points of the whole package.

A full disk (``ENOSPC``) at any write becomes one :class:`~huron_data.errors.DiskFullError`
naming the path and about how much free space the write needs (:func:`disk_full_error`).

Fault injection, for testing the commit protocol: with ``HURON_DATA_FAULT=rename:K``
in the environment the process kills itself with SIGKILL right before its K-th
commit rename; ``HURON_DATA_FAULT=log:PATH`` appends one line per commit rename
to PATH (to count them). The variable is read once, at the first commit rename.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import DiskFullError

_UMASK = os.umask(0)
os.umask(_UMASK)

FAULT_ENV = "HURON_DATA_FAULT"
TEMP_SUFFIX = ".tmp"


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


# --------------------------------------------------------------------------- commit points

_fault: tuple[str, str] | None = None
_fault_read = False
_commits = 0
_guard: Callable[[], None] | None = None


@contextlib.contextmanager
def commit_guard(check: Callable[[], None]) -> Iterator[None]:
    """Within the block, call ``check`` before every commit rename of this process (it raises to refuse
    the commit: a worker whose writer is gone, see :func:`huron_data.format.manifest.check_writer`)."""
    global _guard
    previous, _guard = _guard, check
    try:
        yield
    finally:
        _guard = previous


def _fault_spec() -> tuple[str, str] | None:
    global _fault, _fault_read
    if not _fault_read:
        _fault_read = True
        kind, _, arg = os.environ.get(FAULT_ENV, "").partition(":")
        _fault = (kind, arg) if kind in ("rename", "log", "slow") and arg else None
    return _fault


def _before_commit(dst: Path | str) -> None:
    """The fault hook and the guard: count this commit point, log it, SIGKILL the process at the chosen one, or
    (``slow:SECONDS``, for tests of what happens meanwhile) wait before it; then the guard may refuse it."""
    global _commits
    spec = _fault_spec()
    if spec is not None and spec[0] == "slow":
        time.sleep(float(spec[1]))
    if _guard is not None:
        _guard()
    if spec is None or spec[0] == "slow":
        return
    _commits += 1
    kind, arg = spec
    if kind == "log":
        with open(arg, "a") as f:
            f.write(f"{os.getpid()} {_commits} {dst}\n")
    elif _commits == int(arg):
        os.kill(os.getpid(), signal.SIGKILL)


def commit_rename(src: Path | str, dst: Path | str) -> None:
    """Move ``src`` over ``dst`` in one atomic step (a commit point)."""
    _before_commit(dst)
    os.replace(src, dst)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2: Any = None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (``renameat2(RENAME_EXCHANGE)``); False where the system cannot."""
    global _renameat2
    if _renameat2 is None:
        try:
            fn = ctypes.CDLL(None, use_errno=True).renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError):
            _renameat2 = False
    if _renameat2 is False:
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


def install_dir(staging: Path, final: Path, aside: Path) -> Path | None:
    """Move the finished directory ``staging`` to ``final`` so that ``final`` is at every instant either
    the old directory or the new one.

    An older ``final`` is swapped with ``staging`` in one atomic exchange and then lies at
    ``staging``; where the file system cannot exchange, it is renamed to ``aside`` first (a
    rerun that finds ``final`` missing puts ``aside`` back). Returns where the old directory
    now lies (None when there was none); the caller removes it once its own commit is written.
    """
    if not final.exists():
        commit_rename(staging, final)
        return None
    _before_commit(final)
    if _exchange(staging, final):
        return staging
    aside.parent.mkdir(parents=True, exist_ok=True)
    commit_rename(final, aside)
    commit_rename(staging, final)
    return aside


def replace_dir(staging: Path, final: Path, aside: Path) -> None:
    """:func:`install_dir`, then remove the old directory."""
    old = install_dir(staging, final, aside)
    if old is not None:
        remove_tree(old)


def remove_tree(path: Path) -> None:
    """Remove a directory tree if it exists (leftovers of an interrupted run)."""
    shutil.rmtree(path, ignore_errors=True)


def is_leftover_temp(name: str) -> bool:
    """Whether ``name`` is the temporary file of an atomic write (``.<name>.<random>.tmp``)."""
    return name.startswith(".") and name.endswith(TEMP_SUFFIX) and name.count(".") >= 3


def remove_leftover_temps(directory: Path) -> list[str]:
    """Remove the temporary files that killed atomic writes left in ``directory``; returns their names.

    Call it only while holding the writer lock: a live writer's temporary files look the same.
    """
    removed: list[str] = []
    try:
        entries = list(os.scandir(directory))
    except FileNotFoundError:
        return removed
    for entry in entries:
        if is_leftover_temp(entry.name) and entry.is_file(follow_symlinks=False):
            Path(entry.path).unlink(missing_ok=True)
            removed.append(entry.name)
    return removed


def fsync_tree(path: Path) -> None:
    """fsync every file and directory below ``path`` (and ``path``): a directory written without fsync,
    made durable once before it is committed by a rename (nothing when not durable)."""
    if not _DURABLE:
        return
    for dirpath, _, files in os.walk(path):
        for name in files:
            fsync_file(Path(dirpath) / name)
        fsync_dir(Path(dirpath))


@contextlib.contextmanager
def held_temp_beside(path: Path | str) -> Iterator[Path]:
    """A new temporary file beside ``path`` (``.<name>.<random>.tmp``) for a writer that opens the file by its
    name (a library writing it from its own thread): while the block runs this process holds an exclusive
    ``flock`` on it, which the kernel drops when the process dies, however it dies, so that
    :func:`remove_dead_temps` tells a killed writer's leftover from a live writer's file. Commit it with
    :func:`commit_rename` inside the block (the lock goes with the file); it is removed when the block raises.
    The writer must write the file in place (open it with truncation), not replace it."""
    path = Path(path)
    while True:
        fd, tmp = _temp_beside(path)
        fcntl.flock(fd, fcntl.LOCK_EX)  # waits while a remover that found it a moment ago holds it
        try:
            ours = os.stat(tmp).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            ours = False  # that remover took it for a leftover: make another
        if ours:
            break
        os.close(fd)
    try:
        yield Path(tmp)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


def remove_dead_temps(path: Path | str) -> list[str]:
    """Remove the temporary files beside ``path`` (``.<name>.<random>.tmp``, see :func:`held_temp_beside`) that
    no live process holds: what writers of ``path`` that were killed left; returns their names. A live
    writer's file (its lock held) is left alone, so this needs no other lock."""
    path = Path(path)
    prefix = f".{path.name}."
    removed: list[str] = []
    try:
        entries = list(os.scandir(path.parent))
    except (FileNotFoundError, NotADirectoryError):
        return removed
    for entry in entries:
        rest = entry.name[len(prefix) : -len(TEMP_SUFFIX)]
        if not (entry.name.startswith(prefix) and is_leftover_temp(entry.name) and rest and "." not in rest):
            continue  # not a temporary file of this path (another file's, or a name of someone else's)
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            fd = os.open(entry.path, os.O_RDONLY | os.O_CLOEXEC)
        except FileNotFoundError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # a live writer's
            try:
                same = os.stat(entry.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                continue
            if same:
                os.unlink(entry.path)
                removed.append(entry.name)
        finally:
            os.close(fd)
    return removed


# --------------------------------------------------------------------------- a full disk


def is_disk_full(err: BaseException) -> bool:
    """Whether ``err`` says the file system is full (or the quota is used up)."""
    return isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT)


# how libraries that report a system error as text (Rust's io::Error) say the disk is full
_DISK_FULL_TEXTS = ("no space left on device", "os error 28", "storagefull", "disk quota exceeded", "os error 122")


def mentions_disk_full(text: str) -> bool:
    """Whether ``text`` (an error message, a library's log line) says the disk is full (or the quota used up):
    ``No space left on device (os error 28)``, ``Os { code: 28, kind: StorageFull, ... }``."""
    low = text.lower()
    return any(t in low for t in _DISK_FULL_TEXTS)


def caused_by_disk_full(err: BaseException) -> bool:
    """Whether ``err`` or an error it was raised from or while handling (``__cause__``, ``__context__``, and
    theirs) is a full disk: an ``ENOSPC`` / ``EDQUOT`` :class:`OSError`, or a message that says so
    (:func:`mentions_disk_full`: libraries in Rust or C++ that raise a ``RuntimeError`` with the text)."""
    seen: set[int] = set()
    todo: list[BaseException | None] = [err]
    while todo:
        e = todo.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if is_disk_full(e) or mentions_disk_full(str(e)):
            return True
        todo += [e.__cause__, e.__context__]
    return False


def nearly_full(path: Path | str, margin: int = 1 << 20) -> bool:
    """Whether the file system holding ``path`` has less than ``margin`` bytes free to this user (asked right
    after a write failed, before its partial output is removed: a writer whose error does not say why)."""
    free = free_bytes(path)
    return free is not None and free < margin


def free_bytes(path: Path | str) -> int | None:
    """Bytes free to this user on the file system holding ``path`` (or its nearest existing parent)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def human_bytes(n: float) -> str:
    """``n`` bytes as ``12.3 MB`` (powers of 1000, like ``df -H``)."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"


def disk_full_error(path: Path | str, needed: int | None, what: str = "") -> DiskFullError:
    """The one line for a write of about ``needed`` bytes to ``path`` that found the disk full.

    Call it after the failed write's partial output is removed, so the free space it names is
    what a rerun will find.
    """
    free = free_bytes(path)
    have = f"{human_bytes(free)} free there now" if free is not None else "the free space is unknown"
    need = f"about {human_bytes(needed)} needed" if needed else "more space needed"
    return DiskFullError(
        f"no space left on the device writing {what or path} ({path}): {need}, {have}; "
        "free space (or choose another output directory) and re-run the same command: what finished is kept"
    )


@contextlib.contextmanager
def disk_full_as_error(
    path: Path | str, needed: int | Callable[[], int | None] | None = None, what: str = ""
) -> Iterator[None]:
    """Within the block, an ``ENOSPC`` :class:`OSError` becomes :func:`disk_full_error` (``needed`` may be a
    callable, evaluated only then)."""
    try:
        yield
    except OSError as err:
        if not is_disk_full(err):
            raise
        raise disk_full_error(path, needed() if callable(needed) else needed, what) from err


# --------------------------------------------------------------------------- atomic files


def _temp_beside(path: Path) -> tuple[int, str]:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    _public(tmp)
    return fd, tmp


def write_bytes_atomic(path: Path, data: bytes, *, durable: bool | None = None) -> None:
    """Write ``data`` to a temp file beside ``path``, fsync (unless not durable), and rename over ``path``."""
    path = Path(path)
    sync = _DURABLE if durable is None else durable
    with disk_full_as_error(path, len(data)):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = _temp_beside(path)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                if sync:
                    os.fsync(f.fileno())
            commit_rename(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        if sync:
            fsync_dir(path.parent)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to a temp file in the same directory, fsync, and rename over ``path``."""
    write_bytes_atomic(Path(path), json_text(obj).encode())


def write_parquet_atomic(path: Path, table: pa.Table, **kwargs: Any) -> None:
    """Write a Parquet file via a temp file and rename."""
    path = Path(path)
    with disk_full_as_error(path, table.nbytes, what=f"table {path.name}"):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = _temp_beside(path)
        os.close(fd)
        try:
            pq.write_table(table, tmp, **kwargs)
            fsync_file(Path(tmp))
            commit_rename(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        fsync_dir(path.parent)


def json_text(obj: Any) -> str:
    """``obj`` as the JSON text :func:`write_json_atomic` writes (for a file of a directory committed as a whole)."""
    return json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n"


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
