"""A path or URL resolved once into a :class:`Location`: a ``pyarrow.fs`` filesystem and a path on it.

Local paths (and ``file://`` URLs) keep being plain local paths, so the local code
paths and their speed do not change. ``s3://bucket/key`` and ``gs://bucket/key``
open pyarrow's S3 and GCS filesystems; any other scheme pyarrow knows
(``hdfs://``, ...) goes through :meth:`pyarrow.fs.FileSystem.from_uri`.

Credentials and endpoints come from the usual environment: for S3 the AWS SDK's
chain (``AWS_ACCESS_KEY_ID`` / ``AWS_SECRET_ACCESS_KEY`` / ``AWS_SESSION_TOKEN``,
``AWS_PROFILE`` and ``~/.aws``, the instance metadata), ``AWS_REGION`` /
``AWS_DEFAULT_REGION`` and ``AWS_ENDPOINT_URL_S3`` / ``AWS_ENDPOINT_URL`` for an
S3-compatible server (MinIO, Ceph, a local test server); for GCS the Google
default credentials. ``storage_options`` (``--storage-option KEY=VALUE`` on the
command line) set anything else: the keyword arguments of
:class:`pyarrow.fs.S3FileSystem` / :class:`pyarrow.fs.GcsFileSystem`, given as
strings and converted to the argument's type, plus ``endpoint_url`` (a whole
``http://host:port`` URL) for S3.
"""

from __future__ import annotations

import atexit
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import urlsplit

from huron_data.errors import UsageError

OBJECT_STORES = ("s3", "gs", "gcs")
"""The schemes whose filesystems have no rename: writes use the conditional commit (:mod:`.objects`)."""

# the keyword arguments of pyarrow's filesystems that ``storage_options`` may set, and their types
_S3_OPTIONS: dict[str, type] = {
    "access_key": str,
    "secret_key": str,
    "session_token": str,
    "anonymous": bool,
    "region": str,
    "request_timeout": float,
    "connect_timeout": float,
    "scheme": str,
    "endpoint_override": str,
    "role_arn": str,
    "session_name": str,
    "external_id": str,
    "load_frequency": int,
    "allow_bucket_creation": bool,
    "force_virtual_addressing": bool,
    "tls_ca_file_path": str,
    "background_writes": bool,
}
_GCS_OPTIONS: dict[str, type] = {
    "anonymous": bool,
    "access_token": str,
    "target_service_account": str,
    "credential_token_expiration": str,
    "default_bucket_location": str,
    "scheme": str,
    "endpoint_override": str,
    "retry_time_limit": float,
    "project_id": str,
}


def is_url(target: str | os.PathLike[str]) -> bool:
    """Whether ``target`` names a place on a remote filesystem (a ``scheme://`` URL other than ``file://``)."""
    text = os.fspath(target)
    scheme, sep, _ = text.partition("://")
    return bool(sep) and scheme.isidentifier() and scheme.lower() != "file"


