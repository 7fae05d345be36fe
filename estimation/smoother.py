"""Batch maximum-a-posteriori smoother of the relative pose of robot ``j`` in robot ``i``'s frame.

The reference the relative EKF (:mod:`estimation.relative_ekf`) is measured against: the estimate
and the marginal covariances that the same odometry, detections, noise models and prior allow when
every measurement of the run is used at every step.

State
-----
The relative pose sequence ``s_0 .. s_{T-1}`` (``[x, y, theta]`` of ``j`` in ``i``'s frame, m, m,
rad), the EKF's own state. Estimating both robots' absolute poses instead would add a gauge (only
relative quantities are measured, so the world frame is fixed by the prior alone), twice the
unknowns, and per-robot increments whose noise is rank 2 (no sideways slip); the relative sequence
keeps the EKF's process model and its noise ``Q = G M G^T`` unchanged, so the two estimators differ
only in using the past alone or every measurement.

Factors (all Gaussian, with the covariances of :class:`~estimation.relative_ekf.RelativeEKFParams`)
---------------------------------------------------------------------------------------------------
- prior: ``s_0 - mu_0`` with covariance ``P_0`` (the EKF's prior);
- odometry, between consecutive steps: ``s_{k+1} - f(s_k, u_k)`` (heading wrapped), ``f`` the
  EKF's midpoint motion model, covariance ``Q_k = G_k M_k G_k^T``. ``G_k`` depends on the state
  (robot ``i``'s turn moves ``j`` by its lever arm), so ``Q_k`` is evaluated at the current estimate
  and held fixed while the cost is minimised. Given the EKF's estimates as the starting point, these
  are the very covariances the EKF used (its ``G`` is taken at its own estimate). Re-evaluating
  ``Q`` at the solution and minimising again (``max_rounds > 1``) settles in three rounds on
  simulated runs, moving the estimate by under 3 mm, but on Dataset6 pairs with long stretches without detections the estimate then
  moves by up to metres from round to round without settling (each ``Q`` defines a different
  cost, and there the cost is flat), so one round is the default;
- detections at their steps: observer range/bearing, target range/bearing and relative heading,
  the EKF's measurement models, optionally under a robust loss (Huber or Cauchy on the factor's
  Mahalanobis distance, applied by iteratively reweighted least squares) where the EKF gates.

Solver
------
Every factor touches one step or two consecutive ones, so the information matrix ``A = J^T W J``
is block tridiagonal (3 x 3 blocks, scalar bandwidth 5). Levenberg-Marquardt steps solve
``(A + lambda D) dx = -g`` with LAPACK's banded Cholesky (``scipy.linalg.cholesky_banded``), which
costs O(T) and is exact. ``scipy.optimize.least_squares`` with the analytic sparse Jacobian
(:func:`jacobian` below, ``x_scale='jac'``) reaches the same minimum and is kept as a cross-check
(``solver='scipy'``), but its sparse trust-region steps come from LSMR, an iterative solver that
needs many products per step on a long chain whose conditioning grows with its length: on a
300-step simulated run it took 6.9 s against 0.06 s for the banded solve, to the same minimum (a
Dataset6 pair has 7 700-9 500 steps). GTSAM (on the package index) was not chosen: the
relative-pose factors are not among its built-in ones, Python ``CustomFactor`` callbacks for the
tens of thousands of factors of a pair would dominate the run, and the chain structure already
gives an exact O(T) solver with scipy's LAPACK wrappers.

Marginal covariances
--------------------
The diagonal 3 x 3 blocks of ``A^{-1}`` at the solution, by the selected-inverse recursion on the
banded Cholesky factor ``A = U^T U`` (Takahashi et al., 1973): with ``U_k`` the diagonal and
``V_k`` the super-diagonal blocks of ``U``, ``Z_{T-1} = U_{T-1}^{-1} U_{T-1}^{-T}`` and
``Z_k = U_k^{-1} U_k^{-T} + M_k Z_{k+1} M_k^T`` with ``M_k = U_k^{-1} V_k``; O(T) time and memory,
the inverse is never formed. With a robust loss the covariances are those of the reweighted
problem at the solution (the Gauss-Newton approximation).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ConfigError, SolverFailed
from chainscout.core.validation import check_positive
from chainscout.estimation.relative_ekf import HEADING, KINDS, OBSERVER, TARGET, RelativeEKFParams

LOSSES = ("none", "huber", "cauchy")
SOLVERS = ("banded", "scipy")


@dataclass(frozen=True)
class SmootherParams:
    """Options of the batch smoother.

    Attributes
    ----------
    loss : str
        Robust loss on each detection factor's Mahalanobis distance: ``none``, ``huber`` or
        ``cauchy``.
    loss_scale : float
        Distance (in standard deviations of the 2-dof factor, dimensionless) where the robust loss
        departs from the quadratic; 2.45 is the 95 % chi-square(2) radius.
    max_iterations : int
        Levenberg-Marquardt iterations per round at most.
    max_rounds : int
        Minimisations at most, the odometry covariances re-evaluated at the estimate before each
        one after the first.
    tolerance : float
        Convergence when the relative decrease of the cost is below this, dimensionless.
    step_tolerance : float
        Rounds stop when no pose moves more than this between rounds, m or rad.
    min_separation : float
        Trial steps that put the robots closer than this at a detection are rejected, m: two
        robot bodies cannot overlap, and as the range goes to zero the bearing's Jacobian grows as
        ``1 / range``, so a solution there has an information matrix that does not factorise.
    variance_floor : float
        Added to the diagonal of each odometry covariance so that still robots (no noise in the
        model) keep an invertible factor, m^2 / rad^2.
    solver : str
        ``banded`` (Levenberg-Marquardt on a banded Cholesky) or ``scipy``
        (``scipy.optimize.least_squares``, sparse trust region; slow on long runs).
    """

    loss: str = "huber"
    loss_scale: float = 2.45
    max_iterations: int = 100
    max_rounds: int = 1
    tolerance: float = 1e-6
    step_tolerance: float = 1e-4
    variance_floor: float = 1e-12
    min_separation: float = 0.1
    solver: str = "banded"

    def __post_init__(self):
        if self.loss not in LOSSES:
            raise ConfigError(f"SmootherParams.loss must be one of {LOSSES}, got {self.loss!r}")
        if self.solver not in SOLVERS:
            raise ConfigError(
                f"SmootherParams.solver must be one of {SOLVERS}, got {self.solver!r}"
            )
        check_positive(
            self,
            *("loss_scale", "tolerance", "step_tolerance", "variance_floor", "min_separation"),
            error=ConfigError,
        )
        for name in ("max_iterations", "max_rounds"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"SmootherParams.{name} must be an int >= 1, got {v!r}")


@dataclass(frozen=True, eq=False)
class SmootherResult:
    """Batch estimate of a relative pose sequence.

    Attributes
    ----------
    x : numpy.ndarray
        ``(T, 3)`` estimate at every step, m, m, rad.
    cov : numpy.ndarray
        ``(T, 3, 3)`` marginal covariances, SI units squared.
    cost : float
        Final cost ``sum rho(|e|^2_Sigma) / 2``, dimensionless.
    iterations : int
        Levenberg-Marquardt iterations over all rounds.
    rounds : int
        Rounds of odometry covariance re-evaluation.
    converged : bool
        The last round met the tolerance within ``max_iterations``.
    downweighted : int
        Detection factors with a robust weight below 0.5 at the solution.
    solve_time_s : float
        Wall time of the solve and the covariances, s.
    """

    x: np.ndarray
    cov: np.ndarray
    cost: float
    iterations: int
    rounds: int
    converged: bool
    downweighted: int
    solve_time_s: float


# --- vectorised models (the EKF's, over many steps at once) ------------------------------------


def motion_batch(S: np.ndarray, U: np.ndarray):
    """:func:`~estimation.relative_ekf.motion_model` over ``N`` steps at once.

    Parameters
    ----------
    S : numpy.ndarray
        ``(N, 3)`` relative poses.
    U : numpy.ndarray
        ``(N, 5)`` ``v_i, omega_i, v_j, omega_j, dt`` (m/s, rad/s, s).

    Returns
    -------
    S_new : numpy.ndarray
        ``(N, 3)``, heading wrapped.
    F : numpy.ndarray
        ``(N, 3, 3)`` Jacobian with respect to the pose.
    G : numpy.ndarray
        ``(N, 3, 4)`` Jacobian with respect to ``d_i, phi_i, d_j, phi_j``.
    """
    x, y, th = S[:, 0], S[:, 1], S[:, 2]
    dt = U[:, 4]
    di, pi_, dj, pj = U[:, 0] * dt, U[:, 1] * dt, U[:, 2] * dt, U[:, 3] * dt
    ci, si = np.cos(0.5 * pi_), np.sin(0.5 * pi_)
    cj, sj = np.cos(0.5 * pj), np.sin(0.5 * pj)
    ax, ay, bx, by = di * ci, di * si, dj * cj, dj * sj
    ct, st = np.cos(th), np.sin(th)
    wx = x + ct * bx - st * by - ax
    wy = y + st * bx + ct * by - ay
    ca, sa = np.cos(pi_), np.sin(pi_)
    nx = ca * wx + sa * wy
    ny = -sa * wx + ca * wy
    dwx = -st * bx - ct * by
    dwy = ct * bx - st * by
    n = len(S)
    F = np.zeros((n, 3, 3))
    F[:, 0, 0], F[:, 0, 1], F[:, 0, 2] = ca, sa, ca * dwx + sa * dwy
    F[:, 1, 0], F[:, 1, 1], F[:, 1, 2] = -sa, ca, -sa * dwx + ca * dwy
    F[:, 2, 2] = 1.0
    dax, day = -0.5 * di * si, 0.5 * di * ci
    cr, sr = np.cos(th - pi_), np.sin(th - pi_)
    dbx, dby = -0.5 * dj * sj, 0.5 * dj * cj
    G = np.zeros((n, 3, 4))
    G[:, 0, 0] = -(ca * ci + sa * si)
    G[:, 0, 1] = -(ca * dax + sa * day) + ny
    G[:, 0, 2] = cr * cj - sr * sj
    G[:, 0, 3] = cr * dbx - sr * dby
    G[:, 1, 0] = -(-sa * ci + ca * si)
    G[:, 1, 1] = -(-sa * dax + ca * day) - nx
    G[:, 1, 2] = sr * cj + cr * sj
    G[:, 1, 3] = sr * dbx + cr * dby
    G[:, 2, 1], G[:, 2, 3] = -1.0, 1.0
    return np.column_stack([nx, ny, wrap_angle(th + pj - pi_)]), F, G


def motion_noise_batch(U: np.ndarray, params: RelativeEKFParams) -> np.ndarray:
    """Variances ``(N, 4)`` of ``d_i, phi_i, d_j, phi_j`` (the EKF's odometry model)."""
    dt = U[:, 4]
    out = np.empty((len(U), 4))
    for k in (0, 1):
        d, p = np.abs(U[:, 2 * k] * dt), np.abs(U[:, 2 * k + 1] * dt)
        out[:, 2 * k] = params.alpha1 * d + params.alpha2 * p + params.q_trans * dt
        out[:, 2 * k + 1] = params.alpha3 * d + params.alpha4 * p + params.q_rot * dt
    return out


def measurement_batch(kind: str, S: np.ndarray):
    """Predicted measurements ``(N, m)`` and Jacobians ``(N, m, 3)`` of ``kind`` at poses ``S``."""
    n = len(S)
    if kind == HEADING:
        H = np.zeros((n, 1, 3))
        H[:, 0, 2] = 1.0
        return S[:, 2:3].copy(), H
    x, y = S[:, 0], S[:, 1]
    r2 = x * x + y * y
    if np.any(r2 < 1e-18):
        raise SolverFailed("smoother: the robots coincide at a detection, bearing undefined")
    r = np.sqrt(r2)
    b = np.arctan2(y, x)
    H = np.zeros((n, 2, 3))
    H[:, 0, 0], H[:, 0, 1] = x / r, y / r
    H[:, 1, 0], H[:, 1, 1] = -y / r2, x / r2
    if kind == TARGET:
        H[:, 1, 2] = -1.0
        b = wrap_angle(b + math.pi - S[:, 2])
    elif kind != OBSERVER:
        raise ValueError(f"measurement_batch: unknown kind {kind!r}; expected one of {KINDS}")
    return np.column_stack([r, b]), H


# --- the problem ---------------------------------------------------------------------------------


class _Problem:
    """Factors of one run; evaluates residuals, the cost and the banded normal equations."""

    def __init__(self, odometry, measurements, prior_pose, prior_cov, params, options):
        self.U = np.asarray(odometry, dtype=float)
        if self.U.ndim != 2 or self.U.shape[1] != 5 or not np.all(np.isfinite(self.U)):
            raise ValueError("smooth: odometry must be a finite (T-1, 5) array")
        if np.any(self.U[:, 4] < 0):
            raise ValueError("smooth: odometry time steps must be >= 0")
        self.T = len(self.U) + 1
        self.params = params
        self.options = options
        self.mu0 = np.asarray(prior_pose, dtype=float).reshape(3)
        P0 = np.asarray(prior_cov, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(self.mu0)) and np.all(np.isfinite(P0))):
            raise ValueError("smooth: prior pose and covariance must be finite")
        try:
            self.P0_inv = np.linalg.inv(0.5 * (P0 + P0.T))
            np.linalg.cholesky(self.P0_inv)
        except np.linalg.LinAlgError:
            raise ValueError("smooth: prior covariance must be positive definite") from None
        self.M = motion_noise_batch(self.U, params)
        self.groups = self._group(measurements)
        ranged = [self.groups[k][0] for k in (OBSERVER, TARGET) if k in self.groups]
        self.range_steps = np.unique(np.concatenate(ranged)) if ranged else np.zeros(0, int)
        self.heading_extra = self._heading_drift()

    def _group(self, measurements):
        """``{kind: (steps (n,), z (n, m), R_inv (n, m, m), R_inv_sqrt (n, m, m))}``, by step."""
        by = {k: ([], []) for k in KINDS}
        for step, kind, z in measurements:
            if kind not in KINDS:
                raise ValueError(f"smooth: unknown measurement kind {kind!r}; expected {KINDS}")
            k = int(step)
            if not 0 <= k < self.T:
                raise ValueError(f"smooth: measurement step {k} outside 0..{self.T - 1}")
            zz = np.atleast_1d(np.asarray(z, dtype=float))
            if len(zz) != (1 if kind == HEADING else 2) or not np.all(np.isfinite(zz)):
                raise ValueError(f"smooth: bad {kind} measurement {z!r} at step {k}")
            by[kind][0].append(k)
            by[kind][1].append(zz)
        p = self.params
        times = np.concatenate([[0.0], np.cumsum(self.U[:, 4])])
        out = {}
        for kind, (steps, zs) in by.items():
            if not steps:
                continue
            order = np.argsort(np.array(steps), kind="stable")
            steps = np.array(steps)[order]
            zs = np.array(zs)[order]
            if kind == HEADING:
                R = np.full((len(steps), 1, 1), p.heading_sigma**2)
            else:
                # the EKF's detection noise: range variance growing with the range, and a
                # detection soon after the last of its kind carrying only its share of
                # independent information (its covariance scaled by tau / gap)
                R = np.zeros((len(steps), 2, 2))
                R[:, 0, 0] = p.range_sigma**2 + (p.range_sigma_per_m * zs[:, 0]) ** 2
                R[:, 1, 1] = p.bearing_sigma**2
                tau = p.detection_correlation_time
                if tau > 0:
                    t = times[steps]
                    gap = np.diff(t, prepend=-np.inf)
                    close = gap < tau
                    floor = max(p.time_tolerance, 1e-3)
                    R[close] *= (tau / np.maximum(gap[close], floor))[:, None, None]
            Ri = np.linalg.inv(R)
            out[kind] = (steps, zs, Ri, np.transpose(np.linalg.cholesky(Ri), (0, 2, 1)))
        return out

    def _heading_drift(self) -> np.ndarray:
        """Extra heading variance of each odometry factor, rad^2: the EKF's ``heading_drift``
        term ``2 q ((t + dt)^2 - t^2)``, ``t`` the time since the heading was last observed
        (a detection of ``i`` by ``j`` or a heading measurement; the start counts). Spread over
        independent factors it gives the same growth of the heading variance over a gap as
        the filter's; the correlation between the steps of a gap is not modelled."""
        q = self.params.heading_drift
        dt = self.U[:, 4]
        if q <= 0:
            return np.zeros(len(dt))
        times = np.concatenate([[0.0], np.cumsum(dt)])
        seen = np.zeros(self.T, dtype=bool)
        seen[0] = True
        for kind in (TARGET, HEADING):
            if kind in self.groups:
                seen[self.groups[kind][0]] = True
        idx = np.where(seen, np.arange(self.T), 0)
        last = np.maximum.accumulate(idx)[:-1]
        t = times[:-1] - times[last]
        return 2.0 * q * ((t + dt) ** 2 - t * t)

    # -- odometry whitening, held fixed within a round ----------------------------------------
    def set_linearisation(self, X):
        """Odometry information ``Q_k^{-1}`` (and its square root) at the poses ``X``."""
        _, _, G = motion_batch(X[:-1], self.U)
        Q = np.einsum("nij,nj,nkj->nik", G, self.M, G)
        Q += self.options.variance_floor * np.eye(3)
        Q[:, 2, 2] += self.heading_extra
        L = np.linalg.cholesky(Q)
        Linv = np.linalg.inv(L)
        self.W_sqrt = Linv  # r = L^{-1} e
        self.Omega = np.einsum("nji,njk->nik", Linv, Linv)

    # -- residuals ------------------------------------------------------------------------------
    def _odo_error(self, X):
        pred, F, _ = motion_batch(X[:-1], self.U)
        e = X[1:] - pred
        e[:, 2] = wrap_angle(e[:, 2])
        return e, F

    def _meas_errors(self, X):
        """``{kind: (steps, e (n, m), H (n, m, 3), d2 (n,))}`` with ``e = h(s) - z``."""
        out = {}
        for kind, (steps, z, Ri, _) in self.groups.items():
            zhat, H = measurement_batch(kind, X[steps])
            e = zhat - z
            e[:, -1] = wrap_angle(e[:, -1])
            d2 = np.einsum("ni,nij,nj->n", e, Ri, e)
            out[kind] = (steps, e, H, d2)
        return out

    def too_close(self, X) -> bool:
        """Whether ``X`` puts the robots closer than ``min_separation`` at any detection."""
        if self.range_steps.size == 0:
            return False
        p = X[self.range_steps, :2]
        return bool(np.any(np.einsum("ni,ni->n", p, p) < self.options.min_separation**2))

    def robust(self, d2):
        """Loss ``rho(d2)`` and weight ``rho'(d2)`` of squared Mahalanobis distances."""
        c = self.options.loss_scale
        if self.options.loss == "none":
            return d2, np.ones_like(d2)
        if self.options.loss == "huber":
            d = np.sqrt(d2)
            big = d > c
            rho = np.where(big, 2.0 * c * d - c * c, d2)
            w = np.where(big, c / np.maximum(d, 1e-300), 1.0)
            return rho, w
        rho = c * c * np.log1p(d2 / (c * c))
        return rho, 1.0 / (1.0 + d2 / (c * c))

    def cost(self, X) -> float:
        e0 = wrap_angle_last(X[0] - self.mu0)
        total = float(e0 @ self.P0_inv @ e0)
        e, _ = self._odo_error(X)
        total += float(np.einsum("ni,nij,nj->", e, self.Omega, e))
        if self.too_close(X):  # a trial step into the robots' bodies: reject it
            return math.inf
        errors = self._meas_errors(X)
        for _, _, _, d2 in errors.values():
            total += float(np.sum(self.robust(d2)[0]))
        return 0.5 * total

    def normal_equations(self, X):
        """Blocks of ``A = J^T W J`` (diagonal ``D`` (T,3,3), sub-diagonal ``B`` (T-1,3,3) with
        ``B_k = A[k+1, k]``), gradient ``g`` (T, 3), the cost and the robust weights."""
        T = self.T
        D = np.zeros((T, 3, 3))
        g = np.zeros((T, 3))
        e0 = wrap_angle_last(X[0] - self.mu0)
        D[0] += self.P0_inv
        g[0] += self.P0_inv @ e0
        cost = float(e0 @ self.P0_inv @ e0)
        e, F = self._odo_error(X)
        Om = self.Omega
        OmF = Om @ F
        Ome = np.einsum("nij,nj->ni", Om, e)
        cost += float(np.einsum("ni,ni->", e, Ome))
        D[1:] += Om
        D[:-1] += np.einsum("nji,njk->nik", F, OmF)
        B = -OmF
        g[1:] += Ome
        g[:-1] -= np.einsum("nji,nj->ni", F, Ome)
        weights = {}
        for kind, (steps, em, H, d2) in self._meas_errors(X).items():
            Ri = self.groups[kind][2]
            rho, w = self.robust(d2)
            cost += float(np.sum(rho))
            RiH = np.einsum("nij,njk->nik", Ri, H)
            np.add.at(D, steps, w[:, None, None] * np.einsum("nji,njk->nik", H, RiH))
            np.add.at(g, steps, w[:, None] * np.einsum("nji,nj->ni", RiH, em))
            weights[kind] = w
        return D, B, g, 0.5 * cost, weights

    # -- for scipy.optimize.least_squares -----------------------------------------------------
    def residuals(self, xflat):
        """Whitened residual vector (no robust loss): prior, odometry, detections."""
        X = xflat.reshape(-1, 3)
        L0 = np.linalg.cholesky(self.P0_inv).T
        parts = [L0 @ wrap_angle_last(X[0] - self.mu0)]
        e, _ = self._odo_error(X)
        parts.append(np.einsum("nij,nj->ni", self.W_sqrt, e).ravel())
        for kind, (_, em, _, _) in self._meas_errors(X).items():
            parts.append(np.einsum("nij,nj->ni", self.groups[kind][3], em).ravel())
        return np.concatenate(parts)


