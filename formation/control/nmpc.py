"""NMPC follower: CasADi optimal control on the follower error dynamics.

Prediction model: the tracking error dynamics of :mod:`formation.dynamics`
(:func:`~formation.dynamics.casadi_tracking_error_rates`) with the reference velocity held at its
current value over the horizon, Euler-discretised at the prediction step (``prediction_dt``). The stage state is
``x_k = [e_k, u_{k-1}]`` (the previous command is carried as state so the acceleration limits stay
inside one stage, which the structure-exploiting solver fatrop needs); the stage control is
``[u_k, s_k]`` with a clearance slack ``s_k >= 0``.

    minimise  sum_k  e_k^T Q e_k + (u_k - u_ref)^T R (u_k - u_ref) + w_1 s_k + w_2 s_k^2
              + e_N^T P e_N                    (P: the LQR cost-to-go at the reference motion)
    s.t.      x_{k+1} = [e_k + dt f(e_k, u_k), u_k],  u_min <= u_k <= u_max,
              |u_k - u_{k-1}| <= (a_max, alpha_max) dt,
              gap(p_F,k, obstacle_j) + s_k >= clearance    for the nearest points and discs.

The follower position ``p_F,k = p_ref,k - R(theta_ref,k - e_theta,k) [e_x, e_y]`` is recovered from
the predicted reference poses (leader rolled out at its current command), so obstacles and other
robots (discs from :class:`planning.local.Obstacles`, moved at constant velocity) enter as soft
constraints. Warm start: the previous solution shifted by one stage. fatrop by default, ipopt as
the alternative. Any solver failure or unusable output falls back for this tick, never with an
exception into the loop: without obstacles to the Lyapunov law (status ``"fallback-lyapunov"``),
with obstacles to the improved DWA with the formation critic (``"fallback-dwa"``), which brakes
when it finds no admissible motion (``"safe-stop"``).
"""

from __future__ import annotations

import time
from dataclasses import astuple, dataclass
from functools import lru_cache

import numpy as np

from chainscout.core.kinematics import MECANUM, UNICYCLE, KinematicLimits
from chainscout.core.types import Command, State
from chainscout.formation.control.base import (
    FollowerBase,
    FollowerResult,
    as_obstacles,
    check_nonneg,
    positive,
)
from chainscout.formation.control.lqr import LQRParams, gain_table
from chainscout.formation.control.lyapunov import LyapunovFollower, LyapunovParams
from chainscout.formation.critics import DWAFollower, predict_virtual
from chainscout.formation.dynamics import casadi_tracking_error_rates
from chainscout.formation.virtual import FormationOffset, virtual_pose
from chainscout.planning.local.base import (
    STATUS_FALLBACK_DWA,
    STATUS_FALLBACK_LYAPUNOV,
    STATUS_OK,
    STATUS_REVERSE_INFEASIBLE,
    STATUS_SAFE_STOP,
    control_bounds,
    control_steps,
    controls_of,
)
from chainscout.planning.local.critics import FAR, OBSTACLE_COLUMNS, obstacle_matrix, sym_gaps
from chainscout.planning.local.nmpc import SOLVERS, nlpsol_options


