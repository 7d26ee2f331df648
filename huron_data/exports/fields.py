"""The options every export format takes, declared once (:mod:`huron_data.options`): where the export goes and
which episodes. Each format's options class uses these for its ``out`` and ``episodes`` fields, so ``huron-data
export`` has one ``-o/--output`` and one ``--episodes`` whatever the format."""

from __future__ import annotations

from typing import Any

from huron_data.options import comma_list, option


def output_field() -> Any:
    """``out``: the export directory (required)."""
    return option(
        flag="--output",
        short="-o",
        metavar="DIRECTORY",
        help="Export directory: new, empty, or an earlier export of the format (its unchanged episodes are kept).",
    )


def episodes_field(default: tuple[str, ...] | None) -> Any:
    """``episodes``: the episodes to export, ``ID[,ID]`` on the command line (``default``: every complete one)."""
    return option(default, metavar="ID[,ID]", parse=comma_list, help="Episodes to export.", default_help="all")


__all__ = ["episodes_field", "output_field"]
