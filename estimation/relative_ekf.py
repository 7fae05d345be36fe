"""Relative-pose EKF: the pose of a neighbour ``j`` in robot ``i``'s body frame.

State ``s = [x, y, theta]`` (m, m, rad) is the pose of ``j`` expressed in ``i``'s frame. Both robots
move; over a step of ``dt`` seconds each robot ``r`` travels ``d_r = v_r dt`` along the chord at half
its turn ``phi_r = omega_r dt`` (midpoint unicycle model), giving the body-frame increment
``delta_r = [d cos(phi/2), d sin(phi/2), phi]``. The relative pose then evolves exactly as

    s' = (-)delta_i (+) s (+) delta_j

(``(+)``/``(-)`` are SE(2) composition/inversion). Odometry noise is placed on ``(d_r, phi_r)`` of
each robot with variances that grow with the motion (see :class:`RelativeEKFParams`).

Measurements
------------
- ``i`` detects ``j``: range and bearing of ``j``'s centre in ``i``'s frame,
  ``h = [|p|, atan2(y, x)]``.
- ``j`` detects ``i``: range and bearing of ``i`` in ``j``'s frame,
  ``h = [|p|, wrap(atan2(y, x) + pi - theta)]``; together with the first it makes ``theta``
  observable.
- a relative heading ``h = theta`` (e.g. from the detected shape of ``j``).

Policies
--------
- Gating: an update whose normalised innovation squared (NIS) exceeds the chi-square quantile
  ``gate_probability`` (2 dof, 1 dof for heading) is rejected and counted.
- Time: the filter keeps its time. A measurement older than the filter time is dropped and counted
  (no buffering: detections are rare and a late one carries little). One newer than the filter time
  first predicts forward, holding the last odometry (zero-order hold). Several measurements at the
  same time are all applied; an exact repeat (same kind, time and values) is dropped as a duplicate.
- Invalid measurements (NaN, non-positive range) are rejected and counted, never raised.
- Robust band (``inflate_probability``, off by default): an update whose NIS lies between the
  band's quantile and the gate is applied with ``lambda R``, ``lambda`` chosen so that its NIS
  falls to the band's quantile; counted as ``inflated``. The hard gate stays the outer guard.
- Correlated detections (``detection_correlation_time``, off by default): a detection soon after
  the last applied one of its kind has its covariance scaled up by ``tau / dt``.
- Second-order detection term (``second_order``, off by default): ``1/2 tr(H_a P H_b P)`` of the
  range/bearing Hessians is added to the detection covariance, so an update from a wide
  position prior does not claim more than the curved model gives.
- Heading drift (``heading_drift``, off by default): the heading variance also grows with the
  square of the time since the heading was last observed (a turn-rate error that holds over a
  long detection gap). Second-order motion term (``second_order_motion``, off by default): the
  radial spread a heading error gives ``j``'s displacement since then, which the linearised
  prediction leaves out.
- Restart hypotheses (``restart_misassociation_probability``, off by default): a restart keeps
  the old track as a second hypothesis, weighted by each later detection's likelihood; the
  filter reports their moment-matched mixture until one is pruned.
- Lost track: after ``reinit_after`` consecutive gated detections of ``j`` by ``i`` the filter
  restarts its position from the latest detection (heading mean kept, variance widened, or the
  heading of a two-way pair within ``reinit_pair_window``). With ``lost_after`` a run of gated
  detections of either kind marks the track lost: detections of ``i`` by ``j`` are held back
  and the next detection of ``j`` by ``i`` restarts it. MRCLAM's calibrated parameters
  (``estimation.datasets.mrclam.MRCLAM_PARAMS``, from :mod:`estimation.calibration`) turn all
  of these on; the defaults keep the simulated missions' filter as it was.

Two implementations share the models and the policies: :class:`RelativeEKF` runs the predict and
update of filterpy's ``ExtendedKalmanFilter`` (the reference, Joseph-form covariance update) and
:class:`LeanRelativeEKF` the same maths in scalar arithmetic (the fast path, ``P - K S K^T``
update); both agree to rounding. :class:`RelativeLocalizer` is a bank of one
filter per neighbour (neighbours are independent given ``i``'s odometry; the bank neglects the
cross-correlation through ``i``'s shared odometry noise, which only matters for neighbour-to-
neighbour relative poses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ConfigError
from chainscout.core.validation import check_nonneg, check_positive

#: Measurement kinds.
OBSERVER = "observer"  # i detects j
TARGET = "target"  # j detects i
HEADING = "heading"  # relative heading of j in i's frame
KINDS = (OBSERVER, TARGET, HEADING)


@dataclass(frozen=True)
class RelativeEKFParams:
    """Noise and policy parameters of the relative EKF.

    Odometry noise on each robot's step ``(d, phi)`` (travel, turn) follows the odometry model of
    Thrun et al. written per unit of motion so that it does not depend on the step size:
    ``var(d) = alpha1 |d| + alpha2 |phi| + q_trans dt`` and
    ``var(phi) = alpha3 |d| + alpha4 |phi| + q_rot dt``.

    Attributes
    ----------
    alpha1 : float
        Travel variance per metre travelled, m^2/m.
    alpha2 : float
        Travel variance per radian turned, m^2/rad.
    alpha3 : float
        Turn variance per metre travelled, rad^2/m.
    alpha4 : float
        Turn variance per radian turned, rad^2/rad.
    q_trans : float
        Travel variance per second regardless of motion (slip while standing), m^2/s.
    q_rot : float
        Turn variance per second regardless of motion, rad^2/s.
    range_sigma : float
        Standard deviation of a detection's range at zero range, m.
    range_sigma_per_m : float
        Growth of the range standard deviation with the measured range ``r``, m/m: the range
        variance is ``range_sigma^2 + (range_sigma_per_m r)^2`` (0 keeps it constant).
    bearing_sigma : float
        Standard deviation of a detection's bearing, rad.
    heading_sigma : float
        Standard deviation of a relative heading measurement, rad.
    detection_correlation_time : float
        Time over which detection errors stay correlated (the same geometry gives the same
        error), s. A range/bearing detection that follows the last applied one of its kind by
        ``dt < detection_correlation_time`` has its covariance multiplied by
        ``detection_correlation_time / dt``, so a burst carries about one independent
        detection per correlation time instead of one per sample. 0 treats detections as white.
    second_order : bool
        Add the second-order term of the range/bearing model to the measurement covariance
        (``R + 1/2 tr(H_a P H_b P)`` with ``H_a`` the Hessians over the position, as in the
        Gaussian second-order filter): when the position is uncertain compared with the range
        the linearised update would claim too much, most of all for a bearing.
    gate_probability : float
        Chi-square quantile of the NIS gate in (0, 1); 1.0 disables gating.
    inflate_probability : float or None
        Robust band inside the gate: an update whose NIS lies between this chi-square quantile
        and the gate's is applied with its measurement covariance inflated (``lambda R``, the
        ``lambda >= 1`` that brings the NIS down to this quantile), so one outlier moves the
        estimate a little and barely shrinks the covariance. ``None`` disables the band.
    init_heading_sigma : float
        Heading standard deviation when a filter starts from a single detection, rad.
    reinit_after : int
        After this many consecutive gated detections of ``j`` by ``i`` the track counts as lost
        and restarts from the latest one (0 disables).
    reinit_heading_sigma : float
        On such a restart, unless a detection of ``i`` by ``j`` pairs with it (see
        ``reinit_pair_window``), the heading keeps its mean and its standard deviation becomes at
        least this, rad.
    lost_after : int
        After this many consecutive gated range/bearing detections of either kind the track
        counts as lost (0 disables): the next detection of ``j`` by ``i`` re-initialises it
        without the gate, and detections of ``i`` by ``j`` are held back until then (they cannot
        place ``j``). ``reinit_after`` still restarts on a run of gated detections of ``j``.
    reinit_pair_window : float
        A re-initialisation takes the heading from the two-way pair (``i``'s detection of ``j``
        and ``j``'s latest of ``i``) when the latter is at most this old, s; the heading
        variance then adds the turn of both robots over the gap (held odometry). 0 disables.
    heading_drift : float
        Variance of each robot's slowly varying turn-rate error, (rad/s)^2 (0 disables). The
        white turn noise above grows the heading variance linearly in time; a turn-rate error
        that holds over a detection gap grows it with the square of the gap, so the relative
        heading variance gains ``2 heading_drift ((t + dt)^2 - t^2)`` over a step, ``t`` the
        time since the heading was last observed (an applied detection of ``i`` by ``j``, a
        heading measurement or a restart).
    second_order_motion : bool
        Add the radial spread a heading error gives ``j``'s own displacement ``D`` since the
        heading was last seen: rotated by a Gaussian error of variance ``v`` (``P[2, 2]``) the
        displacement's spread along itself is ``|D|^2 (1/2 (1 + e^{-2v}) - e^{-v})`` (about
        ``v^2 |D|^2 / 2``, bounded by ``|D|^2 / 2``), which the linearised prediction, keeping
        only the spread across ``D``, leaves out; its growth is added to the position
        covariance along ``D``. Matters once the heading is uncertain to tenths of a radian
        over metres of travel (long one-way gaps).
    restart_misassociation_probability : float
        Prior probability, in [0, 1), that the gated burst which restarts a track is a wrong
        association rather than a lost track (0 replaces the old track outright). Otherwise the
        old track is kept as a second hypothesis with this weight; both are predicted and
        updated, the weights follow each detection's likelihood under each, and the filter
        reports their moment-matched mixture (so the disagreement widens the covariance) until
        one falls below ``hypothesis_prune`` and is dropped.
    hypothesis_prune : float
        Weight below which a restart hypothesis is dropped, in (0, 0.5).
    time_tolerance : float
        Times closer than this count as equal, s.
    """

    alpha1: float = 0.01
    alpha2: float = 0.0005
    alpha3: float = 0.005
    alpha4: float = 0.02
    q_trans: float = 1e-6
    q_rot: float = 1e-6
    range_sigma: float = 0.05
    range_sigma_per_m: float = 0.0
    bearing_sigma: float = 0.02
    heading_sigma: float = 0.1
    detection_correlation_time: float = 0.0
    second_order: bool = False
    gate_probability: float = 0.997
    inflate_probability: float | None = None
    init_heading_sigma: float = math.pi
    reinit_after: int = 3
    reinit_heading_sigma: float = 0.5
    lost_after: int = 0
    reinit_pair_window: float = 0.0
    heading_drift: float = 0.0
    second_order_motion: bool = False
    restart_misassociation_probability: float = 0.0
    hypothesis_prune: float = 1e-3
    time_tolerance: float = 1e-6

    def __post_init__(self):
        check_nonneg(
            self,
            *("alpha1", "alpha2", "alpha3", "alpha4", "q_trans", "q_rot", "time_tolerance"),
            *("range_sigma_per_m", "reinit_pair_window", "detection_correlation_time"),
            "heading_drift",
            error=ConfigError,
        )
        m = self.restart_misassociation_probability
        if not (math.isfinite(m) and 0 <= m < 1):
            raise ConfigError(
                f"RelativeEKFParams.restart_misassociation_probability must be in [0, 1), got {m!r}"
            )
        h = self.hypothesis_prune
        if not (math.isfinite(h) and 0 < h < 0.5):
            raise ConfigError(f"RelativeEKFParams.hypothesis_prune must be in (0, 0.5), got {h!r}")
        for name in ("reinit_after", "lost_after"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise ConfigError(f"RelativeEKFParams.{name} must be an int >= 0, got {v!r}")
        check_positive(
            self,
            *("range_sigma", "bearing_sigma", "heading_sigma"),
            *("init_heading_sigma", "reinit_heading_sigma"),
            error=ConfigError,
        )
        g = self.gate_probability
        if not (np.isfinite(g) and 0 < g <= 1):
            raise ConfigError(f"RelativeEKFParams.gate_probability must be in (0, 1], got {g!r}")
        a = self.inflate_probability
        if a is not None and not (np.isfinite(a) and 0 < a < g):
            raise ConfigError(
                f"RelativeEKFParams.inflate_probability must be in (0, gate_probability={g}), "
                f"got {a!r}"
            )

    def inflate_gate(self, dof: int) -> float:
        """NIS above which an update is inflated (``inf`` without the robust band)."""
        a = self.inflate_probability
        return math.inf if a is None else float(chi2.ppf(a, dof))

    def gate(self, dof: int) -> float:
        """NIS threshold for a measurement of ``dof`` dimensions (``inf`` when disabled)."""
        return (
            math.inf if self.gate_probability >= 1 else float(chi2.ppf(self.gate_probability, dof))
        )

    def detection_cov(self, r: float = 0.0) -> np.ndarray:
        """Range/bearing covariance ``(2, 2)`` of a detection at range ``r`` m, m^2 and rad^2."""
        return np.diag(
            [self.range_sigma**2 + (self.range_sigma_per_m * r) ** 2, self.bearing_sigma**2]
        )


@dataclass(frozen=True, eq=False)
class RelativeEstimate:
    """Pose of a neighbour in the observer's frame with its covariance.

    Attributes
    ----------
    pose : numpy.ndarray
        ``(3,)`` ``[x, y, theta]``, m, m, rad.
    cov : numpy.ndarray
        ``(3, 3)`` covariance, SI units squared.
    time : float
        Time of the estimate, s.
    """

    pose: np.ndarray
    cov: np.ndarray
    time: float


@dataclass(frozen=True)
class UpdateResult:
    """Outcome of one measurement.

    Attributes
    ----------
    status : str
        ``accepted``, ``inflated`` (applied with an inflated covariance, the robust band),
        ``gated``, ``reinitialised`` (the track restarted from it), ``held`` (a detection of
        ``i`` by ``j`` while the track is lost), ``stale``, ``duplicate`` or ``invalid``.
    nis : float
        Normalised innovation squared (NaN when not computed).
    """

    status: str
    nis: float = math.nan

    @property
    def accepted(self) -> bool:
        """The measurement was applied to the state (also with an inflated covariance)."""
        return self.status in ("accepted", "inflated")


@dataclass
class FilterStats:
    """Counters of what happened to the inputs of one filter."""

    predictions: int = 0
    accepted: int = 0
    gated: int = 0
    stale: int = 0
    duplicate: int = 0
    invalid: int = 0
    stale_odometry: int = 0
    reinitialised: int = 0
    inflated: int = 0  # applied in the robust band, covariance inflated
    lost: int = 0  # times the track was declared lost (``lost_after``)
    held: int = 0  # detections of i by j held back while lost
    reverted: int = 0  # restarts undone: the kept old hypothesis won
    nis: list = field(default_factory=list)  # NIS of accepted updates, in order
    nis_kind: list = field(default_factory=list)


# --- models (pure functions) ------------------------------------------------------------------


def increment(v: float, omega: float, dt: float) -> tuple[float, float, float]:
    """Body-frame increment ``(dx, dy, dtheta)`` of a unicycle over ``dt`` (midpoint model)."""
    d = v * dt
    phi = omega * dt
    h = 0.5 * phi
    return d * math.cos(h), d * math.sin(h), phi


def motion_model(s, u):
    """Propagate the relative pose by one step of both robots' odometry.

    Parameters
    ----------
    s : array_like
        ``(3,)`` relative pose of ``j`` in ``i``'s frame.
    u : array_like
        ``(5,)`` ``[v_i, omega_i, v_j, omega_j, dt]``, m/s, rad/s, s.

    Returns
    -------
    s_new : numpy.ndarray
        ``(3,)`` propagated pose, heading wrapped.
    F : numpy.ndarray
        ``(3, 3)`` Jacobian with respect to ``s``.
    G : numpy.ndarray
        ``(3, 4)`` Jacobian with respect to ``[d_i, phi_i, d_j, phi_j]`` (travel m, turn rad).
    """
    x_new, f02, f12, ca, sa, g = _motion_scalars(
        float(s[0]), float(s[1]), float(s[2]), *(float(a) for a in u)
    )
    F = np.array([[ca, sa, f02], [-sa, ca, f12], [0.0, 0.0, 1.0]])
    G = np.array([g[0:4], g[4:8], [0.0, -1.0, 0.0, 1.0]])
    return np.array(x_new), F, G


def _motion_scalars(x, y, th, vi, wi, vj, wj, dt):
    """Scalar core of :func:`motion_model`: new pose, ``F[0,2]``, ``F[1,2]``, ``cos/sin phi_i``
    and the first two rows of ``G`` (8 floats, row-major)."""
    di, pi_ = vi * dt, wi * dt
    dj, pj = vj * dt, wj * dt
    ci, si = math.cos(0.5 * pi_), math.sin(0.5 * pi_)
    cj, sj = math.cos(0.5 * pj), math.sin(0.5 * pj)
    ax, ay = di * ci, di * si
    bx, by = dj * cj, dj * sj
    ct, st = math.cos(th), math.sin(th)
    # w = p + R(theta) b - a, then rotate by -phi_i
    wx = x + ct * bx - st * by - ax
    wy = y + st * bx + ct * by - ay
    ca, sa = math.cos(pi_), math.sin(pi_)
    nx = ca * wx + sa * wy
    ny = -sa * wx + ca * wy
    nth = th + pj - pi_
    if not -math.pi <= nth < math.pi:  # skip the array round trip when already wrapped
        nth = wrap_angle(nth)
    # d w / d theta = R'(theta) b
    dwx = -st * bx - ct * by
    dwy = ct * bx - st * by
    f02 = ca * dwx + sa * dwy
    f12 = -sa * dwx + ca * dwy
    # robot i: s'_xy = R(-phi_i)(... - a(d_i, phi_i)); d/d a_theta = [s'_y, -s'_x]
    dax_dp = -0.5 * di * si
    day_dp = 0.5 * di * ci
    # robot j: d s'_xy / d b_xy = R(theta - phi_i)
    cr, sr = math.cos(th - pi_), math.sin(th - pi_)
    dbx_dp = -0.5 * dj * sj
    dby_dp = 0.5 * dj * cj
    g = (
        -(ca * ci + sa * si),
        -(ca * dax_dp + sa * day_dp) + ny,
        cr * cj - sr * sj,
        cr * dbx_dp - sr * dby_dp,
        -(-sa * ci + ca * si),
        -(-sa * dax_dp + ca * day_dp) - nx,
        sr * cj + cr * sj,
        sr * dbx_dp + cr * dby_dp,
    )
    return (nx, ny, nth), f02, f12, ca, sa, g


def motion_noise(u, params: RelativeEKFParams) -> np.ndarray:
    """Covariance ``(4, 4)`` of ``[d_i, phi_i, d_j, phi_j]`` for one step ``u`` (see params)."""
    vi, wi, vj, wj, dt = (float(a) for a in u)
    out = np.zeros((4, 4))
    for k, (v, w) in enumerate(((vi, wi), (vj, wj))):
        d, p = abs(v * dt), abs(w * dt)
        out[2 * k, 2 * k] = params.alpha1 * d + params.alpha2 * p + params.q_trans * dt
        out[2 * k + 1, 2 * k + 1] = params.alpha3 * d + params.alpha4 * p + params.q_rot * dt
    return out


def measurement_model(kind: str, s):
    """Predicted measurement and its Jacobian.

    Parameters
    ----------
    kind : str
        ``observer`` (i sees j: range, bearing), ``target`` (j sees i: range, bearing) or
        ``heading``.
    s : array_like
        ``(3,)`` relative pose.

    Returns
    -------
    z : numpy.ndarray
        ``(2,)`` or ``(1,)`` predicted measurement.
    H : numpy.ndarray
        ``(2, 3)`` or ``(1, 3)`` Jacobian.
    """
    x, y, th = float(s[0]), float(s[1]), float(s[2])
    if kind == HEADING:
        return np.array([th]), np.array([[0.0, 0.0, 1.0]])
    r2 = x * x + y * y
    r = math.sqrt(r2)
    if r < 1e-9:
        raise ValueError("measurement_model: robots coincide, range/bearing undefined")
    b = math.atan2(y, x)
    if kind == OBSERVER:
        return np.array([r, b]), np.array([[x / r, y / r, 0.0], [-y / r2, x / r2, 0.0]])
    if kind == TARGET:
        return (
            np.array([r, wrap_angle(b + math.pi - th)]),
            np.array([[x / r, y / r, 0.0], [-y / r2, x / r2, -1.0]]),
        )
    raise ValueError(f"measurement_model: unknown kind {kind!r}; expected one of {KINDS}")


def residual(a, b) -> np.ndarray:
    """Measurement difference ``a - b`` with the angle component wrapped (last entry)."""
    d = np.subtract(a, b)
    d[-1] = wrap_angle(d[-1])
    return d


def pose_from_detections(z_ij, z_ji=None, params: RelativeEKFParams | None = None):
    """Initial relative pose and an honest covariance from detections.

    Parameters
    ----------
    z_ij : array_like
        ``(2,)`` range, bearing of ``j`` seen by ``i``.
    z_ji : array_like, optional
        ``(2,)`` range, bearing of ``i`` seen by ``j`` at about the same time; without it the
        heading is unknown (``init_heading_sigma``).
    params : RelativeEKFParams, optional
        Detection noise.

    Returns
    -------
    pose : numpy.ndarray
        ``(3,)``.
    cov : numpy.ndarray
        ``(3, 3)``.
    """
    p = params or RelativeEKFParams()
    r, b = float(z_ij[0]), float(z_ij[1])
    c, s = math.cos(b), math.sin(b)
    # d[x, y, theta] / d[r, b_ij, b_ji]
    J = np.array([[c, -r * s, 0.0], [s, r * c, 0.0], [0.0, 1.0, -1.0]])
    Rm = np.diag([p.detection_cov(r)[0, 0], p.bearing_sigma**2, p.bearing_sigma**2])
    cov = J @ Rm @ J.T
    if z_ji is None:
        theta = 0.0
        cov[2, :] = 0.0
        cov[:, 2] = 0.0
        cov[2, 2] = p.init_heading_sigma**2
    else:
        theta = wrap_angle(b + math.pi - float(z_ji[1]))
    return np.array([r * c, r * s, theta]), cov


_I3 = np.eye(3)


def _inv_small(S: np.ndarray) -> np.ndarray:
    """Inverse of a 1x1 or 2x2 innovation covariance (closed form, no LAPACK call)."""
    if S.shape == (1, 1):
        return np.array([[1.0 / S[0, 0]]])
    a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]])


# --- shared policy ----------------------------------------------------------------------------


class _RelativeFilterBase:
    """Time keeping, validation, gating and counting shared by both implementations.

    Subclasses provide ``x`` (3,), ``P`` (3, 3), ``_predict_core(u)``, ``_prepare(kind, z, R) ->
    (nis, ctx)`` and ``_commit(ctx)`` (the update once the gate let it through).
    """

    def _setup(self, params, pose, cov, time):
        self.params = params if params is not None else RelativeEKFParams()
        self.time = float(time)
        self.stats = FilterStats()
        self._u_hold = (0.0, 0.0, 0.0, 0.0)
        self._last = {}
        self._gates = {1: self.params.gate(1), 2: self.params.gate(2)}
        self._R = {
            OBSERVER: self.params.detection_cov(),
            TARGET: self.params.detection_cov(),
            HEADING: np.array([[self.params.heading_sigma**2]]),
        }
        self.initialised = False
        self._gated_run = 0
        self._gated_any = 0
        self.lost = False
        self._back = None
        self._applied = {}
        self._inflate = {1: self.params.inflate_gate(1), 2: self.params.inflate_gate(2)}
        self._hyp = None  # [[x, P, log weight], ...] while a restart is unconfirmed
        self._heading_seen = self.time
        self._D, self._so = (0.0, 0.0), 0.0  # shared by the restart hypotheses
        if pose is not None:
            self.set_prior(pose, cov, time)

    # -- state ---------------------------------------------------------------------------------
    def set_prior(self, pose, cov, time: float | None = None) -> None:
        """Start (or restart) from a given pose and covariance."""
        pose = np.asarray(pose, dtype=float).reshape(3)
        cov = np.asarray(cov, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(cov))):
            raise ValueError("set_prior: pose and cov must be finite")
        if np.any(np.linalg.eigvalsh(0.5 * (cov + cov.T)) <= 0):
            raise ValueError("set_prior: cov must be symmetric positive definite")
        self.x = np.array([pose[0], pose[1], wrap_angle(pose[2])])
        self.P = 0.5 * (cov + cov.T)
        if time is not None:
            self.time = float(time)
        self.initialised = True
        self._hyp = None
        self._heading_seen = self.time
        self._D, self._so = (0.0, 0.0), 0.0

    def initialise_from_detections(self, z_ij, z_ji=None, time: float | None = None) -> None:
        """Start from a detection of ``j`` (and optionally one of ``i`` by ``j``)."""
        pose, cov = pose_from_detections(z_ij, z_ji, self.params)
        self.set_prior(pose, cov, time)

    def estimate(self) -> RelativeEstimate:
        """Current pose of ``j`` in ``i``'s frame with its covariance."""
        if not self.initialised:
            raise ValueError("estimate: filter has no prior yet (set_prior or a first detection)")
        return RelativeEstimate(self.x.copy(), self.P.copy(), self.time)

    # -- prediction ----------------------------------------------------------------------------
    def propagate(self, v_i: float, w_i: float, v_j: float, w_j: float, dt: float) -> None:
        """Predict over ``dt`` seconds with both robots' odometry (m/s, rad/s)."""
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"propagate: dt must be finite and >= 0, got {dt!r}")
        u = (float(v_i), float(w_i), float(v_j), float(w_j))
        if not all(math.isfinite(a) for a in u):
            raise ValueError(f"propagate: odometry must be finite, got {u!r}")
        self._u_hold = u
        if dt == 0:
            return
        if self.initialised:
            if self._hyp is None:
                self._predict_one((*u, dt))
            else:
                for h in self._hyp:
                    self.x, self.P = h[0], h[1]
                    self._predict_one((*u, dt))
                    h[0], h[1] = self.x, self.P
                self._mix()
        self.time += dt
        self.stats.predictions += 1

    def _predict_one(self, u) -> None:
        """One prediction of the current state, with the heading drift and the second-order
        motion terms. ``_D`` is ``j``'s own displacement since the heading was last seen, in
        ``i``'s current frame; ``_so`` the radial variance already added for it."""
        so = self.params.second_order_motion
        if so:
            th = float(self.x[2])
            dj, pj, pi_ = u[2] * u[4], u[3] * u[4], u[1] * u[4]
            bx, by = dj * math.cos(0.5 * pj), dj * math.sin(0.5 * pj)
            ct, st = math.cos(th), math.sin(th)
            Dx, Dy = self._D
            Dx, Dy = Dx + ct * bx - st * by, Dy + st * bx + ct * by
            ca, sa = math.cos(pi_), math.sin(pi_)
            self._D = (ca * Dx + sa * Dy, -sa * Dx + ca * Dy)
        self._predict_core(u)
        q = self.params.heading_drift
        if q > 0 or so:
            P = self.P.copy()
            if q > 0:
                t = max(self.time - self._heading_seen, 0.0)
                P[2, 2] += 2.0 * q * ((t + u[4]) ** 2 - t * t)
            if so:
                v = float(P[2, 2])
                Dx, Dy = self._D
                d2 = Dx * Dx + Dy * Dy
                rad = d2 * (0.5 * (1 + math.exp(-2 * v)) - math.exp(-v))
                inc = rad - self._so
                if inc > 0 and d2 > 0:
                    P[0, 0] += inc * Dx * Dx / d2
                    P[0, 1] += inc * Dx * Dy / d2
                    P[1, 0] += inc * Dx * Dy / d2
                    P[1, 1] += inc * Dy * Dy / d2
                    self._so = rad
            self.P = P

    def _mix(self) -> None:
        """Moment-matched mixture of the restart hypotheses into ``x``, ``P``."""
        lw = np.array([h[2] for h in self._hyp])
        w = np.exp(lw - lw.max())
        w /= w.sum()
        ref = self._hyp[int(np.argmax(w))][0]
        d = np.array([h[0] - ref for h in self._hyp])
        d[:, 2] = wrap_angle(d[:, 2])
        mean_d = w @ d
        x = ref + mean_d
        x[2] = wrap_angle(x[2])
        e = d - mean_d
        P = sum(wk * (h[1] + np.outer(ek, ek)) for wk, h, ek in zip(w, self._hyp, e, strict=True))
        self.x, self.P = x, 0.5 * (P + P.T)

    def _collapse(self) -> None:
        """Keep only the most likely restart hypothesis."""
        if self._hyp is None:
            return
        best = max(range(len(self._hyp)), key=lambda k: self._hyp[k][2])
        if best != 0:
            self.stats.reverted += 1
        self.x, self.P = self._hyp[best][0], self._hyp[best][1]
        self._hyp = None

    def predict_to(self, time: float, v_i: float, w_i: float, v_j: float, w_j: float) -> bool:
        """Predict up to ``time`` with odometry held since the filter time.

        Returns False (and counts it) when ``time`` is older than the filter time.
        """
        dt = float(time) - self.time
        if dt < -self.params.time_tolerance:
            self.stats.stale_odometry += 1
            return False
        self.propagate(v_i, w_i, v_j, w_j, max(dt, 0.0))
        self.time = max(self.time, float(time))  # no drift from summing steps
        return True

    def _restart(self, z, Rm) -> None:
        """Lost track: position from ``i``'s detection ``z`` (covariance from its noise ``Rm``);
        heading from the two-way pair when ``j``'s latest detection of ``i`` is recent enough
        (``reinit_pair_window``), else the heading mean kept with its variance widened. With
        ``restart_misassociation_probability`` the old track stays as a second hypothesis."""
        self._collapse()
        old = (self.x.copy(), self.P.copy())
        r, b = float(z[0]), float(z[1])
        c, s = math.cos(b), math.sin(b)
        J = np.array([[c, -r * s], [s, r * c]])
        P = np.zeros((3, 3))
        P[:2, :2] = J @ Rm @ J.T
        theta = float(self.x[2])
        P[2, 2] = max(float(self.P[2, 2]), self.params.reinit_heading_sigma**2)
        back = self._back
        window = self.params.reinit_pair_window
        if window > 0 and back is not None and 0 <= self.time - back[0] <= window:
            gap = self.time - back[0]
            # the pair is not simultaneous: both robots may have turned in between
            turn = gap * (abs(self._u_hold[1]) + abs(self._u_hold[3]))
            Rb = self._R[TARGET] if back[2] is None else back[2]
            theta = wrap_angle(b + math.pi - float(back[1][1]))
            P[2, 2] = Rm[1, 1] + Rb[1, 1] + turn**2
            P[2, :2] = P[:2, 2] = -r * s * Rm[1, 1], r * c * Rm[1, 1]  # b_ij is shared
        self.x = np.array([r * c, r * s, theta])
        self.P = P
        self._heading_seen = self.time
        self._D, self._so = (0.0, 0.0), 0.0
        self._applied = {OBSERVER: self.time}
        self._gated_run = 0
        self._gated_any = 0
        self.lost = False
        self.stats.reinitialised += 1
        m = self.params.restart_misassociation_probability
        if m > 0:
            self._hyp = [[self.x, self.P, math.log(1.0 - m)], [old[0], old[1], math.log(m)]]
            self._mix()

    # -- updates -------------------------------------------------------------------------------
    def predicted_measurement(self, kind: str = OBSERVER, R=None):
        """Predicted measurement, its innovation covariance ``S`` and Jacobian ``H``."""
        zhat, H = measurement_model(kind, self.x)
        Rm = self._R[kind] if R is None else np.asarray(R, dtype=float)
        return zhat, H @ self.P @ H.T + Rm, H

    def update_measurement(self, kind: str, z, time: float | None = None, R=None) -> UpdateResult:
        """Apply a measurement of ``kind`` (``observer``, ``target`` or ``heading``).

        ``time`` (s) is checked against the filter time (stale, duplicate, predict forward);
        ``R`` overrides the measurement covariance of ``params`` (e.g. a detector's).
        """
        if kind not in KINDS:
            raise ValueError(f"update_measurement: unknown kind {kind!r}; expected one of {KINDS}")
        return self._update(kind, z, time, R)

    def update_observer_detection(self, z, time: float | None = None, R=None) -> UpdateResult:
        """``i``'s detection of ``j``: ``z = [range m, bearing rad]``."""
        return self._update(OBSERVER, z, time, R)

    def update_target_detection(self, z, time: float | None = None, R=None) -> UpdateResult:
        """``j``'s detection of ``i``: ``z = [range m, bearing rad]`` in ``j``'s frame."""
        return self._update(TARGET, z, time, R)

    def update_heading(self, z, time: float | None = None, R=None) -> UpdateResult:
        """Relative heading of ``j`` in ``i``'s frame, rad."""
        return self._update(HEADING, np.atleast_1d(np.asarray(z, dtype=float)), time, R)

    def _update(self, kind, z, time, R) -> UpdateResult:
        st = self.stats
        dim = 1 if kind == HEADING else 2
        try:
            z = np.asarray(z, dtype=float).ravel()
            if R is not None:
                R = np.asarray(R, dtype=float)
        except (TypeError, ValueError):
            st.invalid += 1
            return UpdateResult("invalid")
        zl = z.tolist()  # plain floats: cheaper checks than numpy's on two numbers
        if len(zl) != dim or not all(map(math.isfinite, zl)) or (dim == 2 and zl[0] <= 0):
            st.invalid += 1
            return UpdateResult("invalid")
        if R is not None and (R.shape != (dim, dim) or not np.isfinite(R).all()):
            st.invalid += 1
            return UpdateResult("invalid")
        if time is not None:
            t = float(time)
            if not math.isfinite(t):
                st.invalid += 1
                return UpdateResult("invalid")
            if t < self.time - self.params.time_tolerance:
                st.stale += 1
                return UpdateResult("stale")
            last = self._last.get(kind)
            if last is not None and abs(last[0] - t) <= self.params.time_tolerance:
                if np.array_equal(last[1], z):
                    st.duplicate += 1
                    return UpdateResult("duplicate")
            if t > self.time:
                self.propagate(*self._u_hold, t - self.time)
        if R is None and dim == 2 and self.params.range_sigma_per_m > 0:
            R = self.params.detection_cov(zl[0])
        if kind == TARGET:
            self._back = (self.time, z, R)  # the latest of j's detections of i, for a restart
        if not self.initialised:
            if kind != OBSERVER:
                st.invalid += 1
                return UpdateResult("invalid")
            self.initialise_from_detections(z, None, self.time)
            self._last[kind] = (self.time, z, R)
            st.accepted += 1
            return UpdateResult("accepted", 0.0)
        Rm = R0 = self._R[kind] if R is None else R
        tau = self.params.detection_correlation_time
        share = 1.0  # independent information carried, for the hypothesis weights
        if tau > 0 and dim == 2:
            gap = self.time - self._applied.get(kind, -math.inf)
            if gap < tau:
                Rm = Rm * (tau / max(gap, self.params.time_tolerance, 1e-3))
                share = max(gap, 0.0) / tau
        if self._hyp is not None and not self.lost:
            return self._update_mixture(kind, z, R0, R, Rm, dim, share)
        if self.params.second_order and dim == 2:
            Rm = Rm + _second_order_term(self.x, self.P)
        if self.lost:
            if kind == TARGET:
                st.held += 1
                return UpdateResult("held")
            if kind == OBSERVER:
                self._restart(z, R0)
                self._last[kind] = (self.time, z, R)
                return UpdateResult("reinitialised")
        try:
            nis, ctx = self._prepare(kind, z, Rm)
        except ValueError:  # estimate at zero range: bearing undefined
            st.invalid += 1
            return UpdateResult("invalid")
        if nis > self._gates[dim]:
            return self._gated(kind, z, R0, R, nis)
        if kind == OBSERVER:
            self._gated_run = 0
        if dim == 2:
            self._gated_any = 0
        status = "accepted"
        if nis > self._inflate[dim]:
            lam = _inflation(self._prepare_parts(kind), z, Rm, self._inflate[dim])
            _, ctx = self._prepare(kind, z, lam * Rm)
            status = "inflated"
            st.inflated += 1
        else:
            st.accepted += 1
            st.nis.append(nis)
            st.nis_kind.append(kind)
        self._commit(ctx)
        self._last[kind] = (self.time, z, R)
        self._applied[kind] = self.time
        if kind != OBSERVER:
            self._heading_seen = self.time
            self._D, self._so = (0.0, 0.0), 0.0
        return UpdateResult(status, nis)

    def _update_mixture(self, kind, z, R0, R, Rm, dim, share=1.0) -> UpdateResult:
        """Update every restart hypothesis with ``z``, reweight them by its likelihood (a gated
        one at the gate's) raised to ``share`` (a correlated detection soon after the last one
        carries that fraction of an independent one), prune, and report the mixture; counted
        once, as the most likely hypothesis saw it."""
        st = self.stats
        gate = self._gates[dim]
        outcome = []
        for h in self._hyp:
            self.x, self.P = h[0], h[1]
            Rh = (
                Rm + _second_order_term(self.x, self.P)
                if self.params.second_order and dim == 2
                else Rm
            )
            try:
                nis, ctx = self._prepare(kind, z, Rh)
                _, A = self._prepare_parts(kind)
            except ValueError:  # this hypothesis puts the robots together
                outcome.append(("invalid", math.nan))
                h[2] += -0.5 * gate * share
                continue
            logdet = math.log(max(float(np.linalg.det(A + Rh)), 1e-300))
            h[2] += share * (-0.5 * min(nis, gate) - 0.5 * logdet)
            status = "gated"
            if nis <= gate:
                status = "accepted"
                if nis > self._inflate[dim]:
                    lam = _inflation(self._prepare_parts(kind), z, Rh, self._inflate[dim])
                    _, ctx = self._prepare(kind, z, lam * Rh)
                    status = "inflated"
                self._commit(ctx)
                h[0], h[1] = self.x, self.P
            outcome.append((status, nis))
        best = max(range(len(self._hyp)), key=lambda k: self._hyp[k][2])
        status, nis = outcome[best]
        lw = np.array([h[2] for h in self._hyp])
        lw -= lw.max() + math.log(np.sum(np.exp(lw - lw.max())))
        for h, v in zip(self._hyp, lw, strict=True):
            h[2] = float(v)
        if np.exp(lw).min() < self.params.hypothesis_prune:
            self._collapse()
        else:
            self._mix()
        if status == "gated":
            return self._gated(kind, z, R0, R, nis)
        if status == "invalid":
            st.invalid += 1
            return UpdateResult("invalid")
        if kind == OBSERVER:
            self._gated_run = 0
        if dim == 2:
            self._gated_any = 0
        if status == "inflated":
            st.inflated += 1
        else:
            st.accepted += 1
            st.nis.append(nis)
            st.nis_kind.append(kind)
        self._last[kind] = (self.time, z, R)
        self._applied[kind] = self.time
        if kind != OBSERVER:
            self._heading_seen = self.time
            self._D, self._so = (0.0, 0.0), 0.0
        return UpdateResult(status, nis)

    def _gated(self, kind, z, Rm, R, nis) -> UpdateResult:
        """A measurement outside the gate: counted; a run of them restarts or loses the track."""
        st = self.stats
        st.gated += 1
        if kind == HEADING:
            return UpdateResult("gated", nis)
        self._gated_any += 1
        if kind == OBSERVER:
            self._gated_run += 1
        prm = self.params
        lost = prm.lost_after and self._gated_any >= prm.lost_after
        if kind == OBSERVER and (
            lost or (prm.reinit_after and self._gated_run >= prm.reinit_after)
        ):
            self._restart(z, Rm)
            self._last[kind] = (self.time, z, R)
            return UpdateResult("reinitialised", nis)
        if lost:
            self._collapse()
            self.lost = True
            st.lost += 1
        return UpdateResult("gated", nis)

    def _prepare_parts(self, kind):
        """Predicted measurement, ``H P H^T`` and the measurement Jacobian (numpy)."""
        zhat, H = measurement_model(kind, self.x)
        return zhat, H @ self.P @ H.T


