"""The local-controller protocol and the value types it exchanges.

Every local controller (classic DWA, improved DWA, NMPC) implements :class:`LocalController`:
``command(state, reference, obstacles) -> ControlResult`` once per control period, and
``reset()`` between runs. They never raise into the control loop for numerical trouble; the
outcome is reported in :attr:`ControlResult.status`. Bad *inputs* (NaN pose, malformed obstacle
arrays) are programming errors and raise ``ValueError`` at construction of the value types.
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from chainscout.core.angles import angle_diff
from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import rollout
from chainscout.core.types import Command, State
from chainscout.core.validation import check_nonneg, check_positive  # noqa: F401 - re-exported

# The status vocabulary of every controller, local (ControlResult.status) and formation
# follower (formation.control FollowerResult.status): one spelling, hyphenated, defined here only.
STATUS_OK = "ok"
STATUS_FALLBACK_DWA = "fallback-dwa"  # the optimiser failed this step; the improved DWA answered
# no admissible motion: the braking profile (one period of a window command, then braking to
# rest at the acceleration limits) whose first contact comes latest; with nothing else clear of
# the walls, braking at the acceleration limit straight away
STATUS_SAFE_STOP = "safe-stop"
STATUS_STUCK_RECOVERY = "stuck-recovery"  # no progress detected; rotating / backing off
STATUS_REPLAN = "replan-requested"  # recovery exhausted; the global planner should replan
STATUS_GOAL_REACHED = "goal-reached"  # within the goal tolerance; braking to rest
STATUS_LEADER_SLOW = "leader-slow"  # follower: virtual robot slower than v_eps
STATUS_REVERSING = "reversing"  # follower: reversed-frame law, the virtual robot backs up
STATUS_REVERSE_INFEASIBLE = "reverse-infeasible"  # follower: cannot reverse, holds position
STATUS_FALLBACK_LYAPUNOV = "fallback-lyapunov"  # follower NMPC failed; the Lyapunov law answered
# what a local controller may report
STATUSES = (
    STATUS_OK,
    STATUS_FALLBACK_DWA,
    STATUS_SAFE_STOP,
    STATUS_STUCK_RECOVERY,
    STATUS_REPLAN,
    STATUS_GOAL_REACHED,
)
# what a formation follower may report
FOLLOWER_STATUSES = (
    STATUS_OK,
    STATUS_LEADER_SLOW,
    STATUS_REVERSING,
    STATUS_REVERSE_INFEASIBLE,
    STATUS_FALLBACK_LYAPUNOV,
    STATUS_FALLBACK_DWA,
    STATUS_SAFE_STOP,
)


def _as_xy(name: str, a, allow_empty: bool = True) -> np.ndarray:
    arr = np.asarray(a if a is not None else np.empty((0, 2)), dtype=float)
    if arr.size == 0 and allow_empty:
        return np.empty((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN/inf)")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True, eq=False)
class Obstacles:
    """What the robot knows about its surroundings, in the world frame.

    Attributes
    ----------
    points : numpy.ndarray
        ``(M, 2)`` static obstacle points (LiDAR returns), m. May be empty.
    centers : numpy.ndarray
        ``(K, 2)`` centres of tracked moving discs at the current time, m. May be empty.
    velocities : numpy.ndarray
        ``(K, 2)`` world-frame velocities of the discs, m/s; predicted at constant velocity.
    radii : numpy.ndarray
        ``(K,)`` disc radii, m (>= 0).
    growth : numpy.ndarray
        ``(K,)`` growth of each disc's radius with the prediction time, m/s (>= 0), on top of
        the controller's own (``disc_growth``): how uncertain that disc's velocity is (a track
        confirmed a moment ago, one that has just bounced). Zeros when not given.
    """

    points: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    centers: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    velocities: np.ndarray | None = None
    radii: np.ndarray | None = None
    growth: np.ndarray | None = None

    def __post_init__(self):
        pts = _as_xy("Obstacles.points", self.points)
        c = _as_xy("Obstacles.centers", self.centers)
        k = c.shape[0]
        vel = np.zeros((k, 2)) if self.velocities is None else self.velocities
        vel = _as_xy("Obstacles.velocities", vel)
        if vel.shape[0] != k:
            raise ValueError(f"Obstacles.velocities must have {k} rows, got {vel.shape[0]}")
        r = np.zeros(k) if self.radii is None else np.asarray(self.radii, dtype=float).ravel()
        if r.shape != (k,):
            raise ValueError(f"Obstacles.radii must have shape ({k},), got {r.shape}")
        if not np.all(np.isfinite(r)) or np.any(r < 0):
            raise ValueError("Obstacles.radii must be finite and >= 0")
        g = np.zeros(k) if self.growth is None else np.asarray(self.growth, dtype=float).ravel()
        if g.shape != (k,):
            raise ValueError(f"Obstacles.growth must have shape ({k},), got {g.shape}")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValueError("Obstacles.growth must be finite and >= 0")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "velocities", vel)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "growth", g)

    @classmethod
    def empty(cls) -> Obstacles:
        """No obstacles at all."""
        return cls()

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_discs(self) -> int:
        return int(self.centers.shape[0])

    @property
    def is_empty(self) -> bool:
        return self.n_points == 0 and self.n_discs == 0

    def disc_centers_at(self, times) -> np.ndarray:
        """Disc centres predicted at constant velocity.

        Parameters
        ----------
        times : array_like
            ``(T,)`` times from now, s.

        Returns
        -------
        numpy.ndarray
            ``(T, K, 2)`` centres, m.
        """
        t = np.asarray(times, dtype=float).reshape(-1, 1, 1)
        return self.centers[None] + t * self.velocities[None]

    def disc_radii_at(self, times, sigma0: float = 0.0, growth: float = 0.0) -> np.ndarray:
        """Disc radii grown by the prediction uncertainty: ``radius + sigma0 + (growth + g) * t``
        with ``g`` each disc's own :attr:`growth`.

        Parameters
        ----------
        times : array_like
            ``(T,)`` times from now, s.
        sigma0 : float
            Uncertainty of the current position, m.
        growth : float
            Growth of the uncertainty with the prediction time, m/s.

        Returns
        -------
        numpy.ndarray
            ``(T, K)`` radii, m.
        """
        t = np.asarray(times, dtype=float).reshape(-1, 1)
        return self.radii[None] + (float(sigma0) + (float(growth) + self.growth[None]) * t)

    def nearest_along(
        self, xy, times, k_points: int, k_discs: int, sigma0: float = 0.0, growth: float = 0.0
    ) -> Obstacles:
        """The obstacles that matter along a predicted path.

        Parameters
        ----------
        xy : array_like
            ``(T, 2)`` predicted positions, m.
        times : array_like
            ``(T,)`` times of those positions from now, s (discs are moved to them).
        k_points, k_discs : int
            How many static points / discs to keep.
        sigma0, growth : float
            Disc prediction uncertainty (m, m/s), see :meth:`disc_radii_at`.

        Returns
        -------
        Obstacles
            The ``k_points`` points nearest to any position (nearest first) and the ``k_discs``
            discs whose (grown) surface comes nearest to the position of the same time.
        """
        traj = np.asarray(xy, dtype=float).reshape(-1, 2)
        pts = self.points
        if pts.shape[0] > k_points:
            d2 = np.min(np.sum((pts[:, None, :] - traj[None]) ** 2, axis=-1), axis=1)
            pts = pts[np.argsort(d2)[:k_points]]
        if not self.n_discs:
            return Obstacles(points=pts)
        c = self.disc_centers_at(times)  # (T, K, 2)
        gap = np.hypot(*(c - traj[:, None, :]).transpose(2, 0, 1))
        gap = gap - self.disc_radii_at(times, sigma0, growth)
        idx = np.argsort(np.min(gap, axis=0))[:k_discs]
        return Obstacles(
            points=pts,
            centers=self.centers[idx],
            velocities=self.velocities[idx],
            radii=self.radii[idx],
            growth=self.growth[idx],
        )


def _project(pts: np.ndarray, xy) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Nearest point of the polyline ``pts`` (``K >= 2``) to ``xy``.

    Returns its arc length from the start (m), its distance to ``xy`` (m), the segment lengths
    ``(K-1,)`` and the cumulative arc lengths ``(K,)`` of the vertices.
    """
    p = np.asarray(xy, dtype=float)[:2]
    a, b = pts[:-1], pts[1:]
    ab = b - a
    seg_len = np.hypot(ab[:, 0], ab[:, 1])
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(seg_len**2, 1e-18), 0.0, 1.0)
    proj = a + t[:, None] * ab
    d2 = np.sum((proj - p) ** 2, axis=1)
    i = int(np.argmin(d2))
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    return float(cum[i] + t[i] * seg_len[i]), float(np.sqrt(d2[i])), seg_len, cum


