"""huron-data: dataset toolkit and format converter for social robot navigation.

Imports are lazy so that ``import huron_data`` is cheap and never needs torch::

    import huron_data
    report = huron_data.run_convert("my_dataset", huron_data.ConvertOptions(inputs=("run.bag",)))
    ds = huron_data.Dataset("my_dataset")                     # the converted dataset
    ds.manifest, ds.episode_meta(ds.episode_ids[0])           # typed metadata (Manifest, EpisodeMeta)
    rec = huron_data.open_recording("run.bag")                # a raw recording
    tds = huron_data.TorchDataset("my_dataset", task="predictor")  # needs torch

The stages (``run_<stage>(dataset, options) -> Report``) live in their packages:
:mod:`huron_data.convert`, :mod:`huron_data.processors`, :mod:`huron_data.sim`,
:mod:`huron_data.exports`; see ``docs/ARCHITECTURE.md``.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

__version__ = "0.2.0"

_LAZY = {
    "Dataset": "huron_data.format.reader",
    "Manifest": "huron_data.format.meta",
    "EpisodeMeta": "huron_data.format.meta",
    "open_recording": "huron_data.readers",
    "run_convert": "huron_data.convert",
    "ConvertOptions": "huron_data.convert",
    "TorchDataset": "huron_data.torchdata",
    "HuronError": "huron_data.errors",
}

__all__ = ["__version__", *sorted(_LAZY)]

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
