"""Dynamic-window controllers: the classic DWA (Fox, Burgard, Thrun 1997, as PythonRobotics
implements it) and the paper's improved DWA (Eqs. 8-19), for unicycle and mecanum bases.

Both sample constant commands inside the dynamic window (Eqs. 16-17; a 3-D window
``(vx, vy, omega)`` for mecanum), roll *all* samples forward at once with
:func:`core.kinematics.rollout`, score them with critics (:mod:`planning.local.critics`, lower is
better) and pick the cheapest admissible one (Eq. 19). A sample is inadmissible if its trajectory
touches an obstacle within the horizon (hard cut-off) or, for the improved DWA, if it is faster
than it could brake within the smallest gap along its trajectory (Eq. 18, read as
``|v| <= sqrt(2 * gap * a_max)``; the yaw-rate half of Eq. 18 is dropped because turning in place
sweeps nothing for a disc robot). A robot already inside its protected radius keeps the motions
that take it no deeper (see :meth:`_DynamicWindowController._clear`). When every sample
meets a moving disc, the one clear of static obstacles whose first contact comes latest is taken
(``info["evade"]``): braking in place would wait for a disc that does not give way. No
admissible sample otherwise -> brake at the acceleration limit, status ``"safe-stop"``.

Passive safety (improved DWA, ``passive_safety=True``, the default)
-------------------------------------------------------------------
Moving discs are judged where they will be: every gap moves each disc at constant velocity to
the time of the pose and grows its radius to ``radius + disc_sigma0 + disc_growth * t``. Eq. 18
is extended to a braking rollout: a sample is admissible only if, after one period at its
command, braking to rest at the acceleration limits on every channel stays clear of the points
and of the grown discs until the robot is at rest (:func:`planning.local.passive.braking_check`,
one compiled pass over the batch). A contact, if any, then finds the robot standing. When no
sample is admissible and discs are about, the robot follows the braking profile (one period of a
window command, then braking to rest) that stays clear of the points and whose first disc
contact comes latest, the robot at rest watched for ``predict_time``; ties go to the sample whose
constant-command rollout stays farthest away. Status ``"safe-stop"``, ``info["evade"]``. With a
negative ``v_min`` (or the mecanum ``vy``) in the window, this backs (or slides) away from a disc
coming head-on. Without discs, or with every profile meeting a point, it brakes at the limit.

Differences from PythonRobotics' ``dynamic_window_approach.py``: the rollout is the project's
Euler step (position from the heading *before* the step; PythonRobotics turns first), and
obstacles may be moving discs; the scoring and sampling are otherwise the same, including its
fix for a robot that stops facing an obstacle (``stuck_flag_cons``).
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from chainscout.core.kinematics import UNICYCLE, KinematicLimits, rollout
from chainscout.core.types import State
from chainscout.planning.local.base import (
    STATUS_OK,
    STATUS_SAFE_STOP,
    ControlResult,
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
from chainscout.planning.local.critics import (
    CostWeights,
    CriticContext,
    HeadingCritic,
    ObstacleInverseCritic,
    PathDistanceCritic,
    SpeedCritic,
    clearance,
    disc_gaps,
    total_cost,
)
from chainscout.planning.local.passive import braking_check
from chainscout.planning.local.stuck import StuckMonitor, StuckParams

_DEG = math.pi / 180.0


CLEARANCE_METHODS = ("auto", "scan", "broadcast", "kdtree")


def _check_common(params) -> None:
    name = type(params).__name__
    if params.stuck is not None and not isinstance(params.stuck, StuckParams):
        raise ValueError(f"{name}.stuck must be a StuckParams or None, got {params.stuck!r}")
    if params.clearance_method not in CLEARANCE_METHODS:
        raise ValueError(
            f"{name}.clearance_method must be one of {CLEARANCE_METHODS}, "
            f"got {params.clearance_method!r}"
        )


@dataclass(frozen=True)
class DWAParams:
    """Classic DWA (heading + clearance + velocity).

    Attributes
    ----------
    limits : KinematicLimits
        Speeds and accelerations of the base.
    dt : float
        Control period and rollout step, s.
    predict_time : float
        Rollout horizon, s (``round(predict_time / dt) + 1`` steps, as PythonRobotics).
    v_resolution : float
        Forward (and lateral) speed sampling step, m/s.
    omega_resolution : float
        Yaw-rate sampling step, rad/s.
    heading_gain : float
        Weight of the heading term (PythonRobotics ``to_goal_cost_gain``), 1/rad.
    speed_gain : float
        Weight of the velocity term, s/m.
    obstacle_gain : float
        Weight of the inverse-distance term, m.
    path_gain : float
        Weight of the distance to the A* path, 1/m (0 = classic).
    robot_radius : float
        Robot disc radius, m.
    goal_tolerance : float
        Distance at which the goal counts as reached, m (the velocity term rewards speed, so a
        classic DWA circles a goal it cannot hit exactly; PythonRobotics uses the robot radius).
    lookahead : float
        Look-ahead along a reference path, m.
    stuck_flag_cons : float
        PythonRobotics' freeze fix: if the chosen and current speeds are both below this (m/s),
        turn at ``-alpha_max`` rad/s instead (0 disables).
    stuck : StuckParams or None
        Progress watchdog and recovery (None disables).
    clearance_method : str
        ``"auto" | "scan" | "broadcast" | "kdtree"`` (see
        :func:`planning.local.critics.point_clearance_sq`).
    max_intrusion : float
        How far into ``robot_radius`` a robot that finds itself inside it may go while it moves
        on, m (>= 0; keep it below the margin ``robot_radius`` adds to the body).
    """

    limits: KinematicLimits = field(default_factory=KinematicLimits)
    dt: float = 0.1
    predict_time: float = 2.0
    v_resolution: float = 0.05
    omega_resolution: float = 0.05
    heading_gain: float = 0.15
    speed_gain: float = 1.0
    obstacle_gain: float = 1.0
    path_gain: float = 0.0
    robot_radius: float = 0.3
    goal_tolerance: float = 0.3
    lookahead: float = 1.5
    stuck_flag_cons: float = 0.001
    stuck: StuckParams | None = field(default_factory=StuckParams)
    clearance_method: str = "auto"
    max_intrusion: float = 0.02

    def __post_init__(self):
        if not isinstance(self.limits, KinematicLimits):
            raise ValueError("DWAParams.limits must be a KinematicLimits")
        check_positive(
            self, "dt", "predict_time", "v_resolution", "omega_resolution", "goal_tolerance"
        )
        check_nonneg(self, "heading_gain", "speed_gain", "obstacle_gain", "path_gain")
        check_nonneg(self, "robot_radius", "lookahead", "stuck_flag_cons", "max_intrusion")
        if self.predict_time < self.dt:
            raise ValueError("DWAParams.predict_time must be >= dt")
        _check_common(self)

    @property
    def n_steps(self) -> int:
        return int(round(self.predict_time / self.dt)) + 1

    @classmethod
    def pythonrobotics(cls, **overrides) -> DWAParams:
        """PythonRobotics' ``dynamic_window_approach.py`` defaults (circle robot)."""
        lim = KinematicLimits(
            model=UNICYCLE,
            v_max=1.0,
            v_min=-0.5,
            omega_max=40.0 * _DEG,
            a_max=0.2,
            alpha_max=40.0 * _DEG,
        )
        base = dict(
            limits=lim,
            dt=0.1,
            predict_time=3.0,
            v_resolution=0.01,
            omega_resolution=0.1 * _DEG,
            heading_gain=0.15,
            speed_gain=1.0,
            obstacle_gain=1.0,
            robot_radius=1.0,
            goal_tolerance=1.0,
            stuck_flag_cons=0.001,
            stuck=None,
        )
        base.update(overrides)
        return cls(**base)

    def critics(self) -> list:
        out = [
            HeadingCritic(self.heading_gain),
            SpeedCritic(self.speed_gain),
            ObstacleInverseCritic(self.obstacle_gain),
        ]
        if self.path_gain > 0:
            out.append(PathDistanceCritic(self.path_gain))
        return out


