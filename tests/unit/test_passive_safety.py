"""Passive safety among moving discs that do not give way: the time-aware clearance critic, the
braking test, retreating in a dead-end corridor, braking when boxed in."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import (
    CriticContext,
    DynamicClearanceCritic,
    Obstacles,
    Reference,
    SymContext,
    make_controller,
)
from chainscout.planning.local.critics import clearance, obstacle_matrix
from chainscout.planning.local.passive import braking_check

LIMITS = {
    "unicycle": KinematicLimits(v_max=1.0, v_min=-0.4, omega_max=1.5, a_max=1.0, alpha_max=3.0),
    "mecanum": KinematicLimits(
        model="mecanum", v_max=1.0, v_min=-0.4, vy_max=0.4, omega_max=1.5, a_max=1.0, alpha_max=3.0
    ),
}
R = 0.2  # robot radius, m


def _controller(name, model):
    kw = {"horizon": 15} if name == "mpc" else {}
    return make_controller(name, LIMITS[model], robot_radius=R, stuck=None, **kw)


# -- the time-aware critic -----------------------------------------------------------------------


def _straight_ctx(obstacles, v=0.5, steps=20):
    t = (np.arange(steps) + 1) * 0.1
    poses = np.column_stack([v * t, np.zeros(steps), np.zeros(steps)])[None]
    controls = np.column_stack([np.full(steps, v), np.zeros(steps)])[None]
    return CriticContext(
        poses=poses,
        controls=controls,
        u_current=np.zeros(2),
        start=np.zeros(3),
        goal=np.array([3.0, 0.0]),
        obstacles=obstacles,
        dt=0.1,
        limits=LIMITS["unicycle"],
        robot_radius=R,
    )


def _casadi_value(critic, ctx):
    T, m = ctx.controls.shape[1:]
    K = ctx.obstacles.n_points + ctx.obstacles.n_discs
    P, U, Up = ca.SX.sym("P", T, 3), ca.SX.sym("U", T, m), ca.SX.sym("Up", T, m)
    G, O = ca.SX.sym("G", 2), ca.SX.sym("O", K, 6)
    sym = SymContext(P, U, Up, G, O, ctx.dt, ctx.limits, ctx.robot_radius, None,
                     ctx.obstacles.n_points)  # fmt: skip
    f = ca.Function("f", [P, U, Up, G, O], [critic.casadi(sym)])
    rows = obstacle_matrix(ctx.obstacles, ctx.obstacles.n_points, ctx.obstacles.n_discs, [0, 0])
    return float(f(ctx.poses[0], ctx.controls[0], ctx.prev_controls[0], ctx.goal, rows))


def test_dynamic_clearance_scores_a_disc_moving_away_cheaper_than_one_coming():
    # both discs are at (1.0, 0.35) now; one crosses away from the line at 0.8 m/s, the other
    # comes down the line at the robot at 0.5 m/s
    wall = [[0.0, -0.6]]
    away = Obstacles(points=wall, centers=[[1.0, 0.35]], velocities=[[0.0, 0.8]], radii=[0.2])
    coming = Obstacles(points=wall, centers=[[1.0, 0.35]], velocities=[[-0.5, 0.0]], radii=[0.2])
    c = DynamicClearanceCritic(1.0, mu=0.4, sigma0=0.02, growth=0.05)
    a, b = c.evaluate(_straight_ctx(away))[0], c.evaluate(_straight_ctx(coming))[0]
    assert a < 0.05 < 0.3 < b
    # judged at its current position (velocity ignored) the crossing disc would cost a lot
    still = Obstacles(points=wall, centers=[[1.0, 0.35]], radii=[0.2])
    assert c.evaluate(_straight_ctx(still))[0] > 0.3
    # the radius grows with the prediction time: more growth, more cost
    assert DynamicClearanceCritic(1.0, mu=0.4, growth=0.3).evaluate(_straight_ctx(coming))[0] > b
    # numpy == CasADi (the point row is skipped in both)
    for obs in (away, coming, still):
        ctx = _straight_ctx(obs)
        assert _casadi_value(c, ctx) == pytest.approx(c.score(ctx)[0], abs=1e-9, rel=1e-9)


# -- the braking test ----------------------------------------------------------------------------


def test_braking_check_rejects_a_brake_that_meets_a_predicted_disc_and_keeps_a_short_one():
    # a disc coming down across the line at 1 m/s reaches it at x = 0.7 m after 0.8 s: braking
    # from 0.8 m/s is still moving then (rest after 0.8 s, about 0.4 m on), from 0.3 m/s the
    # robot is at rest 0.06 m on after 0.3 s and the disc passes in front
    lim = LIMITS["unicycle"]
    disc = Obstacles(centers=[[0.7, 0.8]], velocities=[[0.0, -1.0]], radii=[0.2])
    chk = braking_check(np.zeros(3), [[0.8, 0.0], [0.3, 0.0]], lim, 0.1, disc, R, 0.02, 0.05,
                        watch_s=2.0)  # fmt: skip
    assert chk.ok.tolist() == [False, True]
    assert chk.rest_time == pytest.approx([0.8, 0.3])
    assert chk.time_to_contact[0] < chk.rest_time[0]
    assert np.isinf(chk.time_to_contact[1])  # the disc passes 0.6 m ahead of the stopped robot
    # the same disc seen where it is now (no prediction in time) would wrongly pass both
    now = Obstacles(centers=[[0.7, 0.8]], radii=[0.2])
    assert braking_check(np.zeros(3), [[0.8, 0.0], [0.3, 0.0]], lim, 0.1, now, R).ok.all()
    # a wall point the long brake reaches, the short one does not
    wall = Obstacles(points=[[0.55, 0.0]])
    chk = braking_check(np.zeros(3), [[0.8, 0.0], [0.3, 0.0]], lim, 0.1, wall, R)
    assert chk.static_hit.tolist() == [True, False] and chk.ok.tolist() == [False, True]
    # mecanum: every channel brakes; a lateral slide towards a disc beside the robot fails
    side = Obstacles(centers=[[0.0, 0.5]], velocities=[[0.0, 0.0]], radii=[0.2])
    chk = braking_check(np.zeros(3), [[0.0, 0.4, 0.0], [0.0, -0.4, 0.0]], LIMITS["mecanum"],
                        0.1, side, R, 0.02, 0.05)  # fmt: skip
    assert chk.ok.tolist() == [False, True]


def test_a_disc_unsure_of_its_velocity_grows_and_the_brake_towards_it_is_rejected():
    # a disc 1 m ahead said to move away at 0.2 m/s: braking from 0.8 m/s (at rest after
    # 0.8 s) stays clear of where it is predicted; with 0.6 m/s of radius growth (a velocity
    # known to 0.3 m/s, two standard deviations) its predicted disc meets the robot at 0.57 s
    lim = LIMITS["unicycle"]
    sure = Obstacles(centers=[[1.0, 0.0]], velocities=[[0.2, 0.0]], radii=[0.2])
    unsure = Obstacles(centers=[[1.0, 0.0]], velocities=[[0.2, 0.0]], radii=[0.2], growth=[0.6])
    args = (np.zeros(3), [[0.8, 0.0]], lim, 0.1)
    assert braking_check(*args, sure, R, 0.02, 0.05, watch_s=2.0).ok.tolist() == [True]
    chk = braking_check(*args, unsure, R, 0.02, 0.05, watch_s=2.0)
    assert chk.ok.tolist() == [False] and chk.time_to_contact[0] < chk.rest_time[0]
    # the clearance the critics use grows the same way: 0.06 m thinner each 0.1 s step
    poses = np.array([[[0.0, 0.0, 0.0]] * 10])
    g_sure = clearance(poses, sure, 0.1, R, "broadcast")
    g_unsure = clearance(poses, unsure, 0.1, R, "broadcast")
    np.testing.assert_allclose(g_sure - g_unsure, 0.6 * 0.1 * np.arange(1, 11)[None], atol=1e-12)
    with pytest.raises(ValueError, match="growth"):
        Obstacles(centers=[[1.0, 0.0]], radii=[0.2], growth=[-0.1])


@pytest.mark.parametrize("model", ["unicycle", "mecanum"])
def test_inside_one_discs_margin_the_robot_still_keeps_clear_of_the_others(model):
    # a wide, uncertain track lies over the robot (its margin reached, the robot inside it);
    # a second disc stands 0.55 m ahead, on the way to the goal. Each disc keeps its own floor:
    # the robot may move within the first but never closes in on the second
    wide = Obstacles(
        centers=[[-0.3, 0.0], [0.55, 0.0]], velocities=[[0.0, 0.0], [0.0, 0.0]], radii=[1.0, 0.15]
    )
    ctrl = make_controller("dwa", LIMITS[model], robot_radius=R, stuck=None)
    pose, u = np.zeros(3), np.zeros(3)
    gaps = []
    for _ in range(30):
        st = State(Pose2D.from_array(pose), v=u[0], omega=u[2], vy=u[1])
        res = ctrl.command(st, Reference(goal=(3.0, 0.0)), wide)
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt, model)
        gaps.append(np.hypot(*(pose[:2] - [0.55, 0.0])) - 0.15 - R)
    gaps = np.array(gaps)
    # the disc ahead is 0.2 m clear at the start; the robot ends beside or before it, not on it
    assert np.all(gaps > 0.0), gaps.min()
    # and it did not just stand: it moved within the wide track's margin
    assert np.hypot(*pose[:2]) > 0.05


# -- closed loops --------------------------------------------------------------------------------

XS = np.arange(-1.0, 4.0, 0.05)
DEAD_END = np.vstack([
    np.column_stack([XS, np.full_like(XS, 0.42)]),
    np.column_stack([XS, np.full_like(XS, -0.42)]),
    np.column_stack([np.full(17, -1.0), np.linspace(-0.42, 0.42, 17)]),
])  # fmt: skip


def _closed_loop(ctrl, model, walls, disc, steps, start_v=0.0, goal=(3.0, 0.0)):
    """Rows ``[t, x, y, v_world_x, v_world_y, speed, disc_gap, wall_gap]`` and the statuses; the
    disc ``[cx, cy, vx, vy, r]`` keeps its course through everything."""
    c0, dv, dr = np.array(disc[:2]), np.array(disc[2:4]), disc[4]
    pose, u = np.zeros(3), np.array([start_v, 0.0, 0.0])
    rows, statuses = [], []
    ctrl.reset()
    for k in range(steps):
        t = k * ctrl.dt
        obs = Obstacles(points=walls, centers=[c0 + t * dv], velocities=[dv], radii=[dr])
        st = State(Pose2D.from_array(pose), v=u[0], omega=u[2], vy=u[1])
        res = ctrl.command(st, Reference(goal=goal), obs)
        statuses.append(res.status)
        u = res.command.as_array()
        new = step(pose, u, ctrl.dt, model)
        vel = (new[:2] - pose[:2]) / ctrl.dt
        disc_gap = np.hypot(*(c0 + t * dv - pose[:2])) - dr - R
        wall_gap = np.min(np.hypot(*(walls - pose[:2]).T)) - R
        rows.append([t, pose[0], pose[1], vel[0], vel[1], np.hypot(u[0], u[1]), disc_gap, wall_gap])
        pose = new
    return np.array(rows), statuses


@pytest.mark.parametrize("model", ["unicycle", "mecanum"])
@pytest.mark.parametrize("name", ["dwa", "mpc"])
def test_disc_head_on_in_a_dead_end_the_robot_backs_away_and_is_at_rest_at_contact(name, model):
    # corridor 0.84 m wide closed 1 m behind the robot; a 0.25 m disc comes down it at 0.3 m/s
    # from 1.6 m ahead and does not give way (it passes through whatever it meets)
    ctrl = _controller(name, model)
    a, statuses = _closed_loop(ctrl, model, DEAD_END, [1.6, 0.0, -0.3, 0.0, 0.25], 80)
    x, speed, disc_gap, wall_gap = a[:, 1], a[:, 5], a[:, 6], a[:, 7]
    assert x.min() < -0.75  # retreated to the dead end (the wall is 0.8 m behind the start)
    assert x[40] < -0.2 and x[40] < x[10]  # and was moving away while the disc came
    assert np.all(wall_gap > -1e-9)  # never into the walls
    contact = disc_gap <= 0.0
    assert contact.any()  # the disc does reach it: there is nowhere left to go
    onset = np.flatnonzero(contact & ~np.r_[False, contact[:-1]])
    # passive: when the disc touches, the robot has been standing for a step already
    assert np.all(speed[onset] < 0.02) and np.all(speed[onset - 1] < 0.02), speed[onset]
    # while the disc pushes in (the first 0.2 m of overlap), the robot never moves towards it
    c = np.array([1.6, 0.0]) + a[:, :1] * np.array([-0.3, 0.0])
    rel = c - a[:, 1:3]
    towards = np.sum(a[:, 3:5] * rel, axis=1) / np.hypot(rel[:, 0], rel[:, 1])
    pushing = contact & (disc_gap > -0.2)
    assert pushing.any() and np.all(towards[pushing] <= 0.02), towards[pushing]
    assert "safe-stop" in statuses


@pytest.mark.parametrize("name", ["dwa", "mpc"])
def test_boxed_in_with_a_disc_coming_the_robot_brakes_at_the_limit(name):
    # moving at 0.5 m/s inside a ring 0.12 m clear of the robot, a disc coming head-on: no motion
    # is admissible, and the braking profile whose contact comes latest is the hardest brake
    # (at rest, it may then edge away from the disc inside the ring)
    a_ = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    ring = 0.42 * np.column_stack([np.cos(a_), np.sin(a_)]) + [0.0, 0.0]
    ctrl = _controller(name, "unicycle")
    rows, statuses = _closed_loop(ctrl, "unicycle", ring, [1.2, 0.0, -0.5, 0.0, 0.2], 8, 0.5)
    speed = rows[:, 5]
    assert statuses[:5] == ["safe-stop"] * 5
    np.testing.assert_allclose(speed[:5], [0.4, 0.3, 0.2, 0.1, 0.0], atol=1e-9)
    assert np.all(rows[:, 7] > 0.0)  # the walls are never touched


def test_stuck_recovery_backoff_keeps_passive_safety():
    from chainscout.core.kinematics import KinematicLimits
    from chainscout.planning.local import Obstacles
    from chainscout.planning.local.stuck import _safe

    lim = KinematicLimits(model="unicycle", v_max=0.6, v_min=-0.3, omega_max=1.5, a_max=1.0)
    pose = np.array([0.0, 0.0, 0.0])
    back = np.array([-0.2, 0.0])
    # a disc 0.5 m behind, coming at 1 m/s: holding the backoff for one step keeps a gap, but
    # the disc reaches the robot (about 0.13 s) before it can brake to rest after backing (0.2 s)
    disc = Obstacles(centers=[[-0.5, 0.0]], velocities=[[1.0, 0.0]], radii=[0.2])
    assert _safe(pose, back, disc, lim, 0.1, 0.15, horizon_s=0.1) is False
    # the same disc moving away: the backoff is admitted
    away = Obstacles(centers=[[-0.5, 0.0]], velocities=[[-1.0, 0.0]], radii=[0.2])
    assert _safe(pose, back, away, lim, 0.1, 0.15, horizon_s=0.1) is True
