"""Cost terms ("critics") shared by the DWA sampler and the NMPC.

Sign convention
---------------
Every critic is a *cost*: lower is better, and controllers minimise the weighted sum. The paper
writes its evaluation function G (Eq. 8) as a score to maximise; each term here is the paper's
term turned into a cost with the same minimiser:

=====================  ==========================================  ===========================
critic                 cost (unweighted)                           paper
=====================  ==========================================  ===========================
GoalDistanceCritic     ``|p_T - goal|`` (end point)                Eqs. 9-11 (distance, as is)
SmoothnessCritic       ``sum_t (dv_t/dv_max)^2 + (dw_t/dw_max)^2``  Eq. 12 (as is, normalised)
GaussianClearance      ``1 - exp(-((d - mu)/lambda)^2)``           Eq. 14 (1 - score)
HeadingCritic          ``|angle_diff(theta_goal, theta_T)|``        Eq. 15 (minus the score)
ObstacleInverseCritic  ``1 / max(d_centre, eps)``                  Eq. 13 / classic DWA
SpeedCritic            ``v_max - v``                               classic DWA velocity term
PathDistanceCritic     mean distance of the poses to the A* path   (waypoint following)
DynamicClearance       ``mean_t sum_k (max(mu - g_tk, 0) / mu)^2``  (moving discs in time)
=====================  ==========================================  ===========================

Writing a critic
----------------
Subclass :class:`Critic`, set ``name``, implement :meth:`Critic.evaluate` (numpy, a batch of
``N`` trajectories -> ``(N,)`` unweighted cost) and :meth:`Critic.evaluate_casadi` (one
trajectory as CasADi matrices -> scalar, the *same* formula). :meth:`Critic.score` and
:meth:`Critic.casadi` apply the weight. The NMPC solver exploits stage structure, so the CasADi
form must be a sum of terms that each involve one stage only (pose ``t``, control ``t`` and the
control before it); the end-point and per-step forms below all are.

Listing critics by name
-----------------------
Every critic class here is registered under its ``name`` (:func:`critic_names`). A controller
can be given an explicit list of entries ``{"name": ..., "weight": ..., **parameters}`` (the
keyword arguments of the critic's constructor), as in a YAML file; :func:`build_critics` checks
them and raises :class:`core.errors.ConfigError` naming the critic and the field.
:meth:`Critic.spec` turns a critic back into its entry. A new critic class is made available by
decorating it with :func:`register_critic`.

Clearance ``d`` is the *gap*: distance from the robot's disc (radius ``robot_radius``) to the
nearest obstacle surface (a LiDAR point, or a moving disc at its constant-velocity prediction),
negative when overlapping. ``sqrt(d2 + 1e-12)`` is used in both forms so that gradients exist
everywhere. A disc predicted ``t`` seconds ahead may be grown by an uncertainty
``sigma0 + growth * t`` (:meth:`Obstacles.disc_radii_at`); :class:`CriticContext` and
:class:`SymContext` carry that disc model so that every gap (the clearance critics, the
samplers' admissibility, the NMPC's constraints) sees the same predicted discs.
"""

from __future__ import annotations

import inspect
import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from chainscout.core.angles import angle_diff
from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import KinematicLimits
from chainscout.core.validation import check_nonneg, check_positive
from chainscout.planning.local.base import Obstacles, control_steps

_EPS2 = 1e-12  # added under square roots: smooth at 0, < 1e-6 m error
FAR = 1.0e3  # offset of padding obstacles, m (never the nearest)
_NUMBA_MAX_POINTS = 128  # above this many points a KD-tree beats the compiled scan (measured)


@njit(cache=True)
def _min_d2_scan(x, y, q):  # pragma: no cover - compiled
    out = np.empty(x.size)
    for i in range(x.size):
        b = np.inf
        for j in range(q.shape[0]):
            dx = x[i] - q[j, 0]
            dy = y[i] - q[j, 1]
            d = dx * dx + dy * dy
            if d < b:
                b = d
        out[i] = b
    return out


# ------------------------------------------------------------------------------------------------
# clearance (numpy)
# ------------------------------------------------------------------------------------------------


def point_clearance_sq(xy: np.ndarray, points: np.ndarray, method: str = "auto") -> np.ndarray:
    """Squared distance of each position to its nearest obstacle point.

    Parameters
    ----------
    xy : numpy.ndarray
        ``(..., 2)`` positions, m.
    points : numpy.ndarray
        ``(M, 2)`` obstacle points, m (``M >= 1``).
    method : str
        ``"scan"`` (compiled loop over all pairs), ``"broadcast"`` (one ``(..., M)`` numpy array,
        the reference), ``"kdtree"`` (scipy cKDTree) or ``"auto"``: scan up to 128 points,
        KD-tree above. Measured on 405 x 31 poses: 15 points scan 0.22 ms / broadcast 1.7 ms /
        KD-tree 2.0 ms; 360 points scan 9 ms / KD-tree 5 ms.

    Returns
    -------
    numpy.ndarray
        ``(...)`` squared distances, m^2.
    """
    shape = xy.shape[:-1]
    m = points.shape[0]
    if method == "auto":
        method = "scan" if m <= _NUMBA_MAX_POINTS else "kdtree"
    if method == "scan":
        x = np.ascontiguousarray(xy[..., 0], dtype=float).ravel()
        y = np.ascontiguousarray(xy[..., 1], dtype=float).ravel()
        return _min_d2_scan(x, y, np.ascontiguousarray(points, dtype=float)).reshape(shape)
    if method == "broadcast":
        dx = xy[..., 0, None] - points[:, 0]
        dy = xy[..., 1, None] - points[:, 1]
        return np.min(dx * dx + dy * dy, axis=-1)
    if method == "kdtree":
        from scipy.spatial import cKDTree

        d, _ = cKDTree(points).query(xy.reshape(-1, 2), k=1)
        return (d * d).reshape(shape)
    raise ValueError(f"unknown clearance method {method!r}")


