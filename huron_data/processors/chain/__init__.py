"""AR-tag trajectory chaining (SACSoN appendix "Trajectory Chaining for Continual Learning").

::

    from huron_data.processors.chain import ChainIndex, run_chain, plot_chain
    index = ChainIndex.from_dataset(ds, nm=18, rate=3.0, camera="spherical")
    batch = index.sample_batch(4096, rng)          # numpy arrays, T_gt [n, 4, 4]
    run_chain(ds, ChainOptions(), materialize=4)   # derived/chain_{anchors,matches,pairs}.parquet

See ``docs/CHAINING.md`` for the geometry and the conventions.
"""

from huron_data.processors.chain.anchors import episode_anchors
from huron_data.processors.chain.index import ChainIndex
from huron_data.processors.chain.matches import match_anchors
from huron_data.processors.chain.options import ChainOptions
from huron_data.processors.chain.pipeline import compute_chain, run_chain
from huron_data.processors.chain.plot import plot_chain

__all__ = ["ChainIndex", "ChainOptions", "compute_chain", "episode_anchors", "match_anchors", "plot_chain", "run_chain"]
