"""NMPC solve time: unicycle, N = 20, five circular obstacles, 100-step closed loop with warm
start; the project's NMPC with fatrop (compiled and interpreted) and ipopt, and two peers on the
same loop, all in the same run.

Cases:

* ``fatrop`` / ``ipopt``: :class:`planning.local.nmpc.NMPCController` (compiled functions,
  ``compiled="auto"``); ``fatrop-interpreted``: the same with ``compiled="off"``.
* ``plain-fatrop``: a tracking NMPC of the same size written as CasADi's documentation shows
  (``Opti``, stage-wise constraints for fatrop's structure detection, ``expand``, the solver
  as a function of the parameters via ``Opti.to_function``; no compilation): state ``(x, y,
  theta)``, controls ``(v, omega)`` with speed and acceleration bounds, quadratic goal
  tracking and control cost, and soft clearance ``|p_k - c_j| - r >= 0`` to the five discs
  with an L1 + L2 slack penalty.
* ``acados``: the same plain problem in acados (full ``SQP`` to the same tolerance, exact
  Hessian, HPIPM, acados' own soft constraints), when acados is installed
  (:mod:`planning.local.acados_support`); otherwise one ``available`` row with the reason.
  ``SQP_RTI`` (one QP per step) measured slower here: its single QP from the shifted guess
  takes HPIPM longer (3.7 ms) than the four QPs of a converged SQP together (1.8 ms).

Per case ``solve_ms_median`` and ``solve_ms_p99`` (wall time of the solver call alone),
``success_rate``, ``iterations_mean`` (the project's controller), ``min_gap`` and ``progress_x``.
Ratios: ``fatrop`` against ``ipopt`` (as before), against ``plain-fatrop`` (target <= 0.75) and
against ``acados``; ``fatrop`` compiled against ``fatrop-interpreted``; ``acados`` against
``plain-fatrop``. A ``machine`` row gives the 1-minute load average.
"""

from __future__ import annotations

import os
import time

import numpy as np

OBSTACLES = np.array([[2.0, 0.1], [3.5, -0.5], [5.0, 0.4], [6.5, -0.3], [8.0, 0.2]])
RADIUS = 0.3
GOAL = (12.0, 0.0)
N, DT = 20, 0.1
ROBOT_RADIUS = 0.3  # NMPCParams' default body radius
V_MAX, OMEGA_MAX, A_MAX, ALPHA_MAX = 1.0, 1.5, 1.0, 3.0


def _target(solver: str, value: float) -> dict:
    """The issue's targets are fatrop's; ipopt is the reference it is compared with."""
    return {"target": value} if solver == "fatrop" else {}


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="20 steps instead of 100")
    parser.add_argument("--steps", type=int, default=100, help="closed-loop steps")


def _limits():
    from chainscout.core.kinematics import KinematicLimits

    return KinematicLimits(
        model="unicycle", v_max=V_MAX, v_min=0.0, omega_max=OMEGA_MAX, a_max=A_MAX,
        alpha_max=ALPHA_MAX,
    )  # fmt: skip


def _gap(pose) -> float:
    return float(np.min(np.hypot(*(OBSTACLES - pose[:2]).T)) - RADIUS - ROBOT_RADIUS)


def closed_loop(solver: str, steps: int, compiled: str = "auto") -> dict:
    """Run the benchmark loop with the project's NMPC; returns raw per-step data."""
    from chainscout.core.kinematics import step
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles, Reference, make_controller

    ctrl = make_controller(
        "mpc", _limits(), horizon=N, dt=DT, solver=solver, k_points=0, k_discs=5,
        compiled=compiled,
    )  # fmt: skip
    obs = Obstacles(centers=OBSTACLES, radii=np.full(len(OBSTACLES), RADIUS))
    ref = Reference(goal=GOAL)
    pose = np.array([0.0, 0.0, 0.0])
    u = np.zeros(3)
    solve_s, iters, status = [], [], []
    min_gap = np.inf
    for _ in range(steps):
        st = State(Pose2D.from_array(pose), v=u[0], omega=u[2])
        res = ctrl.command(st, ref, obs)
        if "solve_s" in res.info:
            solve_s.append(res.info["solve_s"])
            iters.append(res.iterations)
            status.append(res.status)
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt)
        min_gap = min(min_gap, _gap(pose))
    rep = ctrl.compile_reports[False]
    return {
        "solve_s": np.array(solve_s),
        "iters": np.array(iters),
        "status": status,
        "min_gap": min_gap,
        "progress": float(pose[0]),
        "compiled": rep.compiled,
        "compile_reason": rep.reason,
    }