def clearance(
    poses: np.ndarray,
    obstacles: Obstacles,
    dt: float,
    robot_radius: float,
    method: str = "auto",
    sigma0: float = 0.0,
    growth: float = 0.0,
) -> np.ndarray:
    """Gap from the robot disc to the nearest obstacle surface at every predicted pose.

    Parameters
    ----------
    poses : numpy.ndarray
        ``(N, T, 3)`` poses after steps ``1..T`` (pose ``t`` is at time ``(t + 1) * dt``).
    obstacles : Obstacles
        Points (static) and discs (moved at constant velocity to each pose's time).
    dt : float
        Step, s.
    robot_radius : float
        Robot disc radius, m.
    method : str
        Point search, see :func:`point_clearance_sq`.
    sigma0, growth : float
        Disc prediction uncertainty: radii grow to ``radius + sigma0 + growth * t``
        (m, m/s); points are not grown.

    Returns
    -------
    numpy.ndarray
        ``(N, T)`` gaps, m; ``+inf`` without obstacles, negative when overlapping.
    """
    xy = poses[..., :2]
    best = np.full(poses.shape[:-1], np.inf)
    if obstacles.n_points:
        best = np.sqrt(point_clearance_sq(xy, obstacles.points, method) + _EPS2)
    if obstacles.n_discs:
        t = (np.arange(poses.shape[1]) + 1.0) * dt
        best = np.minimum(best, np.min(disc_gaps(xy, obstacles, t, 0.0, sigma0, growth), axis=-1))
    return best - robot_radius


def disc_gaps(xy, obstacles: Obstacles, times, robot_radius: float, sigma0=0.0, growth=0.0):
    """``(N, T, K)`` gap from the robot disc at each position ``xy`` ``(N, T, 2)`` to each disc
    predicted ``times`` ``(T,)`` s ahead, m (what :func:`clearance` takes the minimum of)."""
    c = obstacles.disc_centers_at(times)  # (T, K, 2)
    d = np.sqrt(np.sum((xy[:, :, None, :] - c[None]) ** 2, axis=-1) + _EPS2)
    return d - obstacles.disc_radii_at(times, sigma0, growth)[None] - robot_radius


OBSTACLE_COLUMNS = 6  # [cx, cy, vx, vy, r, g] per row of obstacle_matrix


def obstacle_matrix(obstacles: Obstacles, k_points: int, k_discs: int, origin) -> np.ndarray:
    """Pack obstacles as the ``(k_points + k_discs, 6)`` rows ``[cx, cy, vx, vy, r, g]`` the
    CasADi forms use (``g`` the disc's own radius growth, m/s, :attr:`Obstacles.growth`): points
    first (static, radius 0, no growth), then discs, padded with far dummies.

    ``obstacles`` should already hold only the chosen nearest points/discs (see
    :meth:`Obstacles.nearest`); extra rows are cut.
    """
    o = np.asarray(origin, dtype=float)[:2]
    rows = np.zeros((k_points + k_discs, OBSTACLE_COLUMNS))
    rows[:, :2] = o + FAR
    p = obstacles.points[:k_points]
    rows[: p.shape[0], :2] = p
    nd = min(obstacles.n_discs, k_discs)
    rows[k_points : k_points + nd, :2] = obstacles.centers[:nd]
    rows[k_points : k_points + nd, 2:4] = obstacles.velocities[:nd]
    rows[k_points : k_points + nd, 4] = obstacles.radii[:nd]
    rows[k_points : k_points + nd, 5] = obstacles.growth[:nd]
    return rows


def obstacles_from_matrix(rows: np.ndarray) -> Obstacles:
    """Inverse of :func:`obstacle_matrix` (every row as a disc), for checks and tests."""
    rows = np.asarray(rows, dtype=float)
    return Obstacles(
        centers=rows[:, :2], velocities=rows[:, 2:4], radii=rows[:, 4], growth=rows[:, 5]
    )


def _softmin_np(x: np.ndarray, beta: float, axis: int) -> np.ndarray:
    m = np.min(x, axis=axis, keepdims=True)
    return np.squeeze(m, axis) - np.log(np.sum(np.exp(-beta * (x - m)), axis=axis)) / beta


def _softmin_ca(x, beta: float):
    """CasADi twin of :func:`_softmin_np` over a column vector (shifted by its minimum, so the
    exponentials cannot overflow)."""
    import casadi as ca

    m = ca.mmin(x)
    return m - ca.log(ca.sum1(ca.exp(-beta * (x - m)))) / beta


# ------------------------------------------------------------------------------------------------
# contexts
# ------------------------------------------------------------------------------------------------


