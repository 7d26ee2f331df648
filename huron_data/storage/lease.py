"""The writer lock of a dataset on object storage: a lease object taken with a conditional write.

On a local disk the writer lock is an ``flock`` that the kernel releases when its holder
dies (:func:`huron_data.format.manifest.writer_lock`). An object store has no locks and
no notion of a dead process, so the lock there is a **lease**: one small JSON object
(``.writer.lease``) naming its holder (host, pid, a random token, the stage) and an
expiry. It is

- **taken** with a create-if-absent write: of two drivers racing for it exactly one gets it,
  the other learns who holds it and until when (:class:`~huron_data.errors.DatasetBusyError`);
- **kept** by renewing it (a replace-if-unchanged write) well before it expires, in a
  background thread while the run lasts (:meth:`Lease.kept`);
- **taken over** once expired: a driver that finds an expired lease replaces exactly that
  version, so of two drivers taking over one lease again only one wins;
- **released** with a delete-if-unchanged, so a holder that lost its lease never deletes
  the new holder's.

A holder that cannot renew in time (its process stalled, the network went) must stop
writing: :meth:`Lease.check` raises :class:`LeaseLost` once its own expiry has passed or
someone else's lease is in place, and the writer checks before every commit. The margin
between the renewal period (a third of the lease) and the expiry is what clock skew
between hosts may use up.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any

from huron_data.errors import DatasetBusyError, DatasetError
from huron_data.storage.objects import ObjectStore, ObjectVersion, PreconditionFailed

LEASE_KEY = ".writer.lease"
LEASE_FORMAT = "huron-lease"
DEFAULT_TTL_S = 60.0
Clock = Callable[[], float]


class LeaseLost(DatasetError):
    """This writer's lease expired or was taken over: it must not commit anything more."""


@dataclass(frozen=True)
class LeaseRecord:
    """What the lease object holds: who holds it, for what, since and until when (Unix seconds)."""

    token: str
    host: str
    pid: int
    stage: str
    acquired_s: float
    expires_s: float
    format: str = LEASE_FORMAT

    def to_bytes(self) -> bytes:
        return (json.dumps(asdict(self), sort_keys=True) + "\n").encode()

    @classmethod
    def from_bytes(cls, data: bytes, where: str) -> LeaseRecord:
        try:
            d = json.loads(data)
            return cls(
                token=str(d["token"]),
                host=str(d["host"]),
                pid=int(d["pid"]),
                stage=str(d["stage"]),
                acquired_s=float(d["acquired_s"]),
                expires_s=float(d["expires_s"]),
                format=str(d.get("format", LEASE_FORMAT)),
            )
        except (ValueError, KeyError, TypeError) as err:
            # unreadable: treat as expired long ago, so the next writer may take it over (and say so)
            return cls("", "?", 0, f"unreadable lease ({err})", 0.0, 0.0)

    def holder(self) -> str:
        return f"{self.stage} (pid {self.pid} on {self.host})"


