"""Byte ranges of remote objects: one request per read, and an optional bounded local cache.

A dataset's frames are byte ranges of its image MCAPs, found through the frames
index; a ROS 1 bag's messages are byte ranges of its chunks, found through its index.
On a local disk both are ``pread`` calls. On an object store each is one ranged GET:
:class:`RemoteFile` opens the object once (one HEAD, which gives its size) and then
issues no request of its own beyond the ranges asked for, and counts them
(``requests``, ``bytes_read``) for the benchmarks and the tests.

:class:`RangeCache` keeps ranges already fetched in a local directory, bounded in
bytes (least recently used first out), so a training loop's second epoch reads the
disk, not the network. Entries are written whole under a temporary name and renamed,
so a killed process never leaves a torn entry that a later read would take for data.
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path
from typing import Any

from huron_data.errors import DatasetError
from huron_data.storage.location import Location


class RemoteFile:
    """Positional reads of one object: opening is one HEAD, each :meth:`pread` one ranged GET (none when the
    cache has it). ``size``, when the caller's index knows it, is checked against the object's."""

    def __init__(self, location: Location, size: int | None = None, cache: RangeCache | None = None):
        self.location = location
        self.cache = cache
        try:
            self._file = location.filesystem.open_input_file(location.path)  # one HEAD: the object's size
        except FileNotFoundError:
            raise DatasetError(f"{location.url}: no such object") from None
        except OSError as err:
            raise DatasetError(f"cannot open {location.url}: {err}") from err
        self.requests = 1
        found = int(self._file.size())
        if size is not None and found != size:
            self._file.close()
            raise DatasetError(
                f"{location.url} holds {found} bytes where its index says {size}: it was replaced after the index "
                "was written; re-convert it"
            )
        size = found
        self.size = size
        self.bytes_read = 0
        self._lock = threading.Lock()

    def pread(self, n: int, offset: int) -> bytes:
        """``n`` bytes at ``offset`` (fewer at the end of the object), as ``os.pread`` gives them."""
        if n <= 0 or offset >= self.size:
            return b""
        n = min(n, self.size - offset)
        if self.cache is not None:
            hit = self.cache.get(self.location.url, self.size, offset, n)
            if hit is not None:
                return hit
        try:
            data = bytes(self._file.read_at(n, offset))
        except OSError as err:
            raise DatasetError(f"reading {n} bytes at byte {offset} of {self.location.url} failed: {err}") from err
        with self._lock:
            self.requests += 1
            self.bytes_read += len(data)
        if self.cache is not None and len(data) == n:
            self.cache.put(self.location.url, self.size, offset, data)
        return data

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RemoteFile:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class RangeCache:
    """Byte ranges of remote objects kept in ``directory``, at most ``max_bytes`` in all (LRU eviction).

    An entry is keyed by the object's URL, its size (a rewritten object of another size misses), the offset
    and the length. Safe between threads and processes sharing the directory: entries are renamed into place
    whole, and eviction tolerates entries another process removed first.
    """

    def __init__(self, directory: str | os.PathLike[str], max_bytes: int):
        if max_bytes <= 0:
            raise ValueError(f"a cache holds a positive number of bytes, got {max_bytes}")
        self.directory = Path(directory)
        self.max_bytes = int(max_bytes)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._bytes = sum(p.stat().st_size for p in self._entries())
        self.hits = 0
        self.misses = 0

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
            os.utime(path)  # recently used
        except FileNotFoundError:
            with self._lock:
                self.misses += 1
            return None
        if len(data) != length:  # another process is replacing it; treat as a miss
            with self._lock:
                self.misses += 1
            return None
        with self._lock:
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
            os.replace(tmp, path)
        except OSError:  # a full or read-only cache disk only costs speed
            tmp.unlink(missing_ok=True)
            return
        with self._lock:
            self._bytes += len(data)
            if self._bytes > self.max_bytes:
                self._evict()

    def _evict(self) -> None:
        entries = []
        for p in self._entries():
            try:
                st = p.stat()
            except FileNotFoundError:
                continue
            entries.append((st.st_mtime_ns, st.st_size, p))
        entries.sort()
        total = sum(size for _, size, _ in entries)
        target = self.max_bytes * 0.9  # leave room, so that not every put evicts
        for _, size, p in entries:
            if total <= target:
                break
            p.unlink(missing_ok=True)
            total -= size
        self._bytes = total

    @property
    def bytes(self) -> int:
        return self._bytes


__all__ = ["RangeCache", "RemoteFile"]