@dataclass(eq=False)
class CriticContext:
    """A batch of candidate trajectories and what they are judged against (numpy).

    Attributes
    ----------
    poses : numpy.ndarray
        ``(N, T, 3)`` predicted poses after each step, m / rad.
    controls : numpy.ndarray
        ``(N, T, m)`` controls of each step, in the kinematic model's order: ``(v, omega)`` for a
        unicycle, ``(vx, vy, omega)`` for mecanum.
    u_current : numpy.ndarray
        ``(m,)`` command the robot is executing now (same order), the reference of step 0's change.
    start : numpy.ndarray
        ``(3,)`` current pose.
    goal : numpy.ndarray
        ``(2,)`` goal the trajectories aim at (a look-ahead point on the path), m.
    obstacles : Obstacles
        Obstacles in the world frame.
    dt : float
        Step, s.
    limits : KinematicLimits
        Limits (normalise the smoothness term, top speed of the speed term).
    robot_radius : float
        Robot disc radius, m.
    path : numpy.ndarray or None
        ``(K, 2)`` path polyline, m.
    clearance_method : str
        Passed to :func:`clearance`.
    disc_sigma0 : float
        Uncertainty of the discs' current positions, m (grows their radii in :attr:`gaps`).
    disc_growth : float
        Growth of that uncertainty with the prediction time, m/s.
    """

    poses: np.ndarray
    controls: np.ndarray
    u_current: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    obstacles: Obstacles
    dt: float
    limits: KinematicLimits
    robot_radius: float = 0.0
    path: np.ndarray | None = None
    clearance_method: str = "auto"
    disc_sigma0: float = 0.0
    disc_growth: float = 0.0
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return int(self.poses.shape[0])

    @cached_property
    def gaps(self) -> np.ndarray:
        """``(N, T)`` gap to the nearest obstacle surface at each pose, m (computed once)."""
        return clearance(
            self.poses,
            self.obstacles,
            self.dt,
            self.robot_radius,
            self.clearance_method,
            self.disc_sigma0,
            self.disc_growth,
        )

    @cached_property
    def start_gap(self) -> float:
        """Gap at the current pose, discs where they are now (grown by ``disc_sigma0``), m
        (negative when overlapping)."""
        g = clearance(
            self.start[None, None, :],
            self.obstacles,
            0.0,
            self.robot_radius,
            "scan",
            self.disc_sigma0,
        )
        return float(g[0, 0])

    @cached_property
    def prev_controls(self) -> np.ndarray:
        """``(N, T, m)`` control in force before each step (step 0: ``u_current``)."""
        u0 = np.broadcast_to(self.u_current, (self.n, 1, self.controls.shape[2]))
        return np.concatenate([u0, self.controls[:, :-1]], axis=1)


@dataclass(eq=False)
class SymContext:
    """One trajectory as CasADi expressions (what the NMPC optimises).

    Attributes
    ----------
    poses : casadi.SX or casadi.MX
        ``(T, 3)`` poses after each step.
    controls : casadi.SX or casadi.MX
        ``(T, m)`` controls.
    prev_controls : casadi.SX or casadi.MX
        ``(T, m)`` control in force before each step (row 0: the current command). In the NMPC
        these rows are state components, which keeps every cost term inside one stage.
    goal : casadi.SX or casadi.MX
        ``(2, 1)`` goal.
    obstacles : casadi.SX or casadi.MX
        ``(K, 6)`` rows ``[cx, cy, vx, vy, r, g]`` (see :func:`obstacle_matrix`).
    dt : float
        Step, s.
    limits : KinematicLimits
        Limits.
    robot_radius : float
        Robot disc radius, m.
    path : casadi.SX or casadi.MX or None
        ``(K, 2)`` path polyline.
    n_points : int
        How many of the first obstacle rows are static points (not grown, not moving); the
        rest are discs.
    disc_sigma0, disc_growth : float
        Disc prediction uncertainty (m, m/s), as in :class:`CriticContext`.
    """

    poses: object
    controls: object
    prev_controls: object
    goal: object
    obstacles: object
    dt: float
    limits: KinematicLimits
    robot_radius: float = 0.0
    path: object = None
    n_points: int = 0
    disc_sigma0: float = 0.0
    disc_growth: float = 0.0

    @property
    def horizon(self) -> int:
        return int(self.poses.shape[0])

    def gaps(self, t: int):
        """``(K, 1)`` gaps of pose ``t`` to every obstacle row (moved to time ``(t+1) dt``,
        disc rows grown by the uncertainty)."""
        return sym_gaps(
            self.poses[t, 0],
            self.poses[t, 1],
            self.obstacles,
            (t + 1) * self.dt,
            self.robot_radius,
            self.n_points,
            self.disc_sigma0,
            self.disc_growth,
        )


def disc_inflation(n_rows: int, n_static: int, time_s: float, sigma0: float, growth: float):
    """``(n_rows,)`` radius added to each obstacle row at ``time_s`` s: 0 for the first
    ``n_static`` rows (points), ``sigma0 + growth * time_s`` (m) for the disc rows."""
    out = np.zeros(n_rows)
    out[n_static:] = float(sigma0) + float(growth) * float(time_s)
    return out


def sym_gaps(
    x,
    y,
    obstacles,
    time_s: float,
    robot_radius: float,
    n_static: int = 0,
    sigma0: float = 0.0,
    growth: float = 0.0,
):
    """CasADi ``(K, 1)`` gaps of position ``(x, y)`` to obstacle rows ``[cx, cy, vx, vy, r, g]``
    predicted at ``time_s`` (the same formula as :func:`clearance`); each row's radius grows by
    ``g * time_s``, and rows after the first ``n_static`` also by ``sigma0 + growth * time_s``
    (m)."""
    import casadi as ca

    o = obstacles
    k = o.shape[0]
    cx = o[:, 0] + time_s * o[:, 2]
    cy = o[:, 1] + time_s * o[:, 3]
    d = ca.sqrt((ca.repmat(x, k, 1) - cx) ** 2 + (ca.repmat(y, k, 1) - cy) ** 2 + _EPS2)
    g = d - (o[:, 4] + time_s * o[:, 5]) - robot_radius
    if sigma0 or growth:
        g = g - ca.DM(disc_inflation(k, n_static, time_s, sigma0, growth))
    return g


# ------------------------------------------------------------------------------------------------
# base class
# ------------------------------------------------------------------------------------------------


