"""Critics: numbers on synthetic trajectories, and numpy == CasADi on random ones."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, rollout
from chainscout.planning.local import (
    Critic,
    CriticContext,
    DynamicClearanceCritic,
    GaussianClearanceCritic,
    GoalDistanceCritic,
    HeadingCritic,
    ObstacleInverseCritic,
    Obstacles,
    PathDistanceCritic,
    SmoothnessCritic,
    SpeedCritic,
    SymContext,
)
from chainscout.planning.local.critics import (
    OBSTACLE_COLUMNS,
    clearance,
    obstacle_matrix,
    point_clearance_sq,
    total_cost,
)

LIM = KinematicLimits(v_max=1.0, omega_max=1.5, a_max=1.0, alpha_max=3.0)
LIM_M = KinematicLimits(model="mecanum", v_max=1.0, vy_max=0.5, omega_max=1.5)


def ctx_for(poses, controls, goal=(5.0, 0.0), obstacles=None, u0=None, path=None, lim=LIM, r=0.0):
    poses = np.asarray(poses, dtype=float)
    controls = np.asarray(controls, dtype=float)
    return CriticContext(
        poses=poses,
        controls=controls,
        u_current=np.zeros(controls.shape[2]) if u0 is None else np.asarray(u0, float),
        start=np.zeros(3),
        goal=np.asarray(goal, dtype=float),
        obstacles=Obstacles.empty() if obstacles is None else obstacles,
        dt=0.1,
        limits=lim,
        robot_radius=r,
        path=path,
    )


def straight(n_steps=10, v=1.0, y=0.0, heading=0.0):
    """One trajectory along x at speed v: poses after each 0.1 s step."""
    t = (np.arange(n_steps) + 1) * 0.1
    poses = np.column_stack([v * t, np.full(n_steps, y), np.full(n_steps, heading)])
    controls = np.column_stack([np.full(n_steps, v), np.zeros(n_steps)])
    return poses[None], controls[None]


# -- numbers -------------------------------------------------------------------------------------


def test_goal_distance_is_end_point_distance():
    poses, controls = straight(10)  # ends at (1, 0)
    c = GoalDistanceCritic(weight=2.0)
    ctx = ctx_for(poses, controls, goal=(4.0, 4.0))
    assert c.evaluate(ctx)[0] == pytest.approx(5.0, abs=1e-9)  # 3-4-5 triangle
    assert c.score(ctx)[0] == pytest.approx(10.0, abs=1e-9)


def test_smoothness_normalised_by_acceleration_limits():
    poses, controls = straight(5, v=0.1)
    # from rest: dv = 0.1 = a_max * dt -> 1 per the first step, then no change
    ctx = ctx_for(poses, controls)
    assert SmoothnessCritic().evaluate(ctx)[0] == pytest.approx(1.0)
    # a yaw-rate change of 0.15 = alpha_max*dt/2 adds 0.25
    ctx2 = ctx_for(poses, controls, u0=[0.1, 0.15])
    assert SmoothnessCritic().evaluate(ctx2)[0] == pytest.approx(0.25)


def test_gaussian_clearance_zero_at_preferred_gap_and_exact_values():
    c = GaussianClearanceCritic(mu=0.5, lam=0.25)
    poses, controls = straight(10)
    # a point 0.8 m to the side of the straight line, robot radius 0.3 -> gap 0.5 = mu
    obs = Obstacles(points=[[0.5, 0.8]])
    assert c.evaluate(ctx_for(poses, controls, obstacles=obs, r=0.3))[0] == pytest.approx(0.0)
    # gap 0.25: 1 - exp(-1)
    obs = Obstacles(points=[[0.5, 0.55]])
    v = c.evaluate(ctx_for(poses, controls, obstacles=obs, r=0.3))[0]
    assert v == pytest.approx(1 - math.exp(-1.0))
    # two-sided (paper) form penalises a gap of 1.0 as much as 0.0; one-sided does not
    obs = Obstacles(points=[[0.5, 1.3]])
    ctx = ctx_for(poses, controls, obstacles=obs, r=0.3)
    assert c.evaluate(ctx)[0] == pytest.approx(1 - math.exp(-4.0))
    assert GaussianClearanceCritic(mu=0.5, lam=0.25, one_sided=True).evaluate(ctx)[0] == 0.0
    # no obstacles: the far-field value
    empty = ctx_for(poses, controls)
    assert c.evaluate(empty)[0] == 1.0
    assert GaussianClearanceCritic(one_sided=True).evaluate(empty)[0] == 0.0


def test_heading_critic_angles():
    poses, controls = straight(10)  # at (1, 0) heading 0
    c = HeadingCritic()
    assert c.evaluate(ctx_for(poses, controls, goal=(5, 0)))[0] == pytest.approx(0.0)
    assert c.evaluate(ctx_for(poses, controls, goal=(1, 3)))[0] == pytest.approx(math.pi / 2)
    assert c.evaluate(ctx_for(poses, controls, goal=(-3, 0)))[0] == pytest.approx(math.pi)
    smooth = HeadingCritic(smooth=True)
    assert smooth.evaluate(ctx_for(poses, controls, goal=(1, 3)))[0] == pytest.approx(1.0)
    assert smooth.evaluate(ctx_for(poses, controls, goal=(-3, 0)))[0] == pytest.approx(2.0)


def test_inverse_distance_and_speed():
    poses, controls = straight(10, v=0.5)  # ends at (0.5, 0)
    obs = Obstacles(points=[[0.5, 2.0]])
    ctx = ctx_for(poses, controls, obstacles=obs, r=0.3)
    assert ObstacleInverseCritic().evaluate(ctx)[0] == pytest.approx(0.5, rel=1e-6)  # 1 / 2 m
    assert SpeedCritic().evaluate(ctx)[0] == pytest.approx(0.5)  # v_max 1.0 - 0.5


def test_path_distance():
    poses, controls = straight(10, y=0.4)
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    c = PathDistanceCritic()
    assert c.evaluate(ctx_for(poses, controls, path=path))[0] == pytest.approx(0.4, abs=1e-6)
    assert c.evaluate(ctx_for(poses, controls))[0] == 0.0  # no path, no cost
    # a one-point path is the distance to the point
    one = c.evaluate(ctx_for(poses, controls, path=np.array([[0.0, 0.4]])))[0]
    assert one == pytest.approx(np.mean(np.arange(1, 11) * 0.1), abs=1e-6)


def test_moving_disc_is_predicted_at_each_step():
    poses, controls = straight(10)
    # disc moving down towards the line: at t = 1 s it sits at (1, 0.5)
    obs = Obstacles(centers=[[1.0, 1.5]], velocities=[[0.0, -1.0]], radii=[0.2])
    g = clearance(poses, obs, 0.1, 0.3)
    assert g.shape == (1, 10)
    assert g[0, -1] == pytest.approx(0.5 - 0.2 - 0.3, abs=1e-6)
    assert np.all(np.diff(g[0]) < 0)  # closing in


def test_clearance_methods_agree():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-5, 5, (40, 12, 2))
    for m in (5, 200):
        pts = rng.uniform(-5, 5, (m, 2))
        ref = point_clearance_sq(xy, pts, "broadcast")
        for method in ("scan", "kdtree", "auto"):
            assert np.allclose(point_clearance_sq(xy, pts, method), ref, atol=1e-12)
    with pytest.raises(ValueError, match="unknown clearance method"):
        point_clearance_sq(xy, pts, "magic")


def test_path_distance_scan_matches_broadcast():
    from chainscout.planning.local.critics import _seg_dist_sq_np, path_distance_sq

    rng = np.random.default_rng(3)
    xy = rng.uniform(-3, 3, (30, 8, 2))
    path = np.cumsum(rng.uniform(-1, 1, (12, 2)), axis=0)
    path[4] = path[3]  # a zero-length segment is handled
    ref = np.min(_seg_dist_sq_np(xy, path), axis=-1)
    assert np.allclose(path_distance_sq(xy, path), ref, atol=1e-12)


def test_total_cost_and_custom_critic():
    class Lateral(Critic):
        """Mean |y| of the trajectory (a formation-style critic)."""

        name = "lateral"

        def evaluate(self, ctx):
            return np.mean(np.abs(ctx.poses[:, :, 1]), axis=1)

        def evaluate_casadi(self, sym):
            return ca.sum1(ca.fabs(sym.poses[:, 1])) / sym.horizon

    p1, c1 = straight(10, y=0.2)
    p2, c2 = straight(10, y=0.5)
    ctx = ctx_for(np.vstack([p1, p2]), np.vstack([c1, c2]))
    total, terms = total_cost([Lateral(weight=2.0), SpeedCritic(0.0)], ctx)
    assert np.allclose(terms["lateral"], [0.4, 1.0])
    assert np.allclose(total, [0.4, 1.0])
    with pytest.raises(ValueError, match="weight"):
        Lateral(weight=-1.0)
    with pytest.raises(TypeError):
        Critic()  # abstract


def test_critic_parameter_validation():
    with pytest.raises(ValueError, match="lam"):
        GaussianClearanceCritic(lam=0.0)
    with pytest.raises(ValueError, match="aggregate"):
        GaussianClearanceCritic(aggregate="max")
    with pytest.raises(ValueError, match="smoothing"):
        GoalDistanceCritic(smoothing=-1)
    with pytest.raises(ValueError, match="eps"):
        ObstacleInverseCritic(eps=0)


# -- numpy == CasADi -----------------------------------------------------------------------------


def _random_case(rng, lim, T=12, n=6):
    m = lim.n_controls
    hi = np.array([1.0, 0.5, 1.5][:m] if m == 3 else [1.0, 1.5])
    controls = rng.uniform(-hi, hi, (n, T, m))
    start = np.array([0.2, -0.1, 0.3])
    poses = rollout(start, controls, 0.1, lim.model)
    obs = Obstacles(
        points=rng.uniform(-1.5, 2.5, (5, 2)),
        centers=rng.uniform(-1.5, 2.5, (2, 2)),
        velocities=rng.uniform(-0.5, 0.5, (2, 2)),
        radii=[0.2, 0.1],
        growth=[0.0, 0.3],  # one disc with a velocity it is unsure of
    )
    path = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, -0.5], [3.0, 0.0]])
    ctx = CriticContext(
        poses=poses,
        controls=controls,
        u_current=rng.uniform(-0.3, 0.3, m),
        start=start,
        goal=np.array([2.5, 1.0]),
        obstacles=obs,
        dt=0.1,
        limits=lim,
        robot_radius=0.25,
        path=path,
        clearance_method="broadcast",
    )
    return ctx


ALL_CRITICS = [
    GoalDistanceCritic(1.3),
    GoalDistanceCritic(1.0, smoothing=0.05),
    SmoothnessCritic(0.7),
    GaussianClearanceCritic(0.9, mu=0.4, lam=0.3),
    GaussianClearanceCritic(0.9, mu=0.4, lam=0.3, one_sided=True),
    GaussianClearanceCritic(1.0, aggregate="mean", softmin=20.0),
    GaussianClearanceCritic(1.0, one_sided=True, aggregate="mean", softmin=20.0),
    HeadingCritic(0.4),
    HeadingCritic(0.4, smooth=True, fade=0.3),
    ObstacleInverseCritic(1.1),
    SpeedCritic(0.8),
    PathDistanceCritic(0.6),
    PathDistanceCritic(0.6, softmin=20.0),
    PathDistanceCritic(0.6, softmin=20.0, smoothing=0.1),
    PathDistanceCritic(0.6, smoothing=0.1),
    DynamicClearanceCritic(1.2, mu=0.8),
    DynamicClearanceCritic(0.9, mu=1.5, sigma0=0.05, growth=0.2),
]


@pytest.mark.parametrize("lim", [LIM, LIM_M], ids=["unicycle", "mecanum"])
@pytest.mark.parametrize(
    "critic", ALL_CRITICS, ids=[f"{i}-{type(c).__name__}" for i, c in enumerate(ALL_CRITICS)]
)
def test_numpy_and_casadi_agree(critic, lim):
    rng = np.random.default_rng(7)
    ctx = _random_case(rng, lim)
    T, m = ctx.controls.shape[1], ctx.controls.shape[2]
    K = ctx.obstacles.n_points + ctx.obstacles.n_discs
    P = ca.SX.sym("P", T, 3)
    U = ca.SX.sym("U", T, m)
    Up = ca.SX.sym("Up", T, m)
    G = ca.SX.sym("G", 2)
    O = ca.SX.sym("O", K, OBSTACLE_COLUMNS)
    W = ca.SX.sym("W", ctx.path.shape[0], 2)
    sym = SymContext(P, U, Up, G, O, ctx.dt, lim, ctx.robot_radius, W, ctx.obstacles.n_points)
    f = ca.Function("f", [P, U, Up, G, O, W], [critic.casadi(sym)])
    rows = obstacle_matrix(ctx.obstacles, ctx.obstacles.n_points, ctx.obstacles.n_discs, [0, 0])
    expected = critic.score(ctx)
    for i in range(ctx.n):
        got = float(
            f(ctx.poses[i], ctx.controls[i], ctx.prev_controls[i], ctx.goal, rows, ctx.path)
        )
        assert got == pytest.approx(expected[i], abs=1e-9, rel=1e-9)


def test_agreement_cases_cover_every_critic():
    import inspect

    import chainscout.planning.local.critics as mod

    concrete = {
        c
        for _, c in inspect.getmembers(mod, inspect.isclass)
        if issubclass(c, Critic) and not inspect.isabstract(c)
    }
    assert concrete and concrete == {type(c) for c in ALL_CRITICS}
