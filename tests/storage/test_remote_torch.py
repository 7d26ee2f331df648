"""The torch adapters on a bucket: the same tensors as from the local copy, with two DataLoader workers that each
open their own filesystem and objects (forked and spawned), and the bounded local cache that makes a second epoch
free of requests. Against the real S3 server of conftest (moto)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pytest
import torch

from huron_data import TorchDataset
from huron_data.errors import UsageError
from huron_data.format.reader import Dataset
from huron_data.storage.ranged import RangeCache


def batches(tds: Any, n: int = 4, batch_size: int = 12, **options: Any) -> list[dict[str, torch.Tensor]]:
    return list(tds.loader(batch_size, num_workers=2, seed=5, num_batches=n, **options))


def assert_same(a: list[dict[str, torch.Tensor]], b: list[dict[str, torch.Tensor]]) -> None:
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for k in x:
            assert x[k].dtype == y[k].dtype and torch.equal(x[k], y[k]), k


def policy(root: Any, **kwargs: Any) -> Any:
    with warnings.catch_warnings():  # this dataset has no chained pairs: the policy warns so, for either copy
        warnings.simplefilter("ignore")
        return TorchDataset(root, task="policy", split="all", **kwargs)


@pytest.mark.parametrize("task", ["predictor", "policy"])
def test_a_task_from_the_bucket_gives_the_tensors_of_the_local_copy(task, torch_dataset, torch_url, counted):
    if task == "predictor":
        local = TorchDataset(torch_dataset, task=task, split="all")
        remote = TorchDataset(torch_url, task=task, split="all", storage_options={"endpoint_url": counted.url})
    else:
        local = policy(torch_dataset)
        remote = policy(torch_url, storage_options={"endpoint_url": counted.url})
    assert len(remote) == len(local) > 50 and remote.lengths == local.lengths
    assert task == "predictor" or remote.lengths[1] > 0  # chained goals, from the chain tables in the bucket
    assert repr(remote) == repr(local).replace(str(torch_dataset), torch_url)
    one, other = remote[7], local[7]
    assert one.keys() == other.keys() and all(torch.equal(one[k], other[k]) for k in one)
    counted.reset()
    assert_same(batches(remote), batches(local))
    if task == "policy":
        # each forked worker opened the image files it read itself (a HEAD each), after the main process had
        # opened them for the loader's first sample: no handle crossed the fork
        assert counted.counts["HEAD"] >= 2
        # one GET per frame of each batch (a frame two samples of a batch share is fetched once), and one per image
        # of the first sample, which the loader makes in this process to learn the shapes
        distinct = sum(len(set(remote._frames_of(b))) for b in remote.batch_sampler(12, seed=5, num_batches=4))
        assert counted.counts["GET"] == distinct + len(remote._frames_of([0]))
        assert distinct < 4 * 12 * (remote.options.context + 2)


def test_spawned_workers_open_their_own_filesystem(torch_dataset, torch_url, s3_options):
    local, remote = policy(torch_dataset), policy(torch_url, storage_options=s3_options)
    options: dict[str, Any] = {"multiprocessing_context": "spawn"}
    assert_same(batches(remote, n=2, **options), batches(local, n=2, **options))


def test_the_cache_serves_the_second_epoch_without_a_request(torch_dataset, torch_url, counted, tmp_path):
    cache = tmp_path / "cache"
    remote = policy(torch_url, storage_options={"endpoint_url": counted.url}, cache_dir=cache, cache_bytes=64 << 20)
    first = batches(remote)
    assert counted.counts["GET"] > 100
    counted.reset()
    second = batches(remote)
    assert dict(counted.counts) == {}  # every frame from the cache, no object opened again
    assert_same(second, first)
    assert_same(first, batches(policy(torch_dataset)))
    held = sum(p.stat().st_size for p in cache.glob("*.range"))
    assert 0 < held <= 64 << 20 and RangeCache(cache, 64 << 20).bytes == held
    # a new dataset on the same cache (a new training run) reads its tables and frames from it too
    counted.reset()
    again = policy(torch_url, storage_options={"endpoint_url": counted.url}, cache_dir=cache, cache_bytes=64 << 20)
    assert_same(batches(again), first)
    # only the documents, which are never cached (they say what the dataset is now): manifest.json, each episode's
    # episode.json and outputs.json, and derived/outputs.json (the chain's tables)
    assert dict(counted.counts) == {"HEAD": 1 + 2 * 2 + 1, "GET": 1 + 2 * 2 + 1}


def test_the_cache_stays_under_its_bound_with_two_workers(torch_dataset, torch_url, s3_options, tmp_path):
    cache, bound = tmp_path / "cache", 300_000
    remote = policy(torch_url, storage_options=s3_options, cache_dir=cache, cache_bytes=bound)
    for _ in range(2):
        assert_same(batches(remote, n=6), batches(policy(torch_dataset), n=6))
        held = sum(p.stat().st_size for p in cache.glob("*.range"))
        assert 0 < held <= bound and RangeCache(cache, bound).bytes == held
    assert not [p for p in cache.iterdir() if p.name.endswith(".tmp")]


def test_a_policy_needs_the_chain_tables_in_the_bucket_for_chained_goals(torch_dataset, torch_url, s3_options):
    local = policy(torch_dataset, chain_nm=10)  # computed on the fly from the local files
    remote = policy(torch_url, storage_options=s3_options, chain_nm=10)
    assert local.lengths[1] > 0 and remote.lengths == (local.lengths[0], 0)
    assert any("no chain tables made with chain_nm=10, rate=3.0, camera='spherical'" in n for n in remote.notes)
    assert any(
        "run `huron-data chain` with those options on the local copy before uploading it" in n for n in remote.notes
    )


def test_storage_options_and_a_cache_go_with_a_url(torch_dataset, torch_url, s3_options, tmp_path):
    with pytest.raises(UsageError, match="storage_options and cache_dir go with the dataset's URL"):
        TorchDataset(Dataset(torch_url, storage_options=s3_options), task="predictor", storage_options=s3_options)
    with pytest.raises(UsageError, match="cache_dir keeps what is read from object storage"):
        TorchDataset(torch_dataset, task="predictor", cache_dir=tmp_path / "cache")
    with pytest.raises(UsageError, match="cache_bytes must be a positive number of bytes"):
        TorchDataset(torch_url, task="predictor", storage_options=s3_options, cache_dir=Path(tmp_path), cache_bytes=0)
