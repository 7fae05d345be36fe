"""An indifferent disc crossing a corridor: the contact accounting in E2 runs of both robot
models, and E3 with indifferent discs through the CLI."""

from __future__ import annotations

import pytest

from chainscout.simulation.cli import main
from chainscout.simulation.experiments import run_e2
from chainscout.simulation.sweep import load_rows

CORRIDOR = """
name: corridor
map: {kind: random, rows: 20, cols: 60, coverage: 0.0, resolution: 0.1, seed: 0,
      start: [0.4, 1.0], goal: [5.6, 1.0]}
team: {radius: 0.12, v_max: 0.6}
lidar: {max_range: 3.0, beams: 120}
dynamic: {count: 1, radius: 0.15, speed: 0.3}
sim: {max_time: 20.0}
"""


@pytest.mark.parametrize("model", ["mecanum", "unicycle"])
@pytest.mark.parametrize("method", ["fused", "astar-only"])
def test_disc_crossing_a_corridor(tmp_path, model, method):
    path = tmp_path / "corridor.yaml"
    path.write_text(CORRIDOR)
    r = run_e2(str(path), 0, {"method": method, "team.model": model})
    assert r["status"] != "error" and r["model"] == model and r["n_discs"] == 1
    for k in ("contacts_active", "contacts_passive", "collisions_dynamic"):
        assert isinstance(r[k], int) and r[k] >= 0
    assert r["contacts_active"] + r["contacts_passive"] == r["collisions_dynamic"]
    ttc = r["min_time_to_collision_s"]
    # the disc starts on the robot's route: the robot closes on it at some point
    assert ttc is not None and ttc >= 0
    if r["collisions_dynamic"]:
        assert ttc == 0.0
    if method == "fused":
        # passive safety: the robot may be hit, never drive into the disc
        assert r["contacts_active"] == 0


def test_e3_indifferent_discs_through_the_cli(tmp_path, capsys):
    out = tmp_path / "e3"
    args = ["paper", "E3", "--quick", "--out", str(out), "--no-progress", "--seeds", "1"]
    assert main([*args, "--set", "dynamic.behaviour=indifferent", "--first-seed", "2"]) == 0
    rows = load_rows(out)
    assert rows and all(r["status"] != "error" for r in rows), [r.get("error") for r in rows]
    assert {r["behaviour"] for r in rows} == {"indifferent"} and {r["seed"] for r in rows} == {2}
    for r in rows:
        assert r["contacts_active"] >= 0 and r["contacts_passive"] >= 0
    text = (out / "report.md").read_text()
    assert "--set dynamic.behaviour=indifferent" in text and "**Seeds.** 2 (1 seed)." in text


ROOM = """
name: crossing
map: {kind: random, rows: 30, cols: 60, coverage: 0.0, resolution: 0.1, seed: 0,
      start: [0.5, 1.5], goal: [5.5, 1.5]}
team: {radius: 0.15, v_max: 0.6}
lidar: {max_range: 4.0, beams: 180}
dynamic: {count: 1, radius: 0.2, speed: 0.35}
sim: {max_time: 40.0}
"""


def _crossing(tmp_path, method: str, model: str):
    import numpy as np

    from chainscout.simulation.experiments import e2_scenario
    from chainscout.simulation.mission import Mission

    path = tmp_path / "crossing.yaml"
    path.write_text(ROOM)
    sc, *_ = e2_scenario(str(path), 0, {"method": method, "team.model": model})
    m = Mission(sc, record_frames=False)
    m.reset()
    # the disc shuttles across the robot's straight route, wall to wall, just ahead of it
    st = m.world.disc_states[0]
    st.xy, st.velocity = np.array([2.2, 0.4]), np.array([0.0, 0.35])
    return m.run()


@pytest.mark.parametrize("model", ["mecanum", "unicycle"])
def test_a_disc_shuttling_across_the_route_is_never_driven_into(tmp_path, model):
    blind = _crossing(tmp_path, "astar-only", model)
    fused = _crossing(tmp_path, "fused", model)
    # the blind pursuit of the straight route meets the disc, driving
    assert blind["contacts_active"] >= 1
    # the fused planner reaches the goal and, if touched at all, only standing
    assert fused["status"] == "reached"
    assert fused["contacts_active"] == 0
    assert fused["contacts_active"] + fused["contacts_passive"] == fused["collisions_dynamic"]
