"""Poses along a monitoring chain: robots ``0, 1, ..., K`` where each link ``k -> k + 1`` is
an estimate of robot ``k + 1``'s pose in robot ``k``'s frame (a relative EKF), anchored by an
estimate of robot 0's pose in the entry (world) frame.

Convention
----------
Poses are ``[x, y, theta]`` (m, m, rad) in the parent frame; ``a (+) b`` is SE(2) composition,
``[x_a + R(theta_a) [x_b, y_b], theta_a + theta_b]``. Uncertainty is first-order and additive on
these coordinates (``X = X_hat + delta``, ``delta ~ N(0, C)``, the heading wrapped), not on the
Lie algebra. The compounding Jacobians of ``c = a (+) b`` are

    J_a = [[1, 0, -(y_c - y_a)], [0, 1, x_c - x_a], [0, 0, 1]],   J_b = blkdiag(R(theta_a), 1),

so ``C_c = J_a C_a J_a^T + J_b C_b J_b^T`` when ``a`` and ``b`` are independent.

Joint refinement
----------------
:func:`refine_chain` is a small pose graph solved by Gauss-Newton (analytic Jacobians, step
halving): a prior on robot 0, one relative-pose factor per link and
any further measurements between robots that are not neighbours in the chain (relative poses,
range-bearing or range detections). Marginal covariances are the diagonal blocks of the inverse
information ``(J^T J)^-1`` at the solution. Without such further measurements the graph is a tree
and the refinement is the composition itself (same means, same covariances to first order).

The links are treated as independent factors. They are not exactly: links ``k -> k + 1`` and
``k + 1 -> k + 2`` both predict with robot ``k + 1``'s odometry. Covariance intersection would be
safe for any correlation but throws away information on every link; here each link is re-anchored
by its own LiDAR detections every few steps (independent noise per scan), which leaves only the
odometry accumulated since the last detection shared, so the pose graph's independence assumption
is close and keeps the full information of the loop measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ChainscoutError

#: 95 % quantile of chi-square with 3 degrees of freedom (the NEES bound of a pose).
NEES_BOUND_95 = float(chi2.ppf(0.95, 3))


class ChainPoseError(ChainscoutError, ValueError):
    """Bad input to the chain-pose functions (shapes, covariances, factor indices)."""


@dataclass(frozen=True, eq=False)
class ChainPoses:
    """Poses of the robots of a chain in the entry frame.

    Attributes
    ----------
    poses : numpy.ndarray
        ``(N, 3)`` ``[x, y, theta]``, m, m, rad.
    covs : numpy.ndarray
        ``(N, 3, 3)`` marginal covariances, SI units squared.
    joint : numpy.ndarray
        ``(3N, 3N)`` joint covariance (pose ``k`` in rows ``3k:3k+3``).
    """

    poses: np.ndarray
    covs: np.ndarray
    joint: np.ndarray


@dataclass(frozen=True, eq=False)
class PoseFactor:
    """Relative pose of robot ``j`` in robot ``i``'s frame (``pose (3,)``, ``cov (3, 3)``)."""

    i: int
    j: int
    pose: np.ndarray
    cov: np.ndarray


@dataclass(frozen=True, eq=False)
class RangeBearingFactor:
    """Robot ``i`` detects robot ``j``: ``z = [range m, bearing rad]`` in ``i``'s frame,
    ``cov (2, 2)``."""

    i: int
    j: int
    z: np.ndarray
    cov: np.ndarray


@dataclass(frozen=True, eq=False)
class RangeFactor:
    """Distance between robots ``i`` and ``j`` (m) with variance ``var`` (m^2)."""

    i: int
    j: int
    range: float
    var: float


