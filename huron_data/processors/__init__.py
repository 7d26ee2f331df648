"""Processors: stages over a converted dataset's tables (pedestrians, tags, chaining, topological graph).

Each processor lives in its own subpackage or module and is imported only when used,
so importing this package costs nothing. Every stage has the same shape:
``run_<stage>(dataset, <Stage>Options(...), *, executor=None, progress=True) -> <Stage>Report``.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "ChainIndex": "huron_data.processors.chain.index",
    "ChainOptions": "huron_data.processors.chain.options",
    "GraphOptions": "huron_data.processors.graph",
    "PedestriansOptions": "huron_data.processors.pedestrians.options",
    "TagsOptions": "huron_data.processors.tags.options",
    "run_chain": "huron_data.processors.chain.pipeline",
    "run_graph": "huron_data.processors.graph",
    "run_pedestrians": "huron_data.processors.pedestrians.pipeline",
    "run_tags": "huron_data.processors.tags.pipeline",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
