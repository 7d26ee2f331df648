"""Exports of a converted dataset into the layouts that other training code reads.

Each format is one :class:`~huron_data.exports.target.ExportTarget` (its plan, its per-episode writer and its
finish) run by the one export stage :func:`~huron_data.exports.target.run_export` (the output check, the writer
lock, the marker, resume per episode, one failure rule), with its stage function
``run_export_<format>(dataset, options) -> Report`` in its own module, registered in :data:`FORMATS`
(:mod:`huron_data.exports.registry`) and imported only when asked for; the CLI's ``--format`` choice is built
from that table::

    from huron_data.exports import get_exporter
    run, Options = get_exporter("gnm")
    report = run("DATASET", Options(out="OUT", rate=4.0))
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "ExportFormat": "huron_data.exports.registry",
    "FORMATS": "huron_data.exports.registry",
    "get_exporter": "huron_data.exports.registry",
    "get_target": "huron_data.exports.registry",
    "ExportMarker": "huron_data.exports.target",
    "ExportReport": "huron_data.exports.target",
    "ExportTarget": "huron_data.exports.target",
    "check_export_output": "huron_data.exports.target",
    "run_export": "huron_data.exports.target",
    "GnmExportOptions": "huron_data.exports.gnm",
    "GnmExportReport": "huron_data.exports.gnm",
    "run_export_gnm": "huron_data.exports.gnm",
    "LeRobotExportOptions": "huron_data.exports.lerobot",
    "LeRobotExportReport": "huron_data.exports.lerobot",
    "run_export_lerobot": "huron_data.exports.lerobot",
    "FoxgloveExportOptions": "huron_data.exports.foxglove",
    "FoxgloveExportReport": "huron_data.exports.foxglove",
    "run_export_foxglove": "huron_data.exports.foxglove",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
