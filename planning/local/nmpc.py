"""Nonlinear MPC in CasADi on the improved DWA's cost.

The optimal control problem over ``N`` steps of ``dt``:

* state per stage ``z_k = [x, y, theta, u_(k-1)]`` (pose plus the control in force, so the
  acceleration bounds and the smoothness term stay inside one stage), control per stage
  ``w_k = [u_k, s_k]`` with the clearance slack ``s_k >= 0`` of pose ``k`` (none at stage 0,
  whose pose is fixed; stage ``N-1`` also carries ``s_N``);
* dynamics ``z_(k+1) = [casadi_step(pose_k, u_k), u_k]`` (:func:`core.kinematics.casadi_step`);
* velocity bounds as variable bounds, acceleration bounds ``|u_k - u_(k-1)| <= a dt`` (the
  dynamic window as constraints);
* soft clearance ``gap_j(pose_k) + s_k >= margin`` (k = 1..N) to the ``k_points`` nearest
  LiDAR points and ``k_discs`` nearest moving discs (constant-velocity prediction), on the
  stage's own state (pose ``N`` through the dynamics of stage ``N-1``), slack penalised
  linearly and quadratically, so the problem is never infeasible;
* cost: the improved DWA's critics in their smooth, stage-wise form
  (:meth:`planning.local.critics.CostWeights.critics` with ``smooth=True``) plus the slack
  penalty.

The NLP is built once; state, goal, obstacles and path are parameters. Constraints are emitted
stage by stage (dynamics, initial condition at stage 0, path constraints) as fatrop's structure
detection needs. Each solve warm-starts from the previous solution shifted by one step. A failed
or unsafe solve falls back to the injected fallback controller for that step (the improved DWA
that :func:`planning.local.factory.make_controller` builds; status ``"fallback-dwa"``), and if
that finds nothing admissible, or there is none, to a braking stop (``"safe-stop"``); nothing is
raised.

Speed
-----
The NLP's functions run as compiled C by default (``NMPCParams.compiled``,
:mod:`planning.local.codegen`: generated once per problem, built with the system C compiler,
cached on disk; the interpreted functions when there is no compiler), which halves the solve
time and gives the same iterates. ``solver="acados"`` solves the same problem in acados
(:mod:`planning.local.nmpc_acados`), when acados is installed beside the environment
(:mod:`planning.local.acados_support`).

Moving discs and passive safety
-------------------------------
The discs in the clearance constraints, the cost and the checks are predicted at constant
velocity to each stage's time and grown to ``radius + disc_sigma0 + disc_growth * t`` (the
improved DWA's disc model, :class:`planning.local.critics.CostWeights`); the cost includes the
time-aware :class:`planning.local.critics.DynamicClearanceCritic`. Passive safety is not a
constraint of the NLP: a terminal rest constraint would shorten every plan to a stop within the
horizon and change the optimum far from any disc. Instead, with ``passive_safety`` (the
default), the first control of a solution must pass the improved DWA's braking test
(:func:`planning.local.passive.braking_check`: one period at that control, then braking to rest
at the acceleration limits stays clear of the points and the grown discs until at rest), on top
of the whole predicted trajectory being clear. A solution that fails is rejected
(``info["reject"] = "not passively safe"``) and the fallback answers: the improved DWA, which
samples only passively safe motions and otherwise follows the braking profile whose first contact
comes latest (``"safe-stop"``). Every command the NMPC sends is therefore passively safe when one
exists in its window.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from chainscout.core.kinematics import KinematicLimits, casadi_step, rollout
from chainscout.core.types import State
from chainscout.planning.local.base import (
    STATUS_FALLBACK_DWA,
    STATUS_OK,
    STATUS_SAFE_STOP,
    GuardedController,
    Obstacles,
    Reference,
    brake,
    check_nonneg,
    check_positive,
    check_state,
    control_bounds,
    control_steps,
    controls_of,
    path_window,
)
from chainscout.planning.local.codegen import COMPILED_MODES, DEFAULT_FLAGS, compiled_nlpsol
from chainscout.planning.local.critics import (
    OBSTACLE_COLUMNS,
    CostWeights,
    CriticContext,
    PathDistanceCritic,
    SymContext,
    clearance,
    obstacle_matrix,
    sym_gaps,
    total_cost,
)
from chainscout.planning.local.passive import braking_check
from chainscout.planning.local.stuck import StuckMonitor, StuckParams

SOLVERS = ("fatrop", "ipopt", "acados")
NLPSOL_SOLVERS = ("fatrop", "ipopt")


def nlpsol_options(
    solver: str,
    max_iter: int,
    tol: float,
    mu_init: float | None = None,
    acceptable_tol: float | None = None,
    equality=None,
    bound_push: float | None = None,
) -> dict:
    """Options of a silent CasADi ``nlpsol`` (or ``Opti.solver``) for fatrop or ipopt.

    Parameters
    ----------
    solver : str
        ``"fatrop"`` (structure detection on) or ``"ipopt"``.
    max_iter : int
        Iteration cap.
    tol : float
        Convergence tolerance.
    mu_init : float, optional
        Initial barrier parameter.
    acceptable_tol : float, optional
        ipopt's acceptable tolerance (ignored by fatrop).
    equality : list of bool, optional
        Which constraint rows are equalities, for fatrop's structure detection of an ``nlpsol``
        problem (``Opti`` finds them itself).
    bound_push : float, optional
        How far the initial point is moved inside its bounds, absolute and relative to the bound
        interval (``bound_push`` and ``bound_frac`` of both solvers).
    """
    inner = {"print_level": 0, "max_iter": int(max_iter), "tol": float(tol)}
    if mu_init is not None:
        inner["mu_init"] = float(mu_init)
    if bound_push is not None:
        inner["bound_push"] = inner["bound_frac"] = float(bound_push)
    opts = {"expand": True, "print_time": False}
    if solver == "fatrop":
        opts["structure_detection"] = "auto"
        if equality is not None:
            opts["equality"] = list(equality)
    elif solver == "ipopt":
        inner["sb"] = "yes"
        if acceptable_tol is not None:
            inner["acceptable_tol"] = float(acceptable_tol)
    else:
        raise ValueError(f"solver must be one of {NLPSOL_SOLVERS}, got {solver!r}")
    opts[solver] = inner
    return opts


@dataclass(frozen=True)
class NMPCParams(CostWeights):
    """NMPC settings. The cost weights and clearance shape (``alpha``, ``beta``, ``gamma``,
    ``delta``, ``path_weight``, ``mu``, ``lam``, ``one_sided``) are the fields of
    :class:`planning.local.critics.CostWeights`, shared with the improved DWA.

    Attributes
    ----------
    limits : KinematicLimits
        Speeds and accelerations of the base.
    dt : float
        Step, s.
    horizon : int
        Number of steps ``N``.
    solver : str
        ``"fatrop"`` (default), ``"ipopt"`` or ``"acados"`` (the same problem in acados' stage
        form, :mod:`planning.local.nmpc_acados`; needs acados,
        :mod:`planning.local.acados_support`, and raises
        :class:`planning.local.acados_support.AcadosUnavailable` without it).
    max_iter : int
        Iteration cap per solve.
    tol : float
        Solver tolerance.
    mu_init : float
        Initial barrier parameter (small: the warm start is already close), fatrop and ipopt.
    bound_push : float
        Distance the initial guess is pushed inside its bounds (``bound_push`` = ``bound_frac``),
        fatrop and ipopt. Small for the same reason: the solvers' default (0.01) moves a warm
        start whose slacks and speeds sit on their bounds away from the solution, which costs
        about one iteration per solve.
    k_points, k_discs : int
        Nearest LiDAR points / moving discs given to the clearance constraints.
    path_points : int
        Path polyline points passed to the path term (resampled from the reference), >= 2.
    margin : float
        Gap the soft clearance constraints ask for, m.
    slack_weight, slack_weight_sq : float
        Linear (1/m) and quadratic (1/m^2) slack penalties.
    robot_radius : float
        Robot disc radius, m.
    goal_tolerance : float
        Distance at which the goal counts as reached, m.
    lookahead : float
        Look-ahead along a reference path, m.
    seed_with_dwa : bool
        Each step, also score the fallback's (the improved DWA's) best sample as an initial
        guess and start from whichever of it and the shifted previous solution is cheaper (costs
        one DWA pass).
    passive_safety : bool
        Accept a solution only if braking to rest after its first control stays clear of the
        points and the predicted, grown discs until at rest; otherwise the fallback answers
        (see the module docstring). Also given to the fallback DWA.
    stuck : StuckParams or None
        Progress watchdog and recovery.
    fallback_predict_time : float or None
        Rollout of the fallback improved DWA (which also seeds the solver, see
        ``seed_with_dwa``), s; None: the horizon, ``horizon * dt``. The sampler runs every step,
        so its rollout and sampling set most of a step's cost.
    fallback_n_v, fallback_n_vy, fallback_n_omega : int or None
        The fallback DWA's speed / sideways / yaw-rate samples; None: the improved DWA's
        defaults.
    compiled : {"auto", "on", "off"}
        Run the NLP's functions as compiled C (:mod:`planning.local.codegen`): ``"auto"``
        (default) compiles with the system C compiler into the on-disk cache and falls back to
        the interpreted functions when there is no compiler or the build fails (the reason is
        in :attr:`NMPCController.compile_reports` and each step's ``info["compiled"]``);
        ``"on"`` raises :class:`planning.local.codegen.CompileError` instead; ``"off"``
        interprets. ``$CHAINSCOUT_COMPILE`` (``off``/``on``/``auto``) says what ``"auto"``
        means. Compiled and interpreted solves give the same solutions (the same solver on the
        same functions); the first build of a problem takes seconds, later ones load from the
        cache.
    compile_flags : tuple of str
        C compiler flags of the compiled functions (part of the cache key).
    cache_dir : str or None
        Cache root of the compiled libraries (default
        :func:`planning.local.codegen.cache_dir`: ``$CHAINSCOUT_CACHE_DIR``,
        ``$XDG_CACHE_HOME/chainscout`` or ``~/.cache/chainscout``).
    """

    limits: KinematicLimits = field(default_factory=KinematicLimits)
    dt: float = 0.1
    horizon: int = 20
    solver: str = "fatrop"
    max_iter: int = 50
    tol: float = 1e-4
    mu_init: float = 1e-4
    bound_push: float = 1e-6
    k_points: int = 8
    k_discs: int = 3
    path_points: int = 8
    margin: float = 0.02
    slack_weight: float = 100.0
    slack_weight_sq: float = 1000.0
    robot_radius: float = 0.3
    goal_tolerance: float = 0.15
    lookahead: float = 1.5
    seed_with_dwa: bool = True
    passive_safety: bool = True
    stuck: StuckParams | None = field(default_factory=StuckParams)
    fallback_predict_time: float | None = None
    fallback_n_v: int | None = None
    fallback_n_vy: int | None = None
    fallback_n_omega: int | None = None
    compiled: str = "auto"
    compile_flags: tuple = DEFAULT_FLAGS
    cache_dir: str | None = None

    def __post_init__(self):
        if not isinstance(self.limits, KinematicLimits):
            raise ValueError("NMPCParams.limits must be a KinematicLimits")
        if self.solver not in SOLVERS:
            raise ValueError(f"NMPCParams.solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.stuck is not None and not isinstance(self.stuck, StuckParams):
            raise ValueError(f"NMPCParams.stuck must be a StuckParams or None, got {self.stuck!r}")
        if self.compiled not in COMPILED_MODES:
            raise ValueError(
                f"NMPCParams.compiled must be one of {COMPILED_MODES}, got {self.compiled!r}"
            )
        flags = self.compile_flags
        flags = flags.split() if isinstance(flags, str) else flags  # "-O2 -march=native"
        object.__setattr__(self, "compile_flags", tuple(str(f) for f in flags))
        super().__post_init__()
        check_positive(self, "dt", "tol", "mu_init", "bound_push", "goal_tolerance")
        check_nonneg(self, "margin")
        check_nonneg(self, "slack_weight", "slack_weight_sq", "robot_radius", "lookahead")
        for n, lo in (("horizon", 1), ("max_iter", 1), ("k_points", 0), ("k_discs", 0)):
            v = getattr(self, n)
            if int(v) != v or v < lo:
                raise ValueError(f"NMPCParams.{n} must be an int >= {lo}, got {v!r}")
        if int(self.path_points) != self.path_points or self.path_points < 2:
            raise ValueError(f"NMPCParams.path_points must be an int >= 2: {self.path_points!r}")
        if self.k_points + self.k_discs < 1:
            raise ValueError("NMPCParams: k_points + k_discs must be >= 1")
        t = self.fallback_predict_time
        if t is not None and not (np.isfinite(t) and t >= self.dt):
            raise ValueError(f"NMPCParams.fallback_predict_time must be None or >= dt: {t!r}")
        for n in ("fallback_n_v", "fallback_n_vy", "fallback_n_omega"):
            v = getattr(self, n)
            if v is not None and (int(v) != v or v < 1):
                raise ValueError(f"NMPCParams.{n} must be None or an int >= 1, got {v!r}")


class NMPCController(GuardedController):
    """CasADi NMPC local controller (see the module docstring).

    Parameters
    ----------
    params : NMPCParams, optional
        Settings.
    critics : list of Critic, optional
        Replace the cost (default: ``params.critics(smooth=True)``, the improved DWA's critics
        in smooth form). Each critic's CasADi form must be stage-separable (see
        :mod:`planning.local.critics`); a :class:`PathDistanceCritic` is dropped when the
        reference has no path.
    fallback : LocalController, optional
        Answers a step the solver fails (and seeds the solver, see ``seed_with_dwa``) through
        its ``evaluate(state, reference, obstacles, t0=None)``, a sampling step without goal
        and stuck handling; :func:`planning.local.factory.make_controller` gives the improved
        DWA with the same weights. None: a failed step brakes (``"safe-stop"``) and a cold
        start holds the current command.
    problem_of : NMPCController, optional
        Share this controller's built problem (its solvers, compiled or not, and their layout)
        instead of building another: a team of robots with the same parameters and critics
        builds each variant once. Raises ``ValueError`` when the parameters or the critics
        differ. Each controller keeps its own warm start, fallback and stuck monitor.
    """

    name = "mpc"

    inject_failure = False
    """Fault injection: while True every solve reports failure (the fallback answers)."""

    def __init__(
        self,
        params: NMPCParams | None = None,
        critics=None,
        fallback=None,
        problem_of: NMPCController | None = None,
    ):
        import casadi as ca

        self.params = NMPCParams() if params is None else params
        if not isinstance(self.params, NMPCParams):
            raise ValueError("NMPCController needs NMPCParams")
        if self.params.solver == "acados":
            from chainscout.planning.local.acados_support import load_acados

            load_acados()  # AcadosUnavailable, with how to install it, when it is not there
        elif not ca.has_nlpsol(self.params.solver):
            raise ValueError(f"CasADi has no {self.params.solver!r} plugin here")
        self.limits = self.params.limits
        self.dt = float(self.params.dt)
        self.fallback = fallback
        self.stuck = (
            StuckMonitor(self.params.stuck, self.dt) if self.params.stuck is not None else None
        )
        self.critics = self.params.critics(smooth=True) if critics is None else list(critics)
        # cost terms are reported in the improved DWA's exact form (comparable across the
        # controllers); a custom cost reports its own terms
        self._report_critics = self.params.critics() if critics is None else self.critics
        if problem_of is not None:
            self._share(problem_of)
        else:
            self._solvers: dict[bool, object] = {}
            self.compile_reports: dict = {}
            """How each problem variant (key: with the path term) was built: a
            :class:`planning.local.codegen.CompileReport`."""
            self._build(with_path=False)  # the path variant on first use or by :meth:`prepare`
        self.reset()

    # the problem's layout: the same for both variants, set by _build, shared with problem_of
    _LAYOUT = (
        "_lbx", "_ubx", "_lbg", "_ubg", "_nz", "_N", "_m",
        "_z_idx", "_u_idx", "_s_idx", "_n_x", "_bounds",
    )  # fmt: skip

    def _share(self, other: NMPCController) -> None:
        if not isinstance(other, NMPCController):
            raise ValueError(f"problem_of must be an NMPCController, got {type(other).__name__}")
        same_critics = [(type(c), c.spec()) for c in self.critics] == [
            (type(c), c.spec()) for c in other.critics
        ]
        if other.params != self.params or not same_critics:
            raise ValueError(
                "problem_of: that controller solves another problem "
                "(its parameters or critics differ)"
            )
        # the dicts themselves are shared: a variant either controller builds serves both
        self._solvers = other._solvers
        self.compile_reports = other.compile_reports
        for name in self._LAYOUT:
            setattr(self, name, getattr(other, name))

    def prepare(self) -> None:
        """Build every problem variant now (the path variant is otherwise built on its first
        step, which then takes the build's time: about half a second)."""
        for with_path in (False, True):
            if with_path not in self._solvers:
                self._build(with_path=with_path)

    # -- problem -----------------------------------------------------------------------------------
    def _build(self, with_path: bool) -> None:
        """Build the NLP once per variant: with or without the path term (the path critic's
        expression is the costliest part of the Hessian, so a path-free problem omits it)."""
        import casadi as ca

        p = self.params
        lim = self.limits
        m = lim.n_controls
        nz, N = 3 + m, int(p.horizon)
        K = p.k_points + p.k_discs
        P = p.path_points

        z_init = ca.SX.sym("z_init", nz)
        goal = ca.SX.sym("goal", 2)
        obs = ca.SX.sym("obs", K, OBSTACLE_COLUMNS)
        path = ca.SX.sym("path", P, 2)
        params = ca.vertcat(z_init, goal, ca.vec(obs), ca.vec(path))

        # Slack of pose k (k >= 1) lives in stage k's controls, so that pose's clearance is a
        # constraint on the stage's own state z_k (a 2-D Hessian block, not one through the
        # dynamics' trigonometry); the last pose has no stage of its own and is reached through
        # the dynamics from stage N-1, which carries its slack as well. Stage 0 has no slack.
        n_s = [0] + [1] * (N - 1)
        n_s[N - 1] += 1
        Z = [ca.SX.sym(f"z{k}", nz) for k in range(N + 1)]
        W = [ca.SX.sym(f"w{k}", m + n_s[k]) for k in range(N)]
        xs, lbx, ubx = [], [], []
        u_lo, u_hi = (b.tolist() for b in control_bounds(lim))
        du = control_steps(lim, self.dt)
        z_idx, u_idx, s_idx = [], [], []
        off = 0
        for k in range(N):
            xs += [Z[k], W[k]]
            lbx += [-np.inf] * nz + u_lo + [0.0] * n_s[k]
            ubx += [np.inf] * nz + u_hi + [np.inf] * n_s[k]
            z_idx.append(np.arange(off, off + nz))
            u_idx.append(np.arange(off + nz, off + nz + m))
            s_idx.extend(range(off + nz + m, off + nz + m + n_s[k]))
            off += nz + m + n_s[k]
        xs.append(Z[N])
        lbx += [-np.inf] * nz
        ubx += [np.inf] * nz
        z_idx.append(np.arange(off, off + nz))

        g, lbg, ubg, eq = [], [], [], []

        def add(expr, lo, hi, is_eq):
            n = expr.shape[0]
            g.append(expr)
            lbg.extend(np.broadcast_to(lo, (n,)).tolist())
            ubg.extend(np.broadcast_to(hi, (n,)).tolist())
            eq.extend([is_eq] * n)

        def clear(xy, k, s):  # soft clearance of pose k (k = 1..N), discs grown to time k dt
            gaps = sym_gaps(
                xy[0], xy[1], obs, k * self.dt, p.robot_radius,
                p.k_points, p.disc_sigma0, p.disc_growth,
            )  # fmt: skip
            add(gaps + s, p.margin, np.inf, False)

        slacks = []
        for k in range(N):
            zk, uk = Z[k], W[k][:m]
            nxt = casadi_step(zk[:3], uk, self.dt, lim.model)
            add(Z[k + 1] - ca.vertcat(nxt, uk), 0.0, 0.0, True)
            if k == 0:
                add(Z[0] - z_init, 0.0, 0.0, True)
            add(uk - zk[3:], -du, du, False)
            if k >= 1:
                clear(zk, k, W[k][m])
                slacks.append(W[k][m])
            if k == N - 1:
                clear(nxt, N, W[k][-1])
                slacks.append(W[k][-1])

        poses = ca.horzcat(*[Z[k][:3] for k in range(1, N + 1)]).T
        controls = ca.horzcat(*[W[k][:m] for k in range(N)]).T
        prev = ca.horzcat(*[Z[k][3:] for k in range(N)]).T
        sym = SymContext(
            poses=poses,
            controls=controls,
            prev_controls=prev,
            goal=goal,
            obstacles=obs,
            dt=self.dt,
            limits=lim,
            robot_radius=p.robot_radius,
            path=path,
            n_points=p.k_points,
            disc_sigma0=p.disc_sigma0,
            disc_growth=p.disc_growth,
        )
        f = 0
        for c in self.critics:
            if isinstance(c, PathDistanceCritic) and not with_path:
                continue
            term = c.casadi(sym)
            f += term
        slack = ca.vertcat(*slacks)
        f += p.slack_weight * ca.sum1(slack) + p.slack_weight_sq * ca.sumsqr(slack)

        self._lbx, self._ubx = np.array(lbx), np.array(ubx)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        self._nz, self._N, self._m = nz, N, m
        # positions in the decision vector: states (N+1, nz), controls (N, m), slacks (N,)
        self._z_idx, self._u_idx = np.array(z_idx), np.array(u_idx)
        self._s_idx = np.array(s_idx)
        self._n_x = len(lbx)
        # the bounds never change: convert them to DM once (a numpy -> DM conversion costs about
        # as much as two fatrop iterations' linear algebra on this problem size)
        self._bounds = {
            "lbx": ca.DM(self._lbx),
            "ubx": ca.DM(self._ubx),
            "lbg": ca.DM(self._lbg),
            "ubg": ca.DM(self._ubg),
        }
        if p.solver == "acados":
            from chainscout.planning.local.codegen import CompileReport
            from chainscout.planning.local.nmpc_acados import AcadosNLP

            self._solvers[with_path] = AcadosNLP(self, with_path)
            self.compile_reports[with_path] = CompileReport(True, "acados")
            return
        nlp = {"x": ca.vertcat(*xs), "f": f, "g": ca.vertcat(*g), "p": params}
        opts = nlpsol_options(
            p.solver,
            p.max_iter,
            p.tol,
            mu_init=p.mu_init,
            acceptable_tol=10 * p.tol,
            equality=eq,
            bound_push=p.bound_push,
        )
        name = "nmpc_path" if with_path else "nmpc"
        solver, report = compiled_nlpsol(
            name, p.solver, nlp, opts, p.compiled, p.compile_flags, p.cache_dir
        )
        self._solvers[with_path] = solver
        self.compile_reports[with_path] = report

    # -- protocol ----------------------------------------------------------------------------------
    def reset(self) -> None:
        self._warm: np.ndarray | None = None
        if self.fallback is not None:
            self.fallback.reset()
        if self.stuck is not None:
            self.stuck.reset()

    def _interrupted(self) -> None:
        self._warm = None  # goal settling or a recovery moved the robot off the last plan

    def _plan_step(self, state, reference, obstacles, t0):
        return self.solve(state, reference, obstacles, t0=t0)

    def solve(self, state: State, reference: Reference, obstacles: Obstacles, t0=None):
        """One NMPC step without goal and stuck handling."""
        t0 = time.perf_counter() if t0 is None else t0
        p = self.params
        pose = check_state(state)
        u_now = controls_of(state, self.limits.model)
        N = self._N
        carrot = reference.carrot(pose, p.lookahead)

        # the path stretch the critics judge: the same for the seed's score and the report
        window = self._path_window(reference, pose)
        x0 = self._initial_guess(pose, u_now, state, reference, obstacles, carrot, window)
        rows = self._obstacle_rows(pose, x0, obstacles)
        has_path = reference.path is not None
        reach = max(p.lookahead, self.limits.v_max * N * self.dt)
        path = reference.local_path(pose, reach, p.path_points, behind=0.0)
        pv = np.concatenate(
            [
                pose,
                u_now,
                carrot,
                rows.ravel(order="F"),
                path.ravel(order="F"),
            ]
        )
        if has_path not in self._solvers:
            self._build(with_path=has_path)
        solver = self._solvers[has_path]
        t_s = time.perf_counter()
        try:
            if p.solver == "acados":
                x, success, iters, ret = solver.solve(x0, pv, self._z_idx, self._u_idx, self._s_idx)
            else:
                sol = solver(x0=x0, p=pv, **self._bounds)
                stats = solver.stats()
                x = np.array(sol["x"].nonzeros())
                success = bool(stats.get("success", False))
                iters = int(stats.get("iter_count", 0))
                ret = str(stats.get("return_status", ""))
            success = success and bool(np.all(np.isfinite(x)))
        except RuntimeError as e:  # CasADi raises on evaluation errors (NaN in callbacks)
            x, success, iters, ret = None, False, 0, f"exception: {e}"
        solve_s = time.perf_counter() - t_s
        if self.inject_failure:
            success, ret = False, "injected failure"

        info = {
            "solver": p.solver,
            "compiled": self.compile_reports[has_path].compiled,
            "return_status": ret,
            "solve_s": solve_s,
            "carrot": carrot,
            "seed": self._seed,
        }
        if not info["compiled"]:
            info["compile_reason"] = self.compile_reports[has_path].reason
        if success:
            U = x[self._u_idx]
            U = np.clip(U, self._lbx[self._u_idx[0]], self._ubx[self._u_idx[0]])
            # the first control must respect the window from the *measured* state
            du = control_steps(self.limits, self.dt)
            U[0] = np.clip(U[0], u_now - du, u_now + du)
            poses = rollout(pose, U[None], self.dt, self.limits.model)
            gaps = clearance(
                poses, obstacles, self.dt, p.robot_radius, "auto", p.disc_sigma0, p.disc_growth
            )
            slack = x[self._s_idx]
            info["max_slack"] = float(np.max(slack))
            info["min_gap"] = float(np.min(gaps))
            passive = True
            if p.passive_safety and np.all(gaps > 0.0):
                chk = braking_check(
                    pose, U[:1], self.limits, self.dt, obstacles, p.robot_radius,
                    p.disc_sigma0, p.disc_growth,
                )  # fmt: skip
                passive = bool(chk.ok[0])
            if np.all(gaps > 0.0) and passive:
                self._warm = x
                ctx = CriticContext(
                    poses=poses,
                    controls=U[None],
                    u_current=u_now,
                    start=pose,
                    goal=carrot,
                    obstacles=obstacles,
                    dt=self.dt,
                    limits=self.limits,
                    robot_radius=p.robot_radius,
                    path=window,
                    disc_sigma0=p.disc_sigma0,
                    disc_growth=p.disc_growth,
                )
                _, terms = total_cost(self._report_critics, ctx)
                cost_terms = {k: float(v[0]) for k, v in terms.items()}
                return self._result(U[0], STATUS_OK, cost_terms, t0, iters, poses[0], info)
            info["reject"] = "predicted collision" if passive else "not passively safe"
        # failure: the fallback for this step, else a braking stop. An unconverged but finite
        # iterate still seeds the next solve (it is closer than a cold start).
        self._warm = x if x is not None and np.all(np.isfinite(x)) else None
        fb = self._dwa_step  # the sampler already ran on this state for the initial guess
        if fb is None and self.fallback is None:
            u = brake(u_now, self.limits, self.dt)
            traj = rollout(pose, u[None, None, :], self.dt, self.limits.model)[0]
            return self._result(u, STATUS_SAFE_STOP, {}, t0, iters, traj, info)
        if fb is None:
            fb = self.fallback.evaluate(state, reference, obstacles, t0=t0)
        info.update({"fallback": fb.info, "fallback_status": fb.status})
        status = STATUS_FALLBACK_DWA if fb.status == STATUS_OK else STATUS_SAFE_STOP
        u = controls_of(
            State(state.pose, fb.command.v, fb.command.omega, fb.command.vy), self.limits.model
        )
        return self._result(u, status, fb.cost_terms, t0, iters, fb.trajectory, info)

    # -- helpers -----------------------------------------------------------------------------------
    def _initial_guess(
        self, pose, u_now, state, reference, obstacles, carrot, window
    ) -> np.ndarray:
        """Shifted previous solution, or the improved DWA's best constant command, whichever
        the NMPC's own (smooth) critics score lower: the sampled seed lets the optimiser leave
        a local minimum (e.g. stalled in front of an obstacle) that the warm start would keep."""
        N = self._N
        candidates, names = [], []
        self._dwa_step = None
        if self._warm is not None:
            U_prev = self._warm[self._u_idx]
            candidates.append(np.concatenate([U_prev[1:], U_prev[-1:]]))
            names.append("warm")
        if self.fallback is None:
            if self._warm is None:  # cold start without a sampler: hold the current command
                candidates.append(np.repeat(u_now[None], N, axis=0))
                names.append("hold")
        elif self._warm is None or self.params.seed_with_dwa:
            fb = self._dwa_step = self.fallback.evaluate(state, reference, obstacles)
            u0 = controls_of(
                State(state.pose, fb.command.v, fb.command.omega, fb.command.vy), self.limits.model
            )
            candidates.append(np.repeat(u0[None], N, axis=0))
            names.append("dwa")
        if len(candidates) == 1:
            U = candidates[0]
            self._seed = names[0]
        else:
            costs = self._seed_costs(pose, u_now, candidates, obstacles, carrot, window)
            k = int(np.argmin(costs))
            U = candidates[k]
            self._seed = names[k]
        # states consistent with the guessed controls (a feasible dynamics start)
        poses = rollout(pose, U[None], self.dt, self.limits.model)[0]
        out = np.zeros(self._n_x)  # slacks start at 0
        out[self._z_idx] = np.hstack([np.vstack([pose, poses]), np.vstack([u_now, U])])
        out[self._u_idx] = U
        return out

    def _seed_costs(self, pose, u_now, candidates, obstacles, carrot, window) -> np.ndarray:
        U = np.stack(candidates)
        poses = rollout(pose, U, self.dt, self.limits.model)
        ctx = CriticContext(
            poses=poses,
            controls=U,
            u_current=u_now,
            start=pose,
            goal=carrot,
            obstacles=obstacles,
            dt=self.dt,
            limits=self.limits,
            robot_radius=self.params.robot_radius,
            path=window,
            disc_sigma0=self.params.disc_sigma0,
            disc_growth=self.params.disc_growth,
        )
        total, _ = total_cost(self.critics, ctx)
        viol = np.maximum(self.params.margin - ctx.gaps, 0.0)
        p = self.params
        return total + p.slack_weight * viol.sum(1) + p.slack_weight_sq * (viol**2).sum(1)

    def _path_window(self, reference, pose) -> np.ndarray | None:
        """The reference path the horizon can reach, as the improved DWA of the same horizon
        sees it (the critics judge the same stretch in both controllers)."""
        p = self.params
        return path_window(reference, pose, self.limits.v_max * (p.horizon * p.dt), p.lookahead)

    def _obstacle_rows(self, pose, x0, obstacles: Obstacles) -> np.ndarray:
        """Nearest points to the guessed trajectory and nearest discs, packed for the NLP."""
        p = self.params
        traj = x0[self._z_idx[:, :2]]
        times = np.arange(self._N + 1) * self.dt
        sel = obstacles.nearest_along(
            traj, times, p.k_points, p.k_discs, p.disc_sigma0, p.disc_growth
        )
        return obstacle_matrix(sel, p.k_points, p.k_discs, pose)


__all__ = ["SOLVERS", "NMPCController", "NMPCParams", "nlpsol_options"]
