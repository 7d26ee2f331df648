"""Shared click helpers for the sub-commands."""

from __future__ import annotations

import click

from huron_data.errors import UsageError


def parse_key_values(pairs, option: str) -> dict[str, str]:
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