class Critic(ABC):
    """Base class of cost terms: lower is better.

    Subclasses set :attr:`name` and implement :meth:`evaluate` (numpy batch) and
    :meth:`evaluate_casadi` (same formula on CasADi symbols). Use :meth:`score` /
    :meth:`casadi`, which multiply by :attr:`weight`.

    Parameters
    ----------
    weight : float
        Non-negative multiplier of the unweighted cost.
    """

    name: str = "critic"

    def __init__(self, weight: float = 1.0):
        if not (np.isfinite(weight) and weight >= 0):
            raise ValueError(f"{type(self).__name__}.weight must be >= 0, got {weight!r}")
        self.weight = float(weight)

    @abstractmethod
    def evaluate(self, ctx: CriticContext) -> np.ndarray:
        """Unweighted cost of each trajectory, ``(N,)``."""

    @abstractmethod
    def evaluate_casadi(self, sym: SymContext):
        """Unweighted cost of one symbolic trajectory (CasADi scalar), same formula."""

    def score(self, ctx: CriticContext) -> np.ndarray:
        """Weighted cost ``(N,)``."""
        return self.weight * self.evaluate(ctx)

    def casadi(self, sym: SymContext):
        """Weighted CasADi cost (scalar)."""
        return self.weight * self.evaluate_casadi(sym)

    def spec(self) -> dict:
        """This critic as a critic-list entry: ``{"name", "weight", **its parameters}``
        (:func:`build_critics` turns it back into an equal critic)."""
        out = {"name": self.name, "weight": self.weight}
        out.update({k: getattr(self, k) for k in critic_fields(type(self))})
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(weight={self.weight:g})"


# ------------------------------------------------------------------------------------------------
# registry: critics by name
# ------------------------------------------------------------------------------------------------

_REGISTRY: dict[str, type[Critic]] = {}


def register_critic(cls: type[Critic]) -> type[Critic]:
    """Class decorator: make a :class:`Critic` subclass listable by its ``name``.

    Its constructor's keyword arguments (besides ``weight``) are the fields an entry may set; the
    instance must keep each under the same attribute name (what :meth:`Critic.spec` reads).
    """
    if not (isinstance(cls, type) and issubclass(cls, Critic)) or inspect.isabstract(cls):
        raise TypeError(f"register_critic needs a concrete Critic subclass, got {cls!r}")
    other = _REGISTRY.get(cls.name)
    if other is not None and other is not cls:
        raise ValueError(f"critic name {cls.name!r} is taken by {other.__name__}")
    _REGISTRY[cls.name] = cls
    return cls


def critic_names() -> tuple[str, ...]:
    """Names of the registered critics, in registration order."""
    return tuple(_REGISTRY)


def critic_fields(cls: type[Critic]) -> dict:
    """``{parameter: default}`` of a critic class's constructor, ``weight`` excluded."""
    sig = inspect.signature(cls.__init__)
    return {
        n: p.default
        for n, p in sig.parameters.items()
        if n not in ("self", "weight") and p.kind is p.POSITIONAL_OR_KEYWORD
    }


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _check_field(name: str, key: str, value, default) -> None:
    """Type of one entry field, judged by its constructor default (the range checks are the
    constructor's own)."""
    if isinstance(default, bool):
        ok, what = isinstance(value, bool), "true or false"
    elif isinstance(default, str):
        ok, what = isinstance(value, str), "a string"
    elif default is None:
        ok, what = value is None or _is_real(value), "a number or null"
    else:
        ok, what = _is_real(value), "a number"
    if not ok:
        raise ConfigError(f"critic {name!r}: {key} must be {what}, got {value!r}")


def critic_from_spec(entry) -> Critic:
    """One critic from its entry ``{"name": ..., "weight": ..., **parameters}``.

    A :class:`Critic` instance is passed through unchanged.

    Raises
    ------
    core.errors.ConfigError
        Unknown name, unknown or mistyped field, missing or bad weight, or a parameter its
        constructor rejects; the one-line message names the critic and the field.
    """
    if isinstance(entry, Critic):
        return entry
    if not isinstance(entry, Mapping):
        raise ConfigError(f"critic entry must be a mapping with a 'name', got {entry!r}")
    name = entry.get("name")
    if name not in _REGISTRY:
        raise ConfigError(f"unknown critic {name!r}; known: {', '.join(critic_names())}")
    cls = _REGISTRY[name]
    fields = critic_fields(cls)
    unknown = [k for k in entry if k not in ("name", "weight") and k not in fields]
    if unknown:
        known = ", ".join(["weight", *fields])
        raise ConfigError(f"critic {name!r}: unknown field {unknown[0]!r}; known: {known}")
    if "weight" not in entry:
        raise ConfigError(f"critic {name!r}: weight is missing")
    w = entry["weight"]
    if not (_is_real(w) and math.isfinite(w) and w >= 0):
        raise ConfigError(f"critic {name!r}: weight must be a finite number >= 0, got {w!r}")
    kwargs = {k: v for k, v in entry.items() if k != "name"}
    for k, v in kwargs.items():
        if k != "weight":
            _check_field(name, k, v, fields[k])
    try:
        return cls(**kwargs)
    except ValueError as e:  # the constructor's range checks name the field
        raise ConfigError(f"critic {name!r}: {e}") from None


def build_critics(entries) -> list[Critic]:
    """Critics from a list of entries (see :func:`critic_from_spec`), in order.

    Raises
    ------
    core.errors.ConfigError
        Not a non-empty list, a bad entry, or a name listed twice (the cost terms are reported by
        name, so a second entry would hide the first).
    """
    if isinstance(entries, (str, bytes, Mapping)) or not hasattr(entries, "__iter__"):
        raise ConfigError(f"critics must be a list of critic entries, got {entries!r}")
    out = [critic_from_spec(e) for e in entries]
    if not out:
        raise ConfigError("critics: the list is empty (a controller needs a cost)")
    seen = set()
    for c in out:
        if c.name in seen:
            raise ConfigError(f"critic {c.name!r} is listed twice")
        seen.add(c.name)
    return out