def _unicycle(x, u):
    import casadi as ca

    return ca.vertcat(
        x[0] + DT * u[0] * ca.cos(x[2]), x[1] + DT * u[0] * ca.sin(x[2]), x[2] + DT * u[1]
    )


W_GOAL, W_U, W_S1, W_S2 = 1.0, 0.1, 100.0, 1000.0
R_CLEAR = RADIUS + ROBOT_RADIUS


def plain_fatrop(steps: int) -> dict:
    """The plain CasADi + fatrop tracking NMPC (see the module docstring) on the same loop."""
    import casadi as ca

    opti = ca.Opti()
    x0 = opti.parameter(5)  # pose and the control in force
    goal = opti.parameter(2)
    X, U, S = [], [], []
    for k in range(N + 1):
        # state (x, y, theta, v_prev, omega_prev): the acceleration bounds on u_k - u_(k-1)
        # stay inside one stage, as fatrop's structure detection needs
        X.append(opti.variable(5))
        if k < N:
            U.append(opti.variable(2))
        if k >= 1:
            S.append(opti.variable(len(OBSTACLES)))
    cost = 0
    opti.subject_to(X[0] == x0)
    for k in range(N):
        # stage-wise: dynamics, then the stage's path constraints
        opti.subject_to(X[k + 1] == ca.vertcat(_unicycle(X[k], U[k]), U[k]))
        opti.subject_to(opti.bounded(0.0, U[k][0], V_MAX))
        opti.subject_to(opti.bounded(-OMEGA_MAX, U[k][1], OMEGA_MAX))
        du = U[k] - X[k][3:]
        opti.subject_to(opti.bounded(-A_MAX * DT, du[0], A_MAX * DT))
        opti.subject_to(opti.bounded(-ALPHA_MAX * DT, du[1], ALPHA_MAX * DT))
        if k >= 1:
            d = ca.sqrt((X[k][0] - OBSTACLES[:, 0]) ** 2 + (X[k][1] - OBSTACLES[:, 1]) ** 2)
            opti.subject_to(d - R_CLEAR + S[k - 1] >= 0)
            opti.subject_to(S[k - 1] >= 0)
        cost += W_GOAL * ca.sumsqr(X[k + 1][:2] - goal) + W_U * ca.sumsqr(U[k])
    d = ca.sqrt((X[N][0] - OBSTACLES[:, 0]) ** 2 + (X[N][1] - OBSTACLES[:, 1]) ** 2)
    opti.subject_to(d - R_CLEAR + S[N - 1] >= 0)
    opti.subject_to(S[N - 1] >= 0)
    s_all = ca.vertcat(*S)
    opti.minimize(cost + W_S1 * ca.sum1(s_all) + W_S2 * ca.sumsqr(s_all))
    opti.solver(
        "fatrop",
        {"expand": True, "structure_detection": "auto", "print_time": False, "debug": False},
        {"print_level": 0, "max_iter": 50, "tol": 1e-4},
    )
    Xv, Uv, Sv = ca.horzcat(*X), ca.horzcat(*U), ca.horzcat(*S)
    fn = opti.to_function(
        "plain", [x0, goal, Xv, Uv, Sv], [Xv, Uv, Sv], ["x0", "goal", "X", "U", "S"],
        ["X_opt", "U_opt", "S_opt"],
    )  # fmt: skip
    pose, u = np.zeros(3), np.zeros(2)
    Xg = np.zeros((5, N + 1))
    Ug = np.zeros((2, N))
    Sg = np.zeros((len(OBSTACLES), N))
    solve_s, ok = [], []
    min_gap = np.inf
    for _ in range(steps):
        z = np.concatenate([pose, u])
        Xg[:, 0] = z
        t = time.perf_counter()
        try:
            Xo, Uo, So = fn(z, GOAL, Xg, Ug, Sg)
            good = True
        except RuntimeError:
            good = False
        solve_s.append(time.perf_counter() - t)
        ok.append(good)
        if good:
            Xo, Uo, So = np.array(Xo), np.array(Uo), np.array(So)
            u = Uo[:, 0]
            Xg = np.hstack([Xo[:, 1:], Xo[:, -1:]])  # the shifted solution seeds the next solve
            Ug = np.hstack([Uo[:, 1:], Uo[:, -1:]])
            Sg = np.hstack([So[:, 1:], So[:, -1:]])
        else:
            u = np.array([max(u[0] - A_MAX * DT, 0.0), 0.0])
        pose = np.array(_unicycle(pose, u)).ravel()
        min_gap = min(min_gap, _gap(pose))
    return {
        "solve_s": np.array(solve_s),
        "ok": np.array(ok),
        "min_gap": min_gap,
        "progress": float(pose[0]),
    }


