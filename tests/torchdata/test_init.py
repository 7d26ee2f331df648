"""The package faces: ``import huron_data`` needs no torch, and the lazy table of ``huron_data.torchdata`` resolves."""

from __future__ import annotations

import subprocess
import sys

import huron_data.torchdata


def test_import_huron_data_does_not_import_torch(tmp_path):
    code = (
        "import sys, huron_data; huron_data.Dataset; import huron_data.format.reader; sys.exit('torch' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False, cwd=tmp_path).returncode == 0


def test_torchdata_imports_torch_only_when_a_name_is_used(tmp_path):
    code = (
        "import sys, huron_data.torchdata as td\n"
        "assert 'torch' not in sys.modules, 'importing the package imported torch'\n"
        "td.TorchDataset\n"
        "assert 'torch' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)


def test_every_public_name_resolves():
    assert huron_data.torchdata.__all__ == sorted(huron_data.torchdata.__all__)
    for name in huron_data.torchdata.__all__:
        assert getattr(huron_data.torchdata, name) is not None, name
    assert set(huron_data.torchdata.__all__) <= set(dir(huron_data.torchdata))
    assert huron_data.TorchDataset is huron_data.torchdata.TorchDataset
