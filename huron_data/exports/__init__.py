"""Exports of a converted dataset into the layouts that other training code reads.

Each format is one stage (``run_export_<format>(dataset, options) -> Report``) in its own
module, registered in :data:`FORMATS` (:mod:`huron_data.exports.registry`) and imported only
when asked for; the CLI's ``--format`` choice is built from that table::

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
    "GnmExportOptions": "huron_data.exports.gnm",
    "GnmExportReport": "huron_data.exports.gnm",
    "run_export_gnm": "huron_data.exports.gnm",
    "LeRobotExportOptions": "huron_data.exports.lerobot",
    "run_export_lerobot": "huron_data.exports.lerobot",
    "FoxgloveExportOptions": "huron_data.exports.foxglove",
    "FoxgloveExportReport": "huron_data.exports.foxglove",
    "run_export_foxglove": "huron_data.exports.foxglove",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