# ------------------------------------------------------------------------------------------------
# critics
# ------------------------------------------------------------------------------------------------


@register_critic
class GoalDistanceCritic(Critic):
    """Distance of the predicted end point to the goal (paper Eqs. 9-11), m.

    ``sqrt(|p_T - goal|^2 + s^2) - s``; ``smoothing`` ``s`` (m) rounds the cone at the goal for
    the optimiser (0 = plain Euclidean distance, the paper's form).
    """

    name = "goal"

    def __init__(self, weight: float = 1.0, smoothing: float = 0.0):
        super().__init__(weight)
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ValueError(f"GoalDistanceCritic.smoothing must be >= 0, got {smoothing!r}")
        self.smoothing = float(smoothing)

    def evaluate(self, ctx):
        d = ctx.poses[:, -1, :2] - ctx.goal
        s2 = self.smoothing**2
        return np.sqrt(np.sum(d * d, axis=1) + s2 + _EPS2) - self.smoothing

    def evaluate_casadi(self, sym):
        import casadi as ca

        T = sym.horizon
        dx = sym.poses[T - 1, 0] - sym.goal[0]
        dy = sym.poses[T - 1, 1] - sym.goal[1]
        s2 = self.smoothing**2
        return ca.sqrt(dx**2 + dy**2 + s2 + _EPS2) - self.smoothing


@register_critic
class SmoothnessCritic(Critic):
    """Change of the commands over the horizon (paper Eq. 12), dimensionless.

    ``sum_t sum_j ((u_tj - u_(t-1)j) / du_max_j)^2`` with ``du_max = a_max * dt`` for the linear
    channels and ``alpha_max * dt`` for the yaw rate: each step's change is divided by the largest
    change the acceleration limits allow in one step, so every channel lies in ``[0, 1]`` per step
    (a DWA sample with constant controls scores at most 2, or 3 for mecanum). Step 0's change is
    measured from the command currently executed.
    """

    name = "smoothness"

    @staticmethod
    def _scale(limits: KinematicLimits, dt: float) -> np.ndarray:
        return control_steps(limits, dt)

    def evaluate(self, ctx):
        du = (ctx.controls - ctx.prev_controls) / self._scale(ctx.limits, ctx.dt)
        return np.sum(du * du, axis=(1, 2))

    def evaluate_casadi(self, sym):
        import casadi as ca

        sc = self._scale(sym.limits, sym.dt)
        du = (sym.controls - sym.prev_controls) @ ca.DM(np.diag(1.0 / sc))
        return ca.sum1(ca.sum2(du**2))


@register_critic
class GaussianClearanceCritic(Critic):
    """Preferred-distance clearance term (paper Eq. 14), dimensionless in ``[0, 1]``.

    Cost ``1 - exp(-((d - mu) / lambda)^2)`` where ``d`` is the gap to the nearest obstacle:
    zero at the preferred gap ``mu``, rising towards 1 nearer and (paper form) farther away.

    Parameters
    ----------
    weight : float
        Multiplier.
    mu : float
        Preferred gap, m.
    lam : float
        Width ``lambda`` of the Gaussian, m (> 0).
    one_sided : bool
        If True, gaps beyond ``mu`` cost 0 (only closeness is penalised); the paper's two-sided
        form also pulls the robot towards obstacles farther than ``mu``.
    aggregate : str
        ``"min"``: ``d`` is the smallest gap along the trajectory (paper); ``"mean"``: mean over
        the steps of each step's cost (a stage-wise sum, as the NMPC needs).
    softmin : float or None
        If set, the nearest obstacle of a pose is a soft minimum ``-log(sum exp(-b g)) / b``
        with this sharpness ``b`` (1/m) instead of the exact minimum (smooth for the optimiser).
    """

    name = "clearance"

    def __init__(
        self,
        weight: float = 1.0,
        mu: float = 0.5,
        lam: float = 0.3,
        one_sided: bool = False,
        aggregate: str = "min",
        softmin: float | None = None,
    ):
        super().__init__(weight)
        if not (np.isfinite(mu) and mu >= 0):
            raise ValueError(f"GaussianClearanceCritic.mu must be >= 0, got {mu!r}")
        if not (np.isfinite(lam) and lam > 0):
            raise ValueError(f"GaussianClearanceCritic.lam must be > 0, got {lam!r}")
        if aggregate not in ("min", "mean"):
            raise ValueError(f"GaussianClearanceCritic.aggregate must be min|mean: {aggregate!r}")
        if softmin is not None and not (np.isfinite(softmin) and softmin > 0):
            raise ValueError(f"GaussianClearanceCritic.softmin must be > 0, got {softmin!r}")
        self.mu, self.lam = float(mu), float(lam)
        self.one_sided, self.aggregate, self.softmin = bool(one_sided), aggregate, softmin

    def _cost_np(self, d):
        if self.one_sided:
            d = np.minimum(d, self.mu)
        with np.errstate(invalid="ignore"):
            c = 1.0 - np.exp(-(((d - self.mu) / self.lam) ** 2))
        return np.where(np.isinf(d), 1.0 - float(self.one_sided), c)

    def _pose_gaps_np(self, ctx) -> np.ndarray:
        if self.softmin is None:
            return ctx.gaps
        # soft minimum over every obstacle (points as discs of radius 0)
        rows = obstacle_matrix(ctx.obstacles, ctx.obstacles.n_points, ctx.obstacles.n_discs, (0, 0))
        if rows.shape[0] == 0:
            return np.full(ctx.poses.shape[:2], np.inf)
        t = (np.arange(ctx.poses.shape[1]) + 1.0) * ctx.dt
        c = rows[None, :, :2] + t[:, None, None] * rows[None, :, 2:4]
        xy = ctx.poses[..., :2]
        d = np.sqrt(np.sum((xy[:, :, None, :] - c[None]) ** 2, axis=-1) + _EPS2)
        g = d - (rows[:, 4] + t[:, None] * rows[:, 5]) - ctx.robot_radius
        n_pts = ctx.obstacles.n_points
        infl = [
            disc_inflation(rows.shape[0], n_pts, ti, ctx.disc_sigma0, ctx.disc_growth) for ti in t
        ]
        g = g - np.stack(infl)[None]
        return _softmin_np(g, self.softmin, axis=-1)

    def evaluate(self, ctx):
        g = self._pose_gaps_np(ctx)
        if self.aggregate == "min":
            return self._cost_np(np.min(g, axis=1))
        return np.mean(self._cost_np(g), axis=1)

    def _pose_gap_ca(self, sym, t):
        import casadi as ca

        g = sym.gaps(t)
        return ca.mmin(g) if self.softmin is None else _softmin_ca(g, self.softmin)

    def _cost_ca(self, d):
        import casadi as ca

        if self.one_sided:
            d = ca.fmin(d, self.mu)
        return 1.0 - ca.exp(-(((d - self.mu) / self.lam) ** 2))

    def evaluate_casadi(self, sym):
        import casadi as ca

        T = sym.horizon
        gaps = [self._pose_gap_ca(sym, t) for t in range(T)]
        if self.aggregate == "min":
            return self._cost_ca(ca.mmin(ca.vertcat(*gaps)))
        return sum(self._cost_ca(g) for g in gaps) / T


