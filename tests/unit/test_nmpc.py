"""NMPC: builds with both solvers, respects the window, uses the DWA's critics, warm-starts,
degrades to the DWA and to a safe stop instead of raising."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import (
    NMPCController,
    NMPCParams,
    Obstacles,
    Reference,
    make_controller,
)

LIM = KinematicLimits(v_max=1.0, v_min=0.0, omega_max=1.5, a_max=1.0, alpha_max=3.0)
DISCS = Obstacles(centers=[[1.5, 0.45], [3.0, -0.5]], radii=[0.3, 0.3])


@pytest.fixture(scope="module")
def fatrop():
    return make_controller("mpc", LIM, horizon=15, stuck=None)


def _loop(ctrl, steps, goal=(4.0, 0.0), obstacles=DISCS):
    pose, u = np.zeros(3), np.zeros(3)
    out = []
    ctrl.reset()
    for _ in range(steps):
        res = ctrl.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                           Reference(goal=goal), obstacles)  # fmt: skip
        out.append((pose.copy(), res))
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt)
    return out


def test_closed_loop_respects_limits_and_avoids_discs(fatrop):
    runs = _loop(fatrop, 30)
    prev = np.zeros(2)
    for pose, res in runs:
        assert res.status == "ok", res.info
        u = np.array([res.command.v, res.command.omega])
        assert LIM.v_min - 1e-9 <= u[0] <= LIM.v_max + 1e-9
        assert abs(u[1]) <= LIM.omega_max + 1e-9
        # acceleration bounds = the dynamic window as constraints
        assert abs(u[0] - prev[0]) <= LIM.a_max * 0.1 + 1e-6
        assert abs(u[1] - prev[1]) <= LIM.alpha_max * 0.1 + 1e-6
        prev = u
        gaps = np.hypot(*(DISCS.centers - pose[:2]).T) - 0.3 - 0.3
        assert np.all(gaps > 0)
        assert res.trajectory.shape == (15, 3)
        assert res.iterations > 0 and res.info["solver"] == "fatrop"
    # made progress past the first disc (x = 1.5 m; more slowly than without the discs' growing
    # uncertainty and the time-aware clearance term)
    assert runs[-1][0][0] > 1.6


def test_same_cost_terms_as_improved_dwa(fatrop):
    res = fatrop.command(State(Pose2D(0, 0, 0)), Reference(goal=[3, 0], path=[[0, 0], [3, 0]]),
                         DISCS)  # fmt: skip
    dwa = make_controller("dwa", LIM)
    res_d = dwa.command(State(Pose2D(0, 0, 0)), Reference(goal=[3, 0], path=[[0, 0], [3, 0]]),
                        DISCS)  # fmt: skip
    assert set(res.cost_terms) == set(res_d.cost_terms) == {
        "goal", "smoothness", "clearance", "heading", "path", "dynamic_clearance"
    }  # fmt: skip


def test_warm_start_is_the_shifted_previous_solution():
    c = make_controller("mpc", LIM, horizon=10, stuck=None, seed_with_dwa=False)
    s0 = State(Pose2D(0, 0, 0), v=0.2)
    r0 = c.command(s0, Reference(goal=[4, 0]), DISCS)
    assert r0.info["seed"] == "dwa"  # cold start from the sampler
    prev = c._warm.copy()
    s1 = State(Pose2D.from_array(step(np.zeros(3), r0.command.as_array(), 0.1)),
               v=r0.command.v, omega=r0.command.omega)  # fmt: skip
    ref1, pose1 = Reference(goal=[4, 0]), s1.pose.as_array()
    guess = c._initial_guess(pose1, np.array([s1.v, s1.omega]), s1, ref1, DISCS,
                             ref1.carrot(pose1, c.params.lookahead),
                             c._path_window(ref1, pose1))  # fmt: skip
    ui = c._u_idx  # (N, 2) positions of the controls in the decision vector
    assert np.allclose(guess[ui[:9]], prev[ui[1:]])
    assert np.allclose(guess[ui[9]], prev[ui[9]])  # the last control is repeated
    assert np.all(guess[c._s_idx] == 0.0)  # slacks start at zero
    # states consistent with the guessed controls: z_0 is the measured pose and control
    assert np.allclose(guess[c._z_idx[0]], [*s1.pose.as_array(), s1.v, s1.omega])
    r1 = c.command(s1, Reference(goal=[4, 0]), DISCS)
    assert r1.info["seed"] == "warm" and r1.status == "ok"


def test_ipopt_selectable_and_agrees():
    ip = make_controller("mpc", LIM, horizon=15, solver="ipopt", stuck=None)
    fa = make_controller("mpc", LIM, horizon=15, stuck=None)
    s, ref = State(Pose2D(0, 0, 0), v=0.3), Reference(goal=[4.0, 0.0])
    a, b = ip.command(s, ref, DISCS), fa.command(s, ref, DISCS)
    assert a.status == b.status == "ok"
    assert a.info["solver"] == "ipopt"
    assert a.command.v == pytest.approx(b.command.v, abs=1e-2)
    assert a.command.omega == pytest.approx(b.command.omega, abs=5e-2)


def test_solver_failure_falls_back_to_dwa_without_raising():
    c = make_controller("mpc", LIM, horizon=10, max_iter=1, stuck=None)
    res = c.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[4, 1]), DISCS)
    assert res.status == "fallback-dwa"
    assert res.info["fallback_status"] == "ok"
    assert res.command.v > 0


def test_collision_already_gives_safe_stop(fatrop):
    res = fatrop.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[3, 0]),
                         Obstacles(points=[[0.1, 0.0]]))  # fmt: skip
    assert res.status == "safe-stop"
    assert res.command.v == pytest.approx(0.4)


def test_goal_at_robot_and_mecanum():
    m = KinematicLimits(model="mecanum", v_max=1.0, vy_max=0.5, omega_max=1.5)
    c = make_controller("mpc", m, horizon=10, stuck=None)
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=[0.0, 0.0]), Obstacles.empty())
    assert res.status == "goal-reached" and res.command.v == 0.0
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=[0.0, 2.0]), Obstacles.empty())
    assert res.status == "ok"
    assert res.command.vy > 0.05  # slides towards a goal on its left


def test_params_validation():
    with pytest.raises(ValueError, match="solver"):
        NMPCParams(solver="snopt")
    with pytest.raises(ValueError, match="horizon"):
        NMPCParams(horizon=0)
    with pytest.raises(ValueError, match="k_points"):
        NMPCParams(k_points=0, k_discs=0)
    with pytest.raises(ValueError, match="tol"):
        NMPCParams(tol=-1.0)


def test_benchmark_quick_run():
    import argparse

    from chainscout.simulation.benchmarking import load_benchmark

    rows = load_benchmark("mpc").run(argparse.Namespace(quick=True, steps=20))
    by = {(r["case"], r["metric"]): r["value"] for r in rows}
    for s in ("fatrop", "ipopt", "fatrop-interpreted"):
        assert by[(s, "solves")] == 20
        assert by[(s, "success_rate")] >= 0.9
        assert by[(s, "min_gap")] > 0
    # compiled and interpreted fatrop drive the same loop
    assert by[("fatrop", "progress_x")] == pytest.approx(by[("fatrop-interpreted", "progress_x")])
    peers = {r["peer"]: r for r in rows if r["case"] == "fatrop" and "peer" in r
             and r["metric"] == "solve_ms_median"}  # fmt: skip
    assert {"ipopt", "plain-fatrop", "fatrop-interpreted"} <= set(peers)
    plain = peers["plain-fatrop"]
    assert plain["target_ratio"] == 0.75 and plain["ratio"] > 0
    assert plain["peer_value"] == by[("plain-fatrop", "solve_ms_median")] > 0
    assert by[("plain-fatrop", "success_rate")] >= 0.9
    assert by[("plain-fatrop", "progress_x")] > 0.5  # the peer drives too
    avail = next(r for r in rows if r["case"] == "acados" and r["metric"] == "available")
    if avail["value"]:
        assert by[("acados", "solve_ms_median")] > 0 and "acados" in peers
    else:
        assert "acados" in avail["reason"] and "acados" not in peers


def test_custom_critics_compose():
    from chainscout.planning.local import GoalDistanceCritic, SmoothnessCritic

    crit = [GoalDistanceCritic(1.0, smoothing=0.05), SmoothnessCritic(0.1)]
    c = make_controller("mpc", LIM, horizon=10, stuck=None, critics=crit)
    res = c.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[3, 1]), Obstacles.empty())
    assert res.status == "ok"
    assert set(res.cost_terms) == {"goal", "smoothness"}
    assert res.command.omega > 0  # turns towards a goal on the left


def _closed_loop_commands(ctrl, steps, path=None):
    pose, u, out = np.zeros(3), np.zeros(3), []
    ctrl.reset()
    for _ in range(steps):
        res = ctrl.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                           Reference(goal=[4.0, 0.0], path=path), DISCS)  # fmt: skip
        u = res.command.as_array()
        out.append(u)
        pose = step(pose, u, ctrl.dt)
    return np.array(out)


def test_problem_built_once_per_variant_and_runs_are_reproducible(monkeypatch):
    import casadi

    c = make_controller("mpc", LIM, horizon=10, stuck=None)
    built = []
    real = casadi.nlpsol
    monkeypatch.setattr(casadi, "nlpsol", lambda *a, **k: built.append(a[:2]) or real(*a, **k))
    first = _closed_loop_commands(c, 6)
    assert built == []  # the path-free problem was built in the constructor, never again
    path = [[0.0, 0.0], [2.0, 1.0], [4.0, 0.0]]
    with_path = _closed_loop_commands(c, 4, path)
    _closed_loop_commands(c, 4, path)
    # the path variant: built on first use only (compiled: the interpreted build the C is
    # generated from, then the compiled library loaded)
    assert set(built) == {("nmpc_path", "fatrop")}
    assert len(built) == (2 if c.compile_reports[True].compiled else 1)
    # same inputs -> the same commands, bit for bit: after reset() and in a fresh controller
    np.testing.assert_array_equal(_closed_loop_commands(c, 6), first)
    fresh = make_controller("mpc", LIM, horizon=10, stuck=None)
    np.testing.assert_array_equal(_closed_loop_commands(fresh, 4, path), with_path)


def test_controllers_share_one_built_problem_and_keep_their_own_state(monkeypatch):
    import casadi

    built = []
    real = casadi.nlpsol
    monkeypatch.setattr(casadi, "nlpsol", lambda *a, **k: built.append(a[0]) or real(*a, **k))
    a = make_controller("mpc", LIM, horizon=10, stuck=None)
    a.prepare()  # both variants, before any step
    assert set(built) == {"nmpc", "nmpc_path"}
    n_built = len(built)
    b = make_controller("mpc", LIM, horizon=10, stuck=None, problem_of=a)
    c = make_controller("mpc", LIM, horizon=10, stuck=None, problem_of=b)
    assert len(built) == n_built  # no new build
    assert b._solvers is a._solvers and c.compile_reports is a.compile_reports
    path = [[0.0, 0.0], [2.0, 1.0], [4.0, 0.0]]
    # interleaved steps of three controllers on one problem: each gets what a controller with
    # a problem of its own gets (warm starts stay per controller)
    alone = _closed_loop_commands(make_controller("mpc", LIM, horizon=10, stuck=None), 5, path)
    runs = [_closed_loop_commands(x, 5, path) for x in (a, b, c)]
    for r in runs:
        np.testing.assert_array_equal(r, alone)
    assert len(built) == n_built + 2  # only the `alone` controller built anything


def test_sharing_a_problem_needs_the_same_parameters_and_critics():
    a = make_controller("mpc", LIM, horizon=10, stuck=None)
    with pytest.raises(ValueError, match="another problem"):
        make_controller("mpc", LIM, horizon=12, stuck=None, problem_of=a)
    crit = [{"name": "goal", "weight": 1.0}, {"name": "speed", "weight": 0.1}]
    with pytest.raises(ValueError, match="another problem"):
        make_controller("mpc", LIM, horizon=10, stuck=None, critics=crit, problem_of=a)
    with pytest.raises(ValueError, match="must be an NMPCController"):
        make_controller("mpc", LIM, horizon=10, stuck=None, problem_of=object())


def test_solver_exception_is_reported_not_raised():
    c = make_controller("mpc", LIM, horizon=10, stuck=None)

    def broken(**kwargs):
        raise RuntimeError("Error in Function::call for 'nmpc': NaN detected")

    c._solvers[False] = broken
    res = c.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[4, 1]), DISCS)
    assert res.status == "fallback-dwa"
    assert res.info["return_status"].startswith("exception: Error in Function::call")
    # the DWA's step: accelerates within its window (less than the full 0.1 m/s step: the discs'
    # grown radii and the dynamic clearance term make it more careful)
    assert 0.5 < res.command.v <= 0.6 + 1e-9
    # boxed in as well: the fallback's fallback is the braking stop
    res = c.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[4, 1]),
                    Obstacles(points=[[0.1, 0.0]]))  # fmt: skip
    assert res.status == "safe-stop" and res.command.v == pytest.approx(0.4)


@pytest.mark.parametrize("horizon", [1, 2, 10])
def test_decision_vector_layout_and_one_slack_per_pose(horizon):
    c = make_controller("mpc", LIM, horizon=horizon, stuck=None)
    idx = np.concatenate([c._z_idx.ravel(), c._u_idx.ravel(), c._s_idx])
    assert np.array_equal(np.sort(idx), np.arange(c._n_x))  # a partition of the vector
    assert c._z_idx.shape == (horizon + 1, 5) and c._u_idx.shape == (horizon, 2)
    assert len(c._s_idx) == horizon  # one clearance slack per predicted pose
    assert np.all(c._lbx[c._s_idx] == 0.0) and np.all(np.isinf(c._ubx[c._s_idx]))
    res = c.command(State(Pose2D(0, 0, 0), v=0.3), Reference(goal=[4.0, 0.0]), DISCS)
    assert res.status == "ok" and res.info["max_slack"] < 1e-3


def test_fallback_is_injected_and_optional():
    from chainscout.planning.local import ImprovedDWA

    c = make_controller("mpc", LIM, horizon=10, max_iter=1, stuck=None)
    assert isinstance(c.fallback, ImprovedDWA)
    assert c.fallback.params.predict_time == pytest.approx(1.0) and c.fallback.stuck is None
    # without a fallback a failed step brakes and a cold start holds the current command
    bare = NMPCController(NMPCParams(limits=LIM, horizon=10, max_iter=1, stuck=None))
    assert bare.fallback is None
    res = bare.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[4, 1]), DISCS)
    assert res.info["seed"] == "hold"
    assert res.status == "safe-stop" and res.command.v == pytest.approx(0.4)
