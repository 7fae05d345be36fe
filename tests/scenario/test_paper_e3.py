"""E3: the greedy chain placement on a known map, and ``chainscout paper E3 --quick`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.raycast import line_of_sight
from chainscout.estimation.coverage import coverage
from chainscout.simulation.cli import main
from chainscout.simulation.experiments import e3_scenario, greedy_chain_placement
from chainscout.simulation.scenario import resolve_scenario
from chainscout.simulation.sweep import load_rows


def _l_corridor() -> OccupancyGrid:
    """A 1 m wide L: 6 m along the bottom, then 6 m up the right side (0.1 m cells)."""
    occ = np.ones((60, 60), dtype=bool)
    occ[0:10, 0:60] = False
    occ[0:60, 50:60] = False
    return OccupancyGrid.from_occupied(occ, 0.1)


def test_greedy_chain_turns_the_corner_with_line_of_sight():
    g = _l_corridor()
    start = np.array([0.5, 0.5])
    pos = greedy_chain_placement(g, start, 3, max_range=3.0, link_range=3.0, robot_radius=0.15)
    assert pos.shape == (3, 2)
    blocked = g.occupied_mask
    prev = start
    for p in pos:  # every link is short enough and unobstructed
        assert np.hypot(*(p - prev)) <= 3.0 + 1e-9
        assert line_of_sight(blocked, g.resolution, g.origin, prev, p)
        prev = p
    covs = [coverage(g, pos[:k], 3.0, start_xy=start).fraction for k in (1, 2, 3)]
    assert covs[0] < covs[1] < covs[2]
    # three 3 m sensors chained from the corner's far end see well over half of the 12 m of L
    assert covs[2] > 0.55
    assert pos[-1][1] > 1.0  # the chain went round the corner
    assert greedy_chain_placement(g, start, 0, 3.0, 3.0).shape == (0, 2)


def test_greedy_chain_stops_when_no_candidate_keeps_the_link():
    g = _l_corridor()
    pos = greedy_chain_placement(g, [0.5, 0.5], 10, max_range=1.0, link_range=0.2)
    assert len(pos) < 10  # links of 0.2 m on a 0.3 m candidate lattice run out quickly


def test_e3_entries_put_start_and_goal_in_opposite_corners():
    sc = resolve_scenario("demo")
    a = e3_scenario(sc, 0, "sw-ne")
    b = e3_scenario(sc, 0, "ne-sw")
    assert a.map.start[0] < 1.5 and a.map.goal[0] > 4.5
    assert b.map.start == pytest.approx(a.map.goal, abs=0.5)
    with pytest.raises(ValueError, match="entry"):
        e3_scenario(sc, 0, "up")


def test_e3_quick_cli(tmp_path):
    out = tmp_path / "e3"
    assert main(["paper", "E3", "--quick", "--out", str(out), "--no-progress"]) == 0
    rows = load_rows(out)
    assert sorted(r["variant.method"] for r in rows) == ["ne-sw", "nw-se", "se-nw", "sw-ne"]
    for r in rows:
        assert r["status"] != "error", r["error"]
        assert r["entry"] == r["variant.method"]
        assert r["greedy_monitors"] <= r["monitors"]
        assert 0.0 <= r["coverage_fraction"] <= 1.0 and 0.0 <= r["greedy_coverage_fraction"] <= 1.0
        assert len(json.loads(r["greedy_positions"])) == r["greedy_monitors"]
        if r["monitors"]:
            assert r["los_link_fraction"] > 0.5
    text = (out / "report.md").read_text()
    assert "greedy coverage" in text and "coverage / greedy" in text


# the coverage-aware deployment, opt-in (the defaults are the link rule alone)
COVERAGE = {
    "chain.placement": "coverage",
    "chain.explore_in_reach": True,
    "chain.relay_distance": 1.0,
}


@pytest.mark.slow
def test_coverage_deployment_reaches_a_measured_fraction_of_greedy():
    from chainscout.simulation.experiments import run_e3

    # paper-150 map of (tuning) seed 60 from the south-west corner: measured 0.141 coverage,
    # 0.872 of the greedy placement's, with the coverage placement and the leader in reach
    row = run_e3("paper-150-dynamic", 60, {"entry": "sw-ne", "output.animation": False, **COVERAGE})
    assert row["placement"] == "coverage"
    assert row["status"] == "explored-in-reach"
    assert row["monitors"] == 5
    assert row["coverage_vs_greedy"] >= 0.75
    assert row["coverage_fraction"] >= 0.12
    assert row["los_link_fraction"] >= 0.995
    assert row["contacts_active"] == 0
    assert 0 < row["coverage_t90_s"] <= row["sim_time_s"]
    assert row["relay_moves"] >= 0 and row["relay_distance_m"] >= 0


@pytest.mark.slow
def test_relays_move_forward_within_their_bound_and_keep_the_links():
    from chainscout.simulation.mission import Mission

    sc = e3_scenario(resolve_scenario("paper-150-dynamic"), 74, "sw-ne")  # a tuning seed
    sc = sc.with_overrides(chain={k.split(".")[1]: v for k, v in COVERAGE.items()})
    m = Mission(sc, record_frames=False)
    m.reset(74)
    s = m.run()
    # measured on this map: one relay moves 0.32 m forward once everyone stands
    assert s["relay_moves"] == len(s["relays"]) >= 1
    bound = sc.chain.relay_distance + sc.chain.arrive_radius
    assert all(0 < r["moved_m"] <= bound for r in s["relays"])
    assert s["relay_distance_m"] == pytest.approx(sum(r["moved_m"] for r in s["relays"]))
    assert s["los_link_fraction"] == 1.0 and s["contacts_active"] == 0
    # the coverage curve ends at the final coverage, after the relays moved (the curve reuses a
    # monitor's view cast where it first stood within 1 mm of its pose, the final coverage casts
    # at the exact pose: rays grazing a corner may differ, a few cells)
    assert s["coverage_curve"][-1][1] == pytest.approx(s["coverage_fraction"], abs=1e-3)
    assert s["coverage_curve"][-1][0] >= max(r["time_s"] for r in s["relays"])
