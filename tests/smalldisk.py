"""A real small disk for full-disk tests: a tmpfs of a chosen size, mounted under the test's directory."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


class SmallDisk:
    """A tmpfs of ``size`` bytes at ``path``; :meth:`grow` frees space (a remount with a larger size)."""

    def __init__(self, path: Path, size: int):
        self.path = path
        path.mkdir()
        got = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True, text=True
        )
        if got.returncode != 0:
            pytest.skip(f"mounting a tmpfs is not permitted here ({got.stderr.strip() or got.returncode})")

    def grow(self, size: int) -> None:
        subprocess.run(["mount", "-o", f"remount,size={size}", str(self.path)], check=True)

    def close(self) -> None:
        subprocess.run(["umount", str(self.path)], check=False)


@pytest.fixture
def small_disk(tmp_path) -> Iterator:
    disks: list[SmallDisk] = []

    def make(size: int) -> SmallDisk:
        if shutil.which("mount") is None:
            pytest.skip("no mount command here")
        disks.append(SmallDisk(tmp_path / f"disk{len(disks)}", size))
        return disks[-1]

    yield make
    for d in disks:
        d.close()
