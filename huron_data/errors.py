"""The error hierarchy of huron-data.

Every user-facing error derives from :class:`HuronError`. Its message names the
file, topic or field concerned and says what to do; the CLI prints it as one line
(exit 1 for data errors, 2 for usage errors) instead of a traceback.

A message that tells the user to set an option names it as the library's options do
(``pass recover=True``); it is a :class:`Message` of text and :class:`Hint` parts, so the
command line writes the same message with its flags (``pass --recover``) without parsing it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any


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


# --------------------------------------------------------------------------- messages that name options


class Placeholder(str):
    """A value the user fills in (``FILE``, ``W``, ``DIR``): written bare in both forms of a hint."""

    def __repr__(self) -> str:
        return str(self)


@dataclass(frozen=True)
class Hint:
    """An option a message tells the user to set: the options field, its value, and how the command line writes
    the value (``cli``): ``None`` renders it from the value (``{'scan': '/b'}`` -> ``scan=/b``, ``(W, H)`` ->
    ``WxH``; a bool is the flag alone), ``""`` is the flag alone.

    ``str()`` is the Python form (``topics={'scan': '/b'}``); :meth:`render` the command line's
    (``--topic scan=/b``) given the flag of the field, or the Python form when the command has none.
    """

    field: str
    value: Any
    cli: str | None = None

    def __str__(self) -> str:
        return f"{self.field}={self.value!r}"

    def render(self, flag: str | None) -> str:
        if flag is None:
            return str(self)
        if self.cli == "" or (self.cli is None and isinstance(self.value, bool)):
            return flag
        return f"{flag} {self.cli if self.cli is not None else _cli_value(self.value)}"


def _cli_value(value: Any) -> str:
    if isinstance(value, Mapping):
        return ",".join(f"{k}={_cli_value(v)}" for k, v in value.items())
    if isinstance(value, tuple):
        return "x".join(_cli_value(v) for v in value)
    if isinstance(value, list):
        return " ".join(_cli_value(v) for v in value)
    return str(value)


class Message(str):
    """A message built from text and :class:`Hint` parts. It is the ``str`` of its Python form
    (``pass recover=True``), so it goes wherever a message goes (an error's argument, a report's warning, an
    episode's reason, JSON); :meth:`render` writes the same message with a command's flags (``pass --recover``).
    A part that is itself a Message contributes its parts, so wrapping a message keeps its hints. Pickled with its
    parts: it crosses process boundaries (the runner's pool, Ray) as it is."""

    parts: tuple[str | Hint, ...]

    def __new__(cls, *parts: str | Hint) -> Message:
        flat: list[str | Hint] = []
        for part in parts:
            if isinstance(part, Message):
                flat.extend(part.parts)
            elif isinstance(part, (str, Hint)):
                flat.append(part)
            else:
                raise TypeError(f"a message is made of text and hints, not {type(part).__name__}")
        self = super().__new__(cls, "".join(str(p) for p in flat))
        self.parts = tuple(flat)
        return self

    @property
    def hints(self) -> tuple[Hint, ...]:
        return tuple(p for p in self.parts if isinstance(p, Hint))

    def render(self, flag_of: Callable[[str], str | None]) -> str:
        """The message with each hint written by ``flag_of(field)`` (the flag; None: the Python form)."""
        return "".join(p.render(flag_of(p.field)) if isinstance(p, Hint) else p for p in self.parts)

    def __reduce__(self) -> tuple[Any, ...]:
        return (Message, self.parts)


def message_of(err: BaseException) -> str:
    """An error's message: the :class:`Message` it was raised with (its hints kept), else ``str(err)``."""
    first = err.args[0] if len(err.args) == 1 else None
    return first if isinstance(first, Message) else str(err)
