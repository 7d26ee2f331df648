"""tds.loader(): batches through reused shared-memory slots, equal to default_collate of the samples in every
way a DataLoader is iterated (persistent workers, abandoned iterations, two live iterations, spawned workers,
errors in a worker, too little shared memory)."""

from __future__ import annotations

import os
import shutil
import sys
import warnings

import numpy as np
import pytest
import torch
from torch.utils.data import default_collate

from huron_data import TorchDataset
from huron_data.errors import DatasetError
from huron_data.torchdata import base as tbase
from huron_data.torchdata.layouts import (
    DEFAULT,
    EQUIRECTANGULAR_SPLIT,
    SACSON,
    default_images,
    dual_fisheye_split,
    lut_scale,
    pixel_lut,
    sacson_images,
)
from huron_data.torchdata.slots import BufferPool, InSlot, SlotRing, collate_with_slots, fields_of
from tests.torchdata.helpers import assert_batches_equal


@pytest.fixture(scope="module")
def sacson(synth_dataset):
    return TorchDataset(synth_dataset, task="policy", split="all", layout="sacson")


def test_the_default_loader_goes_through_slots(sacson):
    loader = sacson.loader(8, num_batches=4, seed=3, num_workers=2)
    ids = list(sacson.batch_sampler(8, num_batches=4, seed=3))
    batches = list(loader)
    assert_batches_equal(sacson, batches, ids)
    ring = loader._ring
    assert ring is not None and ring.count == 2 * 2 + 1 and ring.idle and ring.users == 0
    assert set(ring.fields) == set(batches[0]) and ring.fields["image"] == ((48, 128, 128), torch.uint8)
    # the batches own their memory: refilling every slot leaves them as they were
    before = {k: v.clone() for k, v in batches[-1].items()}
    for a in ring.arrays.values():
        a.reshape(-1).view(np.uint8)[:] = 7
    for k, v in before.items():
        assert torch.equal(batches[-1][k], v), k


def test_persistent_workers_two_epochs_and_an_abandoned_one(sacson):
    loader = sacson.loader(8, num_batches=3, seed=4, num_workers=2, persistent_workers=True)
    ids = list(sacson.batch_sampler(8, num_batches=3, seed=4))
    assert_batches_equal(sacson, list(loader), ids)
    it = iter(loader)
    next(it)  # abandoned with batches in flight in the workers' slots
    del it
    assert_batches_equal(sacson, list(loader), ids)
    assert_batches_equal(sacson, list(loader), ids)
    assert loader._ring is not None and loader._ring.idle


def test_fresh_workers_after_an_abandoned_iteration_get_a_new_ring(sacson):
    loader = sacson.loader(8, num_batches=3, seed=5, num_workers=2)
    ids = list(sacson.batch_sampler(8, num_batches=3, seed=5))
    it = iter(loader)
    assert_batches_equal(sacson, [next(it)], ids[:1])
    held = loader._ring
    assert held is not None and not held.idle  # slots still named by batches in flight
    it.close()
    batches = list(loader)
    assert loader._ring is not held  # the old workers may still have been writing those slots
    assert_batches_equal(sacson, batches, ids)
    again = loader._ring
    assert_batches_equal(sacson, list(loader), ids)
    assert loader._ring is again  # a clean iteration leaves its ring to the next


def test_two_live_iterations_of_one_loader(sacson):
    loader = sacson.loader(8, num_batches=3, seed=6, num_workers=2)
    ids = list(sacson.batch_sampler(8, num_batches=3, seed=6))
    a, b = iter(loader), iter(loader)
    got_a, got_b = [], []
    for _ in range(3):
        got_a.append(next(a))
        got_b.append(next(b))
    assert_batches_equal(sacson, got_a, ids)
    assert_batches_equal(sacson, got_b, ids)


def test_spawned_workers(sacson):
    loader = sacson.loader(4, num_batches=2, seed=7, num_workers=2, multiprocessing_context="spawn")
    ids = list(sacson.batch_sampler(4, num_batches=2, seed=7))
    assert_batches_equal(sacson, list(loader), ids)


@pytest.mark.parametrize("kwargs", [{"layout": "default"}, {"layout": "sacson", "image_dtype": "uint8"}])
def test_other_layouts_and_uint8_batches(synth_dataset, kwargs):
    tds = TorchDataset(synth_dataset, task="policy", split="all", **kwargs)
    ids = list(tds.batch_sampler(6, num_batches=3, seed=8))
    loader = tds.loader(6, num_batches=3, seed=8, num_workers=2, in_order=False)
    batches = list(loader)
    # out of order: match each batch to its indices by the frames it holds
    order = {tuple(default_collate([tds[i] for i in idx])["t_ns"].tolist()): idx for idx in ids}
    assert_batches_equal(tds, batches, [order[tuple(b["t_ns"].tolist())] for b in batches])