@dataclass(frozen=True)
class ImprovedDWAParams(CostWeights):
    """The paper's DWA: G = alpha*goal + beta*smoothness + gamma*clearance + delta*heading
    (Eq. 8, as costs) plus a path-following term. The weights ``alpha``, ``beta``, ``gamma``,
    ``delta``, ``path_weight`` and the clearance shape ``mu``, ``lam``, ``one_sided`` are the
    fields of :class:`planning.local.critics.CostWeights`.

    Attributes
    ----------
    limits : KinematicLimits
        Speeds and accelerations of the base.
    dt : float
        Control period and rollout step, s.
    predict_time : float
        Horizon, s (``round(predict_time / dt)`` steps).
    n_v, n_vy, n_omega : int
        Samples per window axis (``n_vy`` only for mecanum).
    braking : bool
        Apply the braking-distance admissibility of Eq. 18.
    passive_safety : bool
        Admit only samples after which braking to rest stays clear of the points and the
        predicted, grown discs until at rest; with none, follow the braking profile whose first
        contact comes latest (see the module docstring). The disc model is ``disc_sigma0`` (m)
        and ``disc_growth`` (m/s) of :class:`planning.local.critics.CostWeights`.
    robot_radius : float
        Robot disc radius, m.
    goal_tolerance : float
        Distance at which the goal counts as reached, m.
    lookahead : float
        Look-ahead along a reference path, m.
    stuck : StuckParams or None
        Progress watchdog and recovery (None disables).
    clearance_method : str
        ``"auto" | "scan" | "broadcast" | "kdtree"``.
    max_intrusion : float
        How far into ``robot_radius`` a robot that finds itself inside it may go while it moves
        on, m (>= 0; keep it below the margin ``robot_radius`` adds to the body).
    """

    limits: KinematicLimits = field(default_factory=KinematicLimits)
    dt: float = 0.1
    predict_time: float = 2.0
    n_v: int = 9
    n_vy: int = 5
    n_omega: int = 21
    braking: bool = True
    passive_safety: bool = True
    robot_radius: float = 0.3
    goal_tolerance: float = 0.15
    lookahead: float = 1.5
    stuck: StuckParams | None = field(default_factory=StuckParams)
    clearance_method: str = "auto"
    max_intrusion: float = 0.02

    def __post_init__(self):
        if not isinstance(self.limits, KinematicLimits):
            raise ValueError("ImprovedDWAParams.limits must be a KinematicLimits")
        super().__post_init__()
        check_positive(self, "dt", "predict_time", "goal_tolerance")
        check_nonneg(self, "robot_radius", "lookahead", "max_intrusion")
        for n in ("n_v", "n_vy", "n_omega"):
            v = getattr(self, n)
            if int(v) != v or v < 1:
                raise ValueError(f"ImprovedDWAParams.{n} must be an int >= 1, got {v!r}")
        if self.predict_time < self.dt:
            raise ValueError("ImprovedDWAParams.predict_time must be >= dt")
        _check_common(self)

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.predict_time / self.dt)))