@register_critic
class HeadingCritic(Critic):
    """Angle between the predicted end heading and the direction from the end point to the goal
    (paper Eq. 15, classic DWA heading), rad.

    ``|angle_diff(atan2(goal - p_T), theta_T)|``; with ``smooth=True`` the cost is
    ``1 - cos(angle) * |d| / sqrt(|d|^2 + fade^2)`` instead (``d = goal - p_T``): the same
    minimiser far from the goal, differentiable everywhere, and fading out within about
    ``fade`` metres of the goal where the direction to it is undefined (for the optimiser).
    In the exact form the direction at the goal itself is ``atan2(0, 0) = 0``; controllers stop
    before that (goal tolerance).
    """

    name = "heading"

    def __init__(self, weight: float = 1.0, smooth: bool = False, fade: float = 0.0):
        super().__init__(weight)
        if not (np.isfinite(fade) and fade >= 0):
            raise ValueError(f"HeadingCritic.fade must be >= 0, got {fade!r}")
        self.smooth = bool(smooth)
        self.fade = float(fade)

    def evaluate(self, ctx):
        d = ctx.goal - ctx.poses[:, -1, :2]
        th = ctx.poses[:, -1, 2]
        if self.smooth:
            r = np.sqrt(np.sum(d * d, axis=1) + self.fade**2 + _EPS2)
            return 1.0 - (d[:, 0] * np.cos(th) + d[:, 1] * np.sin(th)) / r
        return np.abs(angle_diff(np.arctan2(d[:, 1], d[:, 0]), th))

    def evaluate_casadi(self, sym):
        import casadi as ca

        T = sym.horizon
        dx = sym.goal[0] - sym.poses[T - 1, 0]
        dy = sym.goal[1] - sym.poses[T - 1, 1]
        th = sym.poses[T - 1, 2]
        if self.smooth:
            r = ca.sqrt(dx**2 + dy**2 + self.fade**2 + _EPS2)
            return 1.0 - (dx * ca.cos(th) + dy * ca.sin(th)) / r
        a = ca.atan2(dy, dx) - th
        return ca.fabs(ca.atan2(ca.sin(a), ca.cos(a)))


@register_critic
class ObstacleInverseCritic(Critic):
    """Classic inverse-distance obstacle term (paper Eq. 13; PythonRobotics' obstacle cost), 1/m.

    ``1 / max(d_c, eps)`` with ``d_c`` the smallest distance from the robot *centre* to an
    obstacle surface along the trajectory (gap + robot radius). Collisions are cut off by the
    sampler, not here.
    """

    name = "obstacle"

    def __init__(self, weight: float = 1.0, eps: float = 1e-6):
        super().__init__(weight)
        if not (np.isfinite(eps) and eps > 0):
            raise ValueError(f"ObstacleInverseCritic.eps must be > 0, got {eps!r}")
        self.eps = float(eps)

    def evaluate(self, ctx):
        dc = np.min(ctx.gaps, axis=1) + ctx.robot_radius
        return 1.0 / np.maximum(dc, self.eps)

    def evaluate_casadi(self, sym):
        import casadi as ca

        g = ca.vertcat(*[ca.mmin(sym.gaps(t)) for t in range(sym.horizon)])
        return 1.0 / ca.fmax(ca.mmin(g) + sym.robot_radius, self.eps)


@register_critic
class SpeedCritic(Critic):
    """Classic DWA velocity term: ``v_max - v`` of the last step's forward speed, m/s."""

    name = "speed"

    def evaluate(self, ctx):
        return ctx.limits.v_max - ctx.controls[:, -1, 0]

    def evaluate_casadi(self, sym):
        return sym.limits.v_max - sym.controls[sym.horizon - 1, 0]


@njit(cache=True)
def _min_seg_d2_scan(x, y, a, ab, l2):  # pragma: no cover - compiled
    out = np.empty(x.size)
    for i in range(x.size):
        b = np.inf
        for j in range(a.shape[0]):
            px = x[i] - a[j, 0]
            py = y[i] - a[j, 1]
            t = (px * ab[j, 0] + py * ab[j, 1]) / l2[j]
            t = min(max(t, 0.0), 1.0)
            qx = px - t * ab[j, 0]
            qy = py - t * ab[j, 1]
            d = qx * qx + qy * qy
            if d < b:
                b = d
        out[i] = b
    return out


