"""Reused shared-memory slots that carry a loader's batches from its workers to the main process.

``DataLoader`` hands every batch from a worker to the main process in *fresh* shared memory, one
segment and one file descriptor per key: the worker faults in every page as it writes the batch, the
main process faults them in again as it reads, and both unmap them afterwards. For the policy's
images (63 MB of uint8 per sacson batch of 80) that costs more than scaling them. A :class:`SlotRing`
allocates a few batches' worth of shared memory once, before the workers start; each batch the
loader's sampler sends names a free slot (:class:`SlotBatch`); the worker writes every fixed-shape
tensor of the batch's samples there (images and labels) and sends :class:`InSlot` markers in their
place; the main process scales the images out of the slot into the batch it hands out, copies the
labels out (:meth:`SlotRing.collect`) and frees the slot.

Enough slots: ``DataLoader`` keeps at most ``prefetch_factor * num_workers`` batches in flight and
sends the next index while the batch it just received is still being finished, so
``prefetch_factor * num_workers + 1`` slots never run out for one iteration. When they do (two live
iterations of one loader), a batch goes without a slot, the ordinary way. Only the main process keeps
the books (:meth:`SlotRing.take`, :meth:`SlotRing.release`); a worker only writes the slot it is given.
"""

from __future__ import annotations

import ctypes
import mmap
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.utils.data import default_collate


class SlotBatch(list[int]):
    """The sample indices of one batch, and the slot of the loader's :class:`SlotRing` its tensors go to
    (``None``: they travel in the batch)."""

    def __init__(self, indices: Iterable[int], slot: int | None) -> None:
        super().__init__(indices)
        self.slot = slot

    def __reduce__(self) -> tuple[Any, ...]:  # through the workers' index queues
        return SlotBatch, (list(self), self.slot)


@dataclass(frozen=True)
class InSlot:
    """Stands for the ``n`` values of one key of a batch that a worker wrote into slot ``slot``."""

    slot: int
    n: int