def wrap_angle_last(e: np.ndarray) -> np.ndarray:
    """Copy of ``e`` (..., 3) with its last component wrapped."""
    e = np.array(e, dtype=float)
    e[..., -1] = wrap_angle(e[..., -1])
    return e


def jacobian(problem: _Problem, xflat: np.ndarray):
    """Sparse Jacobian (CSR) of :meth:`_Problem.residuals`, rows in the same order."""
    from scipy.sparse import csr_matrix

    X = xflat.reshape(-1, 3)
    T = problem.T
    rows, cols, vals = [], [], []
    L0 = np.linalg.cholesky(problem.P0_inv).T
    r0 = np.repeat(np.arange(3), 3)
    rows.append(r0)
    cols.append(np.tile(np.arange(3), 3))
    vals.append(L0.ravel())
    _, F, _ = motion_batch(X[:-1], problem.U)
    W = problem.W_sqrt
    n = T - 1
    base = 3 + 3 * np.arange(n)
    ri = (base[:, None, None] + np.arange(3)[None, :, None]) * np.ones((1, 1, 3), dtype=int)
    ck = 3 * np.arange(n)[:, None, None] + np.arange(3)[None, None, :] * np.ones((1, 3, 1), int)
    rows += [ri.ravel(), ri.ravel()]
    cols += [ck.ravel(), (ck + 3).ravel()]
    vals += [(-W @ F).ravel(), W.ravel()]
    row0 = 3 + 3 * n
    for kind, (steps, _, H, _) in problem._meas_errors(X).items():
        S = problem.groups[kind][3]
        m = S.shape[1]
        JH = np.einsum("nij,njk->nik", S, H)
        rr = row0 + m * np.arange(len(steps))[:, None, None] + np.arange(m)[None, :, None]
        rr = rr * np.ones((1, 1, 3), dtype=int)
        cc = 3 * steps[:, None, None] + np.arange(3)[None, None, :] * np.ones((1, m, 1), int)
        rows.append(rr.ravel())
        cols.append(cc.ravel())
        vals.append(JH.ravel())
        row0 += m * len(steps)
    return csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(row0, 3 * T),
    )


