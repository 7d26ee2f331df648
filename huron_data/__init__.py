"""huron-data: dataset toolkit and format converter for social robot navigation.

Imports are lazy so that ``import huron_data`` is cheap and never needs torch::

    import huron_data
    ds = huron_data.Dataset("my_dataset")          # the converted dataset
    rec = huron_data.open_recording("run.bag")     # a raw recording
    tds = huron_data.TorchDataset("my_dataset", task="predictor")  # needs torch
"""

from __future__ import annotations

from importlib import import_module

__version__ = "0.2.0"

_LAZY = {
    "Dataset": "huron_data.format.reader",
    "open_recording": "huron_data.readers",
    "convert": "huron_data.convert",
    "TorchDataset": "huron_data.torchdata",
    "HuronError": "huron_data.errors",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'huron_data' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
