"""Scenario files: defaults, built-ins, and clear errors naming the field and the file."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.simulation.scenario import (
    Scenario,
    builtin_scenarios,
    load_scenario,
    map_file_path,
    resolve_scenario,
    scenario_from_dict,
)


def write(tmp_path, text: str, name: str = "s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtins_present_and_valid():
    names = set(builtin_scenarios())
    assert {"demo", "paper-300", "paper-150-dynamic", "willow"} <= names
    for name in names:
        sc = resolve_scenario(name)
        assert sc.name == name
        assert sc.team.n_robots >= 2
    assert resolve_scenario("paper-150-dynamic").dynamic.count > 0
    assert resolve_scenario("paper-300").map.kind == "paper-300"


def test_empty_file_gives_defaults(tmp_path):
    sc = load_scenario(write(tmp_path, ""))
    assert sc == Scenario(name="s")
    assert sc.team.n_robots == 5 and sc.sim.dt == 0.1


def test_values_are_converted(tmp_path):
    sc = load_scenario(
        write(tmp_path, "team: {n_robots: 3, v_max: 1}\nchain: {trigger: point, point: [1, 2.5]}\n")
    )
    assert sc.team.n_robots == 3 and isinstance(sc.team.v_max, float)
    assert sc.chain.point == (1.0, 2.5)


@pytest.mark.parametrize(
    "text, field",
    [
        ("team: {n_robot: 3}", "team.n_robot: unknown key"),
        ("colour: red", "colour: unknown key"),
        ("team: {n_robots: three}", "team.n_robots: must be an integer"),
        ("team: {n_robots: 2.5}", "team.n_robots: must be an integer"),
        ("team: {n_robots: 13}", "team.n_robots: must be in"),
        ("team: {n_robots: 1}", "team.n_robots: a lone robot cannot deploy a chain"),
        (
            "dynamic: {count: 1, placement: route}\nexploration: {mode: goal-unknown}",
            "exploration.mode: a static plan",
        ),
        (
            "control: {obstacles: scan, point_memory: true}",
            "control.point_memory: needs control.obstacles: truth",
        ),
        ("dynamic: {behaviour: polite}", "dynamic.behaviour: must be one of"),
        ("lidar: {max_range: -1}", "lidar.max_range: must be > 0"),
        ("control: {local: pid}", "control.local: must be one of"),
        ("control: {follower: magic}", "control.follower: must be one of"),
        ("control: {formation: wedge}", "control.formation: must be one of"),
        ("control: {formation_angle: 2.0}", "control.formation_angle: must be in [0, pi/2]"),
        ("control: {formation_hold: -1}", "control.formation_hold: must be >= 0"),
        ("chain: {theta_view: 7}", "chain.theta_view"),
        ("chain: {trigger: point}", "chain.point"),
        ("output: {animation: 1}", "output.animation: must be true or false"),
        ("map: {start: [1]}", "map.start: must be a list of 2 numbers"),
        ("map: {kind: file}", "map.file"),
        ("sim: 3", "sim: must be a mapping"),
        ("- a\n- b", "must hold a mapping"),
    ],
)
def test_bad_scenarios_name_field_and_file(tmp_path, text, field):
    p = write(tmp_path, text, "bad.yaml")
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert field in msg
    assert str(p) in msg


def test_bad_yaml_syntax(tmp_path):
    p = write(tmp_path, "team: {n_robots: [1, 2\n", "broken.yaml")
    with pytest.raises(ConfigError, match="broken.yaml: not valid YAML"):
        load_scenario(p)


def test_missing_file_and_unknown_builtin(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(FileNotFoundError, match="built-ins"):
        resolve_scenario("no-such-scenario")


def test_missing_real_map_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CHAINSCOUT_DATA", str(tmp_path / "absent"))
    sc = resolve_scenario("willow")
    with pytest.raises(ConfigError, match="map.data_file: real map not found"):
        map_file_path(sc)


def test_relative_map_file(tmp_path):
    (tmp_path / "m.map").write_text("type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    sc = load_scenario(write(tmp_path, "map: {kind: file, file: m.map, start: [0.5, 0.5]}"))
    assert map_file_path(sc) == (tmp_path / "m.map").resolve()
    sc2 = load_scenario(
        write(tmp_path, "map: {kind: file, file: x.map, start: [0.5, 0.5]}", "t.yaml")
    )
    with pytest.raises(ConfigError, match="map.file: map file not found"):
        map_file_path(sc2)


def test_overrides_are_validated():
    sc = scenario_from_dict({"name": "x"})
    sc2 = sc.with_overrides(control={"local": "mpc"}, sim={"seed": 4})
    assert sc2.control.local == "mpc" and sc2.sim.seed == 4 and sc.sim.seed == 0
    with pytest.raises(ConfigError, match="control.local"):
        sc.with_overrides(control={"local": "nope"})


def test_round_trip_through_dict():
    sc = resolve_scenario("paper-150-dynamic")
    again = scenario_from_dict(sc.to_dict())
    assert again == sc
    assert np.isclose(again.lidar.fov, 2 * np.pi)
