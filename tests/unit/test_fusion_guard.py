"""Fusion acceptance guard: pair quality gates and the per-view Mahalanobis check of corrections."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.estimation.fusion import (
    FusionInputError,
    FusionParams,
    View,
    demo_room,
    fuse_views,
    perturb_poses,
    pose_errors,
    simulated_points,
)

SIGMA_XY, SIGMA_TH = 0.2, np.radians(3.0)


@pytest.fixture(scope="module")
def room():
    occ, res, origin = demo_room()
    s = np.linspace(0.0, 1.0, 6)
    truth = np.column_stack([1.5 + 9.0 * s, 4.0 + 1.5 * np.sin(3.0 * s), 1.5 * s])
    pts = simulated_points(occ, res, origin, truth, 720, 10.0, 0.01, np.random.default_rng(2))
    noisy = perturb_poses(truth, SIGMA_XY, SIGMA_TH, np.random.default_rng(7))
    return truth, pts, noisy


def _params(**kw):
    return FusionParams(prior_sigma_xy=SIGMA_XY, prior_sigma_theta=SIGMA_TH, **kw)


def test_consistent_priors_accept_every_correction(room):
    truth, pts, noisy = room
    res = fuse_views([View(p, q) for p, q in zip(pts, noisy, strict=True)], _params())
    assert res.rejected == {}
    ta, _ = pose_errors(res.poses, truth)
    assert np.median(ta) < 0.03
    assert res.summary()["corrections_rejected"] == {}


def test_corrections_beyond_the_prior_keep_the_estimate_and_are_reported(room):
    truth, pts, noisy = room
    views = [View(p, q) for p, q in zip(pts, noisy, strict=True)]
    free = fuse_views(views, _params(max_correction_chi2=1e9))
    c = free.corrections
    m2 = c[:, 0] ** 2 / SIGMA_XY**2 + c[:, 1] ** 2 / SIGMA_XY**2 + c[:, 2] ** 2 / SIGMA_TH**2
    # a gate at chi-square 1.0 (instead of the 99 % point 11.34) refuses the larger corrections
    res = fuse_views(views, _params(max_correction_chi2=1.0))
    expect = sorted(int(k) for k in np.flatnonzero(m2 > 1.0))
    assert 0 < len(expect) < len(views)
    assert sorted(res.rejected) == expect
    assert all("Mahalanobis" in r for r in res.rejected.values())
    assert np.array_equal(res.poses[expect], noisy[expect])
    keep = [k for k in range(len(views)) if k not in expect]
    assert np.allclose(res.poses[keep], free.poses[keep])
    assert json.dumps(res.summary())


def test_tight_prior_anchors_the_gauge(room):
    truth, pts, noisy = room
    # view 0 surveyed (its true pose, tiny covariance): the registered set is pulled onto it
    est = noisy.copy()
    est[0] = truth[0]
    covs = [np.diag([1e-4, 1e-4, 2.5e-5])] + [None] * (len(truth) - 1)
    views = [View(p, q, covariance=c) for p, q, c in zip(pts, est, covs, strict=True)]
    res = fuse_views(views, _params())
    world_err = np.hypot(*(res.poses[:, :2] - truth[:, :2]).T)
    assert world_err[0] < 0.02
    assert np.median(world_err) < 0.1


def test_pair_quality_gates_reject_with_reasons(room):
    _, pts, noisy = room
    views = [View(p, q) for p, q in zip(pts, noisy, strict=True)]
    few = fuse_views(views, _params(min_correspondences=100_000))
    assert few.status == "no pair registered"
    assert all("correspondences" in p.reason for p in few.pairs)
    assert np.array_equal(few.poses, noisy)
    rough = fuse_views(views, _params(max_inlier_rmse=1e-4))
    assert all(not p.accepted and "inlier RMSE" in p.reason for p in rough.pairs)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"max_inlier_rmse": 0.0}, "max_inlier_rmse"),
        ({"min_correspondences": 0}, "min_correspondences"),
        ({"max_correction_chi2": -1.0}, "max_correction_chi2"),
    ],
)
def test_guard_params_are_validated(kw, field):
    with pytest.raises(ConfigError, match=field):
        FusionParams(**kw)


def test_bad_covariance_is_a_clear_error():
    with pytest.raises(FusionInputError, match="covariance"):
        View(np.zeros((20, 2)), np.zeros(3), covariance=np.eye(2))
    with pytest.raises(FusionInputError, match="positive definite"):
        View(np.zeros((20, 2)), np.zeros(3), covariance=-np.eye(3))


def test_best_view_gauge_keeps_the_best_known_view(room):
    truth, pts, noisy = room
    est = noisy.copy()
    est[2] = truth[2]
    covs = [None, None, np.diag([1e-4, 1e-4, 2.5e-5]), None, None, None]
    views = [View(p, q, covariance=c) for p, q, c in zip(pts, est, covs, strict=True)]
    res = fuse_views(views, _params(gauge="best-view"))
    assert np.allclose(res.poses[2], truth[2], atol=1e-9)
    world_err = np.hypot(*(res.poses[:, :2] - truth[:, :2]).T)
    assert np.median(world_err) < 0.05
    with pytest.raises(ConfigError, match="gauge"):
        FusionParams(gauge="mean")
