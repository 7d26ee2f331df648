"""``huron-data info`` and ``validate`` on a dataset URL with ``--storage-option``, run as a user runs them (a
process of its own, credentials from the environment), and the failures of object storage as one line each:
no bucket, no dataset at the URL, an endpoint that does not answer (or too slowly), refused credentials."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from huron_data.format.reader import Dataset
from huron_data.format.validate import validate_dataset
from huron_data.storage.access import StorageError
from huron_data.storage.location import resolve
from tests.storage.proxy import CountingProxy

REPO = Path(__file__).resolve().parents[2]


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``huron-data ARGS`` from this checkout, in a process of its own (the AWS_* variables of the test server)."""
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *args], cwd=REPO, capture_output=True, text=True, timeout=120
    )


def one_line_error(done: subprocess.CompletedProcess[str]) -> str:
    """The error line of a failed command, checked to be the only output and no traceback."""
    assert done.returncode != 0 and done.stdout == "", done.stdout
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("huron-data: error: ")
    return lines[0].removeprefix("huron-data: error: ")


def test_info_reads_a_dataset_url(local_dataset, shared_url, s3_server):
    done = cli("info", shared_url, "--storage-option", f"endpoint_url={s3_server}")
    assert done.returncode == 0, done.stderr
    local = cli("info", str(local_dataset))
    assert done.stdout == local.stdout.replace(str(local_dataset), shared_url)
    assert done.stdout.startswith(f"dataset   {shared_url}  (format v2")
    as_json = json.loads(cli("info", shared_url, "--json", "--storage-option", f"endpoint_url={s3_server}").stdout)
    assert as_json["dataset"] == shared_url and [r["episode_id"] for r in as_json["per_episode"]] == ["run0", "run1"]


def test_validate_finds_a_sound_dataset_url_sound(shared_url, s3_server):
    for flags in ((), ("--no-checksums",)):
        done = cli("validate", shared_url, *flags, "--storage-option", f"endpoint_url={s3_server}")
        assert (done.returncode, done.stdout, done.stderr) == (0, f"{shared_url}: ok\n", ""), done.stderr[-3000:]


def test_validate_names_each_damaged_object_by_its_url(local_dataset, bucket_url, s3_options, s3_server):
    root = resolve(bucket_url, s3_options)
    fs = root.filesystem
    e0, e1 = f"{bucket_url}/episodes/run0", f"{bucket_url}/episodes/run1"
    with fs.open_output_stream(f"{root.path}/episodes/run0/odometry.parquet") as f:
        f.write(b"PAR1 truncated PAR1")
    image = (local_dataset / "episodes" / "run0" / "images" / "fisheye.mcap").read_bytes()
    at = len(image) // 2
    with fs.open_output_stream(f"{root.path}/episodes/run0/images/fisheye.mcap") as f:  # one byte flipped
        f.write(image[:at] + bytes([image[at] ^ 0xFF]) + image[at + 1 :])
    with fs.open_output_stream(f"{root.path}/episodes/run1/notes.txt") as f:
        f.write(b"added by hand")
    spherical = (local_dataset / "episodes" / "run1" / "images" / "spherical.mcap").read_bytes()
    at = int(Dataset(local_dataset).frames("run1", "spherical")["image_offset"][4].as_py())
    with fs.open_output_stream(f"{root.path}/episodes/run1/images/spherical.mcap") as f:  # frame 4's length
        f.write(spherical[: at - 4] + b"\x00\x00\x00\x00" + spherical[at:])
    fs.delete_file(f"{root.path}/episodes/run1/scan.parquet")
    problems = validate_dataset(bucket_url, storage_options=s3_options)
    upload_again = "re-convert it on the local copy (delete the episode's directory there, re-run `huron-data convert`)"
    assert f"episode run0 at {e0}: file odometry.parquet has 19 bytes, expected " in "\n".join(problems)
    assert any(
        p.startswith(f"episode run0 at {e0}: file images/fisheye.mcap fails its xxh3_128 checksum") for p in problems
    )
    assert any(
        p.startswith(f"episode run1 at {e1}: scan.parquet is missing (episode.json lists it); ") for p in problems
    )
    assert any(p.startswith(f"episode run1 at {e1}: notes.txt is in no inventory (added by hand?)") for p in problems)
    assert any(
        p.startswith(f"episode run1 at {e1}: file images/spherical.mcap fails its xxh3_128 checksum") for p in problems
    )
    assert all(upload_again in p and "upload it to" in p for p in problems if "in no inventory" not in p)
    done = cli("validate", bucket_url, "--storage-option", f"endpoint_url={s3_server}")
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.splitlines() == [f"problem: {p}" for p in problems] + [
        f"{bucket_url}: {len(problems)} problem(s)"
    ]
    # without checksums: no checksum, so the flipped byte in a frame goes unseen, but every frame of the image
    # objects is checked (read in 8 MiB pieces): frame 4 has lost its length
    quick = validate_dataset(bucket_url, checksums=False, storage_options=s3_options)
    frame = f"episode run1 at {e1}: frame row 4 in images/spherical.mcap at {at} is not the data of an image message"
    assert sorted(quick) == sorted([p for p in problems if "checksum" not in p] + [frame])


