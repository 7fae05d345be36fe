"""The formation convergence notebook runs headless from start to end on small settings."""

from __future__ import annotations

import re

from tests.conftest import run_notebook


def test_formation_convergence_notebook_executes():
    text, images = run_notebook("formation_convergence.ipynb")
    assert "settle_s" in text and "steady-state RMS" in text
    for name in ("lyapunov", "lqr", "mpc"):
        assert f"\n{name:<10} unicycle" in text and f"\n{name:<10} mecanum" in text
    assert images >= 6
    # the mission section: both modes, and auto was rigid for part of the time
    assert "trail  formation error RMS by mode" in text
    auto = text[text.index("auto   formation error RMS by mode") :].splitlines()[0]
    assert re.search(r"'rigid': 0\.\d*[1-9]", auto.split("time fraction")[1]), auto
