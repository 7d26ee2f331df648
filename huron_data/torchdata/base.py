"""The contract every torch dataset of huron-data keeps: :class:`TaskDataset` (the torchvision ``VisionDataset`` idea).

A task dataset takes ``root``, ``split``, ``layout``, ``transform`` and its task's options;
it has two sources of samples (indices ``[0, n_a)`` and ``[n_a, n_a + n_b)``) that
:meth:`TaskDataset.batch_sampler` mixes per batch, :meth:`TaskDataset.loader` (a
:class:`TaskLoader`: those batches through a ``DataLoader``, finished in the main process),
and a ``repr`` that shows what it holds. A task is one subclass: it names its options class
and builds its index (:meth:`TaskDataset._build`), gives one sample (:meth:`TaskDataset._sample`)
and describes itself (:meth:`TaskDataset.extra_repr`); it may carry lighter samples through the
loader's workers (:meth:`TaskDataset._for_workers`) and finish each batch (:meth:`TaskDataset._finisher`).
"""

from __future__ import annotations

import copy
import shutil
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import torch
import torch.utils.data
from torch.utils.data import DataLoader, default_collate

from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import DEFAULT_CACHE_BYTES, Dataset
from huron_data.storage.location import Location
from huron_data.torchdata.layouts import Layout, get_layout
from huron_data.torchdata.mixing import MixedBatchSampler
from huron_data.torchdata.options import SPLITS, TorchOptions, assign_splits, verify_str_arg
from huron_data.torchdata.slots import BufferPool, SlotRing, SlotSampler, collate_with_slots, fields_of, ring_bytes

Sample = dict[str, torch.Tensor]
Transform = Callable[[Sample], Sample]


def scale_images(x: torch.Tensor, layout: str | Layout) -> torch.Tensor:
    """uint8 images of ``image_dtype="uint8"`` as the float32 values of ``layout`` (on any device)."""
    lay = get_layout(layout)
    return x.to(torch.float32).mul_(lay.pixel_scale).add_(lay.pixel_offset)


class TaskLoader(DataLoader):
    """A ``DataLoader`` whose every batch is passed through ``finish = finisher(pin_memory)`` in the main process
    (see :meth:`TaskDataset.loader`); otherwise a plain ``DataLoader`` (``len``, workers, ``persistent_workers``).

    With workers and ``slot_fields`` (the keys of a sample with their shapes and dtypes), the batches reach the
    main process through reused shared memory (:mod:`~huron_data.torchdata.slots`) instead of fresh shared memory
    per batch and key: ``finish(batch, ring)`` reads what it finishes there, and the loader copies out the rest.
    """

    def __init__(
        self,
        dataset: torch.utils.data.Dataset,
        finisher: Callable[[bool], Callable[[Sample, SlotRing | None], Sample]],
        *,
        batch_sampler: Iterable[list[int]],
        slot_fields: Mapping[str, tuple[tuple[int, ...], torch.dtype]] | None = None,
        slot_batch_size: int = 0,
        **kwargs: Any,
    ) -> None:
        use_slots = bool(slot_fields) and slot_batch_size > 0 and kwargs.get("num_workers", 0) > 0
        sampler: Iterable[list[int]] = SlotSampler(batch_sampler) if use_slots else batch_sampler
        if use_slots:
            kwargs["worker_init_fn"] = _TouchRing(kwargs.get("worker_init_fn"))
        super().__init__(dataset, batch_sampler=sampler, **kwargs)
        # the finished tensors are made after DataLoader's pinning thread: page-locked here when it would pin
        pin = self.pin_memory and torch.accelerator.is_available()
        self.finish = finisher(pin)
        self._slot_fields = dict(slot_fields or {}) if use_slots else {}
        self._slot_batch_size = slot_batch_size
        self._ring: SlotRing | None = None
        self._pool = BufferPool(pin=pin)  # for what the slots hold and the finisher leaves

    def __iter__(self) -> Iterator[Sample]:  # type: ignore[override]
        ring = self._ring_for_iteration()
        try:
            for batch in super().__iter__():
                batch = self.finish(batch, ring)
                yield ring.collect(batch, self._pool) if ring is not None else batch
        finally:
            if ring is not None:
                ring.users -= 1

    def _ring_for_iteration(self) -> SlotRing | None:
        """The slots of the iteration that starts now, set on the sampler and (before they start) the workers.

        Persistent workers keep what they started with: their ring, whose slots are all free again because
        ``DataLoader`` drains the last iteration's batches before it sends the new one's (or no ring). Fresh
        workers get the loader's ring when no other iteration uses it and no slot is still held (an abandoned
        iteration's workers may still write those); otherwise a new one. None: batches without slots."""
        ring = self._ring
        started = self.persistent_workers and self._iterator is not None
        if not self._slot_fields or (started and ring is None):
            ring = None
        elif started and ring is not None:
            ring.reset()
        elif ring is None or ring.users > 0 or not ring.idle:
            assert self.prefetch_factor is not None  # set by DataLoader whenever num_workers > 0
            count = self.prefetch_factor * self.num_workers + 1
            fits = _shm_fits(ring_bytes(self._slot_fields, self._slot_batch_size, count))
            ring = self._ring = SlotRing(self._slot_fields, self._slot_batch_size, count) if fits else None
        if not started and self._slot_fields:
            self.dataset._slot_ring = ring  # type: ignore[attr-defined]  # the workers about to start get it
        if ring is not None:
            ring.users += 1
        if isinstance(self.batch_sampler, SlotSampler):
            self.batch_sampler.ring = ring
        return ring