def dynamic_window(u: np.ndarray, limits: KinematicLimits, dt: float) -> np.ndarray:
    """Eqs. 16-17: ``(m, 2)`` ``[low, high]`` per control channel (model order), the speeds
    reachable within ``dt`` that the base allows."""
    u = np.asarray(u, dtype=float)
    lo_lim, hi_lim = control_bounds(limits)
    acc = control_steps(limits, dt)
    lo = np.maximum(lo_lim, u - acc)
    hi = np.minimum(hi_lim, u + acc)
    # a state outside the limits (e.g. after a limit change): window collapses onto the nearer bound
    bad = lo > hi
    lo[bad] = hi[bad] = np.clip(u[bad], lo_lim[bad], hi_lim[bad])
    return np.stack([lo, hi], axis=1)


FLOOR_SLACK = 0.005  # m a trajectory may dip below the gap floor (point-sampled walls scallop)


class _DynamicWindowController(GuardedController, ABC):
    """Sampling machinery shared by :class:`ClassicDWA` and :class:`ImprovedDWA`."""

    name = "dwa"

    def __init__(self, params, critics):
        self.params = params
        self.limits: KinematicLimits = params.limits
        self.dt = float(params.dt)
        self.critics = list(critics)
        self.stuck = StuckMonitor(params.stuck, self.dt) if params.stuck is not None else None
        self._check = None  # the last braking check (passive safety), per sample

    @abstractmethod
    def _samples(self, u: np.ndarray) -> np.ndarray:
        """``(N, m)`` constant-command samples of the dynamic window around ``u``."""

    def _disc_model(self) -> tuple[float, float]:
        """``(sigma0, growth)`` of the disc prediction (m, m/s); none for the classic DWA."""
        return 0.0, 0.0

    def _admissible(self, ctx: CriticContext) -> np.ndarray:
        return self._clear(ctx)[0]

    def _floors(self, ctx: CriticContext) -> tuple[float, np.ndarray, bool]:
        """Gap floors (m) the motions must keep above: one for the points, ``(K,)`` one per
        disc; and whether the robot is inside its margin (see :meth:`_clear`)."""
        o, r = ctx.obstacles, self.params.robot_radius
        d_floor = np.zeros(o.n_discs)
        if ctx.start_gap > 0.0:
            return 0.0, d_floor, False
        start = ctx.start[None, None, :]
        p_floor = 0.0
        if o.n_points:
            s0 = float(clearance(start, Obstacles(points=o.points), 0.0, r, "scan")[0, 0])
            limit = -self.params.max_intrusion
            if s0 > 0.0:
                p_floor = 0.0
            elif s0 > limit:
                p_floor = max(s0 - FLOOR_SLACK, limit)
            else:
                p_floor = s0 - 1e-9
        if o.n_discs:
            # each disc its own floor: inside one disc's margin (a wide, uncertain track over
            # the robot) the robot may not close in on any other
            d0 = disc_gaps(ctx.start[None, None, :2], o, np.zeros(1), r, ctx.disc_sigma0, 0.0)
            d0 = d0[0, 0]
            d_floor = np.where(d0 > 0.0, 0.0, d0 - FLOOR_SLACK)
        return p_floor, d_floor, True

    def _clear(self, ctx: CriticContext, floors=None) -> tuple[np.ndarray, bool]:
        """Samples whose trajectories keep clear, and whether the robot is inside its margin
        (``floors``: :meth:`_floors` of ``ctx`` when the caller has them already).

        Normally every gap must stay positive. A robot already inside its protected radius
        (range noise, a wall seen late, a disc that came at it) would have no admissible motion
        and brake for ever; there static points and discs are judged apart. The static gaps may
        drop :data:`FLOOR_SLACK` below the current one but never below ``-max_intrusion``
        (deeper than that, only motions that take it no deeper); noisy scans would otherwise
        walk the robot into a wall a few millimetres at a time. A disc whose margin the robot
        is inside may not have its gap drop below the current one less the slack; every other
        disc keeps the floor 0 (one floor for all let a robot under a wide, uncertain track
        drive into the next disc).
        """
        p_floor, d_floor, inside = self._floors(ctx) if floors is None else floors
        if not inside:
            return np.all(ctx.gaps > 0.0, axis=1), False
        o, r, m = ctx.obstacles, self.params.robot_radius, self.params.clearance_method
        ok = np.ones(ctx.n, dtype=bool)
        if o.n_points:
            pts = Obstacles(points=o.points)
            ok &= np.all(clearance(ctx.poses, pts, self.dt, r, m) > p_floor, axis=1)
        if o.n_discs:
            t = (np.arange(ctx.poses.shape[1]) + 1.0) * self.dt
            g = disc_gaps(ctx.poses[..., :2], o, t, r, ctx.disc_sigma0, ctx.disc_growth)
            ok &= np.all(g > d_floor, axis=(1, 2))
        return ok, True

    def _postprocess(self, u_best, u_now, status):
        return u_best, status

    # -- protocol --------------------------------------------------------------------------------
    def reset(self) -> None:
        if self.stuck is not None:
            self.stuck.reset()

    def _plan_step(self, state, reference, obstacles, t0):
        return self.evaluate(state, reference, obstacles, t0=t0)

    def evaluate(
        self, state: State, reference: Reference, obstacles: Obstacles, t0: float | None = None
    ) -> ControlResult:
        """One sampling step without goal and stuck handling (used by the NMPC's fallback)."""
        t0 = time.perf_counter() if t0 is None else t0
        pose = check_state(state)
        u_now = controls_of(state, self.limits.model)
        p = self.params
        samples = self._samples(u_now)
        T = p.n_steps
        controls = np.broadcast_to(samples[:, None, :], (samples.shape[0], T, samples.shape[1]))
        poses = rollout(pose, controls, self.dt, self.limits.model)
        carrot = reference.carrot(pose, p.lookahead)
        sigma0, growth = self._disc_model()
        ctx = CriticContext(
            poses=poses,
            controls=controls,
            u_current=u_now,
            start=pose,
            goal=carrot,
            obstacles=obstacles,
            dt=self.dt,
            limits=self.limits,
            robot_radius=p.robot_radius,
            path=self.path_window(reference, pose),
            clearance_method=p.clearance_method,
            disc_sigma0=sigma0,
            disc_growth=growth,
        )
        total, terms = total_cost(self.critics, ctx)
        ok = self._admissible(ctx) & np.isfinite(total)
        info = {"n_samples": int(samples.shape[0]), "n_admissible": int(ok.sum()), "carrot": carrot}
        if not ok.any() and obstacles.n_discs:
            i, status = self._evade(ctx, total)
            if i is not None:
                info["evade"] = True
                info["min_gap"] = float(np.min(ctx.gaps[i]))
                if self._check is not None:
                    info["time_to_contact"] = float(self._check.time_to_contact[i])
                cost_terms = {k: float(v[i]) for k, v in terms.items()}
                return self._result(
                    samples[i].copy(), status, cost_terms, t0, samples.shape[0], poses[i], info
                )
        if not ok.any():
            u = brake(u_now, self.limits, self.dt)
            traj = rollout(pose, u[None, None, :], self.dt, self.limits.model)[0]
            return self._result(u, STATUS_SAFE_STOP, {}, t0, samples.shape[0], traj, info)
        total = np.where(ok, total, np.inf)
        i = int(np.argmin(total))
        u_best, status = self._postprocess(samples[i].copy(), u_now, STATUS_OK)
        cost_terms = {k: float(v[i]) for k, v in terms.items()}
        info["min_gap"] = float(np.min(ctx.gaps[i]))
        return self._result(u_best, status, cost_terms, t0, samples.shape[0], poses[i], info)

    # -- helpers ---------------------------------------------------------------------------------
    def _evade(self, ctx: CriticContext, total: np.ndarray) -> tuple[int | None, str]:
        """The sample (and the status to report) when every one meets a moving disc within the
        horizon: among the samples clear of the static obstacles, the one whose first contact
        comes latest (then the one that stays farthest away). Braking in place would wait for a
        disc that does not give way. None when no sample is clear of the static obstacles (the
        caller brakes)."""
        static = Obstacles(points=ctx.obstacles.points)
        if static.n_points:
            s_gap = clearance(
                ctx.poses, static, self.dt, self.params.robot_radius, self.params.clearance_method
            )
            free = np.all(s_gap > 0.0, axis=1)
        else:
            free = np.ones(ctx.n, dtype=bool)
        if not free.any():
            return None, STATUS_OK
        hit = ctx.gaps <= 0.0
        first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), hit.shape[1])
        first = np.where(free, first, -1)
        return self._latest(ctx, first == first.max()), STATUS_OK

    @staticmethod
    def _latest(ctx: CriticContext, late: np.ndarray) -> int:
        # contact times tie at the step resolution: among the latest, keep the farthest away
        # over the horizon (backing or turning away), not the cheapest towards the goal
        room = np.where(late, np.sum(np.minimum(ctx.gaps, 1.0), axis=1), -np.inf)
        return int(np.argmax(room))

    def path_window(self, reference: Reference, pose) -> np.ndarray | None:
        """The stretch of the reference path the horizon can reach (see
        :func:`planning.local.base.path_window`)."""
        p = self.params
        return path_window(reference, pose, self.limits.v_max * p.predict_time, p.lookahead)


