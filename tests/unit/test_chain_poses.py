"""Chain poses: composition against Monte-Carlo, the pose-graph refinement with a loop."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.angles import wrap_angle
from chainscout.estimation.chain_poses import (
    NEES_BOUND_95,
    ChainPoseError,
    PoseFactor,
    RangeBearingFactor,
    RangeFactor,
    chain_factors,
    compose_chain,
    nees,
    refine_chain,
)

ANCHOR = np.array([1.0, -2.0, 0.4])
ANCHOR_COV = np.diag([0.02**2, 0.03**2, 0.01**2])
RELS = np.array([[2.0, 0.5, 0.6], [1.5, -1.0, -0.9], [2.5, 0.3, 1.2], [1.0, 1.5, -0.4]])
RCOVS = np.array(
    [
        [[0.03**2, 0.0004, 0.0], [0.0004, 0.05**2, 0.0003], [0.0, 0.0003, 0.04**2]],
        np.diag([0.05**2, 0.02**2, 0.03**2]),
        np.diag([0.02**2, 0.04**2, 0.05**2]),
        np.diag([0.04**2, 0.04**2, 0.02**2]),
    ]
)


def _compose_batch(a, b):
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack(
        [
            a[:, 0] + c * b[:, 0] - s * b[:, 1],
            a[:, 1] + s * b[:, 0] + c * b[:, 1],
            wrap_angle(a[:, 2] + b[:, 2]),
        ],
        axis=1,
    )


def _mismatch(C_ref, C):
    """Largest |eigenvalue - 1| of C whitened by C_ref: 0 when equal, scale-free."""
    L = np.linalg.cholesky(C_ref)
    Li = np.linalg.inv(L)
    return float(np.max(np.abs(np.linalg.eigvalsh(Li @ C @ Li.T) - 1.0)))


def test_composition_matches_monte_carlo():
    rng = np.random.default_rng(4)
    n = 40000
    out = compose_chain(ANCHOR, ANCHOR_COV, RELS, RCOVS)
    X = rng.multivariate_normal(ANCHOR, ANCHOR_COV, n)
    samples = [X]
    for r, c in zip(RELS, RCOVS, strict=True):
        X = _compose_batch(X, rng.multivariate_normal(r, c, n))
        samples.append(X)
    S = np.stack(samples, axis=1)  # (n, N, 3)
    for k in range(len(RELS) + 1):
        e = S[:, k] - out.poses[k]
        e[:, 2] = wrap_angle(e[:, 2])
        assert np.allclose(e.mean(axis=0), 0.0, atol=0.02)
        # sampling error of a covariance from 40000 draws is ~1-2 %; first-order terms dominate
        assert _mismatch(out.covs[k], np.cov(e.T)) < 0.08, k
    # the joint covariance: first and last pose together
    e = np.hstack([S[:, 0] - out.poses[0], S[:, -1] - out.poses[-1]])
    e[:, 2] = wrap_angle(e[:, 2])
    e[:, 5] = wrap_angle(e[:, 5])
    idx = np.r_[0:3, 3 * len(RELS) : 3 * len(RELS) + 3]
    assert _mismatch(out.joint[np.ix_(idx, idx)], np.cov(e.T)) < 0.08
    # a Jacobian that forgets the heading's lever arm fails the same check
    wrong = ANCHOR_COV.copy()
    pose = ANCHOR.copy()
    for r, c in zip(RELS, RCOVS, strict=True):
        cth, sth = np.cos(pose[2]), np.sin(pose[2])
        Jb = np.array([[cth, -sth, 0], [sth, cth, 0], [0, 0, 1.0]])
        wrong = wrong + Jb @ c @ Jb.T
        pose = _compose_batch(pose[None], r[None])[0]
    ee = S[:, -1] - out.poses[-1]
    ee[:, 2] = wrap_angle(ee[:, 2])
    assert _mismatch(wrong, np.cov(ee.T)) > 0.5


def test_refinement_without_loop_is_the_composition():
    comp = compose_chain(ANCHOR, ANCHOR_COV, RELS, RCOVS)
    ref = refine_chain(ANCHOR, ANCHOR_COV, chain_factors(RELS, RCOVS))
    assert np.allclose(ref.poses, comp.poses, atol=1e-8)
    assert np.allclose(ref.joint, comp.joint, rtol=1e-6, atol=1e-12)


def _truth_chain():
    T = [ANCHOR]
    for r in RELS:
        T.append(_compose_batch(T[-1][None], r[None])[0])
    return np.array(T)


def _relative(a, b):
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap_angle(b[2] - a[2])])


@pytest.mark.parametrize("loop", ["pose", "range-bearing", "range"])
def test_loop_refinement_no_worse_and_tighter(loop):
    """Simulated chain, noisy links and one extra measurement from robot 0 to robot 4: over
    Monte-Carlo trials the refinement's error is no larger than the composition's, its
    covariance is smaller, and it stays consistent (mean NEES near 3)."""
    rng = np.random.default_rng(11)
    T = _truth_chain()
    u = _relative(T[0], T[-1])
    err_c, err_r, nees_r, nees_c = [], [], [], []
    for _ in range(200):
        a = rng.multivariate_normal(T[0], ANCHOR_COV)
        rels = np.array(
            [rng.multivariate_normal(_relative(T[k], T[k + 1]), RCOVS[k]) for k in range(4)]
        )
        comp = compose_chain(a, ANCHOR_COV, rels, RCOVS)
        if loop == "pose":
            Cz = np.diag([0.05**2, 0.05**2, 0.02**2])
            f = PoseFactor(0, 4, rng.multivariate_normal(u, Cz), Cz)
        else:
            z = np.array([np.hypot(u[0], u[1]), np.arctan2(u[1], u[0])])
            Cz = np.diag([0.03**2, 0.01**2])
            zz = rng.multivariate_normal(z, Cz)
            f = (
                RangeBearingFactor(0, 4, zz, Cz)
                if loop == "range-bearing"
                else RangeFactor(0, 4, float(zz[0]), Cz[0, 0])
            )
        ref = refine_chain(a, ANCHOR_COV, [*chain_factors(rels, RCOVS), f], initial=comp.poses)
        err_c.append(np.sum((comp.poses[1:, :2] - T[1:, :2]) ** 2))
        err_r.append(np.sum((ref.poses[1:, :2] - T[1:, :2]) ** 2))
        nees_c.append(nees(comp.poses, T, comp.covs))
        nees_r.append(nees(ref.poses, T, ref.covs))
        # smaller in the Loewner order: the composition linearised at the same poses minus
        # the refinement is positive semi-definite (the loop only adds information)
        at = compose_chain(
            ref.poses[0], ANCHOR_COV, [_relative(*ref.poses[k : k + 2]) for k in range(4)], RCOVS
        )
        for k in range(1, 5):
            d = np.linalg.eigvalsh(at.covs[k] - ref.covs[k])
            assert d.min() > -1e-9 * np.linalg.eigvalsh(at.covs[k]).max(), k
    assert np.trace(ref.covs[4][:2, :2]) < 0.9 * np.trace(comp.covs[4][:2, :2])
    assert np.mean(err_r) <= np.mean(err_c)
    nr = np.array(nees_r)
    assert 2.4 < nr.mean() < 3.6
    assert np.mean(nr < NEES_BOUND_95) > 0.9
    assert 2.4 < np.mean(nees_c) < 3.6


def test_bad_inputs_raise():
    with pytest.raises(ChainPoseError, match="covariance"):
        compose_chain(ANCHOR, -np.eye(3), RELS, RCOVS)
    with pytest.raises(ChainPoseError, match="one per link"):
        compose_chain(ANCHOR, ANCHOR_COV, RELS, RCOVS[:2])
    with pytest.raises(ChainPoseError, match="indices"):
        refine_chain(ANCHOR, ANCHOR_COV, [PoseFactor(0, 0, RELS[0], RCOVS[0])])
    with pytest.raises(ChainPoseError, match="singular"):
        # robot 2 is tied to nothing
        refine_chain(ANCHOR, ANCHOR_COV, [PoseFactor(0, 1, RELS[0], RCOVS[0])], n_poses=3)


def _compose_chain_reference(anchor, anchor_cov, rel_poses, rel_covs):
    """compose_chain as first written: each link's covariance checked on its own in the loop."""
    from chainscout.estimation.chain_poses import _check_cov, _compose, compose_jacobians

    x, C0 = np.asarray(anchor, float), _check_cov(anchor_cov, 3, "anchor")
    R, Rc = np.asarray(rel_poses, float), np.asarray(rel_covs, float)
    N = len(R) + 1
    poses, joint = np.empty((N, 3)), np.zeros((3 * N, 3 * N))
    poses[0], joint[:3, :3] = x, C0
    for k in range(N - 1):
        Ck = _check_cov(Rc[k], 3, f"link {k}")
        Ja, Jb = compose_jacobians(poses[k], R[k])
        poses[k + 1] = _compose(poses[k], R[k])
        a, b = slice(3 * k, 3 * k + 3), slice(3 * k + 3, 3 * k + 6)
        cross = Ja @ joint[a, : 3 * k + 3]
        joint[b, : 3 * k + 3] = cross
        joint[: 3 * k + 3, b] = cross.T
        joint[b, b] = Ja @ joint[a, a] @ Ja.T + Jb @ Ck @ Jb.T
    return poses, joint


