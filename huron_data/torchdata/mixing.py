"""Two sources in every batch at a fixed ratio: a ConcatDataset-like view and its batch sampler."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np
import torch.utils.data

from huron_data.errors import UsageError


class MapDataset(Protocol):
    """What :class:`MixedDataset` needs of a source: a length and integer indexing."""

    def __len__(self) -> int: ...

    def __getitem__(self, i: int) -> Any: ...


class MixedDataset(torch.utils.data.Dataset):
    """Indices [0, len(a)) read ``a``, [len(a), len(a) + len(b)) read ``b`` (like ``ConcatDataset`` of two)."""

    def __init__(self, a: MapDataset, b: MapDataset) -> None:
        self.a, self.b = a, b

    def __len__(self) -> int:
        return len(self.a) + len(self.b)

    @property
    def lengths(self) -> tuple[int, int]:
        return len(self.a), len(self.b)

    def __getitem__(self, i: int) -> Any:
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"index {i} out of range for a MixedDataset of {len(self)} samples")
        return self.a[i] if i < len(self.a) else self.b[i - len(self.a)]

    def __repr__(self) -> str:
        return f"MixedDataset(a={len(self.a)} samples, b={len(self.b)} samples)"


class MixedBatchSampler(torch.utils.data.Sampler):
    """Batches of ``batch_size`` indices into a two-source dataset, ``round(batch_size * ratio)`` from the second.

    Source a occupies indices [0, len_a), source b [len_a, len_a + len_b) (a
    :class:`MixedDataset`, or a :class:`~huron_data.torchdata.TaskDataset`). Every
    batch holds exactly ``batch_size - n_b`` samples of a followed by ``n_b`` of b. Each
    source is drawn without replacement from a seeded permutation that is renewed when it
    runs out, so every batch is full. An epoch is ``num_batches`` batches, by default one
    pass over source a (over b when a has no share). With ``num_replicas`` > 1 (DDP) rank r
    takes batches r, r + num_replicas, ... of the same sequence; call ``set_epoch`` each epoch.
    """

    def __init__(
        self,
        len_a: int,
        len_b: int,
        batch_size: int,
        ratio: float = 0.5,
        seed: int = 0,
        num_batches: int | None = None,
        num_replicas: int = 1,
        rank: int = 0,
    ) -> None:
        for name, v in (("len_a", len_a), ("len_b", len_b)):
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise UsageError(f"{name} must be an integer >= 0, got {v!r}")
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise UsageError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if not 0.0 <= float(ratio) <= 1.0:
            raise UsageError(f"ratio (share of the second source per batch) must be in [0, 1], got {ratio!r}")
        if not isinstance(num_replicas, (int, np.integer)) or num_replicas < 1 or not 0 <= rank < num_replicas:
            raise UsageError(f"need num_replicas >= 1 and 0 <= rank < num_replicas, got {num_replicas!r}, {rank!r}")
        self.len_a, self.len_b, self.batch_size = int(len_a), int(len_b), int(batch_size)
        self.ratio, self.seed = float(ratio), int(seed)
        self.n_b = int(round(self.batch_size * self.ratio))
        self.n_a = self.batch_size - self.n_b
        if self.n_a and not self.len_a:
            raise UsageError(
                f"the first source is empty but ratio={ratio} asks {self.n_a} of its samples per batch; use ratio=1"
            )
        if self.n_b and not self.len_b:
            raise UsageError(
                f"the second source is empty but ratio={ratio} asks {self.n_b} of its samples per batch; use ratio=0"
            )
        if num_batches is None:
            num_batches = math.ceil(self.len_a / self.n_a) if self.n_a else math.ceil(self.len_b / self.n_b)
        if not isinstance(num_batches, (int, np.integer)) or num_batches < 1:
            raise UsageError(f"num_batches must be an integer >= 1, got {num_batches!r}")
        self.num_batches = int(num_batches)
        self.num_replicas, self.rank = int(num_replicas), int(rank)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return math.ceil(self.num_batches / self.num_replicas)

    @staticmethod
    def _stream(n: int, count: int, rng: np.random.Generator) -> np.ndarray:
        if count == 0:
            return np.zeros(0, dtype=np.int64)
        reps = math.ceil(count / n)
        return np.concatenate([rng.permutation(n) for _ in range(reps)])[:count]

    def __iter__(self) -> Iterator[list[int]]:
        rng = np.random.default_rng([self.seed, self.epoch])
        total = len(self) * self.num_replicas
        a = self._stream(self.len_a, total * self.n_a, rng).reshape(total, self.n_a)
        b = self._stream(self.len_b, total * self.n_b, rng).reshape(total, self.n_b) + self.len_a
        for k in range(self.rank, total, self.num_replicas):
            yield np.concatenate([a[k], b[k]]).tolist()

    def __repr__(self) -> str:
        return (
            f"MixedBatchSampler(len_a={self.len_a}, len_b={self.len_b}, batch_size={self.batch_size} "
            f"({self.n_a} + {self.n_b}), ratio={self.ratio}, batches={len(self)}, seed={self.seed})"
        )