def _second_order_term(x, P) -> np.ndarray:
    """``(2, 2)`` second-order covariance of ``[range, bearing]`` under the position covariance
    (the Hessians are the same for both detection kinds: the heading enters linearly)."""
    px, py = float(x[0]), float(x[1])
    r2 = px * px + py * py
    if r2 < 1e-18:
        return np.zeros((2, 2))
    r = math.sqrt(r2)
    ux, uy = px / r, py / r
    Hr = np.array([[1 - ux * ux, -ux * uy], [-ux * uy, 1 - uy * uy]]) / r
    Hb = np.array([[2 * px * py, py * py - px * px], [py * py - px * px, -2 * px * py]]) / (r2 * r2)
    A = np.asarray(P, dtype=float)[:2, :2]
    HrA, HbA = Hr @ A, Hb @ A
    rr = 0.5 * float(np.sum(HrA * HrA.T))
    rb = 0.5 * float(np.sum(HrA * HbA.T))
    bb = 0.5 * float(np.sum(HbA * HbA.T))
    return np.array([[rr, rb], [rb, bb]])


def _inflation(parts, z, R, target: float) -> float:
    """The ``lambda >= 1`` with ``y^T (H P H^T + lambda R)^-1 y = target`` (bisection in log)."""
    zhat, A = parts
    y = residual(z, zhat)

    def nis(lam):
        return float(y @ _inv_small(A + lam * R) @ y)

    lo, hi = 0.0, 2.0  # log2 of lambda; the NIS falls monotonically as lambda grows
    while nis(2.0**hi) > target and hi < 60:
        lo, hi = hi, 2.0 * hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if nis(2.0**mid) > target:
            lo = mid
        else:
            hi = mid
    return 2.0**hi


