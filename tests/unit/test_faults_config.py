"""The ``faults`` section of a scenario: validation, the shorthand and its expansion."""

from __future__ import annotations

import math

import pytest

from chainscout.core.errors import ConfigError
from chainscout.simulation.faults import SHORTHAND, FaultEvent
from chainscout.simulation.scenario import resolve_scenario, scenario_from_dict
from chainscout.simulation.sweep import apply_overrides


def _faults(value):
    return scenario_from_dict({"faults": value}, source="x.yaml").faults


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"kind": "meteor"}, "x.yaml: faults.kind: must be one of none, robot-loss"),
        (
            [{"kind": "meteor", "robots": 1, "start": 1.0}],
            "x.yaml: faults.events[0].kind: must be one of robot-loss",
        ),
        (
            [{"kind": "stall", "robots": 1, "start": 5.0, "end": 2.0}],
            "x.yaml: faults.events[0].end: must be after start (5.0 s), got 2.0",
        ),
        (
            [
                {"kind": "stall", "robots": 1, "start": 1.0},
                {"kind": "stall", "robots": 7, "start": 1},
            ],
            "x.yaml: faults.events[1].robots: robot 7 is not in the team (ids 0..4)",
        ),
        (
            [{"kind": "stall", "robots": 1, "start": 1.0, "scale": 0.5}],
            "x.yaml: faults.events[0].scale: unknown key for stall (known: kind, robots, start, end)",
        ),
        ({"colour": "red"}, "x.yaml: faults.colour: unknown key"),
        (
            [{"kind": "link-loss", "robots": [2], "start": 1.0}],
            "x.yaml: faults.events[0].robots: link-loss takes 2 robot ids >= 0, got [2]",
        ),
        (
            [{"kind": "lidar-dropout", "robots": 0, "start": 1.0, "missing": 1.2}],
            "x.yaml: faults.events[0].missing: must be in [0, 1], got 1.2",
        ),
        ([{"kind": "stall", "start": 1.0}], "x.yaml: faults.events[0].robots: missing"),
        ({"kind": "link-loss", "robot": 4}, "x.yaml: faults.robot: robot 5 is not in the team"),
    ],
)
def test_bad_faults_sections_name_the_field(value, message):
    with pytest.raises(ConfigError) as e:
        _faults(value)
    assert str(e.value).startswith(message), str(e.value)
    assert "\n" not in str(e.value)


def test_events_parse_with_their_kinds_parameters():
    f = _faults(
        [
            {"kind": "robot-loss", "robots": 1, "start": 3, "end": ".inf", "once_monitor": True},
            {"kind": "odometry-slip", "robots": [2], "start": 1.5, "end": 4, "scale": 0.7},
            {"kind": "link-loss", "robots": [1, 2], "start": 2, "end": 12},
        ]
    )
    loss, slip, cut = f.events
    assert loss.robots == (1,) and math.isinf(loss.end) and loss.once_monitor
    assert slip.scale == 0.7 and slip.start == 1.5 and slip.end == 4.0
    assert cut.robots == (1, 2) and cut.end - cut.start == 10.0
    assert f.enabled
    # the YAML form round-trips through to_dict / with_overrides
    sc = scenario_from_dict({"faults": [loss.as_dict(), slip.as_dict()]})
    assert sc.with_overrides(sim={"seed": 3}).faults == sc.faults
    assert sc.to_dict()["faults"]["events"][1] == {
        "kind": "odometry-slip",
        "robots": [2],
        "start": 1.5,
        "end": 4.0,
        "scale": 0.7,
        "bias_v": 0.0,
        "bias_omega": 0.05,
    }


def test_no_faults_by_default():
    f = resolve_scenario("demo").faults
    assert f.kind == "none" and f.events == () and not f.enabled


@pytest.mark.parametrize("kind", sorted(SHORTHAND))
def test_shorthand_expands_to_one_event_with_the_documented_defaults(kind):
    f = _faults({"kind": kind, "at": 30.0, "robot": 2})
    (ev,) = f.expanded()
    spec = SHORTHAND[kind]
    assert ev.kind == kind and ev.start == 30.0
    assert ev.end == 30.0 + spec["duration"]
    assert ev.robots == ((2, 3) if kind == "link-loss" else (2,))
    for k, v in spec.items():
        if k not in ("duration", "robots"):
            assert getattr(ev, k) == v


def test_shorthand_defaults_link_loss_10s_and_dropout_30_percent():
    (cut,) = _faults({"kind": "link-loss", "at": 5.0}).expanded()
    (drop,) = _faults({"kind": "lidar-dropout", "at": 5.0}).expanded()
    assert cut.end - cut.start == 10.0
    assert (drop.missing, drop.nan_inf) == (0.3, 0.01)
    assert len(_faults({"kind": "all", "at": 1.0}).expanded()) == 6


def test_vary_reaches_the_shorthand_through_dotted_overrides():
    raw = {"name": "x", "faults": {"at": 12.0}}
    for kind in ("none", "stall", "all"):
        sc = scenario_from_dict(apply_overrides(raw, {"faults.kind": kind}))
        assert sc.faults.kind == kind and sc.faults.at == 12.0
    # a scenario without the section gets one
    sc = scenario_from_dict(apply_overrides({"name": "x"}, {"faults.kind": "link-loss"}))
    assert sc.faults.expanded()[0].robots == (1, 2)


def test_event_built_in_python_is_validated():
    with pytest.raises(ConfigError, match="faults.events.end: must be after start"):
        FaultEvent("stall", (1,), 4.0, 4.0)
