"""Exports of a converted dataset into the layouts that other training code reads.

Each format is one module with one entry point, registered in :data:`FORMATS`
and imported only when asked for, so adding a format is a new module plus one
line here (the CLI's ``--format`` choice is built from this table)::

    from huron_data.exports import get_exporter
    report = get_exporter("gnm")("DATASET", "OUT", rate=4.0)

=========  ==========================================  ==================================
format     module                                      readers
=========  ==========================================  ==================================
``gnm``    :mod:`huron_data.exports.gnm`               visualnav-transformer (GNM, ViNT, NoMaD)
=========  ==========================================  ==================================
"""

from __future__ import annotations

from importlib import import_module
from typing import Callable

from huron_data.errors import UsageError

# format name -> (module, entry point, one-line description)
FORMATS: dict[str, tuple[str, str, str]] = {
    "gnm": ("huron_data.exports.gnm", "export_gnm", "visualnav-transformer training layout (GNM / ViNT / NoMaD)"),
}


def get_exporter(name: str) -> Callable:
    """The entry point of export format ``name``; an unknown name lists the known ones."""
    if name not in FORMATS:
        raise UsageError(f"unknown export format {name!r}; formats: {', '.join(sorted(FORMATS))}")
    module, func, _ = FORMATS[name]
    return getattr(import_module(module), func)


def __getattr__(name: str):
    if name in ("export_gnm", "ExportReport"):
        return getattr(import_module("huron_data.exports.gnm"), name)
    raise AttributeError(f"module 'huron_data.exports' has no attribute {name!r}")


__all__ = ["FORMATS", "get_exporter", "export_gnm", "ExportReport"]
