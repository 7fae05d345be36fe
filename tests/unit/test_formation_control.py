"""Follower controllers against their protocol, plus controller-specific checks."""

import control
import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import KinematicLimits
from chainscout.core.types import Command, Pose2D, State
from chainscout.formation.control import (
    CONTROLLERS,
    FollowerController,
    FollowerResult,
    make_follower,
)
from chainscout.formation.control.lqr import LQRFollower, design
from chainscout.formation.dynamics import linearise
from chainscout.formation.virtual import FormationOffset

UNI = KinematicLimits("unicycle", v_max=1.0, v_min=-0.5, omega_max=1.5)
MEC = KinematicLimits("mecanum", v_max=1.0, v_min=-1.0, vy_max=1.0, omega_max=1.5)
STATUSES = {
    "ok", "leader-slow", "reversing", "reverse-infeasible", "fallback-lyapunov", "fallback-dwa",
    "safe-stop",
}  # fmt: skip
OFF = FormationOffset(1.0, np.pi)


def test_status_vocabulary_is_the_local_controllers():
    from chainscout.planning.local.base import FOLLOWER_STATUSES
    from chainscout.planning.local.base import STATUSES as LOCAL

    assert set(FOLLOWER_STATUSES) == STATUSES
    assert {"ok", "fallback-dwa", "safe-stop"} <= set(LOCAL)
    assert not any("_" in s for s in (*FOLLOWER_STATUSES, *LOCAL))


def _states(rng):
    leader = State(Pose2D(*rng.uniform(-2, 2, 2), rng.uniform(-3, 3)), 0.5, 0.1)
    follower = State(Pose2D(*rng.uniform(-4, 0, 2), rng.uniform(-3, 3)), 0.3, -0.2)
    return leader, follower


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("limits", [UNI, MEC], ids=["unicycle", "mecanum"])
def test_protocol_and_limits(name, limits):
    ctrl = make_follower(name, limits)
    assert isinstance(ctrl, FollowerController)
    rng = np.random.default_rng(3)
    for _ in range(10):
        leader, follower = _states(rng)
        res = ctrl.command(follower, leader, Command(0.5, 0.1), OFF, 0.1)
        assert isinstance(res, FollowerResult) and isinstance(res.command, Command)
        assert res.status in STATUSES
        assert res.errors.shape == (3,) and np.all(np.isfinite(res.errors))
        c = res.command
        assert limits.v_min - 1e-9 <= c.v <= limits.v_max + 1e-9
        assert abs(c.omega) <= limits.omega_max + 1e-9
        assert abs(c.vy) <= limits.vy_max + 1e-9
        # acceleration limits relative to the follower's current velocity
        assert abs(c.v - follower.v) <= limits.a_max * 0.1 + 1e-9
        assert abs(c.omega - follower.omega) <= limits.alpha_max * 0.1 + 1e-9
        assert np.isfinite(res.info["V"]) and res.info["V"] >= -1e-12
    # reset -> same answer for the same input
    leader, follower = _states(np.random.default_rng(9))
    ctrl.reset()
    a = ctrl.command(follower, leader, Command(0.5, 0.1), OFF, 0.1)
    ctrl.reset()
    b = ctrl.command(follower, leader, Command(0.5, 0.1), OFF, 0.1)
    np.testing.assert_allclose(a.command.as_array(), b.command.as_array(), atol=1e-9)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_zero_error_gives_feedforward(name):
    ctrl = make_follower(name, UNI, accel_limits=False)
    leader = State(Pose2D(0.0, 0.0, 0.3), 0.5, 0.0)
    vp = np.array([0.0, 0.0, 0.3]) + [np.cos(0.3 + np.pi), np.sin(0.3 + np.pi), 0.0]
    follower = State(Pose2D.from_array(vp), 0.5, 0.0)
    res = ctrl.command(follower, leader, Command(0.5, 0.0), OFF, 0.1)
    np.testing.assert_allclose(res.errors, 0.0, atol=1e-12)
    assert res.command.v == pytest.approx(0.5, abs=1e-4)
    assert res.command.omega == pytest.approx(0.0, abs=1e-4)