@dataclass(frozen=True, eq=False)
class Reference:
    """Where the controller should go.

    Attributes
    ----------
    goal : numpy.ndarray
        ``(2,)`` goal position in the world frame, m (the local goal of exploratory A*, or a
        follower's virtual robot).
    path : numpy.ndarray or None
        ``(K, 2)`` waypoints from the global planner, m, start first; ``None`` = go straight.
        Controllers follow a look-ahead point on it (see :meth:`carrot`) and penalise distance to
        it, so the goal behind a wall is reached around the wall.
    heading : float or None
        Desired final heading, rad; ``None`` = any.
    """

    goal: np.ndarray
    path: np.ndarray | None = None
    heading: float | None = None

    def __post_init__(self):
        g = np.asarray(self.goal, dtype=float).ravel()
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise ValueError(f"Reference.goal must be 2 finite numbers, got {self.goal!r}")
        object.__setattr__(self, "goal", g)
        if self.path is not None:
            p = _as_xy("Reference.path", self.path, allow_empty=False)
            object.__setattr__(self, "path", p)
        if self.heading is not None:
            if not np.isfinite(self.heading):
                raise ValueError(f"Reference.heading must be finite, got {self.heading!r}")
            object.__setattr__(self, "heading", float(self.heading))

    def polyline(self) -> np.ndarray:
        """``(K, 2)`` path points ending at the goal (the goal alone without a path)."""
        if self.path is None:
            return self.goal[None].copy()
        if np.allclose(self.path[-1], self.goal):
            return self.path
        return np.vstack([self.path, self.goal[None]])

    def carrot(self, xy, lookahead: float) -> np.ndarray:
        """Look-ahead point on the path: project ``xy`` onto the polyline, then walk
        ``lookahead`` metres forward along it (clamped at the goal).

        Parameters
        ----------
        xy : array_like
            Current position, m.
        lookahead : float
            Distance along the path, m (>= 0).
        """
        pts = self.polyline()
        if pts.shape[0] == 1:
            return pts[0].copy()
        s0, _, seg_len, cum = _project(pts, xy)
        s = s0 + max(float(lookahead), 0.0)
        if s >= cum[-1]:
            return pts[-1].copy()
        j = int(np.searchsorted(cum, s, side="right") - 1)
        f = (s - cum[j]) / max(seg_len[j], 1e-18)
        return pts[j] + f * (pts[j + 1] - pts[j])

    def local_path(self, xy, ahead: float, n: int, behind: float = 0.5) -> np.ndarray:
        """``n`` points evenly spaced along the polyline from ``behind`` metres before the
        projection of ``xy`` to ``ahead`` metres after it (clamped at both ends): the part of a
        long A* path the critics need, at a bounded cost."""
        pts = self.polyline()
        if pts.shape[0] == 1:
            return np.repeat(pts, max(int(n), 2), axis=0)
        s0, _, _, cum = _project(pts, xy)
        s = np.clip(np.linspace(s0 - behind, s0 + ahead, max(int(n), 2)), 0.0, cum[-1])
        return np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])

    def nearest(self, xy) -> tuple[np.ndarray, float]:
        """Nearest point ``(2,)`` of the polyline to ``xy`` and its distance, m."""
        pts = self.polyline()
        p = np.asarray(xy, dtype=float)[:2]
        if pts.shape[0] == 1:
            return pts[0].copy(), float(np.hypot(*(pts[0] - p)))
        s0, d, _, cum = _project(pts, p)
        return np.array([np.interp(s0, cum, pts[:, 0]), np.interp(s0, cum, pts[:, 1])]), d

    def remaining(self, xy) -> float:
        """Distance left along the polyline from the projection of ``xy`` to the goal, plus the
        distance of ``xy`` to the polyline, m (the progress measure of stuck detection)."""
        pts = self.polyline()
        p = np.asarray(xy, dtype=float)[:2]
        if pts.shape[0] == 1:
            return float(np.hypot(*(pts[0] - p)))
        s0, d, _, cum = _project(pts, p)
        return float(d + (cum[-1] - s0))


