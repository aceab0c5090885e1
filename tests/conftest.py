"""Shared fixtures: the real recordings in ``../shared/data`` (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("QFTRACK_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of real recordings; tests that need it skip when it is absent."""
    if not DATA.is_dir():
        pytest.skip(f"real recordings not found at {DATA} (set QFTRACK_DATA)")
    return DATA


def data_file(relative: str) -> Path:
    """Path of one real recording, skipping the test when it is absent."""
    path = DATA / relative
    if not path.exists():
        pytest.skip(f"real recording {relative} not found under {DATA}")
    return path
