"""The last check before a command goes out covers the whole control period the command holds
for, not only its first simulation step."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.types import Command, Pose2D, State
from chainscout.planning.local import Obstacles
from chainscout.simulation.mission import Mission, policy
from chainscout.simulation.scenario import resolve_scenario


def _mission(every_steps: int) -> Mission:
    sc = resolve_scenario("demo").with_overrides(
        control={"every_steps": every_steps}, sim={"seed": 0, "max_time": 5.0}
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    return m


@pytest.mark.parametrize("what", ["teammate", "wall"])
def test_a_step_clear_now_but_not_at_the_end_of_the_control_period_is_refused(what):
    m = _mission(2)
    r, margin, dt = m.scenario.team.radius, m.scenario.control.brake_margin, m.dt
    assert m.dt_control == pytest.approx(2 * dt)
    v = 0.3
    # clear by one step plus 1 cm after the first step, 2 cm inside the margin after the second
    gap = r + margin + v * dt + 0.01
    m.world.set_state(0, State(Pose2D(2.0, 2.0, 0.0)))
    if what == "teammate":
        obs = Obstacles(centers=np.array([[2.0 + gap + r, 2.0]]), velocities=np.zeros((1, 2)),
                        radii=np.array([r]))  # fmt: skip
    else:
        obs = Obstacles(points=np.array([[2.0 + gap, 2.0]]))
    out = policy.brake(m, 0, Command(v, 0.2, 0.0), obs)
    assert out.v == 0.0 and out.omega == 0.2  # turns on the spot instead
    # the same step held for one simulation step only is admitted
    m1 = _mission(1)
    m1.world.set_state(0, State(Pose2D(2.0, 2.0, 0.0)))
    assert policy.brake(m1, 0, Command(v, 0.2, 0.0), obs).v == v
    # moving away is never refused, however close
    assert policy.brake(m, 0, Command(-0.1, 0.0, 0.0), obs).v == -0.1
