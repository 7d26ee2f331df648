"""``huron_data.TorchDataset``: the factory of the map-style PyTorch datasets for the SACSoN predictor and policy.

::

    tds = TorchDataset("out", task="predictor", split="train", sim_root="sim")   # a PredictorDataset
    loader = DataLoader(tds, batch_sampler=tds.batch_sampler(80), num_workers=4)  # half of each per batch

    tds = TorchDataset("out", task="policy", layout="sacson")                     # a PolicyDataset
    loader = DataLoader(tds, batch_sampler=tds.batch_sampler(80), num_workers=4)  # half chained goals

Construction reads the frames (and pedestrians) tables once and keeps numpy index
arrays; a sample is a few array lookups plus, for the policy, one ``pread`` and one
JPEG decode per image of the stored training-size copies. The object pickles without
file handles (the underlying :class:`~huron_data.Dataset` reopens per process), so it
works with any number of workers, any start method and ``DistributedSampler``; on object
storage (``TorchDataset("s3://bucket/huron_ds", storage_options=..., cache_dir=...)``) each
worker opens its own filesystem and reads every frame with one ranged GET.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from huron_data.errors import UsageError
from huron_data.format.reader import DEFAULT_CACHE_BYTES, Dataset
from huron_data.storage.location import Location
from huron_data.torchdata.base import TaskDataset, Transform
from huron_data.torchdata.layouts import Layout
from huron_data.torchdata.options import verify_str_arg
from huron_data.torchdata.policy import PolicyDataset
from huron_data.torchdata.predictor import PredictorDataset

TASKS: dict[str, type[TaskDataset]] = {cls.task: cls for cls in (PredictorDataset, PolicyDataset)}


def TorchDataset(
    root: str | Path | Location | Dataset,
    task: str = "policy",
    split: str = "train",
    layout: str | Layout = "default",
    transform: Transform | None = None,
    *,
    verify: bool = False,
    storage_options: dict[str, str] | None = None,
    cache_dir: str | Path | None = None,
    cache_bytes: int = DEFAULT_CACHE_BYTES,
    **options: Any,
) -> TaskDataset:
    """The dataset of ``task``: a :class:`PredictorDataset` (``"predictor"``) or :class:`PolicyDataset` (``"policy"``).

    Args:
        root: the dataset directory (``huron-data convert -o``), or its URL on object storage
            (``s3://bucket/huron_ds``, credentials and endpoint from the environment or ``storage_options``).
        task: ``"predictor"`` (pedestrian trajectories, f_psi) or ``"policy"`` (images and labels).
        split: ``"train"``, ``"val"``, ``"test"`` (by episode, seeded) or ``"all"``.
        layout: ``"default"`` (REP-103, channels-first images in [0, 1]) or ``"sacson"``
            (the tensors of the authors' released code; see docs/TORCH.md).
        transform: called on every sample dict (after the layout), returns the dict to use.
        verify: check every file's checksum as it is first read (``Dataset(root, verify=True)``).
        storage_options: for a URL: ``endpoint_url``, credentials, ... (``huron_data.storage.location``).
        cache_dir, cache_bytes: for a URL: a local cache of what is fetched (frames, table bytes), bounded, shared
            by the loader's workers, so a second epoch makes no request.
        **options: the task's options: :class:`~huron_data.torchdata.options.PredictorOptions` or
            :class:`~huron_data.torchdata.options.PolicyOptions` (rate, tolerance, n_past, n_future,
            split_fractions, seed, camera, ...; sim_root, sim_ratio; context, goal_range, chain_ratio, ...).
    """
    cls = TASKS[verify_str_arg(task, "task", tuple(TASKS))]
    own = cls.options_type.names()
    for key in options:
        owners = [name for name, other in TASKS.items() if key in other.options_type.names()]
        if key not in own and owners:
            raise UsageError(f"option {key!r} applies to task={owners[0]!r} only, not task={task!r}")
    return cls(
        root,
        split=split,
        layout=layout,
        transform=transform,
        verify=verify,
        storage_options=storage_options,
        cache_dir=cache_dir,
        cache_bytes=cache_bytes,
        **options,
    )