def acados_plain(steps: int, nlp_solver_type: str = "SQP") -> dict:
    """The plain problem in acados (see the module docstring); raises AcadosUnavailable."""
    import tempfile

    import casadi as ca

    from chainscout.planning.local.acados_support import load_acados, quiet_stdout

    at = load_acados()
    nobs = len(OBSTACLES)
    x = ca.SX.sym("x", 5)  # pose and the control in force (for the acceleration bounds)
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", 2)  # goal
    m = at.AcadosModel()
    m.name = "plain_unicycle"
    m.x, m.u, m.p = x, u, p
    m.disc_dyn_expr = ca.vertcat(_unicycle(x, u), u)
    d = ca.sqrt((x[0] - OBSTACLES[:, 0]) ** 2 + (x[1] - OBSTACLES[:, 1]) ** 2)
    du = u - x[3:]
    # stage k >= 1 constrains its pose; stage 0's pose is fixed, its row is a constant
    m.con_h_expr = ca.vertcat(d - R_CLEAR, du)
    m.con_h_expr_e = d - R_CLEAR
    # acados scales every intermediate stage's cost (slack penalties included) by the time
    # step: divide it out so that the weights are those of the CasADi peer
    m.cost_expr_ext_cost = (W_U * ca.sumsqr(u) + W_GOAL * ca.sumsqr(x[:2] - p)) / DT
    m.cost_expr_ext_cost_0 = W_U * ca.sumsqr(u) / DT
    m.cost_expr_ext_cost_e = W_GOAL * ca.sumsqr(x[:2] - p)
    ocp = at.AcadosOcp()
    ocp.model = m
    ocp.dims.N = N
    ocp.solver_options.tf = N * DT
    ocp.cost.cost_type = ocp.cost.cost_type_0 = ocp.cost.cost_type_e = "EXTERNAL"
    c = ocp.constraints
    c.x0 = np.zeros(5)
    c.lbu, c.ubu, c.idxbu = np.array([0.0, -OMEGA_MAX]), np.array([V_MAX, OMEGA_MAX]), np.arange(2)
    big = 1e3
    c.lh = np.concatenate([np.zeros(nobs), [-A_MAX * DT, -ALPHA_MAX * DT]])
    c.uh = np.concatenate([np.full(nobs, big), [A_MAX * DT, ALPHA_MAX * DT]])
    c.lh_e, c.uh_e = np.zeros(nobs), np.full(nobs, big)
    c.idxsh = np.arange(nobs)  # the clearance rows are soft, the acceleration rows hard
    c.idxsh_e = np.arange(nobs)
    ocp.cost.zl, ocp.cost.zl_e = np.full(nobs, W_S1 / DT), np.full(nobs, W_S1)
    ocp.cost.Zl, ocp.cost.Zl_e = np.full(nobs, 2 * W_S2 / DT), np.full(nobs, 2 * W_S2)  # 0.5 Z s^2
    ocp.cost.zu = ocp.cost.zu_e = np.zeros(nobs)
    ocp.cost.Zu = ocp.cost.Zu_e = np.zeros(nobs)
    ocp.parameter_values = np.array(GOAL, dtype=float)
    so = ocp.solver_options
    so.integrator_type = "DISCRETE"
    so.nlp_solver_type = nlp_solver_type
    so.hessian_approx = "EXACT"
    so.regularize_method = "PROJECT"
    so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    so.nlp_solver_max_iter = 50
    so.tol = 1e-4
    so.print_level = 0
    with tempfile.TemporaryDirectory(prefix="acados-") as tmp, quiet_stdout():
        ocp.code_export_directory = os.path.join(tmp, "c_generated_code")
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver = at.AcadosOcpSolver(ocp, json_file=os.path.join(tmp, "ocp.json"), verbose=False)
        finally:
            os.chdir(cwd)
        for k in range(N + 1):
            solver.set(k, "p", np.array(GOAL, dtype=float))
        pose, u_now = np.zeros(3), np.zeros(2)
        solve_s, ok = [], []
        min_gap = np.inf
        for _ in range(steps):
            z = np.concatenate([pose, u_now])
            solver.set(0, "lbx", z)
            solver.set(0, "ubx", z)
            t = time.perf_counter()
            status = solver.solve()
            solve_s.append(time.perf_counter() - t)
            ok.append(status == 0)
            u_now = np.asarray(solver.get(0, "u"), dtype=float)
            if status not in (0, 2):  # 2: max iterations, still a usable iterate
                u_now = np.array([max(u_now[0] - A_MAX * DT, 0.0), 0.0])
            pose = np.array(_unicycle(pose, u_now)).ravel()
            min_gap = min(min_gap, _gap(pose))
    return {
        "solve_s": np.array(solve_s),
        "ok": np.array(ok),
        "min_gap": min_gap,
        "progress": float(pose[0]),
    }


