"""Locations, conditional object operations and the writer lease, against a real S3 API server on loopback
and on a local directory (one contract, two stores)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.fs as pafs
import pytest

from huron_data.errors import DatasetBusyError, UsageError
from huron_data.storage.lease import LEASE_KEY, Lease, LeaseLost, LeaseRecord, describe
from huron_data.storage.location import Location, is_url, parse_storage_options, resolve
from huron_data.storage.objects import LocalObjectStore, PreconditionFailed, S3ObjectStore, object_store


def test_paths_and_urls_resolve_once(tmp_path, s3_options):
    local = resolve(tmp_path / "ds")
    assert local.is_local and local.url == str(tmp_path / "ds") and os.fspath(local) == str(tmp_path / "ds")
    assert resolve(f"file://{tmp_path}/ds") == local
    remote = resolve("s3://my-bucket/huron/ds/", s3_options)
    assert (remote.url, remote.scheme, remote.bucket, remote.key) == (
        "s3://my-bucket/huron/ds",
        "s3",
        "my-bucket",
        "huron/ds",
    )
    assert remote.is_object_store and not remote.is_local
    child = remote.join("episodes", "e1/")
    assert (child.url, child.path) == ("s3://my-bucket/huron/ds/episodes/e1", "my-bucket/huron/ds/episodes/e1")
    assert child.parent.parent == remote and child.storage_options == s3_options
    assert resolve("gcs://b/x").url == "gs://b/x"
    assert is_url("s3://b/k") and is_url("gs://b") and not is_url("/data/ds") and not is_url("file:///data")
    with pytest.raises(UsageError, match="not on a local disk"):
        os.fspath(remote)


def test_storage_options_are_checked_where_they_are_given(tmp_path):
    assert parse_storage_options(["region=eu-west-1", " anonymous = true"]) == {
        "region": "eu-west-1",
        "anonymous": "true",
    }
    with pytest.raises(UsageError, match="expects KEY=VALUE, got 'region'"):
        parse_storage_options(["region"])
    with pytest.raises(UsageError, match="s3:// takes no option 'colour'; known: access_key"):
        resolve("s3://b/ds", {"colour": "red"})
    with pytest.raises(UsageError, match="connect_timeout=soon: expects a number"):
        resolve("s3://b/ds", {"connect_timeout": "soon"})
    with pytest.raises(UsageError, match="applies to URLs"):
        resolve(tmp_path, {"region": "x"})
    with pytest.raises(UsageError, match="names a bucket"):
        resolve("s3:///no-bucket")


def test_the_pyarrow_filesystem_reads_and_writes_the_server(bucket, s3_options):
    where = resolve(f"s3://{bucket}/ds", s3_options)
    fs = where.filesystem
    assert isinstance(fs, pafs.S3FileSystem)
    with fs.open_output_stream(where.join("a.bin").path) as f:
        f.write(bytes(range(256)) * 4)
    with fs.open_input_file(where.join("a.bin").path) as f:
        assert f.size() == 1024 and f.read_at(4, 510) == bytes([254, 255, 0, 1])
    assert where.filesystem is fs  # one filesystem per process and options


def test_the_endpoint_comes_from_the_environment(bucket, s3_server, monkeypatch):
    monkeypatch.setenv("AWS_ENDPOINT_URL", s3_server)
    where = resolve(f"s3://{bucket}/env")
    store = object_store(where)
    store.create("x", b"1")
    with where.filesystem.open_input_stream(where.join("x").path) as f:
        assert f.read() == b"1"


@pytest.fixture(params=["local", "s3"])
def store(request, tmp_path, bucket, s3_options):
    if request.param == "local":
        return object_store(tmp_path / "store")
    return object_store(resolve(f"s3://{bucket}/store", s3_options))


def test_one_contract_for_both_stores(store):
    assert isinstance(store, (LocalObjectStore, S3ObjectStore))
    assert store.read("k") is None
    v1 = store.create("k", b"one")
    assert store.read("k") == (b"one", v1)
    with pytest.raises(PreconditionFailed):
        store.create("k", b"two")  # If-None-Match: *
    v2 = store.replace("k", b"two", v1)
    assert v2 != v1 and store.read("k") == (b"two", v2)
    with pytest.raises(PreconditionFailed):
        store.replace("k", b"three", v1)  # a stale version loses
    with pytest.raises(PreconditionFailed):
        store.delete("k", v1)
    assert store.read("k") == (b"two", v2)
    store.delete("k", v2)
    assert store.read("k") is None
    with pytest.raises(PreconditionFailed):
        store.delete("k", v2)  # gone already
    with pytest.raises(PreconditionFailed):
        store.replace("k", b"x", v2)


class Clock:
    """A clock the test moves (the lease code is real; only time is the test's)."""

    def __init__(self, now: float = 1_000_000.0):
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_a_second_writer_is_refused_until_the_lease_expires_then_takes_it_over(store):
    clock = Clock()
    first = Lease.acquire(store, "convert", ttl_s=60, clock=clock)
    with pytest.raises(DatasetBusyError, match=r"being written by convert \(pid \d+ on .+\), whose lease runs 60 s"):
        Lease.acquire(store, "pedestrians", ttl_s=60, clock=clock)
    clock.now += 30
    first.renew()  # renewed at +30: runs to +90
    clock.now += 59
    with pytest.raises(DatasetBusyError, match="runs 1 s more"):
        Lease.acquire(store, "pedestrians", ttl_s=60, clock=clock)
    clock.now += 2
    second = Lease.acquire(store, "pedestrians", ttl_s=60, clock=clock)
    assert second.taken_over is not None and second.taken_over.token == first.token
    # the old holder learns it lost the lease, and its release leaves the new holder's lease alone
    with pytest.raises(LeaseLost, match="expired before it was renewed"):
        first.check()
    first.release()
    second.check()
    record = LeaseRecord.from_bytes(store.read(LEASE_KEY)[0], "")
    assert record.token == second.token and record.stage == "pedestrians"
    second.release()
    assert store.read(LEASE_KEY) is None and describe(store) is None


def test_a_writer_whose_lease_was_taken_cannot_renew(store):
    clock = Clock()
    first = Lease.acquire(store, "a", ttl_s=10, clock=clock)
    # a stalled holder: its lease expired, another took over; the stalled one's clock is not past its own expiry
    # when it wakes (clock skew), yet its renewal must fail on the store
    stalled_view = Clock(clock.now + 5)
    first.clock = stalled_view
    clock.now += 11
    second = Lease.acquire(store, "b", ttl_s=10, clock=clock)
    with pytest.raises(LeaseLost, match="another writer took it over"):
        first.renew()
    with pytest.raises(LeaseLost):
        first.check()
    second.check()


def _race(where: str, options: dict[str, str], start: float, out: multiprocessing.Queue) -> None:
    store = object_store(resolve(where, options or None))
    while time.time() < start:
        time.sleep(0.001)
    try:
        lease = Lease.acquire(store, f"racer {os.getpid()}", ttl_s=30)
        out.put(("won", lease.token))
    except DatasetBusyError as err:
        out.put(("busy", str(err)))


@pytest.mark.parametrize("kind", ["local", "s3"])
def test_of_drivers_racing_for_one_lease_exactly_one_wins(kind, tmp_path, bucket, s3_options):
    where = str(tmp_path / "race") if kind == "local" else f"s3://{bucket}/race"
    options = {} if kind == "local" else s3_options
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    start = time.time() + 3.0
    procs = [ctx.Process(target=_race, args=(where, options, start, out)) for _ in range(4)]
    for p in procs:
        p.start()
    results = [out.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(30)
    won = [r for r in results if r[0] == "won"]
    assert len(won) == 1, results
    assert all("being written by racer" in text for kind_, text in results if kind_ == "busy")
    store = object_store(resolve(where, options or None))
    held = store.read(LEASE_KEY)
    assert held is not None and LeaseRecord.from_bytes(held[0], "").token == won[0][1]


def test_a_killed_holder_leaves_a_lease_that_expires_and_is_taken_over(bucket, s3_options, s3_server):
    where = f"s3://{bucket}/killed"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from huron_data.storage.lease import Lease\n"
            "from huron_data.storage.location import resolve\n"
            "from huron_data.storage.objects import object_store\n"
            f"lease = Lease.acquire(object_store(resolve({where!r}, {{'endpoint_url': {s3_server!r}}})), 'convert',"
            " ttl_s=2)\n"
            "with lease.kept(0.2):\n"
            "    print('held', flush=True)\n"
            "    time.sleep(600)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        store = object_store(resolve(where, s3_options))
        time.sleep(0.6)  # a few renewals
        with pytest.raises(DatasetBusyError, match="being written by convert"):
            Lease.acquire(store, "rerun", ttl_s=2)
        holder.send_signal(signal.SIGKILL)
        holder.wait(10)
        deadline = time.time() + 10
        while True:
            try:
                lease = Lease.acquire(store, "rerun", ttl_s=2)
                break
            except DatasetBusyError:
                assert time.time() < deadline, "the dead holder's lease never expired"
                time.sleep(0.2)
        assert lease.taken_over is not None and lease.taken_over.stage == "convert"
        lease.release()
    finally:
        holder.kill()
        holder.wait()


def test_a_kept_lease_is_renewed_in_the_background(store):
    lease = Lease.acquire(store, "long run", ttl_s=0.6)
    with lease.kept(0.1):
        time.sleep(1.0)  # longer than the lease: only the renewals keep it
        lease.check()
        left = describe(store)
        assert left is not None and left["token"] == lease.token and 0 < left["seconds_left"] <= 0.6
    assert store.read(LEASE_KEY) is None  # released


def test_writing_elsewhere_than_s3_or_local_says_what_works():
    with pytest.raises(UsageError, match="implements for s3:// and local paths"):
        object_store(Location("gs://b/ds", "gs", "b/ds"))
