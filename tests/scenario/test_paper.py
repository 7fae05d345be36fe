"""``chainscout paper E1|E2 --quick``: tiny versions of the paper's experiments, end to end."""

from __future__ import annotations

import json

import pytest

from chainscout.simulation.cli import main
from chainscout.simulation.experiments import experiment, experiment_jobs, run_e2
from chainscout.simulation.sweep import load_rows


def _by_method(rows):
    out = {}
    for r in rows:
        out.setdefault(r["variant.method"], []).append(r)
    return out


def test_e1_quick_report_and_resume(tmp_path, capsys):
    out = tmp_path / "e1"
    assert main(["paper", "E1", "--quick", "--out", str(out), "--no-progress"]) == 0
    text = (out / "report.md").read_text()
    assert "chainscout paper E1 --out" in text and "--quick" in text
    assert "8 runs, 2 seeds, 4 groups, 0 failed runs" in text
    rows = _by_method(load_rows(out))
    assert set(rows) == {"full_astar", "explore_known", "explore_unknown", "frontier"}
    for r in rows["full_astar"]:
        assert r["success"] is True and r["length_ratio"] == 1.0 and r["replans"] == 1
    for r in rows["explore_known"]:  # the explorer never beats the optimal length
        assert r["success"] is True and r["length_ratio"] >= 1.0 - 1e-9
        assert r["length_m"] >= r["optimal_m"] - 1e-9 and r["planning_time_s"] > 0
    assert "s planning per 100 m" in text and (out / "boxplots.png").is_file()
    # every method also divided by the same (optimal) length: for full-map A* the two agree, an
    # explorer that drove farther gets the larger same-length figure
    for r in rows["full_astar"]:
        assert r["planning_time_per_100m_optimal_s"] == pytest.approx(r["planning_time_per_100m_s"])
    for r in rows["explore_known"]:
        assert r["planning_time_per_100m_optimal_s"] == pytest.approx(
            100.0 * r["planning_time_s"] / r["optimal_m"]
        )
        assert r["planning_time_per_100m_optimal_s"] >= r["planning_time_per_100m_s"] - 1e-12
    assert "planning per 100 m optimal (s)" in text
    assert "per 100 m of optimal length" in text and "not comparable" in text
    capsys.readouterr()
    # the same command again finds every run done
    assert main(["paper", "E1", "--quick", "--out", str(out), "--no-progress"]) == 0
    assert len(load_rows(out)) == 8


def test_e2_quick_methods_and_smoothness_curve(tmp_path):
    out = tmp_path / "e2"
    assert main(["paper", "E2", "--quick", "--out", str(out), "--no-progress"]) == 0
    rows = _by_method(load_rows(out))
    assert set(rows) == {"fused", "astar-only", "classic-dwa", "classic-dwa-tuned", "nmpc"}
    assert all(r["status"] != "error" for rs in rows.values() for r in rs), [
        r["error"] for rs in rows.values() for r in rs if r["status"] == "error"
    ]
    for r in (r for rs in rows.values() for r in rs):
        assert r["contacts_active"] + r["contacts_passive"] == r["collisions_dynamic"]
        ttc = r["min_time_to_collision_s"]
        assert ttc is None or ttc >= 0
    # the tuned classic DWA is the classic controller with its own tuning
    assert all(r["controller"] == "dwa-classic" for r in rows["classic-dwa-tuned"])
    for r in rows["astar-only"]:
        # pure pursuit on the inflated static plan never touches a wall; a step is a formula
        assert r["collisions_static"] == 0 and 0 < r["solve_time_p50_ms"] < 1.0
        assert r["path_length_m"] > 0.5 * r["plan_length_m"]
    for r in rows["fused"]:
        assert r["solve_time_p50_ms"] > 0 and r["planning_time_s"] > 0
        curve = json.loads(r["smoothness_curve"])
        assert len(curve) == round(r["time_s"] / 0.1)
        assert r["map_seed"] % 10_000 == r["seed"]
        assert sum(curve) == pytest.approx(r["smoothness_cost"], rel=1e-3, abs=1e-3)
    text = (out / "report.md").read_text()
    assert "smoothness_curve.png" in text and (out / "smoothness_curve.png").is_file()
    assert "| fused | 2 |" in text and "| astar-only | 2 |" in text
    assert "| classic-dwa-tuned | 2 |" in text and "active contacts" in text
    assert "**Seeds.** 0-1 (2 seeds)." in text


