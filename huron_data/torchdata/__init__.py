"""PyTorch adapters for huron-data (the only part of huron-data that imports torch).

- :func:`TorchDataset`: the factory of the map-style datasets, one class per task on the
  :class:`TaskDataset` base: :class:`PredictorDataset` (pedestrian trajectories) and
  :class:`PolicyDataset` (images and labels); layouts :class:`DefaultLayout` and :class:`SacsonLayout`
  (:class:`SacsonSplit`: how it cuts a dual-fisheye or equirectangular camera's images);
- :class:`MixedBatchSampler` / :class:`MixedDataset`: two sources at a fixed ratio in every batch;
- :mod:`~huron_data.torchdata.objectives`: unicycle integration, J_cp, J_ps, J_int and the predictor metrics.

See docs/TORCH.md.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "TorchDataset": "huron_data.torchdata.dataset",
    "TaskDataset": "huron_data.torchdata.base",
    "scale_images": "huron_data.torchdata.base",
    "PredictorDataset": "huron_data.torchdata.predictor",
    "PolicyDataset": "huron_data.torchdata.policy",
    "Layout": "huron_data.torchdata.layouts",
    "DefaultLayout": "huron_data.torchdata.layouts",
    "SacsonLayout": "huron_data.torchdata.layouts",
    "SacsonSplit": "huron_data.torchdata.layouts",
    "TorchOptions": "huron_data.torchdata.options",
    "PredictorOptions": "huron_data.torchdata.options",
    "PolicyOptions": "huron_data.torchdata.options",
    "MixedBatchSampler": "huron_data.torchdata.mixing",
    "MixedDataset": "huron_data.torchdata.mixing",
    "integrate_unicycle": "huron_data.torchdata.objectives",
    "counterfactual_perturbation": "huron_data.torchdata.objectives",
    "personal_space_loss": "huron_data.torchdata.objectives",
    "interaction_loss": "huron_data.torchdata.objectives",
    "predictor_metrics": "huron_data.torchdata.objectives",
    "unflatten_xz": "huron_data.torchdata.objectives",
    "R_H": "huron_data.torchdata.objectives",
    "R_R": "huron_data.torchdata.objectives",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