def _ms(d):
    ms = d["solve_s"] * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99))


def run(args) -> list[dict]:
    from chainscout.planning.local.acados_support import AcadosUnavailable
    from chainscout.simulation.benchmarking import result

    steps = 20 if getattr(args, "quick", False) else int(getattr(args, "steps", 100))
    data = {s: closed_loop(s, steps) for s in ("ipopt", "fatrop")}
    data["fatrop-interpreted"] = closed_loop("fatrop", steps, compiled="off")
    plain = plain_fatrop(steps)
    try:
        acados = acados_plain(steps)
        acados_reason = ""
    except AcadosUnavailable as e:
        acados, acados_reason = None, str(e)
    # wall times on a shared machine include preemption: report the load beside them
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = [result("machine", "load_average_1min", load, "processes")]
    pm, pp = _ms(data["ipopt"])
    for s in ("fatrop", "ipopt", "fatrop-interpreted"):
        d = data[s]
        ok = np.mean([x == "ok" for x in d["status"]]) if d["status"] else 0.0
        peer = {"peer": "ipopt"} if s == "fatrop" else {}
        med, p99 = _ms(d)
        rows += [
            result(s, "solve_ms_median", med, "ms", peer_value=pm if peer else None, **peer,
                   **_target(s, 1.5)),
            result(s, "solve_ms_p99", p99, "ms", peer_value=pp if peer else None, **peer,
                   **_target(s, 10.0)),
            result(s, "success_rate", float(ok), "fraction", **_target(s, 0.99)),
            result(s, "iterations_mean", float(np.mean(d["iters"])), "iterations"),
            result(s, "solves", int(len(d["solve_s"])), "solves"),
            result(s, "fallbacks", int(sum(x != "ok" for x in d["status"])), "steps"),
            result(s, "min_gap", d["min_gap"], "m"),
            result(s, "progress_x", d["progress"], "m"),
            result(s, "compiled", bool(d["compiled"]), "bool", reason=d["compile_reason"]),
        ]  # fmt: skip
    fm, fp = _ms(data["fatrop"])
    im, _ = _ms(data["fatrop-interpreted"])
    plm, plp = _ms(plain)
    rows += [
        result("fatrop", "solve_ms_median", fm, "ms", peer="plain-fatrop", peer_value=plm,
               target_ratio=0.75),
        result("fatrop", "solve_ms_median", fm, "ms", peer="fatrop-interpreted", peer_value=im),
        result("plain-fatrop", "solve_ms_median", plm, "ms"),
        result("plain-fatrop", "solve_ms_p99", plp, "ms"),
        result("plain-fatrop", "success_rate", float(np.mean(plain["ok"])), "fraction"),
        result("plain-fatrop", "min_gap", plain["min_gap"], "m"),
        result("plain-fatrop", "progress_x", plain["progress"], "m"),
    ]  # fmt: skip
    if acados is None:
        rows.append(result("acados", "available", False, "bool", reason=acados_reason))
    else:
        am, ap = _ms(acados)
        rows += [
            result("acados", "available", True, "bool", nlp_solver_type="SQP"),
            result("acados", "solve_ms_median", am, "ms", peer="plain-fatrop", peer_value=plm),
            result("acados", "solve_ms_p99", ap, "ms", peer="plain-fatrop", peer_value=plp),
            result("acados", "success_rate", float(np.mean(acados["ok"])), "fraction"),
            result("acados", "min_gap", acados["min_gap"], "m"),
            result("acados", "progress_x", acados["progress"], "m"),
            result("fatrop", "solve_ms_median", fm, "ms", peer="acados", peer_value=am),
        ]
    return rows