@dataclass(frozen=True)
class Location:
    """A place on a filesystem: ``url`` as the user reads it, ``path`` on ``filesystem``.

    Locations are values: :meth:`join` makes a child, ``str()`` gives the URL (the plain path for a local
    one), and a location pickles to another process, which opens its own filesystem from ``storage_options``.
    """

    url: str
    scheme: str
    path: str
    storage_options: Mapping[str, str] = field(default_factory=dict, compare=False)

    @property
    def is_local(self) -> bool:
        return self.scheme == "file"

    @property
    def is_object_store(self) -> bool:
        """Whether the filesystem is an object store: no rename, no append, no locks; conditional writes."""
        return self.scheme in OBJECT_STORES

    @property
    def local_path(self) -> Path:
        """The local path; a :class:`UsageError` for a remote location (code that needs a local file says so)."""
        if not self.is_local:
            raise UsageError(f"{self.url} is not on a local disk; this operation needs a local path")
        return Path(self.path)

    @property
    def name(self) -> str:
        return PurePosixPath(self.path).name

    @property
    def bucket(self) -> str:
        """The bucket of an object-store location (the first part of its path)."""
        return self.path.split("/", 1)[0]

    @property
    def key(self) -> str:
        """The object key inside the bucket of an object-store location ('' for the bucket itself)."""
        parts = self.path.split("/", 1)
        return parts[1] if len(parts) > 1 else ""

    @property
    def filesystem(self) -> Any:
        """The ``pyarrow.fs`` filesystem (one per process and set of options, opened on first use)."""
        return _filesystem(self.scheme, self.url, _frozen(self.storage_options))

    def join(self, *parts: str) -> Location:
        """The location of ``parts`` below this one."""
        rel = "/".join(p.strip("/") for p in parts if p.strip("/"))
        if not rel:
            return self
        if self.is_local:
            child = str(Path(self.path, rel))
            return Location(child, "file", child, self.storage_options)
        return Location(
            f"{self.url.rstrip('/')}/{rel}", self.scheme, f"{self.path.rstrip('/')}/{rel}", self.storage_options
        )

    def __truediv__(self, part: str) -> Location:
        """``location / "name"``: :meth:`join`, as a :class:`~pathlib.Path` joins (a dataset's ``root`` on object
        storage is its location)."""
        return self.join(part)

    @property
    def parent(self) -> Location:
        if self.is_local:
            up = str(Path(self.path).parent)
            return Location(up, "file", up, self.storage_options)
        path = self.path.rstrip("/").rsplit("/", 1)[0]
        url = self.url.rstrip("/").rsplit("/", 1)[0]
        return Location(url, self.scheme, path, self.storage_options)

    def __str__(self) -> str:
        return self.url

    def __fspath__(self) -> str:
        """A local location is a path (``open()``, ``Path()`` take it); a remote one has no local path."""
        return str(self.local_path)


def resolve(target: str | os.PathLike[str] | Location, storage_options: Mapping[str, str] | None = None) -> Location:
    """``target`` (a local path, a ``file://`` URL or a remote URL) as a :class:`Location`. ``storage_options``
    are checked here: an unknown key, or a value of the wrong type, is a :class:`UsageError` naming it."""
    if isinstance(target, Location):
        return target if storage_options is None else Location(target.url, target.scheme, target.path, storage_options)
    options = dict(storage_options or {})
    text = os.fspath(target)
    if not is_url(text):
        if text.startswith("file://"):
            text = urlsplit(text).path
        if options:
            raise UsageError(f"--storage-option applies to URLs (s3://, gs://), not to the local path {text}")
        path = str(Path(text).absolute())
        return Location(path, "file", path)
    parts = urlsplit(text)
    scheme = parts.scheme.lower()
    if scheme in OBJECT_STORES:
        if not parts.netloc:
            raise UsageError(f"{text}: an {scheme}:// URL names a bucket, e.g. {scheme}://my-bucket/huron")
        if parts.query or parts.fragment:
            raise UsageError(f"{text}: object-store URLs take no ?query or #fragment; give storage options instead")
        _check_options(scheme, options)
        path = f"{parts.netloc}{parts.path}".rstrip("/")
        url = f"{'gs' if scheme == 'gcs' else scheme}://{path}"
        return Location(url, "gs" if scheme == "gcs" else scheme, path, options)
    # another filesystem pyarrow knows (hdfs://host:port/path, ...): the path is the URL's
    return Location(text.rstrip("/"), scheme, parts.path.rstrip("/") or "/", options)


def _check_options(scheme: str, options: Mapping[str, str]) -> None:
    known = dict(_S3_OPTIONS, endpoint_url=str) if scheme == "s3" else _GCS_OPTIONS
    for key, value in options.items():
        if key not in known:
            names = ", ".join(sorted(known))
            raise UsageError(f"--storage-option {key}={value}: {scheme}:// takes no option {key!r}; known: {names}")
        _convert(key, value, known[key])


