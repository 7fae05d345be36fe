"""trajectory_metrics on hand-made runs."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits
from chainscout.core.metrics import trajectory_metrics


def _run():
    t = np.arange(5) * 0.1
    poses = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0.0, 0.1], [0.3, 0.4, 0.2]], float)
    cmds = np.array([[1, 0, 0], [1, 0, 0], [1, 0, 0.5], [0.5, 0, 0.5], [0, 0, 0]], float)
    return t, poses, cmds


def test_numbers():
    t, p, u = _run()
    m = trajectory_metrics(t, p, u, clearances=[1.0, 0.8, 0.5, -0.1, 0.2], goal=[0.3, 0.4],
                           goal_tolerance=0.05, limits=KinematicLimits(a_max=1.0, alpha_max=5.0))  # fmt: skip
    # changes: (0,0), (0,0.5), (-0.5,0), (-0.5,-0.5) -> 0 + 0.25 + 0.25 + 0.5
    assert m["smoothness"] == pytest.approx(1.0)
    assert m["smoothness_rate"] == pytest.approx(1.0 / 4 / 0.01)
    # normalised: dv / (a dt) = 5 per 0.5 m/s, domega / (alpha dt) = 1 per 0.5 rad/s
    assert m["smoothness_normalised"] == pytest.approx(1 + 25 + 25 + 1)
    assert m["path_length"] == pytest.approx(0.7)
    assert m["duration"] == pytest.approx(0.4)
    assert m["reached"] and m["time_to_goal"] == pytest.approx(0.4)
    assert m["final_goal_distance"] == pytest.approx(0.0)
    assert m["min_clearance"] == pytest.approx(-0.1)
    assert m["collisions"] == 1
    assert m["mean_abs_omega"] == pytest.approx(0.2)
    assert m["mean_speed"] == pytest.approx(0.7)
    assert m["steps"] == 5


def test_defaults_and_explicit_collisions():
    t, p, u = _run()
    m = trajectory_metrics(t, p, u)
    assert np.isnan(m["min_clearance"]) and m["collisions"] == 0
    assert np.isnan(m["time_to_goal"]) and not m["reached"]
    assert np.isnan(m["smoothness_normalised"])
    assert trajectory_metrics(t, p, u, collisions=3)["collisions"] == 3
    assert trajectory_metrics(t, p, u, collisions=[0, 1, 1, 0, 0])["collisions"] == 2
    single = trajectory_metrics([0.0], p[:1], u[:1], goal=[5, 5])
    assert single["smoothness"] == 0.0 and single["path_length"] == 0.0


def test_bad_inputs():
    t, p, u = _run()
    with pytest.raises(ValueError, match="same length"):
        trajectory_metrics(t[:3], p, u)
    with pytest.raises(ValueError, match="increasing"):
        trajectory_metrics(t[::-1], p, u)
    with pytest.raises(ValueError, match="poses"):
        trajectory_metrics(t, p[:, :2], u)
    bad = p.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        trajectory_metrics(t, bad, u)
    with pytest.raises(ValueError, match="clearances"):
        trajectory_metrics(t, p, u, clearances=[1, 2])
    with pytest.raises(ValueError, match="goal_tolerance"):
        trajectory_metrics(t, p, u, goal=[1, 0], goal_tolerance=-0.1)
    with pytest.raises(ValueError, match="collisions"):
        trajectory_metrics(t, p, u, collisions=-2)
    with pytest.raises(ValueError, match="at least one"):
        trajectory_metrics([], np.empty((0, 3)), np.empty((0, 3)))