def test_make_follower_rejects_unknown_names_and_fields():
    with pytest.raises(ConfigError, match="pid"):
        make_follower("pid", UNI)
    with pytest.raises(ConfigError, match="k_z"):
        make_follower("lyapunov", UNI, k_z=1.0)
    with pytest.raises(ValueError, match="k_x"):
        make_follower("lyapunov", UNI, k_x=-1.0)
    with pytest.raises(ValueError, match="solver"):
        make_follower("mpc", UNI, solver="snopt")
    with pytest.raises(ValueError, match="n_speeds"):
        make_follower("lqr", UNI, n_speeds=3)
    with pytest.raises(ValueError, match="k_points must be an integer >= 0"):
        make_follower("mpc", UNI, k_points=2.5)
    with pytest.raises(ValueError, match="leader_filter_tau must be >= 0"):
        make_follower("lqr", UNI, leader_filter_tau=-0.1)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_bad_inputs_raise_clear_errors(name):
    ctrl = make_follower(name, UNI)
    leader, follower = _states(np.random.default_rng(0))
    with pytest.raises(ValueError, match="dt"):
        ctrl.command(follower, leader, Command(0.5, 0.0), OFF, 0.0)
    with pytest.raises(ValueError, match="dt"):
        ctrl.command(follower, leader, Command(0.5, 0.0), OFF, float("nan"))
    with pytest.raises(TypeError, match="offset"):
        ctrl.command(follower, leader, Command(0.5, 0.0), (1.0, np.pi), 0.1)
    with pytest.raises(TypeError, match="follower"):
        ctrl.command(follower.pose, leader, Command(0.5, 0.0), OFF, 0.1)
    with pytest.raises(ValueError, match="Pose2D"):
        State(Pose2D(np.nan, 0.0, 0.0))


def test_lyapunov_reversing_switch():
    leader = State(Pose2D(0.0, 0.0, 0.0), -0.4, 0.0)
    cmd = Command(-0.4, 0.0)
    # virtual robot at (-1, 0), moving in -x; this follower is 0.2 m ahead of it (in +x)
    follower = State(Pose2D(-0.8, 0.1, 0.05), -0.4, 0.0)
    wide = KinematicLimits("unicycle", v_max=1.0, v_min=-1.0, omega_max=1.5)
    rev = make_follower("lyapunov", wide, accel_limits=False)
    res = rev.command(follower, leader, cmd, OFF, 0.1)
    assert res.status == "reversing"
    # reversed-frame Kanayama: v = -(|v_r| cos e_th + k_x (-e_x)) with e_x < 0: back faster
    assert res.errors[0] < 0
    assert res.command.v == pytest.approx(-(0.4 * np.cos(res.errors[2]) - res.errors[0]))
    # leader forward again (beyond the hysteresis band): back to the forward law
    res = rev.command(follower, State(leader.pose, 0.4, 0.0), Command(0.4, 0.0), OFF, 0.1)
    assert res.status == "ok" and res.command.v > 0
    no_rev = make_follower("lyapunov", KinematicLimits("unicycle", v_min=0.0))
    res = no_rev.command(State(follower.pose, 0.0, 0.0), leader, cmd, OFF, 0.1)
    assert res.status == "reverse-infeasible"
    assert res.command.v == 0.0


def test_lqr_gains_match_dlqr_and_poles_stable():
    ctrl = LQRFollower(UNI)
    tab = ctrl.table(0.1)
    p = ctrl.params
    i, j = 3, 2
    a, b = linearise(tab.speeds[i], tab.yaw_rates[j], "unicycle")
    k, _, _ = design(a, b, np.diag([p.q_x, p.q_y, p.q_theta]), np.diag([p.r_v, p.r_omega]), 0.1)
    np.testing.assert_allclose(tab.gains[i, j], k, atol=1e-10)
    np.testing.assert_allclose(tab.gain(tab.speeds[i], tab.yaw_rates[j]), k, atol=1e-10)
    assert np.all(np.abs(tab.poles) < 1.0)
    # interpolated gains between grid points (and reversing speeds) still stabilise
    for v in np.linspace(-1.0, 1.0, 21):
        for w in np.linspace(-1.5, 1.5, 13):
            if abs(v) < 0.1:
                continue
            poles = ctrl.closed_loop_poles(v, w, 0.1)
            assert np.max(np.abs(poles)) < 1.0, (v, w, poles)
    # continuous-time design with python-control: Hurwitz
    a, b = linearise(0.5, 0.2, "unicycle")
    kc, _, ec = control.lqr(a, b, np.eye(3), np.eye(2))
    assert np.all(np.real(ec) < 0)
    assert np.all(np.real(np.linalg.eigvals(a - b @ kc)) < 0)


