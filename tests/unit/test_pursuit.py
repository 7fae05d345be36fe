"""Pure pursuit (the A*-only baseline's controller): geometry, limits, goal braking, blindness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import Obstacles, Reference
from chainscout.planning.local.pursuit import PurePursuit, PurePursuitParams, pursuit_step

LIM = KinematicLimits(model="unicycle", v_max=0.5, omega_max=1.5, a_max=0.5, alpha_max=2.0)


def test_straight_ahead_accelerates_at_the_limit_without_turning():
    u = pursuit_step([0, 0, 0], [1.0, 0.0], [0.0, 0.0], LIM, 0.1)
    assert u == pytest.approx([0.05, 0.0])
    u = pursuit_step([0, 0, 0], [1.0, 0.0], [0.5, 0.0], LIM, 0.1)
    assert u == pytest.approx([0.5, 0.0])


def test_curvature_is_two_sin_alpha_over_distance():
    # carrot 45 degrees to the left at 1 m: v = v_max cos(45), w = 2 v sin(45) / 1
    v = 0.5 * math.cos(math.pi / 4)
    w = 2 * v * math.sin(math.pi / 4)
    c = [math.cos(math.pi / 4), math.sin(math.pi / 4)]
    u = pursuit_step([0, 0, 0], c, [v, w], LIM, 0.1)
    assert u == pytest.approx([v, w])
    # square to the left: no forward speed, turning at the speed floor's curvature (0.2 v_max)
    u = pursuit_step([0, 0, 0], [0.0, 1.0], [0.0, 0.0], LIM, 0.1)
    assert u[0] == pytest.approx(0.0, abs=1e-12) and u[1] == pytest.approx(0.2)


def test_controller_ignores_obstacles_and_brakes_at_the_goal():
    pp = PurePursuit(LIM, PurePursuitParams(dt=0.1, lookahead=0.3, goal_tolerance=0.1))
    ref = Reference(goal=[2.0, 0.0], path=np.array([[0.0, 0.0], [2.0, 0.0]]))
    s = State(Pose2D(0.0, 0.0, 0.0), 0.3, 0.0)
    wall = Obstacles(points=np.array([[0.4, 0.0], [0.4, 0.1]]))
    a = pp.command(s, ref, Obstacles.empty())
    b = pp.command(s, ref, wall)
    assert a.status == b.status == "ok"
    assert a.command == b.command and a.command.v == pytest.approx(0.35)
    np.testing.assert_allclose(a.info["carrot"], [0.3, 0.0])
    near = pp.command(State(Pose2D(1.95, 0.0, 0.0), 0.3, 0.4), ref, Obstacles.empty())
    assert near.status == "goal-reached"
    assert near.command.v == pytest.approx(0.25) and near.command.omega == pytest.approx(0.2)


def test_bad_inputs():
    with pytest.raises(ValueError, match="lookahead"):
        PurePursuitParams(lookahead=0.0)
    with pytest.raises(ValueError, match="Reference and an Obstacles"):
        PurePursuit(LIM).command(State(Pose2D(0, 0, 0)), [1.0, 0.0], Obstacles.empty())
