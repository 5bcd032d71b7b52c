"""Shared test fixtures: where the authors' data lives, and skipping when it does not."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_root() -> Path | None:
    """The read-only `shared/` folder beside the checkout (or $SNAPSENSE_SHARED), if present."""
    env = os.environ.get("SNAPSENSE_SHARED")
    path = Path(env) if env else REPO_ROOT.parent / "shared"
    return path if (path / "data").is_dir() else None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """`shared/data`; tests using it are skipped when the data set is absent."""
    root = shared_root()
    if root is None:
        pytest.skip("../shared/data not present")
    return root / "data"
