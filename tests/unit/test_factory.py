"""Controller factory and critic lists: names, defaults, explicit lists, one-line config errors."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import KinematicLimits
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import (
    ClassicDWA,
    GaussianClearanceCritic,
    ImprovedDWA,
    Obstacles,
    Reference,
    build_critics,
    controller_names,
    critic_names,
    default_critics,
    make_controller,
    register_controller,
)
from chainscout.planning.local.critics import critic_from_spec

LIM = KinematicLimits(v_max=1.0, v_min=-0.3, omega_max=1.5, a_max=1.0, alpha_max=3.0)
OBS = Obstacles(
    points=[[1.2, 0.35], [1.2, 0.55], [2.2, -0.4], [0.6, -0.5]],
    centers=[[2.0, 0.8]],
    velocities=[[0.0, -0.2]],
    radii=[0.2],
)
PATH = [[0.0, 0.0], [1.5, 0.0], [3.0, 0.5]]


def _states(n=5, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x, y = rng.uniform(-0.3, 0.4), rng.uniform(-0.2, 0.2)
        th = rng.uniform(-0.6, 0.6)
        out.append(State(Pose2D(x, y, th), v=rng.uniform(0.0, 0.6), omega=rng.uniform(-0.5, 0.5)))
    return out


def _commands(ctrl, states, path=PATH):
    out = []
    for s in states:
        ctrl.reset()
        res = ctrl.command(s, Reference(goal=[3.0, 0.5], path=path), OBS)
        out.append(res.command.as_array())
    return np.array(out)


def test_registry_lists_the_built_in_controllers_and_critics():
    assert controller_names()[:3] == ("dwa-classic", "dwa", "mpc")
    assert set(critic_names()) >= {"goal", "smoothness", "clearance", "heading", "path"}
    assert {"obstacle", "speed"} <= set(critic_names())
    assert [e["name"] for e in default_critics("dwa")] == [
        "goal", "smoothness", "clearance", "heading", "path", "dynamic_clearance"
    ]  # fmt: skip
    assert [e["name"] for e in default_critics("dwa-classic")] == ["heading", "speed", "obstacle"]
    clearance = default_critics("mpc", gamma=0.3)[2]
    assert clearance == {
        "name": "clearance", "weight": 0.3, "mu": 0.4, "lam": 0.25, "one_sided": True,
        "aggregate": "mean", "softmin": 20.0,
    }  # fmt: skip


@pytest.mark.parametrize("name", ["dwa-classic", "dwa"])
def test_default_list_given_by_name_gives_the_same_commands(name):
    kw = {"path_gain": 0.5} if name == "dwa-classic" else {"mu": 0.2}
    states = _states()
    ref = _commands(make_controller(name, LIM, **kw), states)
    named = make_controller(name, LIM, critics=default_critics(name, LIM, **kw), **kw)
    np.testing.assert_array_equal(_commands(named, states), ref)


def test_default_list_given_by_name_gives_the_same_nmpc_commands():
    states = _states(3, seed=1)
    kw = {"horizon": 10, "stuck": None}
    ref = _commands(make_controller("mpc", LIM, **kw), states)
    named = make_controller("mpc", LIM, critics=default_critics("mpc", LIM, **kw), **kw)
    np.testing.assert_array_equal(_commands(named, states), ref)


def test_a_list_without_the_clearance_critic_changes_the_choice():
    entries = [e for e in default_critics("dwa") if e["name"] != "clearance"]
    states = _states(8, seed=2)
    ref = _commands(make_controller("dwa", LIM), states)
    blind = make_controller("dwa", LIM, critics=entries)
    assert [c.name for c in blind.critics] == [
        "goal", "smoothness", "heading", "path", "dynamic_clearance"
    ]  # fmt: skip
    assert not np.array_equal(_commands(blind, states), ref)


def test_critic_instances_pass_through_and_round_trip():
    c = GaussianClearanceCritic(0.7, mu=0.3, one_sided=True)
    assert critic_from_spec(c) is c
    again = critic_from_spec(c.spec())
    assert type(again) is GaussianClearanceCritic and again.spec() == c.spec()
    ctrl = make_controller("dwa-classic", LIM, critics=[{"name": "speed", "weight": 2.0}])
    assert isinstance(ctrl, ClassicDWA) and ctrl.critics[0].weight == 2.0


@pytest.mark.parametrize(
    "entry, words",
    [
        ({"name": "clearence", "weight": 1.0}, ["unknown critic 'clearence'", "clearance"]),
        ({"weight": 1.0}, ["unknown critic None"]),
        ({"name": "clearance", "weight": 1.0, "muu": 0.2}, ["'clearance'", "'muu'"]),
        ({"name": "goal", "weight": -1.0}, ["'goal'", "weight"]),
        ({"name": "goal", "weight": "1"}, ["'goal'", "weight"]),
        ({"name": "goal", "weight": float("nan")}, ["'goal'", "weight"]),
        ({"name": "goal"}, ["'goal'", "weight is missing"]),
        ({"name": "clearance", "weight": 1.0, "lam": 0.0}, ["'clearance'", "lam"]),
        ({"name": "clearance", "weight": 1.0, "one_sided": "yes"}, ["'clearance'", "one_sided"]),
        ({"name": "clearance", "weight": 1.0, "aggregate": "max"}, ["'clearance'", "aggregate"]),
        ({"name": "path", "weight": 1.0, "softmin": "x"}, ["'path'", "softmin"]),
        ("goal", ["mapping"]),
    ],
)
def test_bad_entries_raise_config_error_naming_critic_and_field(entry, words):
    for build in (
        lambda: make_controller("dwa", LIM, critics=[entry]),
        lambda: build_critics([entry]),
    ):
        with pytest.raises(ConfigError) as err:
            build()
        msg = str(err.value)
        assert "\n" not in msg
        for w in words:
            assert w in msg


def test_bad_lists_raise_config_error():
    with pytest.raises(ConfigError, match="listed twice"):
        build_critics([{"name": "goal", "weight": 1.0}, {"name": "goal", "weight": 2.0}])
    with pytest.raises(ConfigError, match="empty"):
        build_critics([])
    with pytest.raises(ConfigError, match="list"):
        build_critics({"name": "goal", "weight": 1.0})
    with pytest.raises(ConfigError, match="unknown controller 'teleport'"):
        make_controller("teleport", critics=[])


def test_register_controller_adds_a_name():
    built = []

    def builder(limits=None, critics=None, **overrides):
        built.append((critics, overrides))
        return ImprovedDWA(critics=critics)

    register_controller("test-dwa", builder)
    try:
        assert "test-dwa" in controller_names()
        make_controller("test-dwa", LIM, critics=[{"name": "goal", "weight": 1.0}], x=1)
        assert built[-1][1] == {"x": 1} and built[-1][0][0].name == "goal"
        # without a default_critics function the listing reads the built controller
        assert [e["name"] for e in default_critics("test-dwa")] == [
            "goal", "smoothness", "clearance", "heading", "path", "dynamic_clearance"
        ]  # fmt: skip
    finally:
        from chainscout.planning.local import factory

        factory._BUILDERS.pop("test-dwa")
    with pytest.raises(ValueError, match="callable"):
        register_controller("x", None)


def test_nmpc_module_does_not_import_the_dwa():
    import ast
    import inspect

    from chainscout.planning.local import nmpc

    tree = ast.parse(inspect.getsource(nmpc))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not {"chainscout.planning.local.dwa", "chainscout.planning.local.factory"} & imported
