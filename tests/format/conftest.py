"""Fixtures of the validate tests: one sound dataset built once, a fresh copy of it per test."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.format.test_validate import build_dataset


@pytest.fixture(scope="session")
def sound_dataset(tmp_path_factory) -> Path:
    return build_dataset(tmp_path_factory.mktemp("validate_src"))


@pytest.fixture
def ds_root(sound_dataset, tmp_path) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(sound_dataset, root)
    return root
