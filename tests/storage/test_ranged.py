"""Ranged reads of remote objects: one GET per read (counted on the wire), and the bounded local cache."""

from __future__ import annotations

import os

import numpy as np
import pytest

from huron_data.errors import DatasetError
from huron_data.storage.location import resolve
from huron_data.storage.ranged import RangeCache, RemoteFile


@pytest.fixture
def blob(bucket, s3_options):
    data = np.random.default_rng(0).integers(0, 256, 3 << 20, dtype=np.uint8).tobytes()
    where = resolve(f"s3://{bucket}/blob.bin", s3_options)
    with where.filesystem.open_output_stream(where.path) as f:
        f.write(data)
    return where, data


def test_each_read_is_one_ranged_get_and_nothing_else(blob, counted, bucket):
    where, data = blob
    remote = resolve(where.url, {"endpoint_url": counted.url})
    counted.reset()
    rng = np.random.default_rng(1)
    with RemoteFile(remote, size=len(data)) as f:
        for _ in range(25):
            offset = int(rng.integers(0, len(data) - 1))
            n = int(rng.integers(1, 200_000))
            assert f.pread(n, offset) == data[offset : offset + n]
        assert f.pread(10, len(data) - 4) == data[-4:]  # short at the end, like os.pread
        assert f.pread(10, len(data)) == b""
        assert f.requests == 27
    assert dict(counted.counts) == {"HEAD": 1, "GET": 26} and counted.ranges == 26


def test_an_object_replaced_since_its_index_was_written_is_refused(blob, s3_options):
    where, data = blob
    with RemoteFile(where) as f:
        assert f.size == len(data) and f.pread(3, 5) == data[5:8]
    with pytest.raises(DatasetError, match=f"holds {len(data)} bytes where its index says 12"):
        RemoteFile(where, size=12)


def test_a_missing_object_is_named(bucket, s3_options):
    with pytest.raises((DatasetError, FileNotFoundError), match=f"s3://{bucket}/nothing.bin: no such object"):
        RemoteFile(resolve(f"s3://{bucket}/nothing.bin", s3_options))


def test_the_cache_serves_repeats_from_disk_and_stays_bounded(blob, counted, tmp_path):
    where, data = blob
    cache = RangeCache(tmp_path / "cache", max_bytes=1 << 20)
    remote = resolve(where.url, {"endpoint_url": counted.url})
    counted.reset()
    with RemoteFile(remote, size=len(data), cache=cache) as f:
        chunks = [(i * 100_000, 100_000) for i in range(8)]  # 800 kB: fits
        for _ in range(3):
            for offset, n in chunks:
                assert f.pread(n, offset) == data[offset : offset + n]
    assert dict(counted.counts) == {"HEAD": 1, "GET": 8} and (cache.hits, cache.misses) == (16, 8)
    with RemoteFile(remote, size=len(data), cache=cache) as f:
        for i in range(8, 30):  # 2.2 MB more: the oldest go
            assert f.pread(100_000, i * 100_000) == data[i * 100_000 : (i + 1) * 100_000]
    on_disk = sum(p.stat().st_size for p in (tmp_path / "cache").glob("*.range"))
    assert on_disk <= 1 << 20 and cache.bytes == on_disk
    # no temporary file is ever left, and a torn entry is a miss, not data
    assert not [p for p in os.listdir(tmp_path / "cache") if p.endswith(".tmp")]
    entry = next((tmp_path / "cache").glob("*.range"))
    entry.write_bytes(b"torn")
    with RemoteFile(remote, size=len(data), cache=cache) as f:
        for i in range(30):
            assert f.pread(100_000, i * 100_000) == data[i * 100_000 : (i + 1) * 100_000]
