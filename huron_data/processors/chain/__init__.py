"""AR-tag trajectory chaining (SACSoN appendix "Trajectory Chaining for Continual Learning").

::

    from huron_data.processors.chain import ChainIndex, ChainOptions, run_chain, plot_chain
    index = ChainIndex.from_dataset(ds, nm=18, rate=3.0, camera="spherical")
    batch = index.sample_batch(4096, rng)                   # numpy arrays, T_gt [n, 4, 4]
    report = run_chain(ds, ChainOptions(materialize=4))     # derived/chain_{anchors,matches,pairs}.parquet

Modules, each importing only those before it: :mod:`.options`, :mod:`.anchors` (one
episode), :mod:`.matches` (across episodes), :mod:`.compute` (a dataset: anchors on the
runner, stored tables), :mod:`.index` (sampling pairs), :mod:`.pipeline` (the stage);
:mod:`.plot` draws a pair. See ``docs/CHAINING.md`` for the geometry and the conventions.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "ChainIndex": "huron_data.processors.chain.index",
    "ChainOptions": "huron_data.processors.chain.options",
    "ChainReport": "huron_data.processors.chain.pipeline",
    "ChainResult": "huron_data.processors.chain.pipeline",
    "compute_chain": "huron_data.processors.chain.pipeline",
    "episode_anchors": "huron_data.processors.chain.anchors",
    "match_anchors": "huron_data.processors.chain.matches",
    "plot_chain": "huron_data.processors.chain.plot",
    "run_chain": "huron_data.processors.chain.pipeline",
    "stored_chain": "huron_data.processors.chain.compute",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