@dataclass(frozen=True)
class FollowerNMPCParams:
    """Weights, horizon and solver of the NMPC follower.

    Attributes
    ----------
    horizon : int
        Prediction steps.
    prediction_dt : float
        Prediction step, s (0 = the control step). A step longer than the control period buys a
        longer look-ahead (detours around obstacles need about 2 s) at the same solve cost.
    q_x, q_y : float
        Position error weights, 1/m^2.
    q_theta : float
        Heading error weight, 1/rad^2.
    r_v, r_vy : float
        Weights on the deviation of the speeds from the reference speeds, s^2/m^2.
    r_omega : float
        Weight on the deviation of the yaw rate from the reference yaw rate, s^2/rad^2.
    clearance : float
        Desired gap between the robot disc and obstacle surfaces, m (soft).
    robot_radius : float
        Follower disc radius, m.
    slack_weight : float
        Linear penalty on the clearance slack, 1/m.
    slack_weight_sq : float
        Quadratic penalty on the clearance slack, 1/m^2.
    k_points : int
        Nearest static obstacle points passed to the solver.
    k_discs : int
        Nearest discs (other robots, moving obstacles) passed to the solver.
    restart_margin : float
        With an obstacle closer than ``robot_radius + clearance + restart_margin`` (m), a second
        solve starts from the feed-forward guess and the cheaper solution wins.
    solver : str
        ``"fatrop"`` or ``"ipopt"``.
    max_iter : int
        Solver iteration cap.
    tol : float
        Solver convergence tolerance (scaled KKT error).
    accel_limits : bool
        Enforce the acceleration limits (in the optimisation and on the fallback command).
    leader_filter_tau : float
        Low-pass time constant on the received leader command, s (0 = none).
    """

    horizon: int = 8
    prediction_dt: float = 0.25
    q_x: float = 2.0
    q_y: float = 2.0
    q_theta: float = 1.0
    r_v: float = 0.5
    r_vy: float = 0.5
    r_omega: float = 0.2
    clearance: float = 0.3
    robot_radius: float = 0.2
    slack_weight: float = 100.0
    slack_weight_sq: float = 1000.0
    k_points: int = 6
    k_discs: int = 3
    restart_margin: float = 1.0
    solver: str = "fatrop"
    max_iter: int = 150
    tol: float = 1e-5
    accel_limits: bool = True
    leader_filter_tau: float = 0.0

    def __post_init__(self):
        check_nonneg(self, "leader_filter_tau")
        positive(self, "q_x", "q_y", "q_theta", "r_v", "r_vy", "r_omega", "slack_weight")
        positive(self, "slack_weight_sq", "max_iter", "tol")
        if int(self.horizon) != self.horizon or self.horizon < 2:
            raise ValueError(
                f"FollowerNMPCParams.horizon must be an integer >= 2, got {self.horizon!r}"
            )
        if self.solver not in SOLVERS:
            raise ValueError(
                f"FollowerNMPCParams.solver must be one of {SOLVERS}, got {self.solver!r}"
            )
        check_nonneg(self, "clearance", "robot_radius", "restart_margin", "prediction_dt")
        for n in ("k_points", "k_discs", "max_iter"):
            v, lo = getattr(self, n), 1 if n == "max_iter" else 0
            if int(v) != v or v < lo:
                raise ValueError(f"FollowerNMPCParams.{n} must be an integer >= {lo}, got {v!r}")
        if self.k_points + self.k_discs < 1:
            raise ValueError("FollowerNMPCParams.k_points + k_discs must be >= 1")


@lru_cache(maxsize=16)
def build_solver(limits: KinematicLimits, params: FollowerNMPCParams, dt: float):
    """Build the CasADi function ``(e0, u_prev, ref_vel, ref_poses, obstacles, P, X0, U0) ->
    (X, U)`` for one model, limit set, parameter set and step (cached)."""
    import casadi as ca

    model = limits.model
    n = int(params.horizon)
    m = limits.n_controls
    k_obs = params.k_points + params.k_discs
    opti = ca.Opti()
    e0 = opti.parameter(3)
    u_prev = opti.parameter(m)
    ref_vel = opti.parameter(3)  # v_r, vy_r, omega_r
    ref_poses = opti.parameter(3, n + 1)
    obs = opti.parameter(k_obs, OBSTACLE_COLUMNS)
    p_term = opti.parameter(3, 3)

    lo, hi = control_bounds(limits)
    du = control_steps(limits, dt)
    if model == UNICYCLE:
        r = np.array([params.r_v, params.r_omega])
        u_ref = ca.vertcat(ref_vel[0], ref_vel[2])
    else:
        r = np.array([params.r_v, params.r_vy, params.r_omega])
        u_ref = ref_vel
    q = np.array([params.q_x, params.q_y, params.q_theta])

    xs, us = [], []
    for _ in range(n):
        xs.append(opti.variable(3 + m))
        us.append(opti.variable(m + 1))
    xs.append(opti.variable(3 + m))
    opti.subject_to(xs[0] == ca.vertcat(e0, u_prev))
    cost = 0
    for k in range(n):
        e, up = xs[k][:3], xs[k][3:]
        u, s = us[k][:m], us[k][m]
        f = casadi_tracking_error_rates(e, u, ref_vel[0], ref_vel[1], ref_vel[2], model)
        opti.subject_to(xs[k + 1] == ca.vertcat(e + dt * f, u))
        opti.subject_to(opti.bounded(lo, u, hi))
        if params.accel_limits:
            opti.subject_to(opti.bounded(-du, u - up, du))
        opti.subject_to(s >= 0)
        if k > 0:
            th = ref_poses[2, k] - e[2]
            c, sn = ca.cos(th), ca.sin(th)
            px = ref_poses[0, k] - (c * e[0] - sn * e[1])
            py = ref_poses[1, k] - (sn * e[0] + c * e[1])
            gap = sym_gaps(px, py, obs, k * dt, params.robot_radius)
            opti.subject_to(gap + s >= params.clearance)
        du_ref = u - u_ref
        cost += ca.sum1(q * e**2) + ca.sum1(r * du_ref**2)
        cost += params.slack_weight * s + params.slack_weight_sq * s**2
    e_n = xs[n][:3]
    cost += ca.bilin(p_term, e_n, e_n)
    opti.minimize(cost)
    opti.solver(params.solver, nlpsol_options(params.solver, params.max_iter, params.tol))
    x_all, u_all = ca.horzcat(*xs), ca.horzcat(*us)
    return opti.to_function(
        "formation_nmpc",
        [e0, u_prev, ref_vel, ref_poses, obs, p_term, x_all, u_all],
        [x_all, u_all, opti.f],
    )