class ClassicDWA(_DynamicWindowController):
    """Classic DWA: heading + clearance (inverse distance) + velocity, sampled on a regular grid
    with the resolutions of :class:`DWAParams` (``numpy.arange`` from the low edge, as
    PythonRobotics, plus the high edge of the window).

    Parameters
    ----------
    params : DWAParams, optional
        Settings; :meth:`DWAParams.pythonrobotics` reproduces PythonRobotics' demo.
    critics : list of Critic, optional
        Replace the critic set (default ``params.critics()``).
    """

    name = "dwa-classic"

    def __init__(self, params: DWAParams | None = None, critics=None):
        params = DWAParams() if params is None else params
        if not isinstance(params, DWAParams):
            raise ValueError("ClassicDWA needs DWAParams")
        super().__init__(params, params.critics() if critics is None else critics)

    def _samples(self, u):
        dw = dynamic_window(u, self.limits, self.dt)
        res = np.full(dw.shape[0], self.params.v_resolution)
        res[-1] = self.params.omega_resolution
        axes = []
        for (lo, hi), r in zip(dw, res, strict=True):
            # PythonRobotics' arange(lo, hi, res) plus the upper edge: with a coarse resolution
            # the open interval could exclude every forward speed
            a = np.arange(lo, hi, r)
            a = np.append(a, hi) if a.size == 0 or hi - a[-1] > 1e-9 else a
            axes.append(a)
        grids = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)

    def _postprocess(self, u_best, u_now, status):
        c = self.params.stuck_flag_cons
        if c > 0 and np.linalg.norm(u_best[:-1]) < c and np.linalg.norm(u_now[:-1]) < c:
            # PythonRobotics: a robot that stops facing an obstacle is made to turn (at its yaw
            # acceleration value in rad/s, capped here at the yaw-rate limit)
            u_best[-1] = -min(self.limits.alpha_max, self.limits.omega_max)
        return u_best, status