class SlotRing:
    """``count`` slots of shared memory, each holding one batch of up to ``batch_size`` samples: one
    ``[count, batch_size, *shape]`` tensor per key of ``fields`` (key -> per-sample shape and dtype), allocated
    and touched once."""

    def __init__(self, fields: Mapping[str, tuple[Sequence[int], torch.dtype]], batch_size: int, count: int) -> None:
        self.batch_size, self.count = batch_size, count
        self.fields = {k: (tuple(int(d) for d in shape), dtype) for k, (shape, dtype) in fields.items()}
        # share_memory_ copies into a new shared segment (from an untouched torch.empty: only the segment's pages are
        # written), so none faults later in this process
        self.tensors = {
            k: torch.empty((count, batch_size, *shape), dtype=dtype).share_memory_()
            for k, (shape, dtype) in self.fields.items()
        }
        self.arrays = {k: t.numpy() for k, t in self.tensors.items()}
        self._free = list(range(count))
        self.users = 0  # live iterations using this ring (main process only)

    # ------------------------------------------------------------------ main process
    def take(self) -> int | None:
        """A free slot, or None when every slot is held."""
        return self._free.pop() if self._free else None

    def release(self, slot: int) -> None:
        if slot not in self._free:
            self._free.append(slot)

    def reset(self) -> None:
        """Every slot free (only when no worker can still be writing one)."""
        self._free = list(range(self.count))

    @property
    def idle(self) -> bool:
        """No slot is held."""
        return len(self._free) == self.count

    def view(self, key: str, ref: InSlot) -> np.ndarray:
        """The ``[n, *shape]`` values ``ref`` stands for (in the slot: copy them before the slot is released)."""
        return self.arrays[key][ref.slot, : ref.n]

    def collect(self, batch: dict[str, Any], pool: BufferPool) -> dict[str, Any]:
        """The batch with every :class:`InSlot` left in it copied out as a tensor (a large one into a buffer of
        ``pool``), and its slot released."""
        slots = set()
        for k, v in batch.items():
            if isinstance(v, InSlot):
                src = self.view(k, v)
                out = pool.take(src.shape, src.dtype) if src.nbytes >= BufferPool.MIN_BYTES or pool.pin else None
                if out is None:
                    batch[k] = torch.from_numpy(src.copy())
                else:
                    np.copyto(out, src)
                    batch[k] = torch.from_numpy(out)
                slots.add(v.slot)
        for slot in slots:
            self.release(slot)
        return batch

    # ------------------------------------------------------------------ workers
    def touch(self) -> bool:
        """Map every page of the ring into this process for writing now (a worker, at start-up), rather than one
        page fault per 4 kB during its first batches. Never by writing: another worker may already be filling a
        slot. Linux's ``madvise(MADV_POPULATE_WRITE)`` (5.14+) maps without touching the data; elsewhere this does
        nothing. True if the pages were mapped."""
        return all(_populate_write(t) for t in self.tensors.values())

    def write(self, slot: int, samples: list[Any]) -> list[Any]:
        """Copy the ring's keys of ``samples`` into ``slot`` and put :class:`InSlot` markers in their place.

        A key whose samples do not all have the field's shape and dtype (or more samples than a slot holds, or
        samples that are not dicts) stays in the samples, to be collated as usual."""
        n = len(samples)
        if n == 0 or n > self.batch_size or not all(isinstance(s, dict) for s in samples):
            return samples
        ref, done = InSlot(slot, n), set()
        for k, (shape, dtype) in self.fields.items():
            values = [s.get(k) for s in samples]
            if all(isinstance(v, torch.Tensor) and v.dtype == dtype and tuple(v.shape) == shape for v in values):
                np.stack([v.numpy() for v in values], out=self.arrays[k][slot, :n])
                done.add(k)
        if not done:
            return samples
        return [{k: (ref if k in done else v) for k, v in s.items()} for s in samples]

    def __getstate__(self) -> dict[str, Any]:  # a spawned worker gets the shared tensors, not the bookkeeping
        return {"batch_size": self.batch_size, "count": self.count, "fields": self.fields, "tensors": self.tensors}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.arrays = {k: t.numpy() for k, t in self.tensors.items()}
        self._free, self.users = [], 0

    def __repr__(self) -> str:
        mb = sum(t.numel() * t.element_size() for t in self.tensors.values()) / 1e6
        return f"SlotRing({self.count} slots x {self.batch_size} samples, {mb:.0f} MB, keys {list(self.fields)})"


def fields_of(sample: Any) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """The tensor keys of a sample dict with their shapes and dtypes (what a :class:`SlotRing` carries; none for a
    sample that is not a dict)."""
    if not isinstance(sample, Mapping):
        return {}
    return {k: (tuple(v.shape), v.dtype) for k, v in sample.items() if isinstance(v, torch.Tensor)}


_MADV_POPULATE_WRITE = 23  # linux/mman.h (Python's mmap module names it from 3.12 on)


def _populate_write(t: torch.Tensor) -> bool:
    """``madvise(MADV_POPULATE_WRITE)`` over the pages of ``t``'s memory; False where it is not available."""
    if not sys.platform.startswith("linux") or t.numel() == 0:
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return False
    page = mmap.PAGESIZE
    start = t.data_ptr() & ~(page - 1)
    end = t.data_ptr() + t.numel() * t.element_size()
    length = (end - start + page - 1) // page * page
    libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    return int(libc.madvise(start, length, _MADV_POPULATE_WRITE)) == 0


def _refs(buffers: list[np.ndarray], i: int) -> int:
    """The references to ``buffers[i]``, counted the same way for every buffer and for :data:`_FREE`."""
    return sys.getrefcount(buffers[i])


# what _refs gives for a buffer only its list refers to, in this interpreter (the count of the temporaries
# getrefcount sees differs between Python versions; a wrong constant would refill a batch still in use)
_FREE = _refs([np.empty(0)], 0)


def _torch_dtype(dtype: np.dtype) -> torch.dtype:
    return torch.from_numpy(np.empty(0, dtype)).dtype