def test_e2_same_seed_same_run():
    p = {"method": "astar-only", **experiment("E2").quick_fixed}
    a, b = run_e2("demo", 3, p), run_e2("demo", 3, p)
    for r in (a, b):  # wall-clock figures
        for k in ("wall_time_s", "planning_time_s", "solve_time_p50_ms", "solve_time_p99_ms"):
            r.pop(k)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_experiment_jobs_and_bad_input():
    jobs = experiment_jobs(experiment("e2"), seeds=3, quick=True)
    assert len(jobs) == 15 and {dict(j.variant)["method"] for j in jobs} == {
        "fused",
        "astar-only",
        "classic-dwa",
        "classic-dwa-tuned",
        "nmpc",
    }
    assert sorted({j.seed for j in jobs}) == [0, 1, 2]
    assert dict(jobs[0].fixed) == {"sim.max_time": 12.0} and jobs[0].scenario == "demo"
    with pytest.raises(ValueError, match="unknown experiment"):
        experiment("E9")
    with pytest.raises(ValueError, match="E2 method"):
        run_e2("demo", 0, {"method": "teleport"})
    with pytest.raises(ValueError, match="sim.dt"):
        run_e2("demo", 0, {"method": "astar-only", "sim.dt": -1.0})
    assert main(["paper", "E9", "--out", "/tmp/never"]) == 2
    other = experiment_jobs(experiment("E2"), seeds=1, scenario="demo", **{"dynamic.count": 3})
    assert other[0].scenario == "demo"
    assert dict(other[0].fixed) == {"sim.max_time": 240.0, "dynamic.count": 3}
    with pytest.raises(ValueError, match="builds its own maps"):
        experiment_jobs(experiment("E1"), seeds=1, scenario="demo")
    assert main(["paper", "E2", "--set", "novalue", "--out", "/tmp/never"]) == 2
    assert main(["paper", "E2", "--first-seed", "-1", "--out", "/tmp/never"]) == 2
    with pytest.raises(ValueError, match="first seed"):
        experiment_jobs(experiment("E2"), seeds=1, first_seed=-3)
    some = experiment_jobs(experiment("E2"), seeds=2, quick=True, methods=["nmpc", "fused"])
    assert len(some) == 4 and {dict(j.variant)["method"] for j in some} == {"nmpc", "fused"}
    with pytest.raises(ValueError, match="methods must be among"):
        experiment_jobs(experiment("E2"), seeds=1, methods=["fused", "teleport"])
    assert main(["paper", "E2", "--methods", "warp", "--out", "/tmp/never"]) == 2


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
def test_first_seed_gives_held_out_seeds(name):
    exp = experiment(name)
    jobs = experiment_jobs(exp, seeds=3, quick=True, first_seed=100)
    assert sorted({j.seed for j in jobs}) == [100, 101, 102]
    assert len(jobs) == 3 * len(exp.methods)
    # the default block starts at 0; the ids differ, so held-out runs resume apart
    base = experiment_jobs(exp, seeds=3, quick=True)
    assert sorted({j.seed for j in base}) == [0, 1, 2]
    assert not {j.run_id for j in jobs} & {j.run_id for j in base}


def test_classic_dwa_tuned_is_mission_tuning():
    from chainscout.simulation.experiments import e2_scenario

    sc, label, guidance, ctrl = e2_scenario("demo", 0, {"method": "classic-dwa-tuned"})
    t = sc.control.dwa_classic
    assert (label, guidance, ctrl) == ("classic-dwa-tuned", "exploratory", "dwa-classic")
    assert (t.path_gain, t.obstacle_gain, t.predict_time) == (0.5, 0.1, 1.5)
    assert (t.v_resolution, t.omega_resolution) == (0.1, 0.15)
    # as published: the controller's own defaults
    plain, *_ = e2_scenario("demo", 0, {"method": "classic-dwa"})
    assert plain.control.dwa_classic.path_gain == 0.0
    assert plain.control.dwa_classic.obstacle_gain == 1.0
