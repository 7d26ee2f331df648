"""Reading objects of a remote location, and what a failure to reach them means to the user.

``pyarrow.fs`` reports every failure of an object store as an ``OSError`` whose text
carries the SDK's error (``AWS Error ACCESS_DENIED during HeadObject operation``,
``curlCode: 7, Could not connect to server``), and a missing bucket as a missing
object. :func:`explain` turns that into one :class:`StorageError` line naming the URL
and what to do: an unreachable endpoint, refused credentials, a bucket that does not
exist. :func:`read_object`, :func:`object_size` and :func:`list_objects` are the reads
the dataset reader and ``validate`` make besides byte ranges (:mod:`.ranged`).
"""

from __future__ import annotations

import re
from typing import Any

from huron_data.errors import DatasetError
from huron_data.storage.location import Location, endpoint_url

_DENIED = re.compile(
    r"ACCESS_DENIED|AccessDenied|InvalidAccessKeyId|SignatureDoesNotMatch|ExpiredToken|InvalidToken|"
    r"InvalidClientTokenId|UNRECOGNIZED_CLIENT|Forbidden|PERMISSION_DENIED|Unauthorized"
)
_SLOW = re.compile(r"curlCode: 28|Timeout was reached|Operation too slow|REQUEST_TIMEOUT|RequestTimeout")
_UNREACHABLE = re.compile(
    r"NETWORK_CONNECTION|curlCode|Could not connect|Couldn't connect|Couldn't resolve|Could not resolve|"
    r"Connection refused|timed out|UNAVAILABLE|SERVICE_UNAVAILABLE|Failed to connect"
)
_NO_BUCKET = re.compile(r"NoSuchBucket|NO_SUCH_BUCKET|bucket does not exist", re.IGNORECASE)


class StorageError(DatasetError):
    """An object store that cannot be reached, refuses the credentials, or has no bucket or object where a dataset
    should be; the message names the URL and what to do."""


def endpoint_of(location: Location) -> str:
    """The endpoint a location talks to, as the user would name it (``http://127.0.0.1:9000``, ``AWS S3``)."""
    if location.scheme == "s3":
        return endpoint_url(location) or "AWS S3"
    if location.scheme == "gs":
        return location.storage_options.get("endpoint_override") or "Google Cloud Storage"
    return location.scheme


def _detail(err: BaseException) -> str:
    """The SDK's own words, on one line: the part after ``Detail:`` or the error's text, at most 160 characters."""
    text = " ".join(str(err).split())
    text = re.sub(r"^When [^:]*: ", "", text)  # "When reading information for key ... in bucket ...": the URL says it
    for marker in ("Details: ", "Detail: "):
        if marker in text:
            text = text.split(marker, 1)[1]
            break
    return text if len(text) <= 160 else text[:157] + "..."


def explain(location: Location, err: BaseException, doing: str = "reading") -> StorageError:
    """One line for a failed access to ``location`` (``doing``: what was being done): what happened and what to do."""
    text = str(err)
    where = location.url
    if _SLOW.search(text):
        return StorageError(
            f"the object store at {endpoint_of(location)} did not answer in time {doing} {where} ({_detail(err)}): "
            "it is overloaded or far away; retry, or allow more time (--storage-option request_timeout=SECONDS, "
            "connect_timeout=SECONDS)"
        )
    if _UNREACHABLE.search(text):
        option = "endpoint_url=URL" if location.scheme == "s3" else "endpoint_override=HOST:PORT"
        env = " or AWS_ENDPOINT_URL" if location.scheme == "s3" else ""
        return StorageError(
            f"cannot reach the object store at {endpoint_of(location)} {doing} {where} ({_detail(err)}): check that "
            f"the server is up and the endpoint is right (--storage-option {option}{env})"
        )
    if _DENIED.search(text):
        if location.scheme == "s3":
            how = (
                "AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, AWS_PROFILE, or --storage-option access_key=... "
                "secret_key=..."
            )
        else:
            how = "GOOGLE_APPLICATION_CREDENTIALS, or --storage-option access_token=..."
        return StorageError(
            f"access denied {doing} {where} at {endpoint_of(location)} ({_detail(err)}): the credentials are wrong, "
            f"expired or may not read bucket {location.bucket!r}; set them ({how})"
        )
    if _NO_BUCKET.search(text):
        return missing_bucket(location)
    return StorageError(f"{doing} {where} failed at {endpoint_of(location)} ({_detail(err)})")


def missing_bucket(location: Location) -> StorageError:
    return StorageError(
        f"{location.url}: there is no bucket {location.bucket!r} at {endpoint_of(location)}; check the URL (and the "
        "endpoint, --storage-option endpoint_url=...), or create the bucket"
    )


def bucket_exists(location: Location) -> bool:
    """Whether the bucket of an object-store location exists (one HEAD of the bucket); access errors are explained."""
    import pyarrow.fs as pafs

    try:
        info = location.filesystem.get_file_info(location.bucket)
    except OSError as err:
        raise explain(location, err, "looking for the bucket of") from err
    return bool(info.type != pafs.FileType.NotFound)


def read_object(location: Location) -> bytes | None:
    """The whole object at ``location`` (one HEAD, one GET), or None when there is none."""
    try:
        with location.filesystem.open_input_stream(location.path, compression=None) as f:
            return bytes(f.read())
    except FileNotFoundError:
        return None
    except OSError as err:
        raise explain(location, err) from err


def object_size(location: Location) -> int | None:
    """The size of the object at ``location`` (one HEAD), or None when there is none."""
    import pyarrow.fs as pafs

    try:
        info = location.filesystem.get_file_info(location.path)
    except OSError as err:
        raise explain(location, err) from err
    return int(info.size) if info.type == pafs.FileType.File else None


def list_objects(location: Location) -> dict[str, int]:
    """Every object below ``location`` (its ``/``-separated path relative to it -> its size), from a listing (one
    request per thousand objects on S3); empty when there is none."""
    import pyarrow.fs as pafs

    prefix = location.path.rstrip("/")
    try:
        infos: list[Any] = location.filesystem.get_file_info(
            pafs.FileSelector(prefix, recursive=True, allow_not_found=True)
        )
    except OSError as err:
        raise explain(location, err, "listing") from err
    return {
        info.path[len(prefix) + 1 :]: int(info.size)
        for info in infos
        if info.type == pafs.FileType.File and info.path.startswith(prefix + "/")
    }


__all__ = [
    "StorageError",
    "bucket_exists",
    "endpoint_of",
    "explain",
    "list_objects",
    "missing_bucket",
    "object_size",
    "read_object",
]