def test_a_missing_episode_directory_is_named(bucket_url, s3_options):
    root = resolve(bucket_url, s3_options)
    root.filesystem.delete_dir(f"{root.path}/episodes/run1")
    assert validate_dataset(bucket_url, storage_options=s3_options) == [
        f"episode run1 at {bucket_url}/episodes/run1: listed complete but {bucket_url}/episodes/run1 is missing; "
        "re-run `huron-data convert`"
    ]


def test_storage_options_are_checked_on_the_command_line(shared_url, local_dataset):
    assert one_line_error(cli("info", shared_url, "--storage-option", "endpoint_url")) == (
        "--storage-option expects KEY=VALUE, got 'endpoint_url'"
    )
    assert one_line_error(cli("info", shared_url, "--storage-option", "colour=blue")).startswith(
        "--storage-option colour=blue: s3:// takes no option 'colour'; known: access_key, allow_bucket_creation"
    )
    assert one_line_error(cli("validate", str(local_dataset), "--storage-option", "region=x")) == (
        f"--storage-option applies to URLs (s3://, gs://), not to the local path {local_dataset}"
    )


# ----------------------------------------------------------------- what goes wrong with object storage


def test_a_bucket_that_does_not_exist(s3_server, s3_options):
    url = "s3://huron-no-such-bucket/ds"
    want = (
        f"{url}: there is no bucket 'huron-no-such-bucket' at {s3_server}; check the URL (and the endpoint, "
        "--storage-option endpoint_url=...), or create the bucket"
    )
    with pytest.raises(StorageError) as err:
        Dataset(url, storage_options=s3_options)
    assert str(err.value) == want
    assert one_line_error(cli("info", url, "--storage-option", f"endpoint_url={s3_server}")) == want
    assert validate_dataset(url, storage_options=s3_options) == [want]


def test_a_url_that_holds_no_dataset(shared_url, s3_server, s3_options):
    url = shared_url.rsplit("/", 1)[0] + "/nothing_here"
    want = (
        f"{url} is not a huron-data dataset (no manifest.json there): check the URL; a dataset gets there by "
        "converting locally and uploading the directory (docs/CLUSTER.md)"
    )
    with pytest.raises(StorageError) as err:
        Dataset(url, storage_options=s3_options)
    assert str(err.value) == want
    assert one_line_error(cli("info", url, "--storage-option", f"endpoint_url={s3_server}")) == want
    done = cli("validate", url, "--storage-option", f"endpoint_url={s3_server}")  # a problem, as for a directory
    assert (done.returncode, done.stderr) == (1, f"problem: {want}\n{url}: 1 problem(s)\n")


def test_an_endpoint_that_does_not_answer(shared_url):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    options = {"endpoint_url": f"http://127.0.0.1:{port}", "connect_timeout": "1", "request_timeout": "2"}
    with pytest.raises(StorageError, match=f"cannot reach the object store at http://127.0.0.1:{port} reading "):
        Dataset(shared_url, storage_options=options)
    line = one_line_error(cli("info", shared_url, *(f"--storage-option={k}={v}" for k, v in options.items())))
    assert line.startswith(
        f"cannot reach the object store at http://127.0.0.1:{port} reading {shared_url}/manifest.json ("
    )
    assert line.endswith(
        "): check that the server is up and the endpoint is right (--storage-option endpoint_url=URL or "
        "AWS_ENDPOINT_URL)"
    )
    assert "Could not connect" in line or "Connection refused" in line or "Failed to connect" in line


@pytest.fixture
def strict_server() -> Iterator[str]:
    """A second moto server that checks every request's credentials against its (empty) IAM, as AWS does: any key
    is refused. Its own process, since the setting is moto's global."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, INITIAL_NO_AUTH_ACTION_COUNT="0")
    server = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.1)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.terminate()
        server.wait(10)


def test_credentials_the_store_refuses(strict_server):
    url = "s3://huron-data/ds"
    want = (
        f"access denied reading {url}/manifest.json at {strict_server} (AWS Error ACCESS_DENIED during HeadObject "
        "operation: No response body.): the credentials are wrong, expired or may not read bucket 'huron-data'; set "
        "them (AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, AWS_PROFILE, or --storage-option access_key=... "
        "secret_key=...)"
    )
    with pytest.raises(StorageError) as err:
        Dataset(url, storage_options={"endpoint_url": strict_server})
    assert str(err.value) == want
    assert one_line_error(cli("info", url, "--storage-option", f"endpoint_url={strict_server}")) == want


def test_a_store_that_answers_too_slowly(shared_url, s3_server):
    host, port = s3_server.removeprefix("http://").split(":")
    with CountingProxy((host, int(port)), delay=1.5) as slow:
        options = {"endpoint_url": slow.url, "request_timeout": "1", "connect_timeout": "1"}
        with pytest.raises(StorageError) as err:
            Dataset(shared_url, storage_options=options)
    line = str(err.value)
    assert line.startswith(
        f"the object store at {slow.url} did not answer in time reading {shared_url}/manifest.json ("
    )
    assert line.endswith(
        "): it is overloaded or far away; retry, or allow more time (--storage-option request_timeout=SECONDS, "
        "connect_timeout=SECONDS)"
    )
