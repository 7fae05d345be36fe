"""notebooks/dwa_vs_mpc.ipynb runs headless on its small settings and shows its tables and plots."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[2]


def test_dwa_vs_mpc_notebook_executes():
    nb = nbformat.read(REPO / "notebooks" / "dwa_vs_mpc.ipynb", as_version=4)
    assert any("FULL = False" in c.source for c in nb.cells if c.cell_type == "code")
    client = NotebookClient(
        nb, kernel_name="python3", timeout=240, resources={"metadata": {"path": str(REPO)}}
    )
    client.execute()
    text = ""
    images = 0
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
            data = out.get("data", {})
            text += data.get("text/markdown", "") + data.get("text/plain", "") + out.get("text", "")
            images += "image/png" in data
    assert "6 runs (" in text and "0 failed" in text
    for name in ("| dwa-classic | 2 |", "| dwa | 2 |", "| mpc | 2 |"):
        assert text.count(name) == 2  # in the quality table and in the timing table
    assert "p99 (ms)" in text and "min clearance (m)" in text
    assert images == 2