@dataclass(frozen=True, eq=False)
class ControlResult:
    """One answer of a local controller.

    Attributes
    ----------
    command : core.types.Command
        Body-frame command to apply for the next period.
    status : str
        One of :data:`STATUSES` (``"ok"``, ``"fallback-dwa"``, ``"safe-stop"``,
        ``"stuck-recovery"``, ``"replan-requested"``, ``"goal-reached"``).
    cost_terms : dict[str, float]
        Weighted value of each critic for the chosen motion (lower is better).
    solve_time_s : float
        Wall time spent in ``command``, s.
    iterations : int
        Solver iterations (NMPC) or number of evaluated samples (DWA).
    trajectory : numpy.ndarray
        ``(T, 3)`` predicted poses of the chosen motion (may be empty on a safe stop).
    info : dict
        Controller-specific diagnostics (e.g. ``"n_admissible"``, ``"solver"``, ``"carrot"``).
    """

    command: Command
    status: str = STATUS_OK
    cost_terms: dict = field(default_factory=dict)
    solve_time_s: float = 0.0
    iterations: int = 0
    trajectory: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in (STATUS_OK, STATUS_GOAL_REACHED)


@runtime_checkable
class LocalController(Protocol):
    """Protocol of every local controller.

    ``limits`` is the :class:`core.kinematics.KinematicLimits` the controller respects,
    ``dt`` its control period (s).
    """

    limits: object
    dt: float

    def command(self, state: State, reference: Reference, obstacles: Obstacles) -> ControlResult:
        """Compute the command for the next control period."""

    def reset(self) -> None:
        """Forget the warm start, the previous command and the stuck monitor."""


