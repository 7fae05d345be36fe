"""The NMPC's optimal control problem in acados (``NMPCParams.solver = "acados"``).

The same problem as the CasADi NLP of :class:`planning.local.nmpc.NMPCController`, in acados'
stage form: state ``x_k = [pose_k, u_(k-1)]``, control ``u_k``, discrete dynamics
``[casadi_step(pose_k, u_k), u_k]``, speed bounds on ``u_k``, acceleration bounds as hard rows
``|u_k - x_k[3:]| <= a dt`` and the soft clearance rows ``gap_j(pose_k) >= margin`` with
acados' own slacks (L1 weight ``slack_weight``, L2 weight ``slack_weight_sq``), full SQP with
the exact Hessian (projected to positive definite) and HPIPM.

What differs from the CasADi NLP:

* acados has one stage cost and one constraint function for all intermediate stages, while
  the NLP's cost and the discs' growth depend on the stage's time. Each stage therefore gets
  the sum over stages of ``sel_k * l_k`` with ``sel`` a one-hot stage selector in the stage's
  parameters; ``l_k`` is the NLP's cost with every other stage's variables fixed (a
  stage-separable cost, as fatrop needs too, differs from it by a constant only).
* stage 0's pose is fixed but acados applies the clearance rows there too (soft, so they add
  a constant); the NLP has no clearance row at stage 0.
* the slack of a pose is acados' slack, not a decision variable (read back with the
  solution for ``info["max_slack"]``).
* the solver is SQP, not an interior point method: ``mu_init`` and ``bound_push`` do not apply.

The generated C of one problem is built once per process in a cache directory keyed by the
problem (see :mod:`planning.local.codegen` for the cache root), under a file lock so that
concurrent processes do not build the same one at the same time.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np


class AcadosNLP:
    """Builds and solves the acados form of one problem variant (see the module docstring).

    Parameters
    ----------
    ctrl : NMPCController
        The controller (parameters, limits, critics, index layout of the NLP vector).
    with_path : bool
        Include the path term.
    """

    def __init__(self, ctrl, with_path: bool):
        import casadi as ca

        from chainscout.core.kinematics import casadi_step
        from chainscout.planning.local.acados_support import load_acados
        from chainscout.planning.local.base import control_bounds, control_steps
        from chainscout.planning.local.codegen import cache_dir
        from chainscout.planning.local.critics import (
            OBSTACLE_COLUMNS,
            PathDistanceCritic,
            SymContext,
            sym_gaps,
        )

        at = load_acados()
        p, lim = ctrl.params, ctrl.limits
        m = lim.n_controls
        nz, N = 3 + m, int(p.horizon)
        K, P = p.k_points + p.k_discs, p.path_points
        dt = ctrl.dt
        self.N, self.nz, self.m, self.K = N, nz, m, K

        # the NLP's cost on symbolic stages, then one stage at a time
        Z = [ca.SX.sym(f"z{k}", nz) for k in range(N + 1)]
        W = [ca.SX.sym(f"u{k}", m) for k in range(N)]
        goal = ca.SX.sym("goal", 2)
        obs = ca.SX.sym("obs", K, OBSTACLE_COLUMNS)
        path = ca.SX.sym("path", P, 2)
        sym = SymContext(
            poses=ca.horzcat(*[Z[k][:3] for k in range(1, N + 1)]).T,
            controls=ca.horzcat(*W).T,
            prev_controls=ca.horzcat(*[Z[k][3:] for k in range(N)]).T,
            goal=goal, obstacles=obs, dt=dt, limits=lim, robot_radius=p.robot_radius,
            path=path, n_points=p.k_points, disc_sigma0=p.disc_sigma0, disc_growth=p.disc_growth,
        )  # fmt: skip
        f = 0
        for c in ctrl.critics:
            if isinstance(c, PathDistanceCritic) and not with_path:
                continue
            f += c.casadi(sym)
        every = ca.vertcat(*Z, *W)
        # other stages fixed at a generic point (finite everywhere; only a constant changes)
        z_fix = [0.31, -0.17, 0.2] + [0.1] * m
        x = ca.SX.sym("x", nz)
        u = ca.SX.sym("u", m)
        sel = ca.SX.sym("sel", N + 1)

        def stage_part(k, live_u):
            vals = [x if j == k else ca.DM(z_fix) for j in range(N + 1)]
            vals += [u if (j == k and live_u) else ca.DM([0.1] * m) for j in range(N)]
            return ca.substitute(f, every, ca.vertcat(*vals))

        def gaps(k):
            return sym_gaps(
                x[0], x[1], obs, k * dt, p.robot_radius, p.k_points, p.disc_sigma0,
                p.disc_growth,
            )  # fmt: skip

        cost = sum(sel[k] * stage_part(k, True) for k in range(N))
        cost_e = stage_part(N, False)
        h = sum(sel[k] * gaps(k) for k in range(N))
        params = ca.vertcat(sel, goal, ca.vec(obs), ca.vec(path))

        model = at.AcadosModel()
        model.x, model.u, model.p = x, u, params
        model.disc_dyn_expr = ca.vertcat(casadi_step(x[:3], u, dt, lim.model), u)
        model.con_h_expr = ca.vertcat(h, u - x[3:])
        model.con_h_expr_e = gaps(N)
        # acados scales every intermediate stage's cost (slack penalties included) by its time
        # step; divide it out so the stage and terminal terms weigh as in the NLP
        model.cost_expr_ext_cost = cost / dt
        model.cost_expr_ext_cost_e = cost_e
        ocp = at.AcadosOcp()
        ocp.model = model
        ocp.dims.N = N
        so = ocp.solver_options
        so.tf = N * dt
        so.integrator_type = "DISCRETE"
        so.nlp_solver_type = "SQP"
        so.hessian_approx = "EXACT"
        so.regularize_method = "PROJECT"
        so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        so.nlp_solver_max_iter = int(p.max_iter)
        so.tol = float(p.tol)
        so.print_level = 0
        ocp.cost.cost_type = ocp.cost.cost_type_e = "EXTERNAL"
        cons = ocp.constraints
        cons.x0 = np.zeros(nz)
        lo, hi = control_bounds(lim)
        cons.lbu, cons.ubu, cons.idxbu = np.asarray(lo), np.asarray(hi), np.arange(m)
        du = np.asarray(control_steps(lim, dt), dtype=float)
        big = 1e6
        cons.lh = np.concatenate([np.full(K, p.margin), -du])
        cons.uh = np.concatenate([np.full(K, big), du])
        cons.lh_e, cons.uh_e = np.full(K, p.margin), np.full(K, big)
        cons.idxsh = cons.idxsh_e = np.arange(K)
        c = ocp.cost
        c.zl, c.zl_e = np.full(K, p.slack_weight / dt), np.full(K, float(p.slack_weight))
        # acados' quadratic slack term is 0.5 Z s^2
        c.Zl, c.Zl_e = np.full(K, 2.0 * p.slack_weight_sq / dt), np.full(K, 2.0 * p.slack_weight_sq)
        c.zu = c.zu_e = c.Zu = c.Zu_e = np.zeros(K)
        ocp.parameter_values = np.zeros(params.shape[0])

        key = hashlib.sha256()
        for part in (cost, cost_e, model.con_h_expr, model.con_h_expr_e, model.disc_dyn_expr):
            key.update(str(part).encode())
        key.update(repr((N, dt, lo, hi, du.tolist(), p.margin, p.slack_weight, p.slack_weight_sq,
                         p.max_iter, p.tol)).encode())  # fmt: skip
        name = f"nmpc_{key.hexdigest()[:16]}"
        model.name = name
        root = cache_dir(p.cache_dir) / "acados" / name
        root.mkdir(parents=True, exist_ok=True)
        ocp.code_export_directory = str(root / "c_generated_code")
        json_file = str(root / "ocp.json")
        self.solver = _build_locked(at, ocp, root, json_file)
        self._sel = np.eye(N + 1)
        self._lbx, self._ubx = ctrl._lbx, ctrl._ubx

    def solve(self, x0: np.ndarray, pv: np.ndarray, z_idx, u_idx, s_idx):
        """Solve from the NLP-layout guess ``x0`` with the NLP's parameter vector ``pv``
        (``[z_init, goal, obs, path]``). Returns ``(x in the NLP layout, success, iterations,
        status text)``."""
        s, N, nz = self.solver, self.N, self.nz
        z_init, rest = pv[:nz], pv[nz:]
        s.set(0, "lbx", z_init)
        s.set(0, "ubx", z_init)
        for k in range(N + 1):
            s.set(k, "p", np.concatenate([self._sel[k], rest]))
            s.set(k, "x", x0[z_idx[k]])
            if k < N:
                s.set(k, "u", x0[u_idx[k]])
        status = s.solve()
        x = x0.copy()
        for k in range(N + 1):
            x[z_idx[k]] = s.get(k, "x")
            if k < N:
                x[u_idx[k]] = s.get(k, "u")
        # the NLP's slacks are those of poses 1..N in order
        x[s_idx] = [float(np.max(s.get(k, "sl"), initial=0.0)) for k in range(1, N + 1)]
        iters = int(np.ravel(s.get_stats("sqp_iter"))[0])
        text = {0: "success", 1: "nan detected", 2: "max iterations", 3: "minstep",
                4: "qp failure"}.get(status, f"status {status}")  # fmt: skip
        return x, status == 0, iters, text


def _build_locked(at, ocp, root, json_file):
    """Generate and build the solver unless a complete build is cached; one process at a time."""
    import fcntl

    from chainscout.core.atomic import atomic_write_text
    from chainscout.planning.local.acados_support import quiet_stdout

    # a lock file, not an output: opened as a descriptor only for flock
    lock = os.open(root / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = root / ".built"
        cwd = os.getcwd()
        os.chdir(root)
        try:
            with quiet_stdout():
                fresh = not done.exists()
                solver = at.AcadosOcpSolver(
                    ocp, json_file=json_file, build=fresh, generate=fresh, verbose=False
                )
            if fresh:
                atomic_write_text(done, "")
        finally:
            os.chdir(cwd)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        os.close(lock)
    return solver


__all__ = ["AcadosNLP"]
