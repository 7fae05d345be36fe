"""notebooks/dwa_vs_mpc.ipynb runs headless on its small settings and shows its tables and plots."""

from __future__ import annotations

from tests.conftest import run_notebook


def test_dwa_vs_mpc_notebook_executes():
    text, images = run_notebook("dwa_vs_mpc.ipynb", timeout=240)
    assert "6 runs (" in text and "0 failed" in text
    for name in ("| dwa-classic | 2 |", "| dwa | 2 |", "| mpc | 2 |"):
        assert text.count(name) == 2  # in the quality table and in the timing table
    assert "p99 (ms)" in text and "min clearance (m)" in text
    assert images == 2
