"""Contact accounting: active / passive contacts with what moves, and the time to collision."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.types import Command
from chainscout.simulation.mission import Mission
from chainscout.simulation.mission.physics import (
    ACTIVE,
    PASSIVE,
    classify_contact,
    closing_speeds,
    time_to_collision,
)
from chainscout.simulation.scenario import resolve_scenario


def test_standing_robot_hit_by_a_disc_is_passive():
    # the disc comes from the right at 0.3 m/s; the robot stands for the last 0.3 s
    robot = np.zeros((3, 2))
    vel = np.zeros((3, 2))
    disc = np.array([[0.9, 0.0], [0.6, 0.0], [0.3, 0.0]])
    assert classify_contact(robot, vel, disc) == PASSIVE


def test_robot_backing_away_is_passive_and_driving_in_is_active():
    robot = np.array([[0.0, 0.0], [-0.05, 0.0], [-0.1, 0.0]])
    away = np.tile([-0.5, 0.0], (3, 1))
    disc = np.array([[0.9, 0.0], [0.6, 0.0], [0.3, 0.0]])
    assert classify_contact(robot, away, disc) == PASSIVE
    # driving at a standing disc: closing at 0.4 m/s
    robot = np.array([[0.0, 0.0], [0.04, 0.0], [0.08, 0.0]])
    towards = np.tile([0.4, 0.0], (3, 1))
    standing = np.tile([0.5, 0.0], (3, 1))
    assert classify_contact(robot, towards, standing) == ACTIVE
    # once in the window is enough; a crawl below the threshold is not
    assert classify_contact(robot, [[0, 0], [0, 0], [0.03, 0]], standing) == ACTIVE
    assert classify_contact(robot, [[0.01, 0]] * 3, standing) == PASSIVE
    # moving sideways past it is not closing
    assert closing_speeds([0, 0], [0, 0.5], [0.5, 0])[0] == pytest.approx(0.0)


def test_time_to_collision_head_on_is_gap_over_closing_speed():
    # robot at the origin driving +x at 0.4 m/s, disc 3 m ahead coming at 0.3 m/s
    r = 0.15 + 0.2
    t = time_to_collision([3.0, 0.0], [-0.3 - 0.4, 0.0], r)
    assert float(t) == pytest.approx((3.0 - r) / 0.7)
    assert float(time_to_collision([3.0, 0.0], [0.7, 0.0], r)) == math.inf  # opening
    assert float(time_to_collision([3.0, 1.0], [-0.7, 0.0], r)) == math.inf  # passes by
    assert float(time_to_collision([0.2, 0.0], [0.7, 0.0], r)) == 0.0  # overlapping
    batch = time_to_collision(np.array([[[3.0, 0.0], [2.0, 0.0]]]), np.array([[[-0.7, 0]] * 2]), r)
    assert batch.shape == (1, 2) and batch[0, 1] == pytest.approx((2.0 - r) / 0.7)


def _lone_robot(**dynamic):
    sc = resolve_scenario("demo").with_overrides(
        team={"n_robots": 1},
        chain={"deploy": False},
        dynamic={"count": 1, "behaviour": "indifferent", **dynamic},
        sim={"max_time": 10.0},
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    return m


def _put_disc_ahead(m, distance: float, speed: float):
    p = m.world.pose(0)
    u = np.array([math.cos(p.theta), math.sin(p.theta)])
    st = m.world.disc_states[0]
    st.xy = p.xy + distance * u
    st.velocity = -speed * u


def test_mission_counts_a_standing_robot_hit_as_passive():
    m = _lone_robot()
    _put_disc_ahead(m, 0.6, 0.3)
    for _ in range(20):
        m.step([Command.stop()])
    s = m.summary()
    assert s["collisions_by_kind"]["dynamic"] == 1
    assert (s["contacts_active"], s["contacts_passive"], s["collisions_dynamic"]) == (0, 1, 1)
    assert m.contact_events[0]["class"] == PASSIVE
    # a standing robot has no time to collision
    assert s["min_time_to_collision_s"] is None


def test_mission_counts_driving_into_a_standing_disc_as_active():
    m = _lone_robot(speed=0.0)
    _put_disc_ahead(m, 0.6, 0.0)
    m.step([Command(0.3, 0.0)])
    # after one step at 0.3 m/s: the gap left over the closing speed
    gap = 0.6 - 0.03 - (0.12 + 0.15)
    assert m.min_ttc == pytest.approx(gap / 0.3)
    for _ in range(20):
        m.step([Command(0.3, 0.0)])
    s = m.summary()
    assert (s["contacts_active"], s["contacts_passive"], s["collisions_dynamic"]) == (1, 0, 1)
    assert s["min_time_to_collision_s"] == 0.0  # it ran into it


def test_contact_fields_validated():
    from chainscout.core.errors import ConfigError

    with pytest.raises(ConfigError, match="sim.contact_window"):
        resolve_scenario("demo").with_overrides(sim={"contact_window": -0.1})
    with pytest.raises(ConfigError, match="sim.contact_speed"):
        resolve_scenario("demo").with_overrides(sim={"contact_speed": float("nan")})


def test_team_v_min_validated_and_passed_to_the_limits():
    from chainscout.core.errors import ConfigError

    sc = resolve_scenario("demo")
    assert sc.team.v_min == 0.0 and sc.team.limits().v_min == 0.0
    t = sc.with_overrides(team={"v_min": -0.3, "model": "mecanum"}).team
    assert t.limits().v_min == -0.3 and t.limits().model == "mecanum"
    assert sc.with_overrides(team={"v_min": -0.6}).team.limits().v_min == -0.6  # = -v_max
    for bad in (0.1, -0.7, float("nan")):
        with pytest.raises(ConfigError, match="team.v_min"):
            sc.with_overrides(team={"v_min": bad})
