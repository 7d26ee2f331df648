"""MixedBatchSampler and MixedDataset: exact shares in every batch, full epochs, DDP ranks, errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from huron_data.errors import UsageError
from huron_data.torchdata import MixedBatchSampler, MixedDataset


def test_every_batch_holds_the_ratio_and_a_is_covered():
    s = MixedBatchSampler(100, 1000, batch_size=10, ratio=0.5, seed=1)
    batches = list(s)
    assert len(batches) == len(s) == 20
    a = [i for b in batches for i in b if i < 100]
    for b in batches:
        assert len(b) == 10 and sum(i < 100 for i in b) == 5
    assert sorted(a) == list(range(100))  # one pass over the first source
    assert all(100 <= i < 1100 for b in batches for i in b[5:])


def test_epochs_reshuffle_and_are_reproducible():
    s = MixedBatchSampler(30, 30, batch_size=6, ratio=1 / 3, seed=0)
    first = list(s)
    assert list(s) == first
    s.set_epoch(1)
    assert list(s) != first
    assert all(sum(i >= 30 for i in b) == 2 for b in first)


def test_small_second_source_is_cycled():
    s = MixedBatchSampler(50, 3, batch_size=10, ratio=0.5)
    b = [i for batch in s for i in batch if i >= 50]
    assert len(b) == 50 and set(b) == {50, 51, 52}  # 10 batches of 5


def test_ranks_split_the_batches():
    kw = dict(len_a=64, len_b=64, batch_size=8, seed=4)
    full = list(MixedBatchSampler(**kw))
    r0 = list(MixedBatchSampler(**kw, num_replicas=2, rank=0))
    r1 = list(MixedBatchSampler(**kw, num_replicas=2, rank=1))
    assert r0 == full[0::2] and r1 == full[1::2]


def test_mixed_dataset_and_loader():
    a = torch.utils.data.TensorDataset(torch.zeros(20, 1))
    b = torch.utils.data.TensorDataset(torch.ones(7, 1))
    mixed = MixedDataset(a, b)
    assert len(mixed) == 27 and mixed.lengths == (20, 7)
    loader = torch.utils.data.DataLoader(mixed, batch_sampler=MixedBatchSampler(20, 7, batch_size=8, ratio=0.25))
    for (x,) in loader:
        assert x.shape == (8, 1) and int(x.sum()) == 2
    with pytest.raises(IndexError):
        mixed[27]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(len_a=0, len_b=5, batch_size=4, ratio=0.5), r"first source is empty .* use ratio=1"),
        (dict(len_a=5, len_b=0, batch_size=4, ratio=0.5), r"second source is empty .* use ratio=0"),
        (dict(len_a=5, len_b=5, batch_size=0), r"batch_size must be an integer >= 1"),
        (dict(len_a=5, len_b=5, batch_size=4, ratio=1.5), r"ratio .* must be in \[0, 1\]"),
        (dict(len_a=5, len_b=5, batch_size=4, num_replicas=2, rank=2), r"0 <= rank < num_replicas"),
    ],
)
def test_errors(kwargs, match):
    with pytest.raises(UsageError, match=match):
        MixedBatchSampler(**kwargs)


def test_ratio_zero_uses_only_the_first():
    s = MixedBatchSampler(9, 0, batch_size=4, ratio=0.0)
    assert len(s) == 3 and all(max(b) < 9 for b in s)
    assert np.unique([i for b in s for i in b]).size == 9
