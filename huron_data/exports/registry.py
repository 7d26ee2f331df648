"""The export formats: a name -> where its stage lives, so adding a format is one module and one line here.

- ``gnm``: :mod:`huron_data.exports.gnm`, read by visualnav-transformer (GNM, ViNT, NoMaD);
- ``lerobot``: :mod:`huron_data.exports.lerobot`, read by LeRobot (``LeRobotDataset``, v3.0);
- ``foxglove``: :mod:`huron_data.exports.foxglove`, read by Foxglove (MCAP with its well-known schemas).

Each module defines its :class:`~huron_data.exports.target.ExportTarget` (``target``), its options class
(``options``) and the stage function ``run`` that runs the target through
:func:`~huron_data.exports.target.run_export`; modules are imported only when their format is asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import TYPE_CHECKING, Any

from huron_data.errors import UsageError
from huron_data.stage import StageOptions, StageReport

if TYPE_CHECKING:
    from huron_data.exports.target import ExportTarget


@dataclass(frozen=True)
class ExportFormat:
    """One export format: ``module`` defines the stage function ``run``, its options class ``options`` and its
    :class:`~huron_data.exports.target.ExportTarget` ``target``."""

    module: str
    run: str
    options: str
    target: str
    description: str

    def load(self) -> tuple[Callable[..., StageReport], type[StageOptions]]:
        """The stage function ``run(dataset, options, *, executor=None, progress=True)`` and its options class."""
        mod = import_module(self.module)
        return getattr(mod, self.run), getattr(mod, self.options)

    def load_target(self) -> ExportTarget[Any, Any, Any]:
        """The format's :class:`~huron_data.exports.target.ExportTarget`."""
        return getattr(import_module(self.module), self.target)


FORMATS: dict[str, ExportFormat] = {
    "gnm": ExportFormat(
        "huron_data.exports.gnm",
        "run_export_gnm",
        "GnmExportOptions",
        "GNM",
        "visualnav-transformer training layout (GNM / ViNT / NoMaD)",
    ),
    "lerobot": ExportFormat(
        "huron_data.exports.lerobot", "run_export_lerobot", "LeRobotExportOptions", "LEROBOT", "LeRobot v3.0 dataset"
    ),
    "foxglove": ExportFormat(
        "huron_data.exports.foxglove",
        "run_export_foxglove",
        "FoxgloveExportOptions",
        "FOXGLOVE",
        "Foxglove: one MCAP per episode (well-known schemas) and a layout",
    ),
}


def get_exporter(name: str) -> tuple[Callable[..., Any], type[StageOptions]]:
    """(run function, options class) of export format ``name``; an unknown name lists the known ones."""
    return _format(name).load()


def get_target(name: str) -> ExportTarget[Any, Any, Any]:
    """The :class:`~huron_data.exports.target.ExportTarget` of export format ``name``."""
    return _format(name).load_target()


def _format(name: str) -> ExportFormat:
    if name not in FORMATS:
        raise UsageError(f"unknown export format {name!r}; formats: {', '.join(sorted(FORMATS))}")
    return FORMATS[name]