def _convert(key: str, value: str, kind: type) -> Any:
    if kind is bool:
        lowered = str(value).strip().lower()
        if lowered in ("1", "true", "yes", "on"):
            return True
        if lowered in ("0", "false", "no", "off"):
            return False
        raise UsageError(f"--storage-option {key}={value}: expects true or false")
    if kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            raise UsageError(f"--storage-option {key}={value}: expects a number") from None
    return str(value)


def parse_storage_options(pairs: Iterable[str]) -> dict[str, str]:
    """``KEY=VALUE`` strings (``--storage-option``) into a mapping; a malformed item is a :class:`UsageError`."""
    out: dict[str, str] = {}
    for item in pairs:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--storage-option expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def _frozen(options: Mapping[str, str]) -> tuple[tuple[str, str], ...]:
    return tuple(sorted(options.items()))


_FILESYSTEMS: dict[tuple[Any, ...], Any] = {}


def _release_filesystems() -> None:
    """At exit, before pyarrow finalizes its S3 and GCS clients (its own exit handler, registered earlier, runs
    later): drop the filesystems kept here, so that none is destroyed after its client was (an abort at exit)."""
    import gc

    _FILESYSTEMS.clear()
    gc.collect()


def _filesystem(scheme: str, url: str, options: tuple[tuple[str, str], ...]) -> Any:
    import pyarrow.fs as pafs

    if not _FILESYSTEMS or _FILESYSTEMS.keys() == {("file",)}:
        atexit.unregister(_release_filesystems)  # once: registered after pyarrow.fs, which registers its own
        atexit.register(_release_filesystems)

    key: tuple[Any, ...] = (os.getpid(), scheme, options) if scheme != "file" else ("file",)
    if scheme not in OBJECT_STORES and scheme != "file":
        key = (os.getpid(), scheme, urlsplit(url).netloc, options)  # one filesystem per host, for every path on it
    fs = _FILESYSTEMS.get(key)
    if fs is not None:
        return fs
    given = dict(options)
    if scheme == "file":
        fs = pafs.LocalFileSystem()
    elif scheme == "s3":
        fs = pafs.S3FileSystem(**s3_arguments(given))
    elif scheme == "gs":
        fs = pafs.GcsFileSystem(**{k: _convert(k, v, _GCS_OPTIONS[k]) for k, v in given.items()})
    else:
        fs, _ = pafs.FileSystem.from_uri(url)
    _FILESYSTEMS[key] = fs
    return fs


def s3_arguments(given: Mapping[str, str]) -> dict[str, Any]:
    """The keyword arguments of :class:`pyarrow.fs.S3FileSystem` for ``storage_options`` and the environment:
    ``endpoint_url`` (or ``AWS_ENDPOINT_URL_S3`` / ``AWS_ENDPOINT_URL``) becomes ``endpoint_override`` and
    ``scheme``; the region falls back to ``AWS_REGION`` / ``AWS_DEFAULT_REGION``."""
    args = {k: _convert(k, v, _S3_OPTIONS[k]) for k, v in given.items() if k != "endpoint_url"}
    endpoint = given.get("endpoint_url") or os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL")
    if endpoint and "endpoint_override" not in args:
        parts = urlsplit(endpoint if "://" in endpoint else f"https://{endpoint}")
        args["endpoint_override"] = parts.netloc
        args.setdefault("scheme", parts.scheme)
    region = os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION")
    if region and "region" not in args:
        args["region"] = region
    return args


def endpoint_url(location: Location) -> str | None:
    """The ``http(s)://host:port`` of the S3 endpoint a location talks to (None: AWS's own)."""
    args = s3_arguments(location.storage_options)
    host = args.get("endpoint_override")
    return f"{args.get('scheme', 'https')}://{host}" if host else None


__all__ = ["OBJECT_STORES", "Location", "endpoint_url", "is_url", "parse_storage_options", "resolve", "s3_arguments"]
