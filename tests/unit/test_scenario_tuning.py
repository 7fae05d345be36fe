"""The mission's tuning in the scenario: defaults, YAML overrides, validation, and how it reaches
the local controllers."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.simulation.mission import Mission, make_local_controller
from chainscout.simulation.scenario import Scenario, load_scenario, scenario_from_dict
from chainscout.simulation.sweep import apply_overrides


def write(tmp_path, text: str, name: str = "s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_the_tuned_values():
    sc = Scenario()
    assert (sc.team.safety_margin, sc.team.passage_margin) == (0.03, 0.02)
    assert sc.sim.odometry_noise == (0.02, 0.01) and sc.sim.survey_sigma == (0.01, 0.005)
    f = sc.follow
    assert (f.rollout_steps, f.trail_spacing, f.trail_keep, f.tolerance, f.trail_lookahead) == (
        8,
        0.1,
        400,
        0.15,
        0.3,
    )
    c = sc.control
    assert (c.path_window, c.obstacle_voxel, c.brake_margin) == (2.5, 0.05, 0.03)
    assert (c.goal_tolerance, c.goal_tolerance_cells, c.reach_time, c.reach_margin) == (
        0.15,
        0.35,
        1.5,
        0.3,
    )
    assert c.critics is None and sc.dynamic.track_match == 1.0
    assert c.dwa.overrides(0.03) == {
        "lookahead": 0.8,
        "mu": 0.05,
        "lam": 0.08,
        "gamma": 0.3,
        "predict_time": 1.5,
        "n_v": 7,
        "n_omega": 15,
        "max_intrusion": 0.5 * 0.03,
    }
    # the classic DWA's own sampling and gains, as published
    assert c.dwa_classic.overrides(0.03) == {
        "lookahead": 0.8,
        "max_intrusion": 0.5 * 0.03,
        "predict_time": 2.0,
        "v_resolution": 0.05,
        "omega_resolution": 0.05,
        "path_gain": 0.0,
        "obstacle_gain": 1.0,
    }
    # the NMPC's fallback (and seed) samples as the mission DWA does
    assert c.mpc.overrides(0.03) == {
        "lookahead": 0.8,
        "mu": 0.05,
        "lam": 0.08,
        "gamma": 0.3,
        "fallback_predict_time": 1.5,
        "fallback_n_v": 7,
        "fallback_n_omega": 15,
    }


def test_the_nmpc_fallback_samples_as_its_tuning_says():
    from chainscout.core.kinematics import KinematicLimits
    from chainscout.planning.local import make_controller

    lim = KinematicLimits(model="mecanum", v_max=0.6, v_min=-0.3, omega_max=1.5, a_max=1.0)
    c = make_controller("mpc", lim, horizon=20, fallback_predict_time=1.5, fallback_n_v=7,
                        fallback_n_omega=15)  # fmt: skip
    fp = c.fallback.params
    assert (fp.predict_time, fp.n_v, fp.n_omega, fp.n_vy) == (1.5, 7, 15, 5)
    d = make_controller("mpc", lim, horizon=20).fallback.params  # the horizon, DWA defaults
    assert (d.predict_time, d.n_v, d.n_omega) == (pytest.approx(2.0), 9, 21)
    with pytest.raises(ValueError, match="fallback_n_v"):
        make_controller("mpc", lim, fallback_n_v=0)


def test_yaml_tuning_reaches_the_controller(tmp_path):
    sc = load_scenario(
        write(
            tmp_path,
            "team: {radius: 0.1, safety_margin: 0.05}\n"
            "control: {dwa: {n_v: 5, mu: 0.1}, dwa_classic: {lookahead: 1.2}}\n",
        )
    )
    assert sc.control.dwa.n_omega == 15  # the fields not given keep their defaults
    p = make_local_controller(sc, 0.1, 0.03).params
    assert (p.n_v, p.n_omega, p.mu) == (5, 15, 0.1)
    assert p.robot_radius == pytest.approx(0.15) and p.max_intrusion == pytest.approx(0.025)
    assert make_local_controller(sc, 0.1, 0.03, name="dwa-classic").params.lookahead == 1.2


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("control: {dwa: {n_v: 0}}", "control.dwa.n_v: must be >= 1"),
        ("control: {dwa: {n_v: 2.5}}", "control.dwa.n_v: must be an integer"),
        ("control: {mpc: {mu: -0.1}}", "control.mpc.mu: must be > 0"),
        ("control: {dwa: {intrusion_fraction: 1.5}}", "control.dwa.intrusion_fraction"),
        ("control: {dwa_classic: {n_v: 5}}", "control.dwa_classic.n_v: unknown key"),
        ("control: {dwa: 3}", "control.dwa: must be a mapping"),
        ("control: {critics: [{weight: 1.0}]}", "control.critics[0].name: missing"),
        ("control: {critics: [{name: path, weight: -1}]}", "control.critics[0].weight: must be"),
        ("control: {critics: [{name: path, weight: 1, k: {a: 1}}]}", "control.critics[0].k"),
        ("control: {critics: path}", "control.critics: must be a list"),
        ("control: {critics: []}", "control.critics: must list at least one"),
        ("team: {safety_margin: -0.01}", "team.safety_margin: must be >= 0"),
        ("sim: {odometry_noise: [0.1]}", "sim.odometry_noise: must be a list of 2 numbers"),
        ("sim: {survey_sigma: [0.0, 0.01]}", "sim.survey_sigma[0]: must be > 0"),
        ("follow: {trail_keep: 1}", "follow.trail_keep: must be >= 2"),
        ("follow: {spacing: 1}", "follow.spacing: unknown key"),
    ],
)
def test_bad_tuning_names_file_and_field(tmp_path, text, field):
    with pytest.raises(ConfigError, match="s.yaml: ") as e:
        load_scenario(write(tmp_path, text + "\n"))
    assert field in str(e.value)


def test_critics_passed_only_when_given(monkeypatch):
    import chainscout.planning.local as local

    seen = []
    monkeypatch.setattr(local, "make_controller", lambda name, limits, **kw: seen.append(kw))
    make_local_controller(Scenario(), 0.1, 0.03)
    crit = [{"name": "path", "weight": 2.0}, {"name": "clearance", "weight": 1.0, "mu": 0.1}]
    make_local_controller(scenario_from_dict({"control": {"critics": crit}}), 0.1, 0.03)
    assert "critics" not in seen[0]
    assert seen[1]["critics"] == crit


def test_nested_overrides_round_trip():
    sc = scenario_from_dict({"control": {"dwa": {"n_v": 5}}})
    assert scenario_from_dict(sc.to_dict()) == sc
    swept = scenario_from_dict(apply_overrides(sc.to_dict(), {"control.dwa.mu": 0.2}))
    assert (swept.control.dwa.mu, swept.control.dwa.n_v) == (0.2, 5)
    merged = sc.with_overrides(control={"dwa": {"lam": 0.1}})
    assert (merged.control.dwa.lam, merged.control.dwa.n_v) == (0.1, 5)


def test_a_tuning_override_changes_the_mission():
    base = {
        "map": {"kind": "random", "rows": 40, "cols": 40, "coverage": 0.0, "seed": 1},
        "team": {"n_robots": 3, "radius": 0.12, "spacing": 0.5},
        "lidar": {"max_range": 3.0, "beams": 90},
        "sim": {"max_time": 3.0},
    }

    def ekf_error(**sim):
        sc = scenario_from_dict({**base, "sim": {**base["sim"], **sim}})
        return Mission(sc, record_frames=False).run()["ekf_error_rms_m"]

    assert ekf_error() == ekf_error(odometry_noise=[0.02, 0.01])
    assert not np.isclose(ekf_error(), ekf_error(odometry_noise=[0.3, 0.2]))


def test_named_critics_from_yaml_reach_the_mission_controllers(tmp_path):
    from chainscout.simulation.mission import Mission

    p = tmp_path / "critics.yaml"
    p.write_text(
        "team: {n_robots: 2}\n"
        "sim: {max_time: 1.0}\n"
        "control:\n"
        "  critics:\n"
        "    - {name: goal, weight: 1.0}\n"
        "    - {name: clearance, weight: 0.8, mu: 0.1, lam: 0.2}\n"
        "    - {name: path, weight: 0.5}\n"
    )
    sc = load_scenario(p)
    m = Mission(sc, record_frames=False)
    m.reset()
    got = [(c.name, c.weight) for c in m.local[-1].critics]
    assert got == [("goal", 1.0), ("clearance", 0.8), ("path", 0.5)]
    m.run()  # drives with them


@pytest.mark.parametrize(
    "entry, field",
    [
        ("{name: curvature, weight: 1.0}", "control.critics: unknown critic 'curvature'"),
        (
            "{name: clearance, weight: 1.0, sigma: 2}",
            "control.critics: critic 'clearance': unknown field",
        ),
    ],
)
def test_bad_named_critics_fail_at_load_naming_the_field(tmp_path, entry, field):
    p = tmp_path / "bad.yaml"
    p.write_text(f"control:\n  critics: [{entry}]\n")
    with pytest.raises(ConfigError, match=str(p).replace(".", r"\.") + ": " + field):
        load_scenario(p)
