"""A real S3 API server (moto's server mode) on 127.0.0.1 for the object-storage tests, one per test process.

Nothing here mocks pyarrow or huron-data: the tests talk HTTP to the server through pyarrow's S3 filesystem
and botocore, as they would to AWS or MinIO.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from huron_data.storage.location import resolve
from tests.storage.proxy import CountingProxy


@pytest.fixture(scope="session")
def s3_server() -> Iterator[str]:
    """The endpoint URL of a moto S3 server bound to loopback; credentials and region come from the environment,
    as they would for a user (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_REGION)."""
    from moto.server import ThreadedMotoServer

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    saved = {k: os.environ.get(k) for k in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_REGION")}
    os.environ.update(AWS_ACCESS_KEY_ID="testing", AWS_SECRET_ACCESS_KEY="testing", AWS_REGION="us-east-1")
    try:
        yield f"http://{host}:{port}"
    finally:
        server.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def bucket(s3_server: str) -> str:
    """A fresh, empty bucket on the test server; its name."""
    import boto3

    name = f"huron-{uuid.uuid4().hex[:12]}"
    boto3.client("s3", endpoint_url=s3_server).create_bucket(Bucket=name)
    return name


@pytest.fixture
def s3_options(s3_server: str) -> dict[str, str]:
    """The storage options that point huron-data at the test server (what --storage-option endpoint_url=... sets)."""
    return {"endpoint_url": s3_server}


@pytest.fixture
def counted(s3_server: str) -> Iterator[CountingProxy]:
    """A counting forwarder in front of the S3 server: point storage options at ``counted.url``."""
    host, port = s3_server.removeprefix("http://").split(":")
    proxy = CountingProxy((host, int(port)))
    try:
        yield proxy
    finally:
        proxy.close()


# ----------------------------------------------------------------- datasets on the server


def upload(root: Path, url: str, options: dict[str, str]) -> str:
    """Copy the local dataset ``root`` to ``url`` (``pyarrow.fs.copy_files``, as a user would); returns the URL."""
    import pyarrow.fs as pafs

    where = resolve(url, options)
    pafs.copy_files(str(root), where.path, destination_filesystem=where.filesystem)
    return url


@pytest.fixture(scope="session")
def local_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A converted dataset with every kind of table: two 5 s episodes from the bag factory (odometry at 1 kHz, so
    three row groups; 720-beam scans at 40 Hz, a table worth pruning; training copies of the spherical camera),
    then the pedestrians (LiDAR), chain and graph stages."""
    from huron_data.convert import convert
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from tests.bagfactory import BagSpec, write_ros1_bag

    base = tmp_path_factory.mktemp("storage_src")
    spec = BagSpec(duration_s=5, odom_hz=1000, scan_hz=40, beams=720)
    bags = [write_ros1_bag(base / f"run{i}.bag", spec) for i in range(2)]
    root = base / "ds"
    assert convert(bags, root, image_sizes={"spherical": (64, 32)}, progress=False).ok
    assert run_pedestrians(root, PedestriansOptions(detector="lidar"), progress=False).ok
    assert run_chain(root, ChainOptions(), progress=False).ok
    assert run_graph(root, GraphOptions(), progress=False).ok
    return root


@pytest.fixture(scope="session")
def torch_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two 30 s synthetic episodes with 256x128 training copies, a pedestrians table from the ground truth and the
    chain (the policy's chained goals): what the torch adapters read."""
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.format.reader import Dataset
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.sim.synth import synthesize
    from tests.torchdata.helpers import pedestrians_from_truth

    base = tmp_path_factory.mktemp("storage_torch")
    bags = synthesize(base / "synth", episodes=2, minutes=0.5, seed=0, fmt="ros1", workers=2, progress=False)
    root = base / "ds"
    options = ConvertOptions(inputs=bags, image_sizes={"spherical": (256, 128)}, workers=2)
    assert run_convert(root, options, progress=False).ok
    ds = Dataset(root)
    for eid in ds.episode_ids:
        ds.write_table("pedestrians", pedestrians_from_truth(ds, eid, base / "synth" / f"{eid}.truth"), eid)
    assert run_chain(root, ChainOptions(), progress=False).ok
    return root


@pytest.fixture(scope="session")
def session_bucket(s3_server: str) -> str:
    """A bucket for the whole session (datasets uploaded once and only read)."""
    import boto3

    name = f"huron-session-{uuid.uuid4().hex[:8]}"
    boto3.client("s3", endpoint_url=s3_server).create_bucket(Bucket=name)
    return name


@pytest.fixture(scope="session")
def torch_url(torch_dataset: Path, session_bucket: str, s3_server: str) -> str:
    """``torch_dataset`` on the server, uploaded once."""
    return upload(torch_dataset, f"s3://{session_bucket}/torch_ds", {"endpoint_url": s3_server})


@pytest.fixture(scope="session")
def shared_url(local_dataset: Path, session_bucket: str, s3_server: str) -> str:
    """``local_dataset`` on the server, uploaded once (for the tests that only read it)."""
    return upload(local_dataset, f"s3://{session_bucket}/ds", {"endpoint_url": s3_server})


@pytest.fixture
def bucket_url(local_dataset: Path, bucket: str, s3_options: dict[str, str]) -> str:
    """``local_dataset`` in a fresh bucket of its own (for a test that changes objects)."""
    return upload(local_dataset, f"s3://{bucket}/ds", s3_options)