def compose_jacobians(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``(J_a, J_b)`` of ``a (+) b`` with respect to ``a`` and ``b`` (3 x 3 each)."""
    c, s = math.cos(float(a[2])), math.sin(float(a[2]))
    bx, by = float(b[0]), float(b[1])
    Ja = np.array([[1.0, 0.0, -s * bx - c * by], [0.0, 1.0, c * bx - s * by], [0.0, 0.0, 1.0]])
    Jb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Ja, Jb


def _compose(a, b) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array(
        [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])]
    )


def _check_cov(c, n: int, what: str) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    if c.shape != (n, n) or not np.all(np.isfinite(c)):
        raise ChainPoseError(f"{what}: covariance must be a finite ({n}, {n}) array")
    c = 0.5 * (c + c.T)
    if np.any(np.linalg.eigvalsh(c) < 0):
        raise ChainPoseError(f"{what}: covariance must be positive semi-definite")
    return c


def _check_covs(cs: np.ndarray, what: str) -> np.ndarray:
    """:func:`_check_cov` of each ``(3, 3)`` matrix of ``cs`` ``(K, 3, 3)``, in one stacked
    eigenvalue call (LAPACK solves each matrix of the stack on its own, so the verdicts and the
    symmetrised matrices are those of the calls one by one); the error names the first bad
    matrix as ``f"{what} {k}"``."""
    if len(cs) == 0:
        return cs.copy()
    finite = np.all(np.isfinite(cs), axis=(1, 2))
    n_ok = len(cs) if finite.all() else int(np.flatnonzero(~finite)[0])
    c = 0.5 * (cs + np.swapaxes(cs, 1, 2))
    bad = np.any(np.linalg.eigvalsh(c[:n_ok]) < 0, axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ChainPoseError(f"{what} {k}: covariance must be positive semi-definite")
    if n_ok < len(cs):
        raise ChainPoseError(f"{what} {n_ok}: covariance must be a finite (3, 3) array")
    return c


def _check_pose(p, what: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ChainPoseError(f"{what}: pose must be a finite (3,) array")
    return p


def compose_chain(anchor, anchor_cov, rel_poses, rel_covs) -> ChainPoses:
    """Compose the chain ``X_0 = anchor``, ``X_{k+1} = X_k (+) r_k`` with first-order covariance.

    Parameters
    ----------
    anchor : array_like
        ``(3,)`` pose of robot 0 in the entry frame.
    anchor_cov : array_like
        ``(3, 3)`` its covariance.
    rel_poses : array_like
        ``(K, 3)`` link estimates: robot ``k + 1``'s pose in robot ``k``'s frame.
    rel_covs : array_like
        ``(K, 3, 3)`` their covariances; links and anchor are taken as independent.

    Returns
    -------
    ChainPoses
        ``K + 1`` poses with marginal and joint covariances.
    """
    x = _check_pose(anchor, "anchor")
    C0 = _check_cov(anchor_cov, 3, "anchor")
    R = np.asarray(rel_poses, dtype=float).reshape(-1, 3)
    Rc = np.asarray(rel_covs, dtype=float).reshape(-1, 3, 3)
    if len(R) != len(Rc) or not np.all(np.isfinite(R)):
        raise ChainPoseError("compose_chain: rel_poses and rel_covs must be finite, one per link")
    N = len(R) + 1
    covs_in = _check_covs(Rc, "link")
    poses = np.empty((N, 3))
    joint = np.zeros((3 * N, 3 * N))
    poses[0] = x
    joint[:3, :3] = C0
    for k in range(N - 1):
        Ck = covs_in[k]
        Ja, Jb = compose_jacobians(poses[k], R[k])
        poses[k + 1] = _compose(poses[k], R[k])
        a, b = slice(3 * k, 3 * k + 3), slice(3 * k + 3, 3 * k + 6)
        # cross-covariance with every earlier pose goes through J_a; the link adds J_b C J_b^T
        cross = Ja @ joint[a, : 3 * k + 3]
        joint[b, : 3 * k + 3] = cross
        joint[: 3 * k + 3, b] = cross.T
        joint[b, b] = Ja @ joint[a, a] @ Ja.T + Jb @ Ck @ Jb.T
    covs = np.stack([joint[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] for k in range(N)])
    return ChainPoses(poses, covs, joint)


def relative_jacobians(a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``u = (-)a (+) b`` (pose of ``b`` in ``a``'s frame) and its Jacobians w.r.t. ``a``, ``b``."""
    c, s = math.cos(float(a[2])), math.sin(float(a[2]))
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    u = np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(float(b[2] - a[2]))])
    Ja = np.array([[-c, -s, -s * dx + c * dy], [s, -c, -c * dx - s * dy], [0.0, 0.0, -1.0]])
    Jb = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return u, Ja, Jb


