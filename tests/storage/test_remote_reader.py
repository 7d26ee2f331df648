"""A dataset in a bucket reads as the same dataset on a local disk, at one GET per frame and only what a table read
needs, against the real S3 server of conftest (moto) through pyarrow.fs: no mock of pyarrow or of huron-data."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.fs as pafs
import pytest

from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import Dataset
from huron_data.resources import schemas_root
from huron_data.storage.location import resolve
from tests.storage.conftest import upload
from tests.storage.proxy import CountingProxy

# the tables of an episode (the dataset-level, simulation and ground-truth ones left out)
EPISODE_TABLES = sorted(
    p.stem
    for p in (schemas_root() / "tables").glob("*.yaml")
    if p.stem != "episodes" and not p.stem.startswith(("chain_", "sim_", "truth_"))
)


def same_table(a: pa.Table, b: pa.Table) -> bool:
    """Equal schemas (with metadata) and equal bytes of every buffer: NaN ranges of a scan compare equal too."""

    def ipc(t: pa.Table) -> bytes:
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, t.schema) as writer:
            writer.write_table(t.combine_chunks())
        return bytes(sink.getvalue().to_pybytes())

    return a.schema.equals(b.schema, check_metadata=True) and ipc(a) == ipc(b)


def test_every_reader_method_on_the_bucket_equals_the_local_one(local_dataset, shared_url, s3_options):
    local = Dataset(local_dataset)
    remote = Dataset(shared_url, storage_options=s3_options)
    assert remote.remote and not local.remote
    assert remote.location.url == shared_url and str(remote.root) == shared_url
    assert repr(remote) == repr(local).replace(repr(str(local_dataset)), repr(shared_url))
    assert remote.episode_ids == local.episode_ids and len(local.episode_ids) == 2
    assert remote.failed_episodes == local.failed_episodes
    assert remote.manifest.to_json() == local.manifest.to_json()
    assert same_table(remote.episodes, local.episodes)
    assert remote.cameras() == local.cameras() == ["spherical", "fisheye"]
    assert {"odometry", "scan", "frames", "pedestrians", "detections", "graph_nodes"} <= set(EPISODE_TABLES)
    for eid in local.episode_ids:
        assert remote.episode_meta(eid).to_json() == local.episode_meta(eid).to_json()
        assert remote.extrinsics(eid) == local.extrinsics(eid)
        assert np.array_equal(
            remote.transform(eid, "base_link", "theta_link"), local.transform(eid, "base_link", "theta_link")
        )
        assert remote.episode_location(eid).url == f"{shared_url}/episodes/{eid}"
        for cam in local.cameras(eid):
            assert remote.camera_model(eid, cam) == local.camera_model(eid, cam)
            assert same_table(remote.frames(eid, cam), local.frames(eid, cam))
        for name in EPISODE_TABLES:
            assert remote.has_table(name, eid) == local.has_table(name, eid), name
            assert remote.table_written(name, eid) == local.table_written(name, eid), name
            assert same_table(remote.table(name, eid), local.table(name, eid)), name
        columns = ["t_ns", "range_max"]
        assert same_table(remote.table("scan", eid, columns=columns), local.table("scan", eid, columns=columns))
        for cam, size in (("spherical", "full"), ("spherical", "small"), ("fisheye", "full")):
            n = local.frames(eid, cam).num_rows
            assert n == 15
            for i in range(n):
                assert remote.image(eid, cam, i, size=size) == local.image(eid, cam, i, size=size)
                where, offset, length = remote.image_location(eid, cam, i, size)
                here, offset0, length0 = local.image_location(eid, cam, i, size)
                assert (offset, length) == (offset0, length0)
                assert str(where) == str(here).replace(str(local_dataset), shared_url)
        assert np.array_equal(
            remote.image(eid, "spherical", 3, decode=True), local.image(eid, "spherical", 3, decode=True)
        )
        assert local.table("graph_nodes", eid).num_rows > 0  # a processor table compared above, with rows
    for name in ("chain_anchors", "chain_matches", "chain_pairs"):
        assert same_table(remote.derived_table(name), local.derived_table(name)), name
    for name in ("odometry", "pedestrians", "graph_nodes"):
        assert same_table(remote.table(name), local.table(name)), name  # every episode, with episode_id


def test_rows_read_only_the_row_groups_that_hold_them(local_dataset, shared_url, counted):
    local = Dataset(local_dataset)
    eid = local.episode_ids[0]
    whole = local.table("odometry", eid)
    assert whole.num_rows == 5000  # 1 kHz for 5 s: row groups of 4096 and 904
    remote = Dataset(shared_url, storage_options={"endpoint_url": counted.url})
    for start, stop in ((0, 10), (4090, 4100), (4500, 5000), (4999, 7000), (5000, 5000)):
        want = whole.slice(start, max(0, min(stop, 5000) - start))
        assert same_table(local.table("odometry", eid, rows=(start, stop)), want)
        assert same_table(remote.table("odometry", eid, rows=(start, stop)), want)
    counted.reset()
    remote.table("odometry", eid, rows=(0, 10), columns=["t_ns"])  # the footer is kept: the first row group's chunk
    assert dict(counted.counts) == {"GET": 1}
    first = counted.received
    counted.reset()
    remote.table("odometry", eid, columns=["t_ns"])  # the chunks of both row groups
    assert dict(counted.counts) == {"GET": 2} and counted.received > first
    with pytest.raises(UsageError, match=r"rows must be \(start, stop\) with 0 <= start <= stop"):
        local.table("odometry", eid, rows=(5, 2))
    with pytest.raises(UsageError, match="rows= selects rows of one episode's table"):
        local.table("odometry", rows=(0, 2))


def test_an_image_is_one_ranged_get_per_frame_after_its_file_is_opened(local_dataset, shared_url, counted):
    local = Dataset(local_dataset)
    eid = local.episode_ids[1]
    counted.reset()
    remote = Dataset(shared_url, storage_options={"endpoint_url": counted.url})
    assert dict(counted.counts) == {"HEAD": 1, "GET": 1}  # manifest.json, read once
    remote.image(eid, "spherical", 0)
    # episode.json; frames.parquet (small: one GET); the image file (one HEAD, then the frame)
    assert dict(counted.counts) == {"HEAD": 4, "GET": 4}
    counted.reset()
    n = local.frames(eid, "spherical").num_rows
    for i in np.random.default_rng(0).permutation(n):
        assert remote.image(eid, "spherical", int(i)) == local.image(eid, "spherical", int(i))
    assert dict(counted.counts) == {"GET": n} and counted.ranges == n


def test_a_table_read_fetches_only_the_columns_asked_for(torch_dataset, torch_url, counted):
    eid = Dataset(torch_dataset).episode_ids[0]
    size = (torch_dataset / "episodes" / eid / "scan.parquet").stat().st_size
    assert size > 500_000  # 300 scans of the synthetic world's LiDAR
    remote = Dataset(torch_url, storage_options={"endpoint_url": counted.url})
    remote.episode_meta(eid)
    counted.reset()
    remote.table("scan", eid, columns=["t_ns"])  # the object (a HEAD), its footer, one column chunk
    assert dict(counted.counts) == {"HEAD": 1, "GET": 2}
    counted.reset()
    remote.table("scan", eid, columns=["t_ns"])  # the footer is kept: one GET
    assert dict(counted.counts) == {"GET": 1}
    one = counted.received
    counted.reset()
    t = remote.table("scan", eid)  # every column: the row group's chunks lie together, pyarrow reads them at once
    assert dict(counted.counts) == {"GET": 1} and t.num_rows == 300
    assert one < 0.01 * size and counted.received > 0.9 * size


def test_a_dataset_on_object_storage_is_read_only(local_dataset, shared_url, s3_options):
    remote = Dataset(shared_url, storage_options=s3_options)
    eid = remote.episode_ids[0]
    with pytest.raises(UsageError, match=f"write_table: {shared_url} is on object storage, which this huron-data"):
        remote.write_table("pedestrians", remote.table("pedestrians", eid), eid)
    with pytest.raises(UsageError, match="manifest_transaction: .* does not write yet"):
        with remote.manifest_transaction():
            pass
    with pytest.raises(UsageError, match=f"episode '{eid}' of {shared_url} is on object storage, not in a local"):
        remote.episode_dir(eid)
    with pytest.raises(UsageError, match=f"{shared_url} is not on a local disk"):
        open(remote.root)  # what code that wants a local file meets
    with pytest.raises(UsageError, match="cache_dir keeps what is read from object storage"):
        Dataset(local_dataset, cache_dir=local_dataset.parent / "cache")
    with pytest.raises(UsageError, match="--storage-option applies to URLs"):
        Dataset(local_dataset, storage_options=s3_options)


def test_a_damaged_or_replaced_object_is_named_by_its_url(local_dataset, bucket_url, s3_options):
    remote = Dataset(bucket_url, storage_options=s3_options)
    eid = remote.episode_ids[0]
    where = resolve(f"{bucket_url}/episodes/{eid}", s3_options)
    fs = where.filesystem
    with fs.open_output_stream(f"{where.path}/odometry.parquet") as f:
        f.write(b"PAR1 not a table PAR1")
    with pytest.raises(DatasetError, match=f"{where.url}/odometry.parquet: has 21 bytes, episode.json lists [0-9]+"):
        remote.table("odometry", eid)
    fs.delete_file(f"{where.path}/bumper.parquet")
    with pytest.raises(DatasetError, match=f"{where.url}/bumper.parquet: the file is missing, but episode.json"):
        remote.table("bumper", eid)
    data = (local_dataset / "episodes" / eid / "images" / "spherical.mcap").read_bytes()
    at = int(remote.frames(eid, "spherical")["image_offset"][2].as_py())
    with fs.open_output_stream(f"{where.path}/images/spherical.mcap") as f:  # same size, frame 2's length changed
        f.write(data[: at - 4] + b"\xff\xff\xff\xff" + data[at:])
    with pytest.raises(DatasetError, match=f"{where.url}/images/spherical.mcap: frame 2 of spherical .* does not"):
        remote.image(eid, "spherical", 2)
    fs.delete_file(f"{where.path}/images/fisheye.mcap")
    with pytest.raises(DatasetError, match=f"{where.url}/images/fisheye.mcap: the image file is missing"):
        remote.image(eid, "fisheye", 0)


def test_an_episode_is_read_from_the_directory_its_entry_names(local_dataset, bucket, s3_options):
    """What the write side will do: a re-conversion written into a new directory, the manifest's entry (and the
    episode's own episode.json) switched to it with ``dir``."""
    url = upload(local_dataset, f"s3://{bucket}/ds", s3_options)
    root = resolve(url, s3_options)
    fs = root.filesystem
    eid = Dataset(url, storage_options=s3_options).episode_ids[0]
    moved = f"episodes/{eid}.run2"
    for info in fs.get_file_info(pafs.FileSelector(f"{root.path}/episodes/{eid}", recursive=True)):
        if info.type == pafs.FileType.File:
            fs.copy_file(info.path, info.path.replace(f"/episodes/{eid}/", f"/{moved}/"))
    fs.delete_dir(f"{root.path}/episodes/{eid}")
    for path, doc in ((f"{root.path}/manifest.json", "manifest"), (f"{root.path}/{moved}/episode.json", "meta")):
        with fs.open_input_stream(path) as f:
            content = json.loads(f.read())
        (content["episodes"][eid] if doc == "manifest" else content)["dir"] = moved
        with fs.open_output_stream(path) as f:
            f.write(json.dumps(content, indent=2).encode())
    remote, local = Dataset(url, storage_options=s3_options), Dataset(local_dataset)
    assert remote.manifest.complete[eid].dir == moved and local.manifest.complete[eid].dir is None
    assert remote.episode_location(eid).url == f"{url}/{moved}"
    assert remote.episode_meta(eid).dir == moved
    assert same_table(remote.table("scan", eid), local.table("scan", eid))
    assert remote.image(eid, "spherical", 1, size="small") == local.image(eid, "spherical", 1, size="small")