class NMPCFollower(FollowerBase):
    """Nonlinear MPC follower with soft clearance constraints (module docstring)."""

    name = "mpc"

    inject_failure = False
    """Fault injection: while True every solve reports failure (the fallback answers)."""

    def __init__(self, limits: KinematicLimits, params: FollowerNMPCParams | None = None):
        self.params = params or FollowerNMPCParams()
        super().__init__(limits, self.params.accel_limits, self.params.leader_filter_tau)
        self._fallback = LyapunovFollower(
            limits, LyapunovParams(accel_limits=self.params.accel_limits)
        )
        self._lqr_key = astuple(
            LQRParams(
                q_x=self.params.q_x,
                q_y=self.params.q_y,
                q_theta=self.params.q_theta,
                r_v=self.params.r_v,
                r_vy=self.params.r_vy,
                r_omega=self.params.r_omega,
            )
        )

    def reset(self) -> None:
        super().reset()
        self._warm = None
        if hasattr(self, "_fallback"):
            self._fallback.reset()
        if getattr(self, "_dwa", None) is not None:
            self._dwa.reset()

    def _dwa_fallback(self):
        """The obstacle-aware fallback (:class:`formation.critics.DWAFollower`), built on first
        use with this follower's limits, radius and clearance."""
        if getattr(self, "_dwa", None) is None:
            from chainscout.planning.local.dwa import ImprovedDWAParams

            p = self.params
            dwa = ImprovedDWAParams(
                limits=self.limits, robot_radius=p.robot_radius, mu=p.clearance, stuck=None
            )
            self._dwa = DWAFollower(dwa)
        return self._dwa

    def solver(self, dt: float):
        """The compiled CasADi solver function for prediction step ``dt`` (s)."""
        return build_solver(self.limits, self.params, float(dt))

    def command(
        self,
        follower: State,
        leader: State,
        leader_cmd: Command,
        offset: FormationOffset,
        dt: float,
        obstacles=None,
    ) -> FollowerResult:
        dt = self.check_inputs(follower, leader, leader_cmd, offset, dt)
        leader_cmd = self.filter_leader(leader_cmd, dt)
        obs = as_obstacles(obstacles)
        memory = (self._prev_leader_cmd, self._direction)
        acc = self.leader_acc(leader_cmd, dt)
        p = self.params
        direction = 1 if self.model == MECANUM else self.direction(leader_cmd, offset, 0.02)
        ref = self.reference(leader, leader_cmd, offset, acc, direction)
        e = self.errors_to(ref, follower)
        m = self.limits.n_controls
        u_prev = controls_of(follower, self.model)
        ref_vel = np.array([ref.v, ref.vy, ref.omega])
        h = self.params.prediction_dt or dt
        ref_poses = self._ref_poses(leader, leader_cmd, offset, ref, h)
        obs_rows = self._obs_matrix(obs, follower, ref_poses, h)
        tab = gain_table(self.model, self.limits.v_max, self.limits.omega_max, self._lqr_key, h)
        p_term = tab.cost_matrix(ref.v, ref.omega)
        args = (e, u_prev, ref_vel, ref_poses, obs_rows, p_term)
        guesses = [self._initial_guess(e, u_prev, ref_vel, m, warm=True)]
        gap_now = np.hypot(*(obs_rows[:, :2] - follower.pose.xy).T) - obs_rows[:, 4]
        if (
            self._warm is not None
            and np.min(gap_now) < p.robot_radius + p.clearance + p.restart_margin
        ):
            # near obstacles the shifted solution can sit in a local minimum (stopped in front of
            # an obstacle); a second start from the plain feed-forward often passes it
            guesses.append(self._initial_guess(e, u_prev, ref_vel, m, warm=False))
        t0 = time.perf_counter()
        status, info = STATUS_OK, {}
        ok, best = False, None
        try:
            fn = self.solver(h)
        except RuntimeError as exc:  # e.g. a solver plugin missing: fall back, report it
            fn, guesses = None, []
            info["solver_status"] = str(exc).splitlines()[0][:200]
        for x0, u0 in guesses:
            try:
                xs, us, cost = fn(*args, x0, u0)
                xs, us, cost = np.asarray(xs), np.asarray(us), float(cost)
                stats = fn.stats()
                good = bool(stats.get("success", False)) and bool(np.all(np.isfinite(us)))
                info["iterations"] = info.get("iterations", 0) + int(stats.get("iter_count", 0))
                info["solver_status"] = str(stats.get("return_status", ""))
            except RuntimeError as exc:  # CasADi raises RuntimeError for evaluation errors
                good = False
                info["solver_status"] = str(exc).splitlines()[0][:200]
            if good and (best is None or cost < best[2]):
                ok, best = True, (xs, us, cost)
        info["starts"] = len(guesses)
        if self.inject_failure:
            ok, info["solver_status"] = False, "injected failure"
        if ok:
            xs, us, info["cost"] = best
        solve_time = time.perf_counter() - t0
        if ok:
            u = us[:m, 0]
            cmd, sat = (
                self.limit(u[0], 0.0, u[1], follower, dt)
                if m == 2
                else self.limit(u[0], u[1], u[2], follower, dt)
            )
            self._warm = (xs, us)
            info["slack_max"] = float(np.max(us[m]))
            info["predicted_errors"] = xs[:3].T
            if direction < 0 and self.limits.v_min >= 0:
                status = STATUS_REVERSE_INFEASIBLE
        else:
            self._warm = None
            if obs.is_empty:
                # nothing to avoid: the provably convergent law, started from this controller's
                # memory so that a switch mid-run is smooth
                self._fallback._prev_leader_cmd, self._fallback._direction = memory
                fb = self._fallback.command(follower, leader, leader_cmd, offset, dt)
                cmd, sat = fb.command, fb.info.get("saturated", False)
                status = STATUS_FALLBACK_LYAPUNOV
            else:
                # obstacles around: the improved DWA with the formation critic, which keeps
                # clearance, and brakes ("safe-stop") when it finds no admissible motion
                fb = self._dwa_fallback().command(follower, leader, leader_cmd, offset, dt, obs)
                cmd, sat = fb.command, False
                status = STATUS_FALLBACK_DWA if fb.status == STATUS_OK else STATUS_SAFE_STOP
                info["fallback_status"] = fb.info["dwa_status"]
        info.update(self.base_info(ref, leader, follower, offset))
        info.update(
            V=float(e @ p_term @ e), saturated=sat, law=self.name, solve_time_s=solve_time,
            solver=p.solver,
        )  # fmt: skip
        return FollowerResult(cmd, status, e, info)

    # -- helpers ------------------------------------------------------------------------------
    def _ref_poses(self, leader, leader_cmd, offset, ref, dt) -> np.ndarray:
        """``(3, N+1)`` reference poses: the leader rolled out at its current command.

        With the command held, the course angle ``beta`` is constant over the horizon, so the
        reference heading turns with the leader's heading.
        """
        n = int(self.params.horizon)
        lp = leader.pose.as_array()
        ahead = predict_virtual(lp, leader_cmd, offset, dt, n)  # (n, 3), heading theta_L(t)
        out = np.empty((3, n + 1))
        out[:2, 0] = virtual_pose(lp, offset.d_lv, offset.phi_lv)[:2]
        out[:2, 1:] = ahead[:, :2].T
        # the reference heading turns with the leader (only its sine and cosine are used)
        out[2, 0] = ref.pose[2]
        out[2, 1:] = ref.pose[2] + (ahead[:, 2] - lp[2])
        return out

    def _obs_matrix(self, obs, follower, ref_poses=None, h: float = 0.0) -> np.ndarray:
        """Obstacle rows for the solver: the points and discs nearest to the follower and to the
        predicted reference positions ``ref_poses`` (``(3, N+1)``, steps of ``h`` s), so that an
        obstacle ahead is seen before it is the nearest one."""
        if obs.is_empty:  # padding rows only, far away (what obstacle_matrix would give)
            rows = np.zeros((self.params.k_points + self.params.k_discs, OBSTACLE_COLUMNS))
            rows[:, :2] = follower.pose.xy + FAR
            return rows

        p = self.params
        xy = follower.pose.xy
        if ref_poses is None:
            path, times = xy[None], np.zeros(1)
        else:
            path = np.vstack([xy, ref_poses[:2].T])
            times = np.concatenate([[0.0], np.arange(ref_poses.shape[1]) * h])
        near = obs.nearest_along(path, times, p.k_points, p.k_discs)
        return obstacle_matrix(near, p.k_points, p.k_discs, xy)

    def _initial_guess(self, e, u_prev, ref_vel, m, warm: bool = True):
        n = int(self.params.horizon)
        if warm and self._warm is not None:
            xs, us = self._warm
            x0 = np.hstack([xs[:, 1:], xs[:, -1:]])
            u0 = np.hstack([us[:, 1:], us[:, -1:]])
            x0[:3, 0] = e
            x0[3:, 0] = u_prev
            return x0, u0
        x0 = np.tile(np.concatenate([e, u_prev])[:, None], (1, n + 1))
        u_ref = np.array([ref_vel[0], ref_vel[2]]) if m == 2 else ref_vel
        u0 = np.vstack([np.tile(u_ref[:, None], (1, n)), np.zeros((1, n))])
        return x0, u0