def _whitener(cov) -> np.ndarray:
    """``W`` with ``W^T W = cov^-1`` (upper Cholesky factor of the information)."""
    return np.linalg.cholesky(np.linalg.inv(cov)).T


def refine_chain(
    anchor, anchor_cov, factors, initial=None, n_poses: int | None = None, max_iterations: int = 20
):
    """Joint maximum-likelihood poses of the chain given every measurement (a pose graph).

    Parameters
    ----------
    anchor, anchor_cov : array_like
        Prior ``(3,)`` and ``(3, 3)`` on robot 0's pose (fixes the gauge).
    factors : sequence
        :class:`PoseFactor`, :class:`RangeBearingFactor` and :class:`RangeFactor` between
        robots ``0 .. N-1``; every robot must be connected to robot 0.
    initial : array_like, optional
        ``(N, 3)`` starting poses (e.g. the composition); default: composition of the pose
        factors ``k -> k + 1``.
    n_poses : int, optional
        ``N``; default: one more than the largest index in ``factors``.
    max_iterations : int
        Gauss-Newton iterations at most.

    Returns
    -------
    ChainPoses
        Refined poses with marginal (and joint) covariances from the inverse information.

    Raises
    ------
    ChainPoseError
        Bad factor, or the information is singular (a robot not tied to robot 0).
    """
    a0 = _check_pose(anchor, "anchor")
    W0 = _whitener(_check_cov(anchor_cov, 3, "anchor"))
    factors = list(factors)
    N = n_poses if n_poses is not None else 1 + max([0] + [max(f.i, f.j) for f in factors])
    prepared = []
    for f in factors:
        if not (0 <= f.i < N and 0 <= f.j < N and f.i != f.j):
            raise ChainPoseError(f"factor {f.i} -> {f.j}: indices must differ and be in [0, {N})")
        if isinstance(f, PoseFactor):
            prepared.append(
                (f, _check_pose(f.pose, "factor"), _whitener(_check_cov(f.cov, 3, "factor")))
            )
        elif isinstance(f, RangeBearingFactor):
            z = np.asarray(f.z, dtype=float)
            if z.shape != (2,) or not np.all(np.isfinite(z)) or z[0] <= 0:
                raise ChainPoseError(
                    f"factor {f.i} -> {f.j}: z must be a finite [range > 0, bearing]"
                )
            prepared.append((f, z, _whitener(_check_cov(f.cov, 2, "factor"))))
        elif isinstance(f, RangeFactor):
            if not (math.isfinite(f.range) and f.range > 0 and math.isfinite(f.var) and f.var > 0):
                raise ChainPoseError(f"factor {f.i} -> {f.j}: range and var must be positive")
            prepared.append((f, float(f.range), np.array([[1.0 / math.sqrt(f.var)]])))
        else:
            raise ChainPoseError(f"unknown factor type {type(f).__name__}")
    if initial is None:
        initial = np.zeros((N, 3))
        initial[0] = a0
        links = {f.i: f for f, *_ in prepared if isinstance(f, PoseFactor) and f.j == f.i + 1}
        for k in range(N - 1):
            rel = links[k].pose if k in links else np.zeros(3)
            initial[k + 1] = _compose(initial[k], np.asarray(rel, dtype=float))
    x0 = np.asarray(initial, dtype=float).reshape(N, 3)
    n_res = 3 + sum(
        3 if isinstance(f, PoseFactor) else 2 if isinstance(f, RangeBearingFactor) else 1
        for f, *_ in prepared
    )

    def fun_jac(v):
        X = v.reshape(N, 3)
        r = np.empty(n_res)
        J = np.zeros((n_res, 3 * N))
        e = X[0] - a0
        e[2] = wrap_angle(e[2])
        r[:3] = W0 @ e
        J[:3, :3] = W0
        row = 3
        for f, z, W in prepared:
            u, Ja, Jb = relative_jacobians(X[f.i], X[f.j])
            if isinstance(f, PoseFactor):
                e = u - z
                e[2] = wrap_angle(e[2])
                Ga, Gb = Ja, Jb
            else:
                rr = math.hypot(u[0], u[1])
                if rr < 1e-9:
                    raise ChainPoseError(f"factor {f.i} -> {f.j}: robots coincide")
                Dr = np.array([[u[0] / rr, u[1] / rr, 0.0]])
                if isinstance(f, RangeBearingFactor):
                    Db = np.array([[-u[1] / rr**2, u[0] / rr**2, 0.0]])
                    D = np.vstack([Dr, Db])
                    e = np.array([rr - z[0], wrap_angle(math.atan2(u[1], u[0]) - z[1])])
                else:
                    D = Dr
                    e = np.array([rr - z])
                Ga, Gb = D @ Ja, D @ Jb
            d = len(e)
            r[row : row + d] = W @ e
            J[row : row + d, 3 * f.i : 3 * f.i + 3] = W @ Ga
            J[row : row + d, 3 * f.j : 3 * f.j + 3] = W @ Gb
            row += d
        return r, J

    # Gauss-Newton from the composition (one or two steps when the loops agree with the
    # chain), halving a step that does not lower the cost
    v = x0.ravel().copy()
    r, J = fun_jac(v)
    cost = float(r @ r)
    for _ in range(max_iterations):
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        t = 1.0
        while t > 1e-4:
            v_new = v + t * step
            r_new, J_new = fun_jac(v_new)
            c_new = float(r_new @ r_new)
            if c_new <= cost:
                break
            t *= 0.5
        else:
            break
        v, r, J, done = v_new, r_new, J_new, cost - c_new <= 1e-12 * max(cost, 1.0)
        cost = c_new
        if done or np.max(np.abs(t * step)) < 1e-10:
            break
    X = v.reshape(N, 3).copy()
    X[:, 2] = wrap_angle(X[:, 2])
    info = J.T @ J
    if np.linalg.matrix_rank(info) < 3 * N:
        raise ChainPoseError("refine_chain: information is singular (a robot not tied to robot 0)")
    joint = np.linalg.inv(info)
    joint = 0.5 * (joint + joint.T)
    covs = np.stack([joint[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] for k in range(N)])
    return ChainPoses(X, covs, joint)


def chain_factors(rel_poses, rel_covs) -> list[PoseFactor]:
    """One :class:`PoseFactor` per link ``k -> k + 1``."""
    return [
        PoseFactor(k, k + 1, np.asarray(p, dtype=float), np.asarray(c, dtype=float))
        for k, (p, c) in enumerate(zip(rel_poses, rel_covs, strict=True))
    ]


def pose_errors(estimate, truth) -> np.ndarray:
    """``(N, 3)`` errors ``estimate - truth`` with the heading wrapped."""
    e = np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float)
    e = np.atleast_2d(e).copy()
    e[:, 2] = wrap_angle(e[:, 2])
    return e


def nees(estimate, truth, covs) -> np.ndarray:
    """Normalised estimation error squared of each pose ``(N,)`` (3 dof)."""
    e = pose_errors(estimate, truth)
    C = np.asarray(covs, dtype=float).reshape(-1, 3, 3)
    return np.einsum("ni,ni->n", e, np.linalg.solve(C, e[..., None])[..., 0])
