"""Chain deployment: Eqs. 23-25, line of sight, the tail trigger and the supervisor, with numbers."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.formation.chain import (
    MONITOR,
    MOVING,
    REASON_BLOCKED,
    REASON_CHAIN_LIMIT,
    REASON_EXPLORATION,
    REASON_TRIGGER,
    REASON_VIEW,
    ChainParams,
    ChainSupervisor,
    in_view,
    link_holds,
    relative_bearing,
    tail_triggered,
)


def clear(a, b):
    return True


def wall_at_x5(a, b):
    """A wall on x = 5 from y = 1 upwards blocks segments that cross it there."""
    a, b = np.asarray(a), np.asarray(b)
    if (a[0] - 5) * (b[0] - 5) >= 0:
        return True
    t = (5 - a[0]) / (b[0] - a[0])
    y = a[1] + t * (b[1] - a[1])
    return y < 1.0


def test_relative_bearing_eq24():
    # Monitor at origin facing +y; a robot at (1, 1) is 45 deg to its right: -pi/4.
    assert relative_bearing([0, 0, np.pi / 2], [1, 1]) == pytest.approx(-np.pi / 4)
    # Wrapped into [-pi, pi): straight behind a monitor facing +x.
    assert relative_bearing([0, 0, 0], [-1, 0]) == pytest.approx(-np.pi)
    b = relative_bearing([1, 2, 0.3], np.array([[2, 2], [1, 3]]))
    np.testing.assert_allclose(b, [-0.3, np.pi / 2 - 0.3])


def test_in_view_eq23_eq25():
    pts = np.array([[3.0, 0.0], [3.0, 3.5], [0.0, 3.0], [4.0, 0.0]])
    a_ok, d_ok = in_view([0, 0, 0], pts, theta_view=np.pi / 4, d_robot=3.5)
    # angles 0, 0.862, pi/2, 0; distances 3, 4.61, 3, 4
    np.testing.assert_array_equal(a_ok, [True, False, False, True])
    np.testing.assert_array_equal(d_ok, [True, False, True, False])


def test_link_holds_checks_every_predicted_step_with_margins():
    p = ChainParams(theta_view=1.0, d_robot=3.0, distance_margin=0.2, angle_margin=0.05)
    mon = [0.0, 0.0, 0.0]
    assert link_holds(mon, [[1.0, 0.0], [2.0, 0.0], [2.7, 0.0]], p, clear)
    # 2.9 m is inside d_robot but not inside d_robot - margin: the robot must stop now.
    assert not link_holds(mon, [[1.0, 0.0], [2.9, 0.0]], p, clear)
    assert link_holds(mon, [[2.9, 0.0]], p, clear, with_margins=False)
    # bearing 0.97 rad < theta_view but > theta_view - margin
    xy = [np.cos(0.97), np.sin(0.97)]
    assert not link_holds(mon, [xy], p, clear)
    assert link_holds(mon, [xy], p, clear, with_margins=False)


def test_link_holds_needs_line_of_sight():
    p = ChainParams(theta_view=np.pi, d_robot=10.0)
    mon = [4.0, 2.0, 0.0]
    assert link_holds(mon, [[6.0, -1.0]], p, wall_at_x5)  # crosses x = 5 at y = 0.5
    assert not link_holds(mon, [[6.0, 4.0]], p, wall_at_x5)


def test_params_validation_names_field():
    with pytest.raises(ConfigError, match="chain.theta_view"):
        ChainParams(theta_view=4.0)
    with pytest.raises(ConfigError, match="chain.d_robot"):
        ChainParams(d_robot=-1.0)
    with pytest.raises(ConfigError, match="chain.point"):
        ChainParams(trigger="point")
    with pytest.raises(ConfigError, match="chain.trigger"):
        ChainParams(trigger="never")
    with pytest.raises(ConfigError, match="chain.distance_margin"):
        ChainParams(d_robot=1.0, distance_margin=1.0)


def test_tail_triggers():
    assert not tail_triggered(ChainParams(entered_distance=1.5), [0, 0], 1.4, 99.0)
    assert tail_triggered(ChainParams(entered_distance=1.5), [0, 0], 1.5, 0.0)
    assert tail_triggered(ChainParams(trigger="time", time_s=4.0), [0, 0], 0.0, 4.0)
    assert not tail_triggered(ChainParams(trigger="time", time_s=4.0), [0, 0], 9.0, 3.9)
    pp = ChainParams(trigger="point", point=(2.0, 1.0), point_radius=0.5)
    assert tail_triggered(pp, [2.3, 1.4], 0.0, 0.0)  # 0.5 m away
    assert not tail_triggered(pp, [2.3, 1.5], 0.0, 0.0)


def _straight_line_run(params, n=4, speed=0.5, dt=0.1, steps=400, los=clear, leader_stop_at=None):
    """Robots in single file along +x, 1 m apart, all moving at ``speed`` until they stop."""
    sup = ChainSupervisor(n, params)
    x = -np.arange(n)[::-1].astype(float)  # robot n-1 (leader) at x = 0, tail at x = -(n-1)
    start = x.copy()
    link_log = []
    for k in range(steps):
        t = k * dt
        poses = np.column_stack([x, np.zeros(n), np.zeros(n)])
        preds = [
            np.column_stack([x[i] + speed * dt * np.arange(1, 11), np.zeros(10)]) for i in range(n)
        ]
        done = leader_stop_at is not None and t >= leader_stop_at
        sup.update(t, poses, preds, x - start, los, leader_done=done)
        links = sup.links(poses, los)
        link_log.append(links)
        for i in range(n):
            if sup.roles[i] == MOVING:
                x[i] += speed * dt
        if sup.all_stopped:
            break
    return sup, x, link_log


def test_supervisor_straight_line_spacing_and_invariant():
    p = ChainParams(entered_distance=1.0, theta_view=1.0, d_robot=3.0, distance_margin=0.2)
    sup, x, log = _straight_line_run(p)
    ev = sup.events
    assert [e.robot for e in ev] == [0, 1, 2, 3]
    assert ev[0].reason == REASON_TRIGGER and ev[0].pose[0] == pytest.approx(-2.0, abs=0.051)
    assert [e.reason for e in ev[1:3]] == [REASON_VIEW, REASON_VIEW]
    assert ev[3].reason == REASON_CHAIN_LIMIT
    gaps = np.diff(x)
    # Each stops as soon as its predicted step (0.5 m ahead) would leave d_robot - margin = 2.8.
    assert np.all(gaps < 2.8) and np.all(gaps >= 2.8 - 0.5 - 0.05 - 1e-9)
    # Every monitor keeps its predecessor in view at every step.
    for links in log:
        for i, ls in enumerate(links, start=1):
            if ls is not None and sup.is_monitor(i):
                assert ls.ok


def test_supervisor_leader_exploration_ends():
    p = ChainParams(entered_distance=0.5, d_robot=50.0, theta_view=np.pi)
    sup, x, _ = _straight_line_run(p, n=3, steps=30, leader_stop_at=1.5)
    assert sup.roles == [MONITOR, MOVING, MONITOR]
    assert sup.events[-1].reason == REASON_EXPLORATION
    ev = sup.stop_all(3.0, np.column_stack([x, np.zeros(3), np.zeros(3)]))
    assert [e.robot for e in ev] == [1] and sup.all_stopped


def test_supervisor_stops_before_line_of_sight_breaks():
    # Wall at x = 5 above y = 1: a robot moving up from (6, 0) is seen by a monitor at (4, 2)...
    # only while the segment passes below y = 1 at x = 5; it stops before losing the view.
    def blocked(a, b):
        return wall_at_x5(a, b)

    p = ChainParams(theta_view=np.pi, d_robot=20.0, horizon_steps=5)
    sup = ChainSupervisor(2, p)
    sup.roles[0] = MONITOR
    mon = np.array([4.0, 2.0, 0.0])
    y = -3.0
    for k in range(100):
        poses = np.array([mon, [6.0, y, np.pi / 2]])
        preds = [np.empty((0, 2)), np.column_stack([np.full(5, 6.0), y + 0.1 * np.arange(1, 6)])]
        sup.update(k * 0.1, poses, preds, [0.0, 0.0], blocked)
        ls = sup.links(poses, blocked)[0]
        assert ls.los_ok
        if sup.all_stopped:
            break
        y += 0.1
    assert sup.all_stopped and sup.events[-1].reason == REASON_CHAIN_LIMIT
    # LOS from (4, 2) to (6, y) crosses x = 5 at (2 + y) / 2 < 1  <=>  y < 0.
    assert -0.6 < y < 0.0


def test_supervisor_rejects_bad_team():
    with pytest.raises(ValueError, match="n_robots"):
        ChainSupervisor(0, ChainParams())


def test_stop_blocked_stops_the_rearmost_mover_one_at_a_time():
    sup = ChainSupervisor(3, ChainParams())
    poses = np.array([[0.0, 0.0, 0.0], [0.7, 0.0, 0.0], [1.4, 0.0, 0.0]])
    order = []
    while (ev := sup.stop_blocked(5.0, poses)) is not None:
        order.append(ev.robot)
        assert ev.reason == REASON_BLOCKED and ev.pose == tuple(poses[ev.robot])
    assert order == [0, 1, 2] and sup.all_stopped
