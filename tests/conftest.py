"""Shared fixtures: where the real recordings live, and session-wide synthetic data."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.smalldisk import small_disk  # noqa: F401 (a real small disk, shared by the full-disk tests)

DATA = Path(__file__).resolve().parent / "data"
REALBAGS = DATA / "realbags"
IMAGES = DATA / "images"


@pytest.fixture(scope="session")
def realbags() -> Path:
    if not REALBAGS.is_dir():
        raise FileNotFoundError(f"real recordings expected at {REALBAGS} (tests/data/realbags in the checkout)")
    return REALBAGS


@pytest.fixture(scope="session")
def real_images() -> Path:
    if not IMAGES.is_dir():
        raise FileNotFoundError(f"real photographs expected at {IMAGES} (tests/data/images in the checkout)")
    return IMAGES