class RelativeEKF(_RelativeFilterBase, ExtendedKalmanFilter):
    """Relative-pose EKF on filterpy's ``ExtendedKalmanFilter`` (the reference implementation).

    Parameters
    ----------
    params : RelativeEKFParams, optional
    pose, cov : array_like, optional
        Given prior ``(3,)`` and ``(3, 3)``; without them the first detection of ``j`` starts the
        filter with an unknown heading.
    time : float
        Time of the prior, s.

    Notes
    -----
    ``predict(u)`` takes ``u = [v_i, omega_i, v_j, omega_j, dt]``; prefer :meth:`propagate`,
    which also keeps the filter time.
    """

    def __init__(self, params: RelativeEKFParams | None = None, pose=None, cov=None, time=0.0):
        ExtendedKalmanFilter.__init__(self, dim_x=3, dim_z=2)
        self.x = np.zeros(3)
        self.P = np.eye(3)
        self._setup(params, pose, cov, time)

    def predict_x(self, u=0):
        """Nonlinear state prediction; also sets ``F`` and ``Q`` for filterpy's ``predict``."""
        x_new, F, G = motion_model(self.x, u)
        self.F = F
        self.Q = G @ motion_noise(u, self.params) @ G.T
        self.x = x_new

    def _predict_core(self, u):
        ExtendedKalmanFilter.predict(self, u)

    def _prepare(self, kind, z, R):
        """NIS of ``z`` and what the update needs (numpy, from the shared models)."""
        zhat, H = measurement_model(kind, self.x)
        y = residual(z, zhat)
        Si = _inv_small(H @ self.P @ H.T + R)
        return float(y @ Si @ y), (z, H, zhat, R)

    def _commit(self, ctx):
        z, H, zhat, R = ctx
        ExtendedKalmanFilter.update(self, z, lambda _x: H, lambda _x: zhat, R=R, residual=residual)
        self.x[2] = wrap_angle(self.x[2])


