"""The fusion notebook runs headless from start to end."""

from __future__ import annotations

from tests.conftest import run_notebook


def test_multiview_fusion_notebook_executes():
    text, images = run_notebook("multiview_fusion.ipynb")
    assert "translation_error_after_m" in text
    assert images >= 3