def path_distance_sq(xy: np.ndarray, path: np.ndarray) -> np.ndarray:
    """``(...)`` squared distance of positions ``(..., 2)`` to a polyline ``(K >= 2, 2)``
    (compiled scan over segments; equals the minimum of :func:`_seg_dist_sq_np`)."""
    a = np.ascontiguousarray(path[:-1], dtype=float)
    ab = np.ascontiguousarray(path[1:] - path[:-1], dtype=float)
    l2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    x = np.ascontiguousarray(xy[..., 0], dtype=float).ravel()
    y = np.ascontiguousarray(xy[..., 1], dtype=float).ravel()
    return _min_seg_d2_scan(x, y, a, ab, l2).reshape(xy.shape[:-1])


def _seg_dist_sq_np(xy: np.ndarray, path: np.ndarray) -> np.ndarray:
    """``(..., K-1)`` squared distances of positions to each path segment."""
    a, b = path[:-1], path[1:]
    ab = b - a
    l2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    ap = xy[..., None, :] - a
    t = np.clip(np.sum(ap * ab, axis=-1) / l2, 0.0, 1.0)
    q = ap - t[..., None] * ab
    return np.sum(q * q, axis=-1)


@register_critic
class PathDistanceCritic(Critic):
    """Mean distance of the predicted poses to the path polyline (A* waypoints), m.

    Zero without a path. ``softmin`` (1/m) replaces the minimum over segments by a soft minimum,
    and ``smoothing`` ``s`` (m) rounds the distance ``d`` to ``sqrt(d^2 + s^2) - s`` (the cone
    on the path itself would otherwise stall a Newton-type optimiser); both are for the NMPC.
    A one-point path is treated as a point.
    """

    name = "path"

    def __init__(self, weight: float = 1.0, softmin: float | None = None, smoothing: float = 0.0):
        super().__init__(weight)
        if softmin is not None and not (np.isfinite(softmin) and softmin > 0):
            raise ValueError(f"PathDistanceCritic.softmin must be > 0, got {softmin!r}")
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ValueError(f"PathDistanceCritic.smoothing must be >= 0, got {smoothing!r}")
        self.softmin = softmin
        self.smoothing = float(smoothing)

    @staticmethod
    def _poly(path):
        return np.vstack([path, path[-1:]]) if path.shape[0] == 1 else path

    def evaluate(self, ctx):
        if ctx.path is None:
            return np.zeros(ctx.n)
        poly = self._poly(ctx.path)
        s2 = self.smoothing**2
        if self.softmin is None:
            m = np.sqrt(path_distance_sq(ctx.poses[..., :2], poly) + s2 + _EPS2) - self.smoothing
        else:
            d = np.sqrt(_seg_dist_sq_np(ctx.poses[..., :2], poly) + s2 + _EPS2) - self.smoothing
            m = _softmin_np(d, self.softmin, -1)
        return np.mean(m, axis=1)

    def evaluate_casadi(self, sym):
        import casadi as ca

        if sym.path is None:
            return ca.DM(0.0)
        P = sym.path
        if P.shape[0] == 1:
            P = ca.vertcat(P, P)
        a, b = P[:-1, :], P[1:, :]
        ab = b - a
        l2 = ca.fmax(ca.sum2(ab**2), 1e-18)
        k = a.shape[0]
        total = 0
        for t in range(sym.horizon):
            p = ca.repmat(sym.poses[t, :2], k, 1)
            ap = p - a
            s = ca.fmin(ca.fmax(ca.sum2(ap * ab) / l2, 0.0), 1.0)
            q = ap - ca.repmat(s, 1, 2) * ab
            d = ca.sqrt(ca.sum2(q**2) + self.smoothing**2 + _EPS2) - self.smoothing
            total += ca.mmin(d) if self.softmin is None else _softmin_ca(d, self.softmin)
        return total / sym.horizon


@register_critic
class DynamicClearanceCritic(Critic):
    """Clearance to the moving discs where they will be, dimensionless.

    Each disc is moved at constant velocity to the time ``t_k = (k + 1) dt`` of pose ``k`` and
    grown to ``r_k = radius + sigma0 + growth * t_k`` (its position is less certain the further
    ahead it is predicted); with ``g_kj`` the gap of pose ``k`` to disc ``j``, the cost is
    ``(1/T) sum_k sum_j (max(mu - g_kj, 0) / mu)^2``: 0 while every disc stays ``mu`` away, 1 per
    step in contact, growing further with the overlap. A disc crossing ahead that will have
    moved on costs little; one coming at the robot costs a lot, though both may be as near now.
    Static points are left to the other clearance critics.

    Parameters
    ----------
    weight : float
        Multiplier.
    mu : float
        Gap below which a disc costs, m (> 0).
    sigma0 : float
        Uncertainty of a disc's current position, m (>= 0).
    growth : float
        Growth of that uncertainty with the prediction time, m/s (>= 0).
    """

    name = "dynamic_clearance"

    def __init__(
        self, weight: float = 1.0, mu: float = 0.5, sigma0: float = 0.0, growth: float = 0.0
    ):
        super().__init__(weight)
        if not (np.isfinite(mu) and mu > 0):
            raise ValueError(f"DynamicClearanceCritic.mu must be > 0, got {mu!r}")
        for n, v in (("sigma0", sigma0), ("growth", growth)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"DynamicClearanceCritic.{n} must be >= 0, got {v!r}")
        self.mu, self.sigma0, self.growth = float(mu), float(sigma0), float(growth)

    def evaluate(self, ctx):
        o = ctx.obstacles
        T = ctx.poses.shape[1]
        if not o.n_discs:
            return np.zeros(ctx.n)
        t = (np.arange(T) + 1.0) * ctx.dt
        c = o.disc_centers_at(t)  # (T, K, 2)
        d = np.sqrt(np.sum((ctx.poses[:, :, None, :2] - c[None]) ** 2, axis=-1) + _EPS2)
        g = d - o.disc_radii_at(t, self.sigma0, self.growth)[None] - ctx.robot_radius
        h = np.maximum(self.mu - g, 0.0) / self.mu
        return np.sum(h * h, axis=(1, 2)) / T

    def evaluate_casadi(self, sym):
        import casadi as ca

        o = sym.obstacles[sym.n_points :, :]
        if o.shape[0] == 0:
            return ca.DM(0.0)
        total = 0
        for t in range(sym.horizon):
            g = sym_gaps(
                sym.poses[t, 0],
                sym.poses[t, 1],
                o,
                (t + 1) * sym.dt,
                sym.robot_radius,
                0,
                self.sigma0,
                self.growth,
            )
            h = ca.fmax(self.mu - g, 0.0) / self.mu
            total += ca.sumsqr(h)
        return total / sym.horizon