class LeanRelativeEKF(_RelativeFilterBase):
    """The same filter as :class:`RelativeEKF` without filterpy's bookkeeping (the fast path)."""

    def __init__(self, params: RelativeEKFParams | None = None, pose=None, cov=None, time=0.0):
        self.x = np.zeros(3)
        self.P = np.eye(3)
        self._setup(params, pose, cov, time)

    def _predict_core(self, u):
        x, y, th = self.x.tolist()
        (nx, ny, nth), f02, f12, ca, sa, g = _motion_scalars(x, y, th, *u)
        vi, wi, vj, wj, dt = u
        prm = self.params
        di, pi_, dj, pj = abs(vi * dt), abs(wi * dt), abs(vj * dt), abs(wj * dt)
        m0 = prm.alpha1 * di + prm.alpha2 * pi_ + prm.q_trans * dt
        m1 = prm.alpha3 * di + prm.alpha4 * pi_ + prm.q_rot * dt
        m2 = prm.alpha1 * dj + prm.alpha2 * pj + prm.q_trans * dt
        m3 = prm.alpha3 * dj + prm.alpha4 * pj + prm.q_rot * dt
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self.P.tolist()
        # A = F P (rows 0 and 1; row 2 of F is [0, 0, 1])
        a00 = ca * p00 + sa * p01 + f02 * p02
        a01 = ca * p01 + sa * p11 + f02 * p12
        a02 = ca * p02 + sa * p12 + f02 * p22
        a10 = -sa * p00 + ca * p01 + f12 * p02
        a11 = -sa * p01 + ca * p11 + f12 * p12
        a12 = -sa * p02 + ca * p12 + f12 * p22
        g00, g01, g02, g03, g10, g11, g12, g13 = g
        q00 = g00 * g00 * m0 + g01 * g01 * m1 + g02 * g02 * m2 + g03 * g03 * m3
        q01 = g00 * g10 * m0 + g01 * g11 * m1 + g02 * g12 * m2 + g03 * g13 * m3
        q11 = g10 * g10 * m0 + g11 * g11 * m1 + g12 * g12 * m2 + g13 * g13 * m3
        q02 = -g01 * m1 + g03 * m3
        q12 = -g11 * m1 + g13 * m3
        n00 = a00 * ca + a01 * sa + a02 * f02 + q00
        n01 = -a00 * sa + a01 * ca + a02 * f12 + q01
        n11 = -a10 * sa + a11 * ca + a12 * f12 + q11
        n02 = a02 + q02
        n12 = a12 + q12
        n22 = p22 + m1 + m3
        self.x = np.array([nx, ny, nth])
        self.P = np.array([[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]])

    def _prepare(self, kind, z, R):
        """Scalar NIS and gain for range/bearing; the numpy path for a heading."""
        if kind == HEADING:
            zhat, H = measurement_model(kind, self.x)
            y = residual(z, zhat)
            Si = _inv_small(H @ self.P @ H.T + R)
            return float(y @ Si @ y), (False, y, H, R, Si)
        x, y, th = self.x.tolist()
        r2 = x * x + y * y
        if r2 < 1e-18:
            raise ValueError("robots coincide")
        r = math.sqrt(r2)
        b = math.atan2(y, x)
        h00, h01 = x / r, y / r
        h10, h11 = -y / r2, x / r2
        if kind == TARGET:
            h12 = -1.0
            bhat = b + math.pi - th
        else:
            h12 = 0.0
            bhat = b
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self.P.tolist()
        # C = P H^T (3x2)
        c00 = p00 * h00 + p01 * h01
        c10 = p01 * h00 + p11 * h01
        c20 = p02 * h00 + p12 * h01
        c01 = p00 * h10 + p01 * h11 + p02 * h12
        c11 = p01 * h10 + p11 * h11 + p12 * h12
        c21 = p02 * h10 + p12 * h11 + p22 * h12
        (r00, r01), (r10, r11) = R.tolist()
        s00 = h00 * c00 + h01 * c10 + r00
        s01 = h00 * c01 + h01 * c11 + r01
        s10 = h10 * c00 + h11 * c10 + h12 * c20 + r10
        s11 = h10 * c01 + h11 * c11 + h12 * c21 + r11
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        e0 = float(z[0]) - r
        e1 = float(z[1]) - bhat
        if not -math.pi <= e1 < math.pi:
            e1 = wrap_angle(e1)
        nis = e0 * (i00 * e0 + i01 * e1) + e1 * (i10 * e0 + i11 * e1)
        return nis, (True, e0, e1, (c00, c10, c20, c01, c11, c21), (i00, i01, i10, i11))

    def _commit(self, ctx):
        if not ctx[0]:
            _, y, H, R, Si = ctx
            K = self.P @ H.T @ Si
            x = self.x + K @ y
            x[2] = wrap_angle(x[2])
            self.x = x
            IKH = _I3 - K @ H
            self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
            return
        _, e0, e1, (c00, c10, c20, c01, c11, c21), (i00, i01, i10, i11) = ctx
        # K = C S^-1; P' = P - K C^T (optimal gain), symmetric by construction
        k00, k01 = c00 * i00 + c01 * i10, c00 * i01 + c01 * i11
        k10, k11 = c10 * i00 + c11 * i10, c10 * i01 + c11 * i11
        k20, k21 = c20 * i00 + c21 * i10, c20 * i01 + c21 * i11
        x, y, th = self.x.tolist()
        th = th + k20 * e0 + k21 * e1
        if not -math.pi <= th < math.pi:
            th = wrap_angle(th)
        self.x = np.array([x + k00 * e0 + k01 * e1, y + k10 * e0 + k11 * e1, th])
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self.P.tolist()
        n00 = p00 - (k00 * c00 + k01 * c01)
        n01 = p01 - (k00 * c10 + k01 * c11)
        n02 = p02 - (k00 * c20 + k01 * c21)
        n11 = p11 - (k10 * c10 + k11 * c11)
        n12 = p12 - (k10 * c20 + k11 * c21)
        n22 = p22 - (k20 * c20 + k21 * c21)
        self.P = np.array([[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]])