def test_lqr_mecanum_poles_stable():
    ctrl = LQRFollower(MEC)
    for w in np.linspace(-1.5, 1.5, 9):
        assert np.max(np.abs(ctrl.closed_loop_poles(0.5, w, 0.1))) < 1.0


def test_nmpc_reports_solver_and_falls_back():
    leader = State(Pose2D(0.0, 0.0, 0.0), 0.5, 0.0)
    follower = State(Pose2D(-2.5, 0.4, 0.2), 0.4, 0.0)
    ok = make_follower("mpc", UNI).command(follower, leader, Command(0.5, 0.0), OFF, 0.1)
    assert ok.status == "ok" and ok.info["solve_time_s"] > 0
    assert ok.info["predicted_errors"].shape == (9, 3)
    # an iteration cap of 1 cannot converge from this start: the Lyapunov law answers
    starved = make_follower("mpc", UNI, max_iter=1)
    res = starved.command(follower, leader, Command(0.5, 0.0), OFF, 0.1)
    assert res.status == "fallback-lyapunov"
    lyap = make_follower("lyapunov", UNI).command(follower, leader, Command(0.5, 0.0), OFF, 0.1)
    np.testing.assert_allclose(res.command.as_array(), lyap.command.as_array())


def test_nmpc_falls_back_to_the_dwa_follower_near_obstacles():
    from chainscout.formation.critics import DWAFollower
    from chainscout.planning.local import Obstacles
    from chainscout.planning.local.dwa import ImprovedDWAParams

    leader = State(Pose2D(0.0, 0.0, 0.0), 0.5, 0.0)
    follower = State(Pose2D(-2.5, 0.4, 0.2), 0.4, 0.0)
    obs = Obstacles(points=[[-1.6, 0.9], [-1.0, -0.6]])
    starved = make_follower("mpc", UNI, max_iter=1)
    res = starved.command(follower, leader, Command(0.5, 0.0), OFF, 0.1, obstacles=obs)
    assert res.status == "fallback-dwa" and res.info["fallback_status"] == "ok"
    dwa = DWAFollower(ImprovedDWAParams(limits=UNI, robot_radius=0.2, mu=0.3, stuck=None))
    same = dwa.command(follower, leader, Command(0.5, 0.0), OFF, 0.1, obstacles=obs)
    np.testing.assert_array_equal(res.command.as_array(), same.command.as_array())
    # boxed in (a ring of points 0.3 m around it): nothing admissible, the follower brakes
    ring = 0.3 * np.column_stack([np.cos(np.linspace(0, 6.2, 40)), np.sin(np.linspace(0, 6.2, 40))])
    boxed = Obstacles(points=ring + follower.pose.xy)
    res = starved.command(follower, leader, Command(0.5, 0.0), OFF, 0.1, obstacles=boxed)
    assert res.status == "safe-stop" and res.info["fallback_status"] == "safe-stop"
    assert res.command.v == pytest.approx(0.4 - UNI.a_max * 0.1)


def test_nmpc_ipopt_agrees_with_fatrop():
    leader = State(Pose2D(0.0, 0.0, 0.0), 0.5, 0.1)
    follower = State(Pose2D(-1.5, 0.4, 0.2), 0.4, 0.0)
    a = make_follower("mpc", UNI).command(follower, leader, Command(0.5, 0.1), OFF, 0.1)
    b = make_follower("mpc", UNI, solver="ipopt").command(
        follower, leader, Command(0.5, 0.1), OFF, 0.1
    )
    assert a.status == b.status == "ok"
    np.testing.assert_allclose(a.command.as_array(), b.command.as_array(), atol=1e-3)


def test_zoh_matches_python_control_c2d():
    from chainscout.formation.control.lqr import zoh

    a, b = linearise(0.6, -0.4, "unicycle")
    sysd = control.c2d(control.ss(a, b, np.eye(3), np.zeros((3, 2))), 0.1)
    ad, bd = zoh(a, b, 0.1)
    np.testing.assert_allclose(ad, sysd.A, atol=1e-12)
    np.testing.assert_allclose(bd, sysd.B, atol=1e-12)