@dataclass(frozen=True)
class CostWeights:
    """The paper's evaluation function G = alpha*goal + beta*smoothness + gamma*clearance +
    delta*heading (Eq. 8, as costs) plus a path-following term: the cost the improved DWA
    samples and the NMPC optimises (their parameter sets extend this one).

    Attributes
    ----------
    alpha : float
        Weight of the end-point goal distance (Eqs. 9-11), 1/m.
    beta : float
        Weight of the normalised smoothness term (Eq. 12).
    gamma : float
        Weight of the Gaussian clearance term (Eq. 14).
    delta : float
        Weight of the heading term (Eq. 15), 1/rad.
    path_weight : float
        Weight of the mean distance to the A* path, 1/m.
    mu : float
        Preferred gap to obstacles, m (Eq. 14).
    lam : float
        Width of the clearance Gaussian, m (Eq. 14).
    one_sided : bool
        Clearance only penalises gaps below ``mu`` (the paper's form is two-sided).
    dynamic_weight : float
        Weight of the time-aware clearance to the moving discs
        (:class:`DynamicClearanceCritic`; 0 leaves it out).
    dynamic_mu : float
        Gap below which a predicted disc costs, m.
    disc_sigma0 : float
        Uncertainty of a disc's current position, m: the discs' radii grow to
        ``radius + disc_sigma0 + disc_growth * t`` at a prediction ``t`` s ahead, in the dynamic
        clearance term and in every gap the controllers check (admissibility, constraints).
    disc_growth : float
        Growth of that uncertainty with the prediction time, m/s.
    """

    alpha: float = 1.0
    beta: float = 0.05
    gamma: float = 0.5
    delta: float = 0.3
    path_weight: float = 0.5
    mu: float = 0.4
    lam: float = 0.25
    one_sided: bool = True
    dynamic_weight: float = 0.5
    dynamic_mu: float = 0.4
    disc_sigma0: float = 0.02
    disc_growth: float = 0.05

    def __post_init__(self):
        check_positive(self, "lam", "dynamic_mu")
        check_nonneg(self, "alpha", "beta", "gamma", "delta", "path_weight", "mu")
        check_nonneg(self, "dynamic_weight", "disc_sigma0", "disc_growth")

    def critics(self, smooth: bool = False) -> list[Critic]:
        """The critic set; ``smooth=True`` gives the differentiable variants the NMPC uses
        (stage-wise mean clearance with a soft minimum, cosine heading fading out within 0.3 m of
        the goal, goal cone rounded over 0.05 m, path distance soft-minimised over segments and
        rounded over 0.1 m). The dynamic clearance term comes last, when its weight is > 0."""
        out = [
            GoalDistanceCritic(self.alpha, smoothing=0.05 if smooth else 0.0),
            SmoothnessCritic(self.beta),
            GaussianClearanceCritic(
                self.gamma,
                mu=self.mu,
                lam=self.lam,
                one_sided=self.one_sided,
                aggregate="mean" if smooth else "min",
                softmin=20.0 if smooth else None,
            ),
            HeadingCritic(self.delta, smooth=smooth, fade=0.3 if smooth else 0.0),
            PathDistanceCritic(
                self.path_weight,
                softmin=20.0 if smooth else None,
                smoothing=0.1 if smooth else 0.0,
            ),
        ]
        if self.dynamic_weight > 0:
            out.append(
                DynamicClearanceCritic(
                    self.dynamic_weight,
                    mu=self.dynamic_mu,
                    sigma0=self.disc_sigma0,
                    growth=self.disc_growth,
                )
            )
        return out


def total_cost(critics, ctx: CriticContext) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Sum of the weighted critic costs ``(N,)`` and each critic's weighted ``(N,)`` term."""
    terms = {c.name: c.score(ctx) for c in critics}
    total = np.zeros(ctx.n)
    for v in terms.values():
        total = total + v
    return total, terms


__all__ = [
    "FAR",
    "CostWeights",
    "Critic",
    "CriticContext",
    "DynamicClearanceCritic",
    "GaussianClearanceCritic",
    "GoalDistanceCritic",
    "HeadingCritic",
    "ObstacleInverseCritic",
    "PathDistanceCritic",
    "SmoothnessCritic",
    "SpeedCritic",
    "SymContext",
    "build_critics",
    "clearance",
    "critic_fields",
    "critic_from_spec",
    "critic_names",
    "disc_gaps",
    "disc_inflation",
    "OBSTACLE_COLUMNS",
    "obstacle_matrix",
    "obstacles_from_matrix",
    "path_distance_sq",
    "point_clearance_sq",
    "register_critic",
    "sym_gaps",
    "total_cost",
]
