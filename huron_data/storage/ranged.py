"""Byte ranges of remote objects: one request per read, and an optional bounded local cache.

A dataset's frames are byte ranges of its image MCAPs, found through the frames
index; a ROS 1 bag's messages are byte ranges of its chunks, found through its index.
On a local disk both are ``pread`` calls. On an object store each is one ranged GET:
:class:`RemoteFile` opens the object once (one HEAD, which gives its size) and then
issues no request of its own beyond the ranges asked for, and counts them
(``requests``, ``bytes_read``) for the benchmarks and the tests. :meth:`RemoteFile.as_file`
gives the same reads as a seekable file object, which ``pyarrow.parquet`` reads a
table's footer and column chunks through (so a table read fetches only the columns
asked for, and goes through the cache too).

:class:`RangeCache` keeps ranges already fetched in a local directory, bounded in
bytes (least recently used first out), so a training loop's second epoch reads the
disk, not the network. Entries are written whole under a temporary name and renamed,
so a killed process never leaves a torn entry that a later read would take for data;
the bytes held are counted in the directory's lock file under an exclusive ``flock``,
so the bound holds for every process that shares the directory (data-loader workers).
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from huron_data.errors import DatasetError
from huron_data.storage.access import StorageError, explain
from huron_data.storage.location import Location

CHUNK = 8 * 1024 * 1024
"""The size of each GET when a whole object is read (:meth:`RemoteFile.iter_chunks`)."""
SMALL_OBJECT = 64 * 1024
"""Tables up to this size are fetched whole in one GET: pyarrow reads this much of a Parquet file's end for its
footer anyway (its footer read size), so fetching the rest with it saves the requests for the column chunks."""


class MissingObject(StorageError):
    """There is no object at the location (a file of a dataset that its inventory lists, say)."""


class ObjectChanged(DatasetError):
    """The object is not of the size its index says: it was replaced after the index was written."""

    def __init__(self, location: Location, found: int, expected: int) -> None:
        self.found, self.expected = found, expected
        super().__init__(
            f"{location.url} holds {found} bytes where its index says {expected}: it was replaced after the index "
            "was written; re-convert it"
        )


class RemoteFile:
    """Positional reads of one object: opening is one HEAD, each :meth:`pread` one ranged GET (none when the
    cache has it). ``size``, when the caller's index knows it, is checked against the object's.

    With ``defer=True`` (``size`` given) the object is opened at the first read the cache cannot serve, so reads
    that the cache holds cost no request at all (a second epoch); the size is checked then.
    """

    def __init__(
        self, location: Location, size: int | None = None, cache: RangeCache | None = None, *, defer: bool = False
    ) -> None:
        if defer and size is None:
            raise ValueError("a deferred RemoteFile needs the object's size")
        self.location = location
        self.cache = cache
        self.requests = 0
        self.bytes_read = 0
        self._lock = threading.Lock()
        self._file: Any = None
        self._expected = size
        self.size: int = size if size is not None else 0
        if not defer:
            self._open()

    def _open(self) -> Any:
        with self._lock:
            if self._file is not None:
                return self._file
            try:
                f = self.location.filesystem.open_input_file(self.location.path)  # one HEAD: the object's size
            except FileNotFoundError:
                raise MissingObject(f"{self.location.url}: no such object") from None
            except OSError as err:
                raise explain(self.location, err, "opening") from err
            self.requests += 1
            found = int(f.size())
            if self._expected is not None and found != self._expected:
                f.close()
                raise ObjectChanged(self.location, found, self._expected)
            self.size = found
            self._file = f
            return f

    @property
    def is_open(self) -> bool:
        """Whether the object was opened (its HEAD made): always, unless deferred and every read was cached."""
        return self._file is not None

    def pread(self, n: int, offset: int) -> bytes:
        """``n`` bytes at ``offset`` (fewer at the end of the object), as ``os.pread`` gives them."""
        if n <= 0 or offset >= self.size:
            return b""
        n = min(n, self.size - offset)
        if self.cache is not None:
            hit = self.cache.get(self.location.url, self.size, offset, n)
            if hit is not None:
                return hit
        data = self._fetch(n, offset)
        if self.cache is not None and len(data) == n:
            self.cache.put(self.location.url, self.size, offset, data)
        return data

    def _fetch(self, n: int, offset: int) -> bytes:
        f = self._file if self._file is not None else self._open()
        try:
            data = bytes(f.read_at(n, offset))
        except OSError as err:
            raise explain(self.location, err, f"reading {n} bytes at byte {offset} of") from err
        with self._lock:
            self.requests += 1
            self.bytes_read += len(data)
        return data

    def iter_chunks(self, chunk: int = CHUNK) -> Iterator[bytes]:
        """The whole object in order, ``chunk`` bytes per GET, past the cache (a checksum of a whole file)."""
        if self._file is None:
            self._open()
        for offset in range(0, self.size, chunk):
            yield self._fetch(min(chunk, self.size - offset), offset)

    def read_all(self) -> bytes:
        """The whole object (one GET per :data:`CHUNK`; through the cache)."""
        if self.size <= CHUNK:
            return self.pread(self.size, 0)
        return b"".join(self.pread(CHUNK, offset) for offset in range(0, self.size, CHUNK))

    def as_file(self) -> RangeReader:
        """A read-only, seekable file object over this object whose every ``read`` is one :meth:`pread`."""
        return RangeReader(self)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> RemoteFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RangeReader(io.RawIOBase):
    """A :class:`RemoteFile` as a file object (for ``pyarrow.parquet``, ``mcap``): each ``read(n)`` is one ranged
    read at the position, which ``seek`` moves without a request."""

    def __init__(self, remote: RemoteFile) -> None:
        super().__init__()
        self.remote = remote
        self._pos = 0

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        if whence == io.SEEK_SET:
            pos = offset
        elif whence == io.SEEK_CUR:
            pos = self._pos + offset
        elif whence == io.SEEK_END:
            pos = self.remote.size + offset
        else:
            raise ValueError(f"invalid whence {whence}")
        if pos < 0:
            raise ValueError(f"negative seek position {pos}")
        self._pos = pos
        return pos

    def read(self, size: int | None = -1) -> bytes:
        n = self.remote.size - self._pos if size is None or size < 0 else size
        data = self.remote.pread(n, self._pos)
        self._pos += len(data)
        return data

    def readall(self) -> bytes:
        return self.read(-1)

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        data = self.read(len(view))
        view[: len(data)] = data
        return len(data)

    def size(self) -> int:
        return self.remote.size


class RangeCache:
    """Byte ranges of remote objects kept in ``directory``, at most ``max_bytes`` in all (LRU eviction).

    An entry is keyed by the object's URL, its size (a rewritten object of another size misses), the offset
    and the length. Safe between threads and processes sharing the directory: entries are renamed into place
    whole, the bytes held are counted in ``.lock`` under an exclusive ``flock`` (so the bound holds across the
    processes), and eviction tolerates entries another process removed first.
    """

    LOCK = ".lock"

    def __init__(self, directory: str | os.PathLike[str], max_bytes: int) -> None:
        if max_bytes <= 0:
            raise ValueError(f"a cache holds a positive number of bytes, got {max_bytes}")
        self.directory = Path(directory)
        self.max_bytes = int(max_bytes)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.hits = 0
        self.misses = 0
        self._pid = -1
        self._lock = threading.Lock()
        self._fd = -1

    def _entries(self) -> list[Path]:
        return [p for p in self.directory.glob("*.range") if p.is_file()]

    def _path(self, url: str, size: int, offset: int, length: int) -> Path:
        digest = hashlib.sha256(f"{url}\0{size}\0{offset}\0{length}".encode()).hexdigest()[:40]
        return self.directory / f"{digest}.range"

    def get(self, url: str, size: int, offset: int, length: int) -> bytes | None:
        path = self._path(url, size, offset, length)
        try:
            with open(path, "rb") as f:
                data = f.read()
        except FileNotFoundError:
            self.misses += 1
            return None
        if len(data) != length:  # damaged by hand: a miss, never data
            self.misses += 1
            return None
        try:
            os.utime(path)  # recently used
        except FileNotFoundError:
            pass  # evicted by another process meanwhile: the bytes read are still the entry's
        self.hits += 1
        return data

    def put(self, url: str, size: int, offset: int, data: bytes) -> None:
        if len(data) > self.max_bytes:
            return
        path = self._path(url, size, offset, len(data))
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            with open(tmp, "wb") as f:
                f.write(data)
            with self._locked() as fd:
                total = self._total(fd)
                try:
                    total -= path.stat().st_size  # the same range put by another process: replaced, not added
                except FileNotFoundError:
                    pass
                os.replace(tmp, path)
                total += len(data)
                if total > self.max_bytes:
                    total = self._evict()
                self._store_total(fd, total)
        except OSError:  # a full or read-only cache disk only costs speed
            tmp.unlink(missing_ok=True)

    @contextmanager
    def _locked(self) -> Iterator[int]:
        """The lock file's descriptor, held exclusively by this thread and process."""
        if self._pid != os.getpid():  # a forked child: its own lock and descriptor
            self._lock = threading.Lock()
            self._fd = -1
            self._pid = os.getpid()
        with self._lock:
            if self._fd < 0:
                self._fd = os.open(self.directory / self.LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            fcntl.flock(self._fd, fcntl.LOCK_EX)
            try:
                yield self._fd
            finally:
                fcntl.flock(self._fd, fcntl.LOCK_UN)

    def _total(self, fd: int) -> int:
        """The bytes the entries hold, as counted in the lock file (counted afresh when it holds no number)."""
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else self._scan()

    @staticmethod
    def _store_total(fd: int, total: int) -> None:
        data = f"{total}\n".encode()
        os.pwrite(fd, data, 0)
        os.ftruncate(fd, len(data))

    def _scan(self) -> int:
        total = 0
        for p in self._entries():
            try:
                total += p.stat().st_size
            except FileNotFoundError:
                continue
        return total

    def _evict(self) -> int:
        """Remove the least recently used entries down to 90% of the bound (so that not every put evicts);
        the bytes left."""
        entries = []
        for p in self._entries():
            try:
                st = p.stat()
            except FileNotFoundError:
                continue
            entries.append((st.st_mtime_ns, st.st_size, p))
        entries.sort()
        total = sum(size for _, size, _ in entries)
        target = self.max_bytes * 0.9
        for _, size, p in entries:
            if total <= target:
                break
            p.unlink(missing_ok=True)
            total -= size
        return total

    @property
    def bytes(self) -> int:
        """The bytes the cache holds now (all processes' entries)."""
        with self._locked() as fd:
            total = self._total(fd)
            self._store_total(fd, total)
            return total


__all__ = ["CHUNK", "SMALL_OBJECT", "MissingObject", "ObjectChanged", "RangeCache", "RangeReader", "RemoteFile"]
