"""Object storage costs nothing where it is not used: ``import huron_data``, a local conversion and local reads load
no botocore, boto3 or moto and make no S3 or GCS filesystem (pyarrow's S3 client is started by the first one)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

_PROBE = """
import json, sys
from pathlib import Path

def loaded(*tops):
    return sorted(m for m in sys.modules if m.split(".")[0] in tops)

import huron_data
after_import = {"storage": loaded("botocore", "boto3", "moto"), "pyarrow": loaded("pyarrow")}
before = set(sys.modules)
import pyarrow.parquet  # what a local conversion writes with; it imports pyarrow.fs, and so pyarrow._s3fs, itself
by_pyarrow = sorted(m for m in set(sys.modules) - before if m.startswith("pyarrow."))

from huron_data.convert import convert
from huron_data.format.reader import Dataset
from huron_data.storage import location
from tests.bagfactory import BagSpec, write_ros1_bag

out = Path(sys.argv[1])
bag = write_ros1_bag(out / "run0.bag", BagSpec(duration_s=2))
assert convert([bag], out / "ds", image_sizes={"spherical": (64, 32)}, progress=False).ok
ds = Dataset(out / "ds")
eid = ds.episode_ids[0]
ds.table("odometry", eid, rows=(0, 5))
ds.image(eid, "spherical", 0, size="small")
print(json.dumps({
    "after_import": after_import,
    "by_pyarrow": by_pyarrow,
    "storage": loaded("botocore", "boto3", "moto"),
    "objects": [m for m in sys.modules if m in ("huron_data.storage.objects", "huron_data.storage.lease")],
    "filesystems": sorted(str(key[0] if key[0] == "file" else key[1]) for key in location._FILESYSTEMS),
}))
"""


def test_import_and_a_local_conversion_load_no_object_storage_client(tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["after_import"] == {"storage": [], "pyarrow": []}
    assert "pyarrow._s3fs" in found["by_pyarrow"]  # there before huron-data asks for anything
    assert found["storage"] == [] and found["objects"] == []
    assert all(fs == "file" for fs in found["filesystems"])  # at most the local one: no S3 or GCS client made