def test_composition_with_the_checks_stacked_is_bit_identical():
    rng = np.random.default_rng(8)
    for n_links in (0, 1, 4, 7):
        for _ in range(30):
            rels = rng.normal(0.0, 1.5, (n_links, 3))
            A = rng.normal(0.0, 0.05, (n_links, 3, 3))
            # asymmetric round-off on purpose: the symmetrisation must be the same
            covs = A @ np.swapaxes(A, 1, 2) + 1e-9 * rng.random((n_links, 3, 3))
            out = compose_chain(ANCHOR, ANCHOR_COV, rels, covs)
            poses, joint = _compose_chain_reference(ANCHOR, ANCHOR_COV, rels, covs)
            assert np.array_equal(out.poses, poses) and np.array_equal(out.joint, joint)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({1: -np.eye(3)}, "link 1: covariance must be positive"),
        ({2: np.full((3, 3), np.nan)}, "link 2: covariance must be a finite"),
        # the first bad link is named, whatever is wrong with it
        ({3: np.full((3, 3), np.inf), 1: -np.eye(3)}, "link 1: covariance must be positive"),
        ({0: np.full((3, 3), np.nan), 2: -np.eye(3)}, "link 0: covariance must be a finite"),
    ],
)
def test_the_first_bad_link_covariance_is_named(bad, message):
    covs = RCOVS.copy()
    for k, c in bad.items():
        covs[k] = c
    with pytest.raises(ChainPoseError, match=message):
        compose_chain(ANCHOR, ANCHOR_COV, RELS, covs)
