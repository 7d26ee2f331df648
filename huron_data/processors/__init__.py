"""Processors: stages over a converted dataset's tables (pedestrians, chaining, topological graph).

Each processor lives in its own subpackage or module and is imported only when used,
so importing this package costs nothing. Every stage has the same shape:
``run_<stage>(dataset, <Stage>Options(...), *, executor=None, progress=True) -> <Stage>Report``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_LAZY = {
    "ChainIndex": "huron_data.processors.chain.index",
    "ChainOptions": "huron_data.processors.chain.options",
    "GraphOptions": "huron_data.processors.graph",
    "PedestriansOptions": "huron_data.processors.pedestrians.options",
    "run_chain": "huron_data.processors.chain.pipeline",
    "run_graph": "huron_data.processors.graph",
    "run_pedestrians": "huron_data.processors.pedestrians.pipeline",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_LAZY))
