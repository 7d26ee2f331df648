"""The factory and the base contract: one class per task, repr, errors that list the valid values."""

from __future__ import annotations

import pytest
import torch

from huron_data import TorchDataset
from huron_data.errors import UsageError
from huron_data.torchdata import (
    DefaultLayout,
    PolicyDataset,
    PolicyOptions,
    PredictorDataset,
    PredictorOptions,
    SacsonLayout,
    TaskDataset,
)


@pytest.fixture(scope="module")
def pred(synth_dataset):
    return TorchDataset(synth_dataset, task="predictor", split="all", layout="sacson")


@pytest.fixture(scope="module")
def pol(synth_dataset):
    return TorchDataset(synth_dataset, task="policy", split="all", chain_ratio=0.0)


def test_factory_returns_one_class_per_task(pred, pol):
    assert type(pred) is PredictorDataset and type(pol) is PolicyDataset
    assert isinstance(pred, TaskDataset) and isinstance(pol, TaskDataset)
    assert isinstance(pred.options, PredictorOptions) and isinstance(pol.options, PolicyOptions)
    assert isinstance(pred.layout, SacsonLayout) and isinstance(pol.layout, DefaultLayout)
    assert pred.task == "predictor" and pol.task == "policy"


def test_classes_built_directly_equal_the_factory(synth_dataset, pred):
    direct = PredictorDataset(synth_dataset, split="all", layout="sacson")
    assert direct.lengths == pred.lengths
    for k, v in pred[3].items():
        assert torch.equal(direct[3][k], v), k
    pol = PolicyDataset(synth_dataset, split="all", layout="sacson", chain_ratio=0.0)
    assert pol.options.context == 6 and pol[0]["image"].shape == (48, 128, 128)  # the layout's context


def test_repr_shows_what_the_dataset_holds(pred, pol):
    text = repr(pred)
    assert text.startswith("PredictorDataset: TorchDataset predictor (sacson layout)")
    assert f"Number of samples: {len(pred)}" in text and f"Root location: {pred.root}" in text
    assert f"Source 0, real (pedestrians tables): {pred.lengths[0]}" in text and "social force" not in text
    assert "Split: all (3 episodes" in text and "Sampling: 3.0 samples/s, tolerance 0.1 s, camera 'spherical'" in text
    assert "Windows: 7 past + now, 8 future steps" in text
    text = repr(pol)
    assert text.startswith("PolicyDataset: TorchDataset policy (default layout)")
    assert f"Source 0, same-trajectory goals (k in [2, 20] steps): {pol.lengths[0]}" in text
    assert "Source 1, chained goals (N_m=18): 0; 0% of each batch" in text
    assert "Context: now + 5 past images; 8 future poses" in text


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "planner"}, r"unknown task 'planner'; valid values: 'predictor', 'policy'"),
        ({"task": "policy", "layout": "gnm"}, r"unknown layout 'gnm'; valid values: 'default', 'sacson'"),
        ({"task": "predictor", "layout": "gnm"}, r"unknown layout 'gnm'; valid values: 'default', 'sacson'"),
        ({"task": "policy", "split": "dev"}, r"unknown split 'dev'; valid values: 'train', 'val', 'test', 'all'"),
    ],
)
def test_unknown_task_or_layout_lists_the_valid_values(synth_dataset, kwargs, match):
    with pytest.raises(UsageError, match=match):
        TorchDataset(synth_dataset, **kwargs)


def test_a_class_lists_its_own_options(synth_dataset):
    with pytest.raises(
        UsageError, match=r"unknown option 'sim_root' for task='policy'; valid options: rate, .*chain_ratio"
    ):
        PolicyDataset(synth_dataset, sim_root="x")
    with pytest.raises(UsageError, match=r"unknown layout 'gnm'; valid values: 'default', 'sacson'"):
        PredictorDataset(synth_dataset, layout="gnm")
