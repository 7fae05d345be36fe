"""The mission commands end to end: demo (with its GIF), run, scenarios, validate."""

from __future__ import annotations

import importlib.util
import json

import pytest

from chainscout.simulation.cli import main
from chainscout.simulation.outputs import read_trajectories

SUMMARY_KEYS = {
    "status",
    "sim_time_s",
    "wall_time_s",
    "collisions",
    "coverage_fraction",
    "explored_fraction",
    "los_link_fraction",
    "formation_error_rms_m",
    "smoothness_cost",
    "robots",
}

SMALL = """
name: tiny
map: {kind: random, rows: 30, cols: 30, coverage: 0.0, seed: 2}
team: {n_robots: 2, radius: 0.12, spacing: 0.5}
lidar: {max_range: 2.5, beams: 72}
chain: {entered_distance: 0.4, theta_view: 3.0, d_robot: 6.0}
sim: {max_time: 4.0}
"""


def test_demo_writes_everything(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert SUMMARY_KEYS <= set(s)
    assert s["collisions"] == 0
    assert s["status"] in (
        "reached",
        "explored",
        "unreachable",
        "chain-limit",
        "explored-in-reach",
        "timeout",
    )
    for name in ("summary.json", "trajectories.csv", "map.png", "animation.gif", "cloud.ply"):
        assert (out / name).stat().st_size > 0, name
    disk = json.loads((out / "summary.json").read_text())
    assert disk["status"] == s["status"] and disk["robots"] == s["robots"]
    tr = read_trajectories(out / "trajectories.csv")
    assert set(tr["robot"]) == set(range(len(s["robots"])))
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"


def test_run_yaml_with_overrides_and_table(tmp_path, capsys):
    p = tmp_path / "tiny.yaml"
    p.write_text(SMALL)
    out = tmp_path / "o"
    rc = main(
        [
            "run",
            str(p),
            "--controller",
            "dwa-classic",
            "--follower",
            "lqr",
            "--localisation",
            "truth",
            "--seed",
            "5",
            "--out",
            str(out),
            "--no-animation",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "mission tiny" in text and "dwa-classic / lqr / truth" in text
    assert "collisions" in text
    assert not (out / "animation.gif").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["seed"] == 5 and s["controller"] == "dwa-classic" and s["follower"] == "lqr"
    assert s["sim_time_s"] == pytest.approx(4.0)


def test_scenarios_lists_builtins(capsys):
    assert main(["scenarios", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)["scenarios"]}
    assert {"demo", "paper-300", "paper-150-dynamic", "willow"} <= names


def test_validate_good_and_bad(tmp_path, capsys):
    assert main(["validate", "demo"]) == 0
    assert capsys.readouterr().out.startswith("ok: demo")
    bad = tmp_path / "bad.yaml"
    bad.write_text("team: {n_robots: 1}\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "team.n_robots" in err and "bad.yaml" in err and len(err.strip().splitlines()) == 1


def test_run_unknown_scenario_is_one_line(capsys):
    assert main(["run", "no-such-thing"]) == 2
    err = capsys.readouterr().err
    assert "no-such-thing" in err and len(err.strip().splitlines()) == 1


def test_bench_mission_quick(capsys):
    assert main(["bench", "mission", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["results"]
    rtf = [r for r in rows if r["metric"] == "realtime_factor"]
    assert [r["case"] for r in rtf] == ["dwa", "dwa-classic", "mpc"]
    for r in rtf:
        assert r["value"] > 0 and r["robots"] == 5
        assert r["simulated_s"] == pytest.approx(3.0)
    same = {r["case"]: r for r in rows if r["metric"] == "realtime_factor_same_stretch"}
    assert list(same) == ["dwa-classic", "mpc"]
    for case, r in same.items():
        # both runs span 3 s here: the realtime factors of the two full runs
        rt = {x["case"]: x["value"] for x in rtf}
        assert r["peer"] == "dwa" and r["steps"] == 30 and r["repeats"] == 1
        assert r["pair_ratios"] == [pytest.approx(r["ratio"])]
        assert r["value"] == pytest.approx(rt[case]) and r["peer_value"] == pytest.approx(rt["dwa"])
        assert r["ratio"] == pytest.approx(rt[case] / rt["dwa"])
    peer = {r["case"]: r for r in rows if r["metric"] == "step_ms"}
    assert list(peer) == ["dwa", "dwa-classic", "mpc", "world+scans"]
    for case, r in peer.items():
        assert r["value"] > 0 and r["unit"] == "ms"
        if case != "world+scans":
            # the mean step of the stretch the realtime factor was measured on
            rt = next(x for x in rtf if x["case"] == case)
            assert r["value"] == pytest.approx(rt["step_ms"])
        if importlib.util.find_spec("irsim") is None:
            assert (
                r["peer_value"] is None and r["ratio"] is None and "not installed" in r["skipped"]
            )
        else:
            assert r["peer"] == "ir-sim env.step" and r["peer_version"] == "2.12.0"
            assert r["steps"] == 30 and r["peer_value"] > 0
            assert r["ratio"] == pytest.approx(r["value"] / r["peer_value"])
            if case != "world+scans":
                # the replayed commands drove ir-sim's robots exactly where ours went
                assert r["peer_final_position_gap_m"] < 1e-6
