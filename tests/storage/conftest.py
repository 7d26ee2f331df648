"""A real S3 API server (moto's server mode) on 127.0.0.1 for the object-storage tests, one per test process.

Nothing here mocks pyarrow or huron-data: the tests talk HTTP to the server through pyarrow's S3 filesystem
and botocore, as they would to AWS or MinIO.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator

import pytest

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