class Lease:
    """A held lease on ``store``'s ``key``; made by :meth:`acquire`."""

    def __init__(
        self,
        store: ObjectStore,
        key: str,
        record: LeaseRecord,
        version: ObjectVersion,
        ttl_s: float,
        clock: Clock,
        taken_over: LeaseRecord | None = None,
    ) -> None:
        self.store = store
        self.key = key
        self.record = record
        self.version = version
        self.ttl_s = ttl_s
        self.clock = clock
        self.taken_over = taken_over
        self._lost: str | None = None
        self._guard = threading.Lock()

    @property
    def token(self) -> str:
        return self.record.token

    @classmethod
    def acquire(
        cls,
        store: ObjectStore,
        stage: str,
        *,
        key: str = LEASE_KEY,
        ttl_s: float = DEFAULT_TTL_S,
        clock: Clock = time.time,
        attempts: int = 5,
    ) -> Lease:
        """Take the lease, or take over an expired one; :class:`DatasetBusyError` naming the holder and when
        its lease ends when another writer holds it."""
        if not ttl_s > 0:
            raise ValueError(f"a lease lasts a positive time, got {ttl_s} s")
        token = uuid.uuid4().hex
        for _ in range(attempts):
            now = clock()
            mine = LeaseRecord(token, socket.gethostname(), os.getpid(), stage, now, now + ttl_s)
            try:
                return cls(store, key, mine, store.create(key, mine.to_bytes()), ttl_s, clock)
            except PreconditionFailed:
                pass
            found = store.read(key)
            if found is None:
                continue  # released between our create and our read: try again
            data, version = found
            theirs = LeaseRecord.from_bytes(data, store.where(key))
            if clock() < theirs.expires_s:
                raise DatasetBusyError(
                    f"{store.location} is being written by {theirs.holder()}, whose lease runs "
                    f"{theirs.expires_s - clock():.0f} s more; wait for it to finish (a writer that died leaves "
                    f"its lease to expire, then the next run takes over)"
                )
            try:
                return cls(store, key, mine, store.replace(key, mine.to_bytes(), version), ttl_s, clock, theirs)
            except PreconditionFailed:
                continue  # another driver took it over first; look again
        raise DatasetBusyError(f"{store.location}: could not take the writer lease in {attempts} attempts; re-run")

    def renew(self) -> None:
        """Extend the lease by its length from now; :class:`LeaseLost` when it expired or was taken over."""
        with self._guard:
            self._check_time()
            now = self.clock()
            renewed = LeaseRecord(
                self.record.token, self.record.host, self.record.pid, self.record.stage, self.record.acquired_s,
                now + self.ttl_s,
            )  # fmt: skip
            try:
                self.version = self.store.replace(self.key, renewed.to_bytes(), self.version)
            except PreconditionFailed:
                self._lost = "another writer took it over"
                raise LeaseLost(self._message()) from None
            self.record = renewed

    def check(self) -> None:
        """Raise :class:`LeaseLost` unless this lease is still held (before a commit). Checks the expiry
        locally and the object on the store."""
        with self._guard:
            self._check_time()
            found = self.store.read(self.key)
            if found is None or found[1] != self.version:
                self._lost = "it was taken over or removed"
                raise LeaseLost(self._message())

    def _check_time(self) -> None:
        if self._lost is None and self.clock() >= self.record.expires_s:
            self._lost = "it expired before it was renewed"
        if self._lost is not None:
            raise LeaseLost(self._message())

    def _message(self) -> str:
        return (
            f"{self.store.location}: this writer's lease ({self.record.stage}) is lost: {self._lost}; nothing more "
            "is committed; re-run to go on from the last commit"
        )

    def release(self) -> None:
        """Give the lease up (only the version this writer holds: a lease taken over stays its new holder's)."""
        with self._guard:
            if self._lost is not None:
                return
            try:
                self.store.delete(self.key, self.version)
            except PreconditionFailed:
                pass
            self._lost = "it was released"

    @contextmanager
    def kept(self, period_s: float | None = None) -> Iterator[Lease]:
        """Renew the lease every ``period_s`` (default a third of its length) in a background thread while the
        block runs, then release it. A renewal that fails marks the lease lost (:meth:`check` raises)."""
        period = self.ttl_s / 3 if period_s is None else period_s
        stop = threading.Event()

        def keep() -> None:
            while not stop.wait(period):
                try:
                    self.renew()
                except (LeaseLost, DatasetError, OSError) as err:
                    with self._guard:
                        self._lost = self._lost or f"a renewal failed ({err})"
                    return

        thread = threading.Thread(target=keep, name=f"lease {self.store.where(self.key)}", daemon=True)
        thread.start()
        try:
            yield self
        finally:
            stop.set()
            thread.join()
            self.release()


def describe(store: ObjectStore, key: str = LEASE_KEY, clock: Clock = time.time) -> dict[str, Any] | None:
    """Who holds the lease of ``store`` and for how long more (negative: expired), or None (for validate, info)."""
    found = store.read(key)
    if found is None:
        return None
    record = LeaseRecord.from_bytes(found[0], store.where(key))
    return {"holder": record.holder(), "token": record.token, "seconds_left": record.expires_s - clock()}


__all__ = ["DEFAULT_TTL_S", "LEASE_KEY", "Lease", "LeaseLost", "LeaseRecord", "describe"]
