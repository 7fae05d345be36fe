"""Shared fixtures. Real data lives in ../shared/data; without it tests skip visibly, except under
CI=true, where its absence is a failure."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = Path(os.environ.get("CHAINSCOUT_DATA", REPO.parent / "shared" / "data"))


def data_path(*parts: str) -> Path:
    """Path under the shared data folder; skips (or fails under CI=true) when it is missing."""
    p = DATA_DIR.joinpath(*parts)
    if not p.exists():
        msg = f"real data not found: {p}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg + " (CI=true requires ../shared/data)")
        pytest.skip(msg)
    return p


@pytest.fixture
def shared_data():
    """Callable fixture: ``shared_data("movingai", "den312d")`` -> Path, skipping when absent."""
    return data_path