class RelativeLocalizer:
    """A bank of relative filters, one per neighbour of robot ``i``.

    Parameters
    ----------
    params : RelativeEKFParams, optional
    lean : bool
        Use :class:`LeanRelativeEKF` (fast) instead of :class:`RelativeEKF` (filterpy).
    """

    def __init__(self, params: RelativeEKFParams | None = None, lean: bool = False):
        self.params = params if params is not None else RelativeEKFParams()
        self._cls = LeanRelativeEKF if lean else RelativeEKF
        self.filters: dict = {}

    def add_neighbour(self, nid, pose=None, cov=None, time: float = 0.0):
        """Register neighbour ``nid`` (with an optional given prior); returns its filter."""
        f = self._cls(self.params, pose, cov, time)
        self.filters[nid] = f
        return f

    def predict(self, dt: float, own: tuple[float, float], neighbours: dict) -> None:
        """Predict every filter over ``dt`` s with ``own = (v, omega)`` and each neighbour's.

        A neighbour missing from ``neighbours`` keeps its last odometry (zero-order hold).
        """
        for nid, f in self.filters.items():
            v_j, w_j = neighbours.get(nid, f._u_hold[2:])
            f.propagate(own[0], own[1], v_j, w_j, dt)

    def update(self, nid, z, kind: str = OBSERVER, time: float | None = None, R=None):
        """Apply a measurement of ``kind`` about neighbour ``nid``; returns :class:`UpdateResult`."""
        return self.filters[nid].update_measurement(kind, z, time, R)

    def update_detections(self, detections, time: float | None = None) -> dict:
        """Associate unlabelled detections (see :func:`estimation.detection.associate`) and update.

        Only neighbours with a prior take part; start the others with :meth:`add_neighbour`
        (``pose=...``) or a labelled :meth:`update`. Returns ``{nid: UpdateResult}`` for the
        neighbours that received a detection.
        """
        from chainscout.estimation.detection import associate

        preds = {}
        for nid, f in self.filters.items():
            if f.initialised:
                zhat, _, H = f.predicted_measurement(OBSERVER)
                preds[nid] = (zhat, H @ f.P @ H.T)  # the detection adds its own covariance
        pairs = associate(detections, preds, self.params.gate_probability)
        return {
            nid: self.update(nid, detections[k].z, OBSERVER, time, detections[k].cov)
            for k, nid in pairs
        }

    def estimates(self) -> dict:
        """``{nid: RelativeEstimate}`` of the initialised neighbours."""
        return {nid: f.estimate() for nid, f in self.filters.items() if f.initialised}
