"""chainscout.core.kinematics: limits, Euler steps, batched rollouts and their CasADi twins."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from chainscout.core.kinematics import (
    KinematicLimits,
    casadi_rollout,
    casadi_step,
    mecanum_step,
    rollout,
    step,
    unicycle_step,
)


def test_limits_defaults_and_validation():
    lim = KinematicLimits()
    assert lim.model == "unicycle" and lim.n_controls == 2
    assert KinematicLimits(model="mecanum", vy_max=0.5).n_controls == 3
    for kw, field in [
        ({"model": "tank"}, "model"),
        ({"v_max": 0.0}, "v_max"),
        ({"omega_max": -1.0}, "omega_max"),
        ({"a_max": math.nan}, "a_max"),
        ({"alpha_max": math.inf}, "alpha_max"),
        ({"v_min": 2.0}, "v_min"),
        ({"vy_max": -0.1, "model": "mecanum"}, "vy_max"),
        ({"vy_max": 0.3}, "vy_max"),  # a unicycle cannot strafe
    ]:
        with pytest.raises(ValueError, match=field):
            KinematicLimits(**kw)


def test_unicycle_and_mecanum_single_steps():
    x, y, th = unicycle_step(1.0, 2.0, math.pi / 2, 0.5, 0.2, 0.1)
    assert (x, y, th) == pytest.approx((1.0, 2.05, math.pi / 2 + 0.02))
    x, y, th = mecanum_step(0.0, 0.0, math.pi / 2, 1.0, 0.5, -0.1, 0.2)
    # body x along world +y, body y along world -x
    assert (x, y, th) == pytest.approx((-0.1, 0.2, math.pi / 2 - 0.02))
    out = step([0.0, 0.0, math.pi - 0.01], [0.0, 0.0, 1.0], 0.1)
    assert out[2] == pytest.approx(math.pi - 0.01 + 0.1 - 2 * math.pi)  # wrapped
    np.testing.assert_allclose(step([0, 0, 0], [1.0, 5.0, 0.0], 1.0), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        step([0, 0, 0], [1.0, 5.0, 0.0], 1.0, model="mecanum"), [1.0, 5.0, 0.0]
    )
    with pytest.raises(ValueError):
        step([0, 0, 0], [1.0, 0.0, 0.0], 1.0, model="boat")


def test_steps_broadcast():
    th = np.linspace(-1, 1, 6).reshape(2, 3)
    x, y, t = unicycle_step(0.0, 0.0, th, np.ones((2, 3)), 0.5, 0.1)
    assert x.shape == y.shape == t.shape == (2, 3)
    np.testing.assert_allclose(x, 0.1 * np.cos(th))


@pytest.mark.parametrize("model, m", [("unicycle", 2), ("mecanum", 3)])
def test_rollout_equals_repeated_steps(model, m):
    rng = np.random.default_rng(0)
    pose = np.array([0.3, -0.2, 2.9])
    u = rng.uniform(-1, 1, size=(4, 12, m))
    traj = rollout(pose, u, 0.1, model)
    assert traj.shape == (4, 12, 3)
    for n in range(4):
        p = pose.copy()
        for t in range(12):
            if model == "unicycle":
                p = np.array(unicycle_step(*p, u[n, t, 0], u[n, t, 1], 0.1))
            else:
                p = np.array(mecanum_step(*p, *u[n, t], 0.1))
            np.testing.assert_allclose(traj[n, t], p, atol=1e-12)
    with pytest.raises(ValueError):
        rollout(pose, u[..., :1], 0.1, model)
    with pytest.raises(ValueError):
        rollout(pose, u, 0.1, "boat")


def test_straight_and_circular_rollouts():
    u = np.tile([1.0, 0.0], (1, 10, 1))
    np.testing.assert_allclose(rollout([0, 0, 0], u, 0.1)[0, -1], [1.0, 0.0, 0.0], atol=1e-12)
    # constant v, omega: Euler points lie near the circle of radius v / omega
    u = np.tile([1.0, 1.0], (1, 2000, 1))
    traj = rollout([0, 0, 0], u, 0.001)[0]
    r = np.hypot(traj[:, 0], traj[:, 1] - 1.0)
    np.testing.assert_allclose(r, 1.0, atol=2e-3)


@pytest.mark.parametrize("model, m", [("unicycle", 2), ("mecanum", 3)])
def test_casadi_step_matches_numpy(model, m):
    rng = np.random.default_rng(1)
    s = ca.SX.sym("s", 3)
    u = ca.SX.sym("u", m)
    f = ca.Function("f", [s, u], [casadi_step(s, u, 0.1, model)])
    for _ in range(20):
        p = rng.uniform(-3, 3, 3)
        c = rng.uniform(-1, 1, m)
        got = np.array(f(p, c)).ravel()
        if model == "unicycle":
            ref = np.array(unicycle_step(*p, c[0], c[1], 0.1))
        else:
            ref = np.array(mecanum_step(*p, *c, 0.1))
        np.testing.assert_allclose(got, ref, atol=1e-12)
    with pytest.raises(ValueError):
        casadi_step(s, u, 0.1, "boat")


@pytest.mark.parametrize("model, m", [("unicycle", 2), ("mecanum", 3)])
def test_casadi_rollout_matches_numpy_rollout(model, m):
    rng = np.random.default_rng(2)
    T = 15
    pose = np.array([1.0, 2.0, -0.4])
    U = ca.MX.sym("U", T, m)
    f = ca.Function("r", [U], [casadi_rollout(pose, U, 0.1, model)])
    for _ in range(5):
        u = rng.uniform(-1, 1, (T, m))
        got = np.array(f(u))
        assert got.shape == (T, 3)
        np.testing.assert_allclose(got, rollout(pose, u[None], 0.1, model)[0], atol=1e-12)