# ------------------------------------------------------------------------------------------------
# helpers shared by the controllers
# ------------------------------------------------------------------------------------------------


def controls_of(state: State, model: str) -> np.ndarray:
    """The state's body velocities in the kinematic model's control order:
    ``(v, omega)`` for a unicycle, ``(vx, vy, omega)`` for mecanum."""
    if model == "unicycle":
        return np.array([state.v, state.omega])
    return np.array([state.v, state.vy, state.omega])


def command_of(u, model: str) -> Command:
    """Inverse of :func:`controls_of`."""
    u = np.asarray(u, dtype=float)
    if model == "unicycle":
        return Command(v=float(u[0]), omega=float(u[1]))
    return Command(v=float(u[0]), omega=float(u[2]), vy=float(u[1]))


def control_bounds(limits) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` velocity limits in the kinematic model's control order (m/s, rad/s):
    ``(v, omega)`` for a unicycle, ``(vx, vy, omega)`` for mecanum (Eq. 16)."""
    if limits.n_controls == 2:
        return (
            np.array([limits.v_min, -limits.omega_max]),
            np.array([limits.v_max, limits.omega_max]),
        )
    return (
        np.array([limits.v_min, -limits.vy_max, -limits.omega_max]),
        np.array([limits.v_max, limits.vy_max, limits.omega_max]),
    )


def control_steps(limits, dt: float) -> np.ndarray:
    """Largest change of each control channel within one step of ``dt`` s (model order):
    ``a_max dt`` for the linear channels, ``alpha_max dt`` for the yaw rate (Eq. 17)."""
    out = np.full(limits.n_controls, limits.a_max * dt)
    out[-1] = limits.alpha_max * dt
    return out


def brake(u, limits, dt: float) -> np.ndarray:
    """Controls one step closer to rest, each channel changed by at most its acceleration
    limit times ``dt`` (the hardest stop the window allows)."""
    u = np.asarray(u, dtype=float)
    step = control_steps(limits, dt)
    return u - np.clip(u, -step, step)


def path_window(reference: Reference, pose, reach: float, lookahead: float) -> np.ndarray | None:
    """The stretch of the reference path a horizon can reach, at 0.25 m spacing (None without a
    path): ``reach`` (m, top speed times horizon) plus ``lookahead`` (m) ahead of ``pose``."""
    if reference.path is None:
        return None
    ahead = reach + lookahead
    return reference.local_path(pose, ahead, int(np.ceil((ahead + 0.5) / 0.25)) + 1)


def build_params(cls, overrides: dict):
    """``cls(**overrides)`` for a parameter dataclass; unknown fields raise a
    :class:`core.errors.ConfigError` that names them."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(f"{cls.__name__}: unknown field(s) {unknown}; known: {sorted(names)}")
    return cls(**overrides)


def check_state(state: State) -> np.ndarray:
    """``[x, y, theta]`` of a state, or ``ValueError`` if it is not a finite :class:`State`."""
    if not isinstance(state, State):
        raise ValueError(f"state must be a core.types.State, got {type(state).__name__}")
    p = state.pose.as_array()
    if not np.all(np.isfinite(p)):
        raise ValueError(f"state pose must be finite, got {p!r}")
    return p


class GuardedController(ABC):
    """What the DWA and the NMPC share around their own step.

    :meth:`command` checks the inputs, settles at the goal within ``params.goal_tolerance``
    (``"goal-reached"``), and runs the stuck monitor ``self.stuck`` (``"stuck-recovery"``,
    ``"replan-requested"``); otherwise it calls the subclass's :meth:`_plan_step`. Subclasses set
    ``params`` (with ``goal_tolerance`` and ``robot_radius``), ``limits``, ``dt`` and ``stuck``.
    """

    @abstractmethod
    def _plan_step(self, state, reference, obstacles, t0: float) -> ControlResult:
        """The controller's own step (sampling or optimisation)."""

    def _interrupted(self) -> None:  # noqa: B027 - optional hook, a no-op for the samplers
        """Called when goal settling or a recovery takes over (e.g. to drop a warm start)."""

    def command(self, state: State, reference: Reference, obstacles: Obstacles) -> ControlResult:
        t0 = time.perf_counter()
        pose = check_state(state)
        if not isinstance(reference, Reference) or not isinstance(obstacles, Obstacles):
            raise ValueError("command() needs a Reference and an Obstacles")
        p = self.params
        u_now = controls_of(state, self.limits.model)
        if float(np.hypot(*(reference.goal - pose[:2]))) <= p.goal_tolerance:
            if self.stuck is not None:
                self.stuck.progress_made()
            self._interrupted()
            return self.settle_at_goal(pose, u_now, reference, t0)
        if self.stuck is not None:
            goal = (float(reference.goal[0]), float(reference.goal[1]))
            if goal != getattr(self, "_stuck_goal", goal):
                self.stuck.new_goal()
            self._stuck_goal = goal
            if not self.stuck.recovering and self.stuck.observe(reference.remaining(pose)):
                status = self.stuck.start(pose, obstacles, p.robot_radius, reference)
                self._interrupted()
                if status == STATUS_REPLAN:
                    u = brake(u_now, self.limits, self.dt)
                    return self._result(u, STATUS_REPLAN, {}, t0, 0, np.empty((0, 3)), {})
            if self.stuck.recovering:
                u = self.stuck.recovery_controls(
                    pose, u_now, obstacles, self.limits, p.robot_radius
                )
                if u is not None:
                    self._interrupted()
                    traj = rollout(pose, u[None, None, :], self.dt, self.limits.model)[0]
                    info = {"attempt": self.stuck.attempts}
                    return self._result(u, STATUS_STUCK_RECOVERY, {}, t0, 0, traj, info)
        return self._plan_step(state, reference, obstacles, t0)

    def settle_at_goal(self, pose, u_now, reference, t0) -> ControlResult:
        """Inside the goal tolerance: brake at the acceleration limits and, if the reference
        asks for a heading, turn towards it; status ``"goal-reached"``."""
        u = brake(u_now, self.limits, self.dt)
        if reference.heading is not None:
            err = float(angle_diff(reference.heading, pose[2]))
            w_target = np.clip(2.0 * err, -self.limits.omega_max, self.limits.omega_max)
            dw = self.limits.alpha_max * self.dt
            u[-1] = u_now[-1] + np.clip(w_target - u_now[-1], -dw, dw)
        traj = rollout(pose, u[None, None, :], self.dt, self.limits.model)[0]
        return self._result(u, STATUS_GOAL_REACHED, {}, t0, 0, traj, {})

    def _result(self, u, status, cost_terms, t0, iterations, traj, info) -> ControlResult:
        return ControlResult(
            command=command_of(u, self.limits.model),
            status=status,
            cost_terms=cost_terms,
            solve_time_s=time.perf_counter() - t0,
            iterations=int(iterations),
            trajectory=np.asarray(traj),
            info=info,
        )