_SHM = Path("/dev/shm")
_SHM_WARNED: set[int] = set()


def _shm_fits(need: int) -> bool:
    """Whether ``need`` bytes of shared memory fit in /dev/shm (where torch puts it on Linux) with room to spare for
    everything else; if not, warn once: a full /dev/shm is a bus error, not an exception."""
    try:
        free = shutil.disk_usage(_SHM).free
    except OSError:
        return True  # no /dev/shm: not Linux, or shared memory elsewhere
    if need * 1.25 <= free:
        return True
    if need not in _SHM_WARNED:
        _SHM_WARNED.add(need)
        warnings.warn(
            f"the loader's reused shared memory needs {need / 1e6:.0f} MB but {_SHM} has {free / 1e6:.0f} MB free: "
            "its batches go through DataLoader's shared memory per batch instead (slower, and still short of room); "
            "give the machine or container more shared memory (docker: --shm-size), or fewer workers or a smaller "
            "batch_size / prefetch_factor",
            RuntimeWarning,
            stacklevel=4,
        )
    return False


class _TouchRing:
    """A worker's ``worker_init_fn``: map the pages of the worker's :class:`SlotRing` in at start-up (not one page
    fault per 4 kB during the first batches), then call the user's ``worker_init_fn``."""

    def __init__(self, user: Callable[[int], None] | None) -> None:
        self.user = user

    def __call__(self, worker_id: int) -> None:
        info = torch.utils.data.get_worker_info()
        ring = getattr(info.dataset, "_slot_ring", None) if info is not None else None
        if ring is not None:
            ring.touch()
        if self.user is not None:
            self.user(worker_id)


# DataLoader arguments that loader() sets itself
_LOADER_OWN = ("batch_size", "batch_sampler", "sampler", "shuffle", "drop_last", "collate_fn")