def test_nmpc_falls_back_when_the_solver_cannot_be_built(monkeypatch):
    import chainscout.formation.control.nmpc as nmpc

    def broken(*args, **kwargs):
        raise RuntimeError("plugin 'fatrop' not found")

    ctrl = make_follower("mpc", UNI)
    monkeypatch.setattr(nmpc, "build_solver", broken)
    leader = State(Pose2D(0.0, 0.0, 0.0), 0.5, 0.0)
    follower = State(Pose2D(-1.5, 0.2, 0.0), 0.5, 0.0)
    res = ctrl.command(follower, leader, Command(0.5, 0.0), OFF, 0.1)
    assert res.status == "fallback-lyapunov"
    assert "fatrop" in res.info["solver_status"]
    assert res.command.v > 0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_same_inputs_same_commands(name):
    from chainscout.core.kinematics import step

    def run(ctrl):
        ctrl.reset()
        fol, lead, out = State(Pose2D(-1.5, 0.5, 0.3)), State(Pose2D(0, 0, 0), 0.5, 0.1), []
        for _ in range(8):
            res = ctrl.command(fol, lead, Command(0.5, 0.1), OFF, 0.1, obstacles=[[-0.6, 0.1]])
            c = res.command
            fol = State(Pose2D.from_array(step(fol.pose.as_array(), c.as_array(), 0.1)),
                        c.v, c.omega, c.vy)  # fmt: skip
            lead = State(
                Pose2D.from_array(step(lead.pose.as_array(), [0.5, 0, 0.1], 0.1)), 0.5, 0.1
            )
            out.append(c.as_array())
        return np.array(out)

    ctrl = make_follower(name, UNI)
    first = run(ctrl)
    assert np.abs(first).max() > 0.1
    np.testing.assert_array_equal(run(ctrl), first)  # after reset(): warm start forgotten
    np.testing.assert_array_equal(run(make_follower(name, UNI)), first)


def test_kanayama_linearisation_matches_the_documented_polynomial():
    from chainscout.formation.control.lyapunov import LyapunovParams, kanayama
    from chainscout.formation.dynamics import FollowerReference, tracking_error_rates

    p = LyapunovParams()
    for v_r, w_r in [(0.1, 0.0), (0.5, 0.0), (0.5, 1.0), (1.0, -1.5)]:
        ref = FollowerReference(np.zeros(3), v_r, 0.0, w_r)

        def f(e, ref=ref, v_r=v_r, w_r=w_r):
            v, w = kanayama(e, v_r, w_r, p)
            return tracking_error_rates(e, [v, 0.0, w], ref)

        h = 1e-6
        jac = np.column_stack([(f(h * d) - f(-h * d)) / (2 * h) for d in np.eye(3)])
        poly = np.polyadd(
            np.polymul([1, p.k_x], [1, v_r * p.k_theta, v_r**2 * p.k_y]),
            np.polymul([w_r**2], [1, v_r * p.k_theta]),
        )
        np.testing.assert_allclose(np.poly(jac), poly, atol=1e-6)
        assert np.max(np.linalg.eigvals(jac).real) < -0.1


def test_nmpc_obstacle_rows_include_what_lies_ahead_on_the_reference():
    from chainscout.planning.local import Obstacles

    ctrl = make_follower("mpc", UNI)  # k_points = 6
    leader = State(Pose2D(0.0, 0.0, 0.0), 0.5, 0.0)
    follower = State(Pose2D(-1.0, 0.0, 0.0), 0.5, 0.0)
    wall = np.column_stack([np.linspace(-1.3, -0.7, 20), np.full(20, 0.6)])  # beside it
    ahead = np.array([[0.2, 0.05]])  # on the virtual robot's path, 1.2 m ahead
    obs = Obstacles(points=np.vstack([wall, ahead]))
    ref = ctrl.reference(leader, Command(0.5, 0.0), OFF, np.zeros(3), 1)
    ref_poses = ctrl._ref_poses(leader, Command(0.5, 0.0), OFF, ref, 0.25)
    rows = ctrl._obs_matrix(obs, follower, ref_poses, 0.25)
    assert rows.shape == (9, 6)
    assert np.any(np.all(np.isclose(rows[:6, :2], ahead), axis=1))
    # judged from the follower's position alone, the six wall points would crowd it out
    alone = ctrl._obs_matrix(obs, follower)
    assert not np.any(np.all(np.isclose(alone[:6, :2], ahead), axis=1))
