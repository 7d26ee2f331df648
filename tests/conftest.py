"""Shared fixtures: where the real recordings live, and session-wide synthetic data."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED = REPO_ROOT.parent / "shared"
REALBAGS = SHARED / "data" / "realbags"
IMAGES = SHARED / "data" / "images"


@pytest.fixture(scope="session")
def realbags() -> Path:
    if not REALBAGS.is_dir():
        raise FileNotFoundError(f"real recordings expected at {REALBAGS} (../shared/data/realbags from the project root)")
    return REALBAGS


@pytest.fixture(scope="session")
def real_images() -> Path:
    return IMAGES
