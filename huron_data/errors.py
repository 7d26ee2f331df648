"""The error hierarchy of huron-data.

Every user-facing error derives from :class:`HuronError`. Its message names the
file, topic or field concerned and says what to do; the CLI prints it as one line
(exit 1 for data errors, 2 for usage errors) instead of a traceback.
"""

from __future__ import annotations


class HuronError(Exception):
    """Root of all huron-data errors."""

    exit_code = 1


class UsageError(HuronError):
    """The user asked for something inconsistent (bad option, bad path)."""

    exit_code = 2


class ReaderError(HuronError):
    """A recording could not be opened or read."""


class ProfileError(HuronError):
    """Topic roles could not be resolved against a recording (missing, ambiguous, wrong type)."""

    exit_code = 2


class SchemaError(HuronError):
    """A table does not match its declared schema."""


class DatasetError(HuronError):
    """A dataset directory is missing, foreign, or of an unsupported format version."""


class ConvertError(HuronError):
    """An episode could not be converted."""


class ProcessingError(HuronError):
    """A processor (pedestrians, chain, graph, export) could not run on the given data."""


class DatasetBusyError(DatasetError):
    """Another process holds the writer lock of a dataset (or export directory); the message names it."""


class DiskFullError(HuronError):
    """A write ran out of space; the message names the path and about how much more space it needs."""


class ExecutorError(HuronError):
    """Tasks cannot run where the executor sends them (a cluster node that cannot see the data, no cluster)."""