class TaskDataset(torch.utils.data.Dataset, ABC):
    """Samples of one task of a converted dataset, as dicts of tensors.

    Args:
        root: the dataset directory (``huron-data convert -o``), its URL on object storage
            (``s3://bucket/prefix``) or an open :class:`~huron_data.Dataset`.
        split: ``"train"``, ``"val"``, ``"test"`` (by episode, seeded) or ``"all"``.
        layout: ``"default"`` (REP-103, channels-first images in [0, 1]) or ``"sacson"`` (the tensors
            of the authors' released code), or a :class:`~huron_data.torchdata.layouts.Layout`.
        transform: called on every sample dict (after the layout), returns the dict to use.
        verify: check every file's checksum as it is first read (see :class:`~huron_data.Dataset`); the
            cheap checks (sizes, row counts, a re-convert since construction) run regardless.
        storage_options: for a URL, what the environment does not set (``endpoint_url``, credentials).
        cache_dir, cache_bytes: for a URL, a local directory that keeps the frames and table bytes fetched, at
            most ``cache_bytes`` (shared by the loader's workers; a second epoch then makes no request).
        **options: the fields of the task's options class (:attr:`options_type`).

    Each data-loader worker opens its own filesystem and objects (the dataset pickles without them).

    Indices [0, n_a) are the first source, [n_a, n_a + n_b) the second; :attr:`lengths` holds
    (n_a, n_b) and :attr:`mix_ratio` the second source's share of a batch.
    """

    task: ClassVar[str]
    options_type: ClassVar[type[TorchOptions]] = TorchOptions
    _slot_ring: SlotRing | None = None  # set on the copy a loader's workers read (TaskLoader)

    lengths: tuple[int, int]
    mix_ratio: float

    def __init__(
        self,
        root: str | Path | Location | Dataset,
        split: str = "train",
        layout: str | Layout = "default",
        transform: Transform | None = None,
        *,
        verify: bool = False,
        storage_options: dict[str, str] | None = None,
        cache_dir: str | Path | None = None,
        cache_bytes: int = DEFAULT_CACHE_BYTES,
        **options: Any,
    ) -> None:
        self.split = verify_str_arg(split, "split", SPLITS)
        self.layout = get_layout(layout)
        if transform is not None and not callable(transform):
            raise UsageError(f"transform must be callable (sample dict -> sample dict), got {type(transform).__name__}")
        self.transform = transform
        self.options = self._make_options(options)
        if isinstance(root, Dataset) and verify and not root.verify:
            raise UsageError(
                "verify=True needs the dataset's path, or a Dataset opened with Dataset(root, verify=True)"
            )
        if isinstance(root, Dataset) and (storage_options is not None or cache_dir is not None):
            raise UsageError(
                "storage_options and cache_dir go with the dataset's URL; an open Dataset has its own "
                "(Dataset(url, storage_options=..., cache_dir=...))"
            )
        self.ds = (
            root
            if isinstance(root, Dataset)
            else Dataset(
                root, verify=verify, storage_options=storage_options, cache_dir=cache_dir, cache_bytes=cache_bytes
            )
        )
        self.root = self.ds.root
        opts = self.options
        all_ids = self.ds.episode_ids
        if not all_ids:
            raise DatasetError(
                f"dataset {self.root} has no complete episode; convert recordings with `huron-data convert`"
            )
        verify_str_arg(opts.camera, "camera", self.ds.cameras())
        labels = assign_splits(len(all_ids), opts.split_fractions, opts.seed)
        self.episode_splits = {eid: SPLITS[s] for eid, s in zip(all_ids, labels)}
        self.episode_ids = [
            e
            for e in all_ids
            if (split == "all" or self.episode_splits[e] == split) and opts.camera in self.ds.episode_meta(e).cameras
        ]
        if not self.episode_ids:
            raise UsageError(
                f"split {split!r} of {self.root} has no episode with camera {opts.camera!r} "
                f"({len(all_ids)} episodes, split_fractions={opts.split_fractions}, seed={opts.seed}); "
                "choose other split_fractions or split='all'"
            )
        self.notes: list[str] = []
        self._build()
        if len(self) == 0:
            raise DatasetError(f"{self!r}\nholds no samples: {self._why_empty()}")

    # ------------------------------------------------------------------ what a task defines
    def _option_defaults(self) -> dict[str, Any]:
        """Values for options given as None (or not at all) that depend on the layout."""
        return {}

    @abstractmethod
    def _build(self) -> None:
        """Read the split's episodes into index arrays; set :attr:`lengths` and :attr:`mix_ratio`."""

    @abstractmethod
    def _sample(self, i: int) -> Sample:
        """Sample ``i`` (0 <= i < len) before the transform."""

    def _frames_of(self, indices: Sequence[int]) -> list[tuple[str, str, int, str]]:
        """The images the samples ``indices`` read, as (episode, camera, frame, size), for a dataset on object storage
        to fetch at once (default: none)."""
        return []

    @abstractmethod
    def _why_empty(self) -> str:
        """Why no sample was found, in terms of the options."""

    @abstractmethod
    def extra_repr(self) -> str:
        """Lines of ``repr`` particular to the task: its sources and windows."""

    # ------------------------------------------------------------------ construction
    def _make_options(self, given: Mapping[str, Any]) -> TorchOptions:
        names = self.options_type.names()
        unknown = [k for k in given if k not in names]
        if unknown:
            raise UsageError(f"unknown option {unknown[0]!r} for task={self.task!r}; valid options: {', '.join(names)}")
        opts = dict(given)
        for key, value in self._option_defaults().items():
            if opts.get(key) is None:
                opts[key] = value
        return self.options_type(**opts)

    # ------------------------------------------------------------------ map-style access
    def __len__(self) -> int:
        return int(sum(self.lengths))

    def source_of(self, i: int) -> int:
        """0 for the first source, 1 for the second."""
        return int(i >= self.lengths[0])

    def __getitem__(self, i: int) -> Sample:
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"index {i} out of range for a {type(self).__name__} of {len(self)} samples")
        sample = self._sample(i)
        if self.transform is not None:
            sample = self.transform(sample)
        return sample

    def __getitems__(self, indices: Sequence[int]) -> list[Sample]:
        """The samples of one batch (``DataLoader`` calls this in its workers). A batch of :meth:`loader` may name
        a shared-memory slot (:class:`~huron_data.torchdata.slots.SlotBatch`): its tensors are written there. On
        object storage the batch's images are fetched first, many requests at once (:meth:`Dataset.prefetched`)."""
        if self.ds.remote:
            with self.ds.prefetched(self._frames_of(indices)):
                samples = [self[i] for i in indices]
        else:
            samples = [self[i] for i in indices]
        slot, ring = getattr(indices, "slot", None), self._slot_ring
        if slot is not None and ring is not None:
            return ring.write(slot, samples)
        return samples

    # ------------------------------------------------------------------ batching
    def batch_sampler(
        self,
        batch_size: int = 80,
        seed: int | None = None,
        num_batches: int | None = None,
        num_replicas: int = 1,
        rank: int = 0,
    ) -> MixedBatchSampler:
        """A :class:`MixedBatchSampler` that puts :attr:`mix_ratio` of every batch in the second source."""
        return MixedBatchSampler(
            self.lengths[0],
            self.lengths[1],
            batch_size,
            ratio=self.mix_ratio,
            seed=self.options.seed if seed is None else seed,
            num_batches=num_batches,
            num_replicas=num_replicas,
            rank=rank,
        )

    def collate(self, samples: list[Sample]) -> dict[str, torch.Tensor]:
        """``default_collate`` (a task with uint8 images scales them here)."""
        return default_collate(samples)

    def loader(
        self,
        batch_size: int = 80,
        *,
        num_workers: int = 0,
        seed: int | None = None,
        num_batches: int | None = None,
        num_replicas: int = 1,
        rank: int = 0,
        **dataloader_options: Any,
    ) -> TaskLoader:
        """The fast way to iterate batches: :meth:`batch_sampler` batches through a ``DataLoader``.

        The batches equal ``default_collate`` of the samples (values, shapes, dtypes), but a task may carry
        lighter samples through the workers and finish the batch in the main process (the policy: uint8
        images, scaled to float32 once per batch). ``dataloader_options`` go to ``DataLoader``
        (``pin_memory``, ``persistent_workers``, ``prefetch_factor``, ``multiprocessing_context``, ...).
        """
        own = [k for k in _LOADER_OWN if k in dataloader_options]
        if own:
            raise UsageError(
                f"loader() draws its own mixed batches and collates them; do not pass {', '.join(own)} "
                "(or build a DataLoader yourself with batch_sampler=tds.batch_sampler(...))"
            )
        sampler = self.batch_sampler(
            batch_size, seed=seed, num_batches=num_batches, num_replicas=num_replicas, rank=rank
        )
        light = self._for_workers()
        if light is self:  # the loader's workers get a shared-memory ring set on their dataset: never on this one
            light = copy.copy(self)
        return TaskLoader(
            light,
            self._finisher,
            batch_sampler=sampler,
            # the fields of a sample (one made now, without the transform, which may vary them or have side effects)
            slot_fields=fields_of(light._sample(0)) if num_workers > 0 and light.transform is None else None,
            slot_batch_size=batch_size,
            num_workers=num_workers,
            collate_fn=collate_with_slots,
            **dataloader_options,
        )

    def _for_workers(self) -> TaskDataset:
        """The dataset the loader's workers read (default: this one; a task may return a copy with lighter samples)."""
        return self

    def _finisher(self, pin_memory: bool = False) -> Callable[[Sample, SlotRing | None], Sample]:
        """What turns a collated batch from the workers into the batch the user receives (in the main process; one
        per loader, so it may keep state such as reusable buffers), given the iteration's shared-memory slots
        (None without workers; what it leaves in the slots, the loader copies out). ``pin_memory``: the tensors
        it makes go to an accelerator, so page-locked memory pays. Default: the batch as it is."""
        return _as_is

    # ------------------------------------------------------------------ description
    def __repr__(self) -> str:
        o = self.options
        head = f"{type(self).__name__}: TorchDataset {self.task} ({self.layout.name} layout)"
        lines = [
            f"Number of samples: {len(self)}",
            f"Root location: {self.root}",
            f"Split: {self.split} ({len(self.episode_ids)} episodes, fractions {o.split_fractions}, seed {o.seed})",
            f"Sampling: {o.rate} samples/s, tolerance {o.tolerance} s, camera {o.camera!r}",
            *self.extra_repr().splitlines(),
        ]
        if self.transform is not None:
            lines.append(f"Transform: {self.transform!r}")
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join([head] + ["    " + line for line in lines])


def _as_is(batch: Sample, ring: SlotRing | None = None) -> Sample:
    return batch
