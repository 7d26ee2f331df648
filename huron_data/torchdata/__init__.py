"""PyTorch adapters for huron-data (the only part of huron-data that imports torch).

- :class:`TorchDataset`: map-style datasets for the SACSoN pedestrian predictor and policy;
- :class:`MixedBatchSampler` / :class:`MixedDataset`: two sources at a fixed ratio in every batch;
- :mod:`~huron_data.torchdata.objectives`: unicycle integration, J_cp, J_ps, J_int and the predictor metrics.

See docs/TORCH.md.
"""

from huron_data.torchdata.dataset import TorchDataset
from huron_data.torchdata.mixing import MixedBatchSampler, MixedDataset
from huron_data.torchdata.objectives import (
    R_H,
    R_R,
    counterfactual_perturbation,
    integrate_unicycle,
    interaction_loss,
    personal_space_loss,
    predictor_metrics,
)
from huron_data.torchdata.options import TorchOptions

__all__ = [
    "TorchDataset",
    "TorchOptions",
    "MixedBatchSampler",
    "MixedDataset",
    "integrate_unicycle",
    "counterfactual_perturbation",
    "personal_space_loss",
    "interaction_loss",
    "predictor_metrics",
    "R_H",
    "R_R",
]
