"""Shared fixtures. Real data lives in ../shared/data; without it tests skip visibly, except under
CI=true, where its absence is a failure."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = Path(os.environ.get("CHAINSCOUT_DATA", REPO.parent / "shared" / "data"))
# The NMPC's compiled NLP gives the interpreted one's solutions bit for bit
# (tests/unit/test_nmpc_codegen.py builds and compares them explicitly); elsewhere the suite
# interprets, so a fresh machine does not spend minutes building a library per problem variant.
os.environ.setdefault("CHAINSCOUT_COMPILE", "off")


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


def run_notebook(name: str, timeout: int = 120) -> tuple[str, int]:
    """Execute ``notebooks/NAME`` headless on its small settings (``FULL = False`` must be in a
    code cell); returns the text of its outputs and the number of images. A cell error fails."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(REPO / "notebooks" / name, as_version=4)
    assert any("FULL = False" in c.source for c in nb.cells if c.cell_type == "code")
    client = NotebookClient(
        nb, kernel_name="python3", timeout=timeout, resources={"metadata": {"path": str(REPO)}}
    )
    client.execute()
    text, images = "", 0
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
            data = out.get("data", {})
            text += data.get("text/markdown", "") + data.get("text/plain", "") + out.get("text", "")
            images += "image/png" in data
    return text, images
