"""The formation convergence notebook runs headless from start to end on small settings."""

from __future__ import annotations

import nbformat
from nbclient import NotebookClient

from tests.conftest import REPO


def test_formation_convergence_notebook_executes():
    nb = nbformat.read(REPO / "notebooks" / "formation_convergence.ipynb", as_version=4)
    assert any("FULL = False" in c.source for c in nb.cells if c.cell_type == "code")
    client = NotebookClient(
        nb, kernel_name="python3", timeout=120, resources={"metadata": {"path": str(REPO)}}
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "settle_s" in text and "steady-state RMS" in text
    for name in ("lyapunov", "lqr", "mpc"):
        assert f"\n{name:<10} unicycle" in text and f"\n{name:<10} mecanum" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 5
