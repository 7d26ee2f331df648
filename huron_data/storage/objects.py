"""Conditional object operations: create only if absent, replace or delete only if unchanged.

Object stores have no rename, so a commit cannot be "write aside, then rename into
place". What they do have is the conditional write: S3's ``If-None-Match: *`` (create
only if absent) and ``If-Match: <etag>`` (replace or delete only the version one has
read), GCS's ``ifGenerationMatch``. Two writers that race for one object through these
operations cannot both win; the loser gets :class:`PreconditionFailed`. The manifest's
commit and the writer lease (:mod:`.lease`) are built on them.

``pyarrow.fs`` does not expose these headers, so S3 goes through botocore (``pip install
huron-data[s3]``) with the same credentials and endpoint as the pyarrow filesystem
(:func:`~.location.s3_arguments`). A local directory implements the same contract with
``O_EXCL`` creation and a short ``flock`` around compare-and-replace, so code above this
module has one path for both.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import os
import threading
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from huron_data.errors import DatasetError, UsageError
from huron_data.storage.location import Location, resolve, s3_arguments


class PreconditionFailed(DatasetError):
    """A conditional operation found the object created, changed or deleted by someone else in between."""


@dataclass(frozen=True)
class ObjectVersion:
    """The version of an object a conditional operation is relative to (S3's ETag, a local file's identity)."""

    tag: str


class ObjectStore(ABC):
    """The conditional operations on the objects of one location (a bucket prefix or a local directory).

    Keys are ``/``-separated paths relative to the store's location.
    """

    def __init__(self, location: Location) -> None:
        self.location = location

    @abstractmethod
    def read(self, key: str) -> tuple[bytes, ObjectVersion] | None:
        """The object's bytes and version, or None when there is no such object."""

    @abstractmethod
    def create(self, key: str, data: bytes) -> ObjectVersion:
        """Write the object only if there is none; :class:`PreconditionFailed` when there is."""

    @abstractmethod
    def replace(self, key: str, data: bytes, expected: ObjectVersion) -> ObjectVersion:
        """Overwrite the object only if it still is ``expected``; :class:`PreconditionFailed` otherwise."""

    @abstractmethod
    def delete(self, key: str, expected: ObjectVersion) -> None:
        """Delete the object only if it still is ``expected``; :class:`PreconditionFailed` otherwise (also
        when it is gone already)."""

    def where(self, key: str) -> str:
        return str(self.location.join(key))


