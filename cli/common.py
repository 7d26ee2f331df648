"""Shared click helpers for the sub-commands."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from functools import partial

import click

from huron_data.errors import UsageError


def parse_key_values(pairs: Iterable[str] | None, option: str) -> dict[str, str]:
    """``KEY=VALUE`` strings into a dict; a malformed item names the option."""
    out = {}
    for item in pairs or ():
        if "=" not in item:
            raise UsageError(f"{option} expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        if not key:
            raise UsageError(f"{option} expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


workers_option = click.option(
    "--workers", "-j", type=click.IntRange(1, 256), default=1, show_default=True, help="Parallel worker processes."
)


def flag_of(command: click.Command, flags: Mapping[str, str], option: str) -> str | None:
    """The command-line flag of a stage option: ``flags[option]``, else the click option of that name."""
    if option in flags:
        return flags[option]
    for param in command.params:
        if param.name == option and isinstance(param, click.Option):
            return max(param.opts, key=len)
    return None


# how library messages name options (in Python terms), and the same hint on the command line
Render = Callable[[str, "re.Match[str]"], str]
_HINTS: tuple[tuple[re.Pattern[str], Render], ...] = (
    (
        re.compile(r"\b([a-z_]+)=\{'([^']*)': '([^']*)'\}"),
        lambda flag, m: f"{flag} {m[2]}={m[3]}",
    ),  # topics={'r': '/t'}
    (re.compile(r"\b([a-z_]+)=\{'([^']*)': \((\w+), (\w+)\)\}"), lambda flag, m: f"{flag} {m[2]}={m[3]}x{m[4]}"),
    (re.compile(r"\b([a-z_]+)=True\b"), lambda flag, m: flag),  # recover=True
    (re.compile(r"\b([a-z_]+)=([A-Z][A-Z_]*)\b"), lambda flag, m: f"{flag} {m[2]}"),  # profile=FILE
)


def with_flags(message: str, command: click.Command, flags: Mapping[str, str]) -> str:
    """``message`` with the option hints of the library (``recover=True``, ``topics={'scan': '/b'}``,
    ``profile=FILE``) written as this command's flags (``--recover``, ``--topic scan=/b``, ``--profile FILE``)."""
    for pattern, render in _HINTS:
        message = pattern.sub(partial(_replace, render, command, flags), message)
    return message


def _replace(render: Render, command: click.Command, flags: Mapping[str, str], m: re.Match[str]) -> str:
    flag = flag_of(command, flags, m[1])
    return render(flag, m) if flag is not None else m[0]
