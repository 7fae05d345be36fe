"""The fusion notebook runs headless from start to end."""

from __future__ import annotations

import nbformat
from nbclient import NotebookClient

from tests.conftest import REPO


def test_multiview_fusion_notebook_executes():
    nb = nbformat.read(REPO / "notebooks" / "multiview_fusion.ipynb", as_version=4)
    assert any("FULL = False" in c.source for c in nb.cells if c.cell_type == "code")
    client = NotebookClient(
        nb, kernel_name="python3", timeout=120, resources={"metadata": {"path": str(REPO)}}
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "translation_error_after_m" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3