def test_predictor_loader(synth_dataset, sim_dir):
    tds = TorchDataset(synth_dataset, task="predictor", split="all", sim_root=sim_dir)
    ids = list(tds.batch_sampler(32, num_batches=3, seed=9))
    loader = tds.loader(32, num_batches=3, seed=9, num_workers=2)
    assert_batches_equal(tds, list(loader), ids)
    assert loader._ring is not None and set(loader._ring.fields) == set(tds[0])


def test_a_damaged_image_in_a_worker_names_it_and_the_next_iteration_is_whole(synth_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(synth_dataset, root)
    tds = TorchDataset(root, task="policy", split="all", layout="sacson")
    loader = tds.loader(8, num_batches=3, seed=10, num_workers=2)
    ids = list(tds.batch_sampler(8, num_batches=3, seed=10))
    eid = tds.episode_ids[int(tds[ids[0][0]]["episode_idx"])]
    path, offset, _ = tds.ds.image_location(eid, "spherical", int(tds[ids[0][0]]["frame_index"]), "small")
    with open(path, "r+b") as f:
        f.seek(offset)
        good = f.read(2)
        f.seek(offset)
        f.write(b"\x00\x00")  # no JPEG start marker any more
    with pytest.raises(DatasetError, match=f"{eid}.*spherical"):
        list(loader)
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(good)
    assert_batches_equal(tds, list(loader), ids)


def test_a_transform_keeps_the_plain_path(synth_dataset):
    seen = []

    def transform(sample):
        seen.append(1)
        return sample

    tds = TorchDataset(synth_dataset, task="policy", split="all", layout="sacson", transform=transform)
    loader = tds.loader(4, num_batches=2, seed=13, num_workers=2)
    assert not seen  # building the loader ran no transform
    ids = list(tds.batch_sampler(4, num_batches=2, seed=13))
    assert_batches_equal(tds, list(loader), ids)
    assert loader._ring is None


def test_too_little_shared_memory_warns_and_still_loads(sacson, monkeypatch):
    free = tbase.shutil.disk_usage(tbase._SHM).free
    with pytest.warns(RuntimeWarning, match=r"reused shared memory needs .* MB but /dev/shm has .* MB free"):
        assert not tbase._shm_fits(2 * free + 1)
    assert tbase._shm_fits(1)
    monkeypatch.setattr(tbase, "_shm_fits", lambda need: False)
    loader = sacson.loader(8, num_batches=2, seed=11, num_workers=2)
    ids = list(sacson.batch_sampler(8, num_batches=2, seed=11))
    assert_batches_equal(sacson, list(loader), ids)
    assert loader._ring is None


def test_pin_memory_without_an_accelerator_gives_the_same_batches(sacson):
    loader = sacson.loader(8, num_batches=2, seed=14, num_workers=2, pin_memory=True)
    ids = list(sacson.batch_sampler(8, num_batches=2, seed=14))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DataLoader's "no accelerator is found"
        batches = list(loader)
    assert_batches_equal(sacson, batches, ids)
    assert loader._pool.pin == torch.accelerator.is_available()


def test_no_slots_without_workers(sacson):
    loader = sacson.loader(8, num_batches=2, seed=12)
    ids = list(sacson.batch_sampler(8, num_batches=2, seed=12))
    assert_batches_equal(sacson, list(loader), ids)
    assert loader._ring is None and loader.batch_sampler.batch_size == 8 and len(loader) == 2


def test_the_sampler_keeps_its_interface(sacson):
    loader = sacson.loader(8, num_batches=5, num_workers=2)
    assert len(loader) == 5 and loader.batch_sampler.batch_size == 8
    loader.batch_sampler.set_epoch(3)  # forwarded to the MixedBatchSampler
    assert [list(b) for b in loader.batch_sampler] == list(loader.batch_sampler.sampler)


# ---------------------------------------------------------------------------------------------- the parts
def test_ring_write_collect_and_fallbacks():
    fields = {"img": ((2, 3), torch.uint8), "y": ((), torch.float32)}
    ring = SlotRing(fields, batch_size=4, count=2)
    assert ring_bytes_match(ring)
    s0, s1 = ring.take(), ring.take()
    assert {s0, s1} == {0, 1} and ring.take() is None and not ring.idle
    samples = [
        {"img": torch.full((2, 3), i, dtype=torch.uint8), "y": torch.tensor(float(i)), "z": torch.ones(i)}
        for i in range(3)
    ]
    written = ring.write(s0, samples)
    assert all(isinstance(s["img"], InSlot) and isinstance(s["y"], InSlot) for s in written)
    assert [tuple(s["z"].shape) for s in written] == [(0,), (1,), (2,)]  # not a field: left to the collate
    batch = collate_with_slots([{k: v for k, v in s.items() if k != "z"} for s in written])
    assert batch == {"img": InSlot(s0, 3), "y": InSlot(s0, 3)}
    out = ring.collect(batch, BufferPool())
    assert torch.equal(out["img"], torch.arange(3, dtype=torch.uint8).view(3, 1, 1).expand(3, 2, 3))
    assert torch.equal(out["y"], torch.tensor([0.0, 1.0, 2.0])) and s0 in ring._free
    # a sample of another shape, or more samples than a slot holds, or no dicts: left as they are
    odd = [{"img": torch.zeros((3, 3), dtype=torch.uint8), "y": torch.tensor(1.0)}]
    assert isinstance(ring.write(s1, odd)[0]["img"], torch.Tensor) and isinstance(ring.write(s1, odd)[0]["y"], InSlot)
    assert ring.write(s1, samples * 2) == samples * 2
    assert ring.write(s1, [(1, 2)]) == [(1, 2)]
    ring.reset()
    assert ring.idle and fields_of((1, 2)) == {}


def test_touch_maps_the_slots_without_changing_them():
    """A worker maps the ring in at start-up while another may already be filling a slot: touch() must not write
    (it once zeroed a byte per page: a batch written by a faster worker came out with -1.0 at every 4 kB)."""
    ring = SlotRing({"img": ((64, 1024), torch.uint8), "y": ((3,), torch.float32)}, batch_size=8, count=2)
    rng = np.random.default_rng(1)
    for a in ring.arrays.values():
        a[...] = rng.integers(1, 255, a.shape).astype(a.dtype)
    before = {k: a.copy() for k, a in ring.arrays.items()}
    mapped = ring.touch()
    assert mapped == sys.platform.startswith("linux")  # this kernel has MADV_POPULATE_WRITE
    for k, a in ring.arrays.items():
        assert np.array_equal(a, before[k]), k


def ring_bytes_match(ring):
    from huron_data.torchdata.slots import ring_bytes

    return ring_bytes(ring.fields, ring.batch_size, ring.count) == sum(
        t.numel() * t.element_size() for t in ring.tensors.values()
    )


def test_buffer_pool_reuses_only_free_buffers():
    pool = BufferPool(keep=3)
    a = pool.take((1000, 300), np.float32)
    assert len(pool.buffers) == 2  # the first take of a shape allocates the pair a loop needs
    first = a.ctypes.data
    held = torch.from_numpy(a)  # a batch that still refers to it
    del a
    b = pool.take((1000, 300), np.float32)
    assert b.ctypes.data != first
    del b
    assert pool.take((1000, 300), np.float32).ctypes.data != first  # still held
    del held
    assert pool.take((1000, 300), np.float32).ctypes.data == first
    c = pool.take((10,), np.uint8)
    assert c.dtype == np.uint8 and len(pool.buffers) == 4


_HALF_MASK = np.tile(np.arange(256) % 3 > 0, (128, 1))  # a mask with holes in both halves


@pytest.mark.parametrize("layout, split", [(SACSON, "dual_fisheye"), (SACSON, "equirectangular"), (DEFAULT, None)])
def test_lut_scale_equals_the_float_images_and_starts_no_thread(layout, split):
    rng = np.random.default_rng(0)
    bgr = [rng.integers(0, 256, (128, 256, 3), dtype=np.uint8) for _ in range(8)]
    if layout is SACSON:
        sp = dual_fisheye_split(_HALF_MASK) if split == "dual_fisheye" else EQUIRECTANGULAR_SPLIT

        def make(images, dtype):
            return sacson_images(images, dtype, split=sp)
    else:
        make = default_images
    u8, ref = make(bgr, "uint8"), make(bgr, "float32")
    threads = len(os.listdir("/proc/self/task"))
    out = np.empty(u8.shape, np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lut_scale(u8, pixel_lut(layout), out)
    assert np.array_equal(out, ref)
    assert len(os.listdir("/proc/self/task")) == threads  # OpenCV's thread pool never started here
    with pytest.raises(ValueError, match="C-contiguous arrays of one shape"):
        lut_scale(u8, pixel_lut(layout), out[:1])