# --- banded linear algebra -----------------------------------------------------------------------


def _to_banded(D: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Upper banded storage ``(6, 3T)`` of the block tridiagonal matrix with diagonal blocks ``D``
    and sub-diagonal blocks ``B`` (``A[k+1, k]``)."""
    T = len(D)
    ab = np.zeros((6, 3 * T))
    k3 = 3 * np.arange(T)
    for a in range(3):
        for b in range(a, 3):
            ab[5 + a - b, k3 + b] = D[:, a, b]
    k3 = 3 * np.arange(1, T)
    for a in range(3):
        for b in range(3):
            # A[3k + a, 3(k+1) + b] = B_k[b, a]
            ab[2 + a - b, k3 + b] = B[:, b, a]
    return ab


def _from_banded(ub: np.ndarray, T: int):
    """Diagonal blocks ``U_k`` (T,3,3) and super-diagonal blocks ``V_k`` (T-1,3,3) of the upper
    banded factor ``ub``."""
    U = np.zeros((T, 3, 3))
    k3 = 3 * np.arange(T)
    for a in range(3):
        for b in range(a, 3):
            U[:, a, b] = ub[5 + a - b, k3 + b]
    V = np.zeros((T - 1, 3, 3))
    k3 = 3 * np.arange(1, T)
    for a in range(3):
        for b in range(3):
            if 2 + a - b >= 0:
                V[:, a, b] = ub[2 + a - b, k3 + b]
    return U, V


def block_marginals(ub: np.ndarray, T: int) -> np.ndarray:
    """Diagonal 3 x 3 blocks of ``A^{-1}`` from the banded Cholesky factor of ``A`` (recursion in
    the module notes), ``(T, 3, 3)``."""
    U, V = _from_banded(ub, T)
    Uinv = np.linalg.inv(U)
    C = Uinv @ np.swapaxes(Uinv, 1, 2)
    Mk = Uinv[:-1] @ V
    Z = np.empty((T, 3, 3))
    Z[-1] = C[-1]
    for k in range(T - 2, -1, -1):
        m = Mk[k]
        Z[k] = C[k] + m @ Z[k + 1] @ m.T
    return 0.5 * (Z + np.swapaxes(Z, 1, 2))


# --- the smoother --------------------------------------------------------------------------------


def smooth(
    odometry,
    measurements,
    prior_pose,
    prior_cov,
    params: RelativeEKFParams | None = None,
    options: SmootherParams | None = None,
    initial=None,
) -> SmootherResult:
    """Batch MAP estimate of a relative pose sequence and its marginal covariances.

    Parameters
    ----------
    odometry : array_like
        ``(T-1, 5)`` ``v_i, omega_i, v_j, omega_j, dt`` for each step (m/s, rad/s, s), as the EKF
        is driven: step ``k`` takes ``s_k`` to ``s_{k+1}``.
    measurements : iterable of (int, str, array_like)
        ``(step, kind, z)`` with ``kind`` ``observer``, ``target`` (``z`` = range m, bearing rad)
        or ``heading`` (``z`` = rad).
    prior_pose, prior_cov : array_like
        ``(3,)`` and ``(3, 3)`` prior of ``s_0``.
    params : RelativeEKFParams, optional
        Noise models (the EKF's).
    options : SmootherParams, optional
    initial : array_like, optional
        ``(T, 3)`` starting estimate (e.g. the EKF's); dead reckoning from the prior without it.

    Returns
    -------
    SmootherResult

    Raises
    ------
    SolverFailed
        The information matrix is not positive definite or the robots coincide at a detection.
    """
    p = params if params is not None else RelativeEKFParams()
    opt = options if options is not None else SmootherParams()
    tic = time.perf_counter()
    prob = _Problem(odometry, list(measurements), prior_pose, prior_cov, p, opt)
    T = prob.T
    if initial is None:
        X = np.empty((T, 3))
        X[0] = prob.mu0
        for k in range(T - 1):  # dead reckoning (the chain of motion models)
            X[k + 1] = motion_batch(X[k : k + 1], prob.U[k : k + 1])[0][0]
    else:
        X = np.array(initial, dtype=float).reshape(T, 3)
        if not np.all(np.isfinite(X)):
            raise ValueError("smooth: initial estimate must be finite")
    iterations = 0
    converged = False
    rounds = 0
    while rounds < opt.max_rounds:
        rounds += 1
        prob.set_linearisation(X)
        X_prev = X.copy()
        if opt.solver == "scipy":
            X, it, converged = _solve_scipy(prob, X)
        else:
            X, it, converged = _solve_banded(prob, X)
        iterations += it
        moved = np.max(np.abs(wrap_angle_last(X - X_prev)))
        if moved < opt.step_tolerance:
            break
    D, B, _, cost, weights = prob.normal_equations(X)
    try:
        ub = cholesky_banded(_to_banded(D, B), lower=False)
    except LinAlgError:
        raise SolverFailed("smoother: information matrix not positive definite") from None
    cov = block_marginals(ub, T)
    down = int(sum(int(np.sum(w < 0.5)) for w in weights.values()))
    return SmootherResult(
        X, cov, cost, iterations, rounds, converged, down, time.perf_counter() - tic
    )


def _solve_banded(prob: _Problem, X: np.ndarray):
    """Levenberg-Marquardt with the banded Cholesky solve (cost held on the current ``Q``)."""
    opt = prob.options
    lam = 1e-6
    D, B, g, cost, _ = prob.normal_equations(X)
    for it in range(1, opt.max_iterations + 1):
        ab = _to_banded(D, B)
        diag = ab[5].copy()
        while True:
            ab[5] = diag * (1.0 + lam)
            try:
                ub = cholesky_banded(ab, lower=False)
            except LinAlgError:
                lam *= 10.0
                continue
            dx = cho_solve_banded((ub, False), -g.ravel()).reshape(-1, 3)
            Xn = X + dx
            Xn[:, 2] = wrap_angle(Xn[:, 2])
            new_cost = prob.cost(Xn)
            if new_cost <= cost:
                break
            lam *= 10.0
            if lam > 1e12:
                return X, it, True  # no descent left: at the minimum to rounding
        lam = max(lam / 10.0, 1e-12)
        decrease = cost - new_cost
        X = Xn
        D, B, g, cost, _ = prob.normal_equations(X)
        if decrease <= opt.tolerance * max(cost, 1.0):
            return X, it, True
    return X, opt.max_iterations, False


def _solve_scipy(prob: _Problem, X: np.ndarray):
    """``scipy.optimize.least_squares`` on the whitened residuals (no robust loss: it applies
    losses per residual component, not per factor)."""
    from scipy.optimize import least_squares

    if prob.options.loss != "none":
        raise ConfigError("SmootherParams: solver='scipy' supports loss='none' only")
    sol = least_squares(
        prob.residuals,
        X.ravel(),
        jac=lambda x: jacobian(prob, x),
        x_scale="jac",
        method="trf",
        tr_solver="lsmr",
        ftol=prob.options.tolerance,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=prob.options.max_iterations * 4,
    )
    Xn = sol.x.reshape(-1, 3)
    Xn[:, 2] = wrap_angle(Xn[:, 2])
    return Xn, int(sol.nfev), bool(sol.status > 0)