def test_a_batch_of_frames_is_fetched_many_requests_at_once(local_dataset, shared_url, s3_server):
    """What a data loader's worker does with a batch on object storage (TaskDataset.__getitems__): the store's
    latency is paid once per batch, not once per frame."""
    local = Dataset(local_dataset)
    frames = [(eid, "spherical", i, "small") for eid in local.episode_ids for i in range(15)]
    host, port = s3_server.removeprefix("http://").split(":")
    with CountingProxy((host, int(port)), delay=0.05) as slow:
        for threads, most in ((8, 8), (1, 1)):  # (with one thread the frames are read in the block, one by one)
            remote = Dataset(shared_url, storage_options={"endpoint_url": slow.url}, fetch_threads=threads)
            for eid, camera, i, size in (frames[0], frames[15]):  # each episode's episode.json, frames, image file
                remote.image(eid, camera, i, size=size)
            slow.reset()
            with remote.prefetched(frames + frames[:5]):  # a frame asked for twice is fetched once
                got = [remote.image(*f[:3], size=f[3]) for f in frames]
                assert slow.counts["GET"] == len(frames) and slow.most_waiting == most
            assert got == [local.image(*f[:3], size=f[3]) for f in frames]
            slow.reset()
            remote.image(*frames[3][:3], size="small")  # after the block: read again, one GET
            assert dict(slow.counts) == {"GET": 1}
    with pytest.raises(UsageError, match="fetch_threads must be at least 1, got 0"):
        Dataset(shared_url, fetch_threads=0)
    with local.prefetched(frames):  # a local dataset reads as before: nothing is fetched ahead
        assert local._prefetched == {}