class ImprovedDWA(_DynamicWindowController):
    """The paper's improved DWA (Eqs. 8-19) with the path-following term.

    Parameters
    ----------
    params : ImprovedDWAParams, optional
        Settings.
    critics : list of Critic, optional
        Replace the critic set (default ``params.critics()``); e.g. add a formation critic.
    """

    name = "dwa"

    def __init__(self, params: ImprovedDWAParams | None = None, critics=None):
        params = ImprovedDWAParams() if params is None else params
        if not isinstance(params, ImprovedDWAParams):
            raise ValueError("ImprovedDWA needs ImprovedDWAParams")
        super().__init__(params, params.critics() if critics is None else critics)

    def _samples(self, u):
        dw = dynamic_window(u, self.limits, self.dt)
        p = self.params
        counts = [p.n_v, p.n_omega] if self.limits.model == UNICYCLE else [p.n_v, p.n_vy, p.n_omega]
        axes = []
        for (lo, hi), n in zip(dw, counts, strict=True):
            a = np.linspace(lo, hi, n) if hi > lo else np.array([lo])
            if lo < 0.0 < hi:
                a = np.union1d(a, [0.0])  # rest must always be a candidate
            axes.append(a)
        grids = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)

    def _disc_model(self):
        return self.params.disc_sigma0, self.params.disc_growth

    def _admissible(self, ctx):
        floors = self._floors(ctx)
        ok, inside = self._clear(ctx, floors)
        self._check = None
        if self.params.passive_safety:
            p_floor, d_floor, _ = floors
            self._check = braking_check(
                ctx.start,
                ctx.controls[:, 0, :],
                self.limits,
                self.dt,
                ctx.obstacles,
                self.params.robot_radius,
                ctx.disc_sigma0,
                ctx.disc_growth,
                p_floor,
                d_floor,
                watch_s=self.params.predict_time,
            )
            ok &= self._check.ok
        if self.params.braking:
            u = ctx.controls[:, 0, :-1]  # linear channels
            speed = np.sqrt(np.sum(u * u, axis=1))
            gap = np.maximum(np.min(ctx.gaps, axis=1), 0.0)
            # Eq. 18; slowing down is always allowed (otherwise a fast robot near a wall
            # would have no admissible sample at all). Inside the margin (floor < 0) the
            # admissible motions never close in on anything, so there is nothing to brake for
            slowest = speed <= np.min(speed) + 1e-12
            if not inside:
                ok &= (speed <= np.sqrt(2.0 * gap * self.limits.a_max)) | slowest
        return ok

    def _evade(self, ctx, total):
        """Without passive safety, as the classic DWA. With it: the braking profile clear of
        the points whose first disc contact comes latest, reported as ``"safe-stop"`` (see the
        module docstring)."""
        if self._check is None:
            return super()._evade(ctx, total)
        free = ~self._check.static_hit & np.isfinite(total)
        if not free.any():
            return None, STATUS_SAFE_STOP
        ttc = np.where(free, self._check.time_to_contact, -np.inf)
        # contact times are multiples of dt: the same step counts as a tie
        late = free & (ttc >= np.max(ttc) - 1e-9)
        return self._latest(ctx, late), STATUS_SAFE_STOP


__all__ = [
    "ClassicDWA",
    "DWAParams",
    "ImprovedDWA",
    "ImprovedDWAParams",
    "dynamic_window",
]
