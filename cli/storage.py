"""``--storage-option KEY=VALUE`` (repeatable): what the environment does not say about a dataset URL's store."""

from __future__ import annotations

from collections.abc import Callable
from functools import wraps
from typing import Any

import click

from huron_data.storage.location import parse_storage_options

_HELP = (
    "For a dataset URL (s3://, gs://): an option of its filesystem, e.g. endpoint_url=http://127.0.0.1:9000, "
    "region=eu-west-1, anonymous=true, access_key=... (repeatable). Credentials and the endpoint come from the "
    "environment otherwise (AWS_*, AWS_ENDPOINT_URL, a profile)."
)


def with_storage_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--storage-option KEY=VALUE`` to a command; the command function gets them as one ``storage_options``
    dict (None when none was given). A malformed item is a usage error naming the flag; an unknown key is one when
    the URL is resolved (:func:`huron_data.storage.location.resolve`)."""

    @wraps(command)
    def run(*args: Any, **kwargs: Any) -> Any:
        given = kwargs.pop("storage_option")
        return command(*args, storage_options=parse_storage_options(given) if given else None, **kwargs)

    return click.option("--storage-option", "storage_option", multiple=True, metavar="KEY=VALUE", help=_HELP)(run)


__all__ = ["with_storage_options"]