def ring_bytes(fields: Mapping[str, tuple[Sequence[int], torch.dtype]], batch_size: int, count: int) -> int:
    """The bytes of shared memory a :class:`SlotRing` of these fields takes."""
    per_sample = sum(
        int(np.prod(shape, dtype=np.int64)) * torch.empty(0, dtype=dt).element_size() for shape, dt in fields.values()
    )
    return per_sample * batch_size * count


class BufferPool:
    """Batch buffers of one loader, reused once nothing refers to them any more.

    A batch's tensor is ``torch.from_numpy(buffer)``: that tensor and every view of it keep the numpy buffer
    alive, so a buffer whose reference count is back to the pool's own is free to refill. Fresh memory is slow
    to fill on a VM (the first write to every page faults: 0.25-5 GB/s measured on the 2-core development VM,
    against 6-8 GB/s into warm memory), so the first batch of a shape allocates the two buffers that a loop holding
    one batch while the next is made needs (the start-up pays for them, not a later batch); a user who keeps more
    batches gets new buffers (at most ``keep`` per shape are kept). ``pin``: page-locked buffers, for batches that
    go to an accelerator (``pin_memory=True``)."""

    MIN_BYTES = 1 << 20  # smaller arrays are copied into fresh memory: cheap, and no buffer to hold

    def __init__(self, keep: int = 3, *, pin: bool = False) -> None:
        self.buffers: list[np.ndarray] = []
        self.keep, self.pin = keep, pin

    def _free(self, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray | None:
        for i in range(len(self.buffers)):
            if self.buffers[i].shape == shape and self.buffers[i].dtype == dtype and _refs(self.buffers, i) <= _FREE:
                return self.buffers[i]
        return None

    def take(self, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        """A ``shape`` / ``dtype`` buffer that nothing else refers to (contents undefined)."""
        dtype = np.dtype(dtype)
        buf = self._free(shape, dtype)
        if buf is not None:
            return buf
        same = sum(b.shape == shape and b.dtype == dtype for b in self.buffers)
        for _ in range(2 if same == 0 else 1):
            if same < self.keep:
                self.buffers.append(self._new(shape, dtype))
                same += 1
        buf = self._free(shape, dtype)
        return buf if buf is not None else self._new(shape, dtype)

    def _new(self, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
        if self.pin:
            return torch.empty(shape, dtype=_torch_dtype(dtype), pin_memory=True).numpy()
        buf = np.empty(shape, dtype=dtype)
        buf.reshape(-1).view(np.uint8)[::4096] = 0  # fault every page in now
        return buf


def collate_with_slots(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """``default_collate``, keeping the :class:`InSlot` markers of :meth:`SlotRing.write` (one per key)."""
    if not samples:
        return default_collate(samples)
    first = samples[0]
    marked = [k for k, v in first.items() if isinstance(v, InSlot)]
    if not marked:
        return default_collate(samples)
    rest = (
        default_collate([{k: v for k, v in s.items() if k not in marked} for s in samples])
        if len(marked) < len(first)
        else {}
    )
    return {k: (first[k] if k in marked else rest[k]) for k in first}


class SlotSampler:
    """A batch sampler whose batches carry a slot of the current :class:`SlotRing` (see the module).

    ``len`` and every attribute (``set_epoch``, ``batch_size``, ...) are those of the wrapped sampler."""

    def __init__(self, sampler: Iterable[list[int]]) -> None:
        self.sampler = sampler
        self.ring: SlotRing | None = None

    def __len__(self) -> int:
        return len(self.sampler)  # type: ignore[arg-type]

    def __getattr__(self, name: str) -> Any:
        if name in ("sampler", "ring"):
            raise AttributeError(name)
        return getattr(self.sampler, name)

    def __iter__(self) -> Iterator[SlotBatch]:
        return self._batches(self.ring)  # the ring of the iteration that starts now

    def _batches(self, ring: SlotRing | None) -> Iterator[SlotBatch]:
        for indices in self.sampler:
            yield SlotBatch(indices, ring.take() if ring is not None else None)

    def __repr__(self) -> str:
        return f"SlotSampler({self.sampler!r})"