class LocalObjectStore(ObjectStore):
    """A local directory with the object-store contract (``O_EXCL`` creation; compare-and-replace under a
    short ``flock`` of the store's ``.objects.lock``, then an atomic rename)."""

    _threads = threading.Lock()

    def __init__(self, location: Location) -> None:
        super().__init__(location)
        self.root = location.local_path

    def _path(self, key: str) -> Path:
        return self.root / key

    @staticmethod
    def _version(st: os.stat_result, data: bytes) -> ObjectVersion:
        digest = hashlib.blake2b(data, digest_size=8).hexdigest()
        return ObjectVersion(f"{st.st_ino}-{st.st_mtime_ns}-{st.st_size}-{digest}")

    @contextmanager
    def _exclusive(self) -> Iterator[None]:
        self.root.mkdir(parents=True, exist_ok=True)
        with self._threads:
            fd = os.open(self.root / ".objects.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
                yield
            finally:
                os.close(fd)

    def _read(self, key: str) -> tuple[bytes, ObjectVersion] | None:
        path = self._path(key)
        try:
            with open(path, "rb") as f:
                data = f.read()
                return data, self._version(os.fstat(f.fileno()), data)
        except FileNotFoundError:
            return None

    def read(self, key: str) -> tuple[bytes, ObjectVersion] | None:
        with self._exclusive():
            return self._read(key)

    def _write(self, key: str, data: bytes) -> ObjectVersion:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        got = self._read(key)
        if got is None:
            raise DatasetError(f"{path} vanished right after it was written")
        return got[1]

    def create(self, key: str, data: bytes) -> ObjectVersion:
        with self._exclusive():
            if self._path(key).exists():
                raise PreconditionFailed(f"{self.where(key)} exists already")
            return self._write(key, data)

    def replace(self, key: str, data: bytes, expected: ObjectVersion) -> ObjectVersion:
        with self._exclusive():
            current = self._read(key)
            if current is None or current[1] != expected:
                raise PreconditionFailed(f"{self.where(key)} changed since it was read")
            return self._write(key, data)

    def delete(self, key: str, expected: ObjectVersion) -> None:
        with self._exclusive():
            current = self._read(key)
            if current is None or current[1] != expected:
                raise PreconditionFailed(f"{self.where(key)} changed or went since it was read")
            self._path(key).unlink()


class S3ObjectStore(ObjectStore):
    """S3 (and S3-compatible servers) through botocore's conditional ``PutObject`` / ``DeleteObject``."""

    def __init__(self, location: Location) -> None:
        super().__init__(location)
        self.bucket = location.bucket
        self.prefix = location.key
        self._client = _s3_client(location)

    def _key(self, key: str) -> str:
        return f"{self.prefix.rstrip('/')}/{key}" if self.prefix else key

    def _call(self, op: str, key: str, **kwargs: Any) -> Any:
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            return getattr(self._client, op)(Bucket=self.bucket, Key=self._key(key), **kwargs)
        except ClientError as err:
            code = str(err.response.get("Error", {}).get("Code", ""))
            status = err.response.get("ResponseMetadata", {}).get("HTTPStatusCode")
            if code in ("PreconditionFailed", "ConditionalRequestConflict") or status in (409, 412):
                raise PreconditionFailed(f"{self.where(key)}: {code or status} (someone else wrote it)") from None
            if code in ("NoSuchKey", "404") or status == 404:
                raise FileNotFoundError(errno.ENOENT, "no such object", self.where(key)) from None
            if code in ("NoSuchBucket",):
                raise DatasetError(f"{self.where(key)}: no bucket {self.bucket!r}; create it first") from None
            if code in ("AccessDenied", "InvalidAccessKeyId", "SignatureDoesNotMatch", "403") or status == 403:
                raise DatasetError(
                    f"{self.where(key)}: access denied ({code}); check the credentials (AWS_* or --storage-option)"
                ) from None
            raise DatasetError(f"{self.where(key)}: {op} failed: {code or status}: {err}") from None
        except BotoCoreError as err:
            raise DatasetError(f"{self.where(key)}: cannot reach the object store: {err}") from None

    def read(self, key: str) -> tuple[bytes, ObjectVersion] | None:
        try:
            got = self._call("get_object", key)
        except FileNotFoundError:
            return None
        return got["Body"].read(), ObjectVersion(got["ETag"])

    def create(self, key: str, data: bytes) -> ObjectVersion:
        return ObjectVersion(self._call("put_object", key, Body=data, IfNoneMatch="*")["ETag"])

    def replace(self, key: str, data: bytes, expected: ObjectVersion) -> ObjectVersion:
        try:
            return ObjectVersion(self._call("put_object", key, Body=data, IfMatch=expected.tag)["ETag"])
        except FileNotFoundError:
            raise PreconditionFailed(f"{self.where(key)} went since it was read") from None

    def delete(self, key: str, expected: ObjectVersion) -> None:
        try:
            self._call("delete_object", key, IfMatch=expected.tag)
        except FileNotFoundError:
            raise PreconditionFailed(f"{self.where(key)} went since it was read") from None


def _s3_client(location: Location) -> Any:
    try:
        import botocore.config
        import botocore.session
    except ImportError:
        raise UsageError(
            f"{location.url}: writing to S3 needs botocore for its conditional writes: pip install 'huron-data[s3]'"
        ) from None
    args = s3_arguments(location.storage_options)
    session = botocore.session.Session()
    host = args.get("endpoint_override")
    return session.create_client(
        "s3",
        endpoint_url=f"{args.get('scheme', 'https')}://{host}" if host else None,
        region_name=args.get("region") or session.get_config_variable("region") or "us-east-1",
        aws_access_key_id=args.get("access_key"),
        aws_secret_access_key=args.get("secret_key"),
        aws_session_token=args.get("session_token"),
        config=botocore.config.Config(
            retries={"max_attempts": 3, "mode": "standard"},
            connect_timeout=args.get("connect_timeout", 10),
            read_timeout=args.get("request_timeout", 60),
            s3={"addressing_style": "virtual" if args.get("force_virtual_addressing") else "path"},
        ),
    )


def object_store(target: Location | str) -> ObjectStore:
    """The conditional operations of ``target``'s filesystem: S3 (``s3://``) or a local directory."""
    location = resolve(target) if not isinstance(target, Location) else target
    if location.is_local:
        return LocalObjectStore(location)
    if location.scheme == "s3":
        return S3ObjectStore(location)
    raise UsageError(
        f"{location.url}: writing needs conditional writes, which huron-data implements for s3:// and local paths; "
        f"read {location.scheme}:// datasets, write them to s3:// or a local directory"
    )


__all__ = ["LocalObjectStore", "ObjectStore", "ObjectVersion", "PreconditionFailed", "S3ObjectStore", "object_store"]
