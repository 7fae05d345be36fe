"""The built wheel, installed into a fresh virtual environment outside the checkout, works from
another folder: built-in scenarios, the demo and a benchmark are found as package data, and
nothing but ``chainscout`` is installed at top level."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.slow


def _run(cmd, cwd, timeout=600, check=True):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    p = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    if check and p.returncode != 0:
        raise AssertionError(
            f"{cmd} exited {p.returncode}:\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
        )
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("wheel")
    dist = root / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, REPO], cwd=root)
    (wheel,) = dist.glob("chainscout-*.whl")
    # a plain interpreter, not this test's virtual environment
    base = Path(getattr(sys, "_base_executable", sys.executable))
    venv = root / "venv"
    _run([base, "-m", "venv", venv], cwd=root)
    _run([venv / "bin" / "pip", "install", "-q", f"{wheel}[bench]"], cwd=root, timeout=900)
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    return wheel, venv / "bin", elsewhere


def test_wheel_holds_one_top_level_package_and_the_data(installed):
    wheel, _, _ = installed
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
        metadata = z.read(meta).decode()
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"chainscout"}
    for required in (
        "chainscout/scenarios/demo.yaml",
        "chainscout/scenarios/paper-150-dynamic.yaml",
        "chainscout/benchmarks/astar.py",
        "chainscout/core/grid.py",
        "chainscout/simulation/cli.py",
    ):
        assert required in names
    assert "License-Expression: MIT" in metadata


def test_old_top_level_names_are_not_importable(installed):
    _, bin_dir, elsewhere = installed
    for name in ("core", "planning", "formation", "estimation", "simulation"):
        p = _run([bin_dir / "python", "-c", f"import {name}"], cwd=elsewhere, check=False)
        assert p.returncode != 0 and "ModuleNotFoundError" in p.stderr, name
    p = _run(
        [bin_dir / "python", "-c", "import chainscout.core.grid as g; print(g.__file__)"], elsewhere
    )
    assert "site-packages" in p.stdout


def test_scenarios_demo_and_bench_from_another_folder(installed):
    _, bin_dir, elsewhere = installed
    exe = bin_dir / "chainscout"
    listed = _run([exe, "scenarios"], elsewhere).stdout
    for name in ("demo", "paper-150-dynamic", "paper-300", "willow"):
        assert name in listed

    out = elsewhere / "demo-output"
    _run([exe, "demo", "--out", out], elsewhere)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "demo"
    assert len(summary["monitors"]) >= 1 and summary["sim_time_s"] > 0

    p = _run([exe, "bench", "astar", "--quick", "--json"], elsewhere)
    report = json.loads(p.stdout)
    assert report["benchmark"] == "astar"
    timed = [r for r in report["results"] if r["metric"] == "time_ms_median"]
    assert timed and all(r["peer"] == "pyastar2d" and r["ratio"] > 0 for r in timed)
