"""The A* benchmark runs (quick mode) and reports comparable rows against pyastar2d."""

from __future__ import annotations

import json

import pytest

from chainscout.simulation.cli import main
from tests.conftest import data_path


def test_quick_benchmark_json_rows(capsys):
    data_path("movingai")  # the MovingAI cases need the shared data
    assert main(["bench", "astar", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["benchmark"] == "astar"
    rows = out["results"]
    by = {(r["case"], r["metric"]): r for r in rows}
    for case in ("grid300_cov25", "grid150_cov45"):
        t = by[(case, "time_ms_median")]
        assert t["peer"] == "pyastar2d" and t["value"] > 0 and t["peer_value"] > 0
        assert t["ratio"] == pytest.approx(t["value"] / t["peer_value"])
        ours = by[(case, "path_length_cells_mean")]
        cuts = by[(case, "peer_corner_cut_paths")]["value"]
        # octile-optimal without corner cuts: never longer than a peer path that cuts none
        assert cuts > 0 or ours["value"] <= ours["peer_value"] + 1e-9
    opt = [r for r in rows if r["metric"] == "optimal_fraction"]
    assert len(opt) == 5 and all(r["value"] == 1.0 for r in opt)
    assert by[("all", "time_ratio_geomean")]["value"] > 0
    # the closed-loop explorer against full-map A*, both per 100 m of the same optimal length
    e = by[("explore60_cov25", "planning_per_100m_optimal_s")]
    assert e["peer"] == "full_astar" and e["value"] > e["peer_value"] > 0
    over = by[("explore60_cov25", "overhead_per_100m_optimal_s")]["value"]
    assert over == pytest.approx(e["value"] - e["peer_value"])
