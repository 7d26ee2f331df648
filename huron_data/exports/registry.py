"""The export formats: a name -> where its stage lives, so adding a format is one module and one line here.

- ``gnm``: :mod:`huron_data.exports.gnm`, read by visualnav-transformer (GNM, ViNT, NoMaD);
- ``lerobot``: :mod:`huron_data.exports.lerobot`, read by LeRobot (``LeRobotDataset``, v3.0);
- ``foxglove``: :mod:`huron_data.exports.foxglove`, read by Foxglove (MCAP with its well-known schemas).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import Any

from huron_data.errors import UsageError
from huron_data.stage import StageOptions, StageReport


@dataclass(frozen=True)
class ExportFormat:
    """One export format: ``module`` defines the stage function ``run`` and its options class ``options``."""

    module: str
    run: str
    options: str
    description: str

    def load(self) -> tuple[Callable[..., StageReport], type[StageOptions]]:
        """The stage function ``run(dataset, options, *, executor=None, progress=True)`` and its options class."""
        mod = import_module(self.module)
        return getattr(mod, self.run), getattr(mod, self.options)


FORMATS: dict[str, ExportFormat] = {
    "gnm": ExportFormat(
        "huron_data.exports.gnm",
        "run_export_gnm",
        "GnmExportOptions",
        "visualnav-transformer training layout (GNM / ViNT / NoMaD)",
    ),
    "lerobot": ExportFormat(
        "huron_data.exports.lerobot", "run_export_lerobot", "LeRobotExportOptions", "LeRobot v3.0 dataset"
    ),
    "foxglove": ExportFormat(
        "huron_data.exports.foxglove",
        "run_export_foxglove",
        "FoxgloveExportOptions",
        "Foxglove: one MCAP per episode (well-known schemas) and a layout",
    ),
}


def get_exporter(name: str) -> tuple[Callable[..., Any], type[StageOptions]]:
    """(run function, options class) of export format ``name``; an unknown name lists the known ones."""
    if name not in FORMATS:
        raise UsageError(f"unknown export format {name!r}; formats: {', '.join(sorted(FORMATS))}")
    return FORMATS[name].load()
