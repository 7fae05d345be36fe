"""Relative EKF: models and Jacobians, filterpy reference vs lean path, policies, bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from chainscout.core.errors import ConfigError
from chainscout.core.se2 import compose, inverse
from chainscout.estimation.detection import Detection
from chainscout.estimation.relative_ekf import (
    HEADING,
    OBSERVER,
    TARGET,
    LeanRelativeEKF,
    RelativeEKF,
    RelativeEKFParams,
    RelativeEstimate,
    RelativeLocalizer,
    increment,
    measurement_model,
    motion_model,
    motion_noise,
    pose_from_detections,
    residual,
)

BOTH = [RelativeEKF, LeanRelativeEKF]


def numeric_jacobian(f, x, eps=1e-6, angle_last=False):
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = eps
        d = np.asarray(f(x + e)) - np.asarray(f(x - e))
        if angle_last:
            d[-1] = math.remainder(d[-1], 2 * math.pi)
        cols.append(d / (2 * eps))
    return np.column_stack(cols)


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform([-4, -4, -math.pi], [4, 4, math.pi], size=(n, 3))
    s = s[np.hypot(s[:, 0], s[:, 1]) > 0.3]
    # headings right at the wrap point are the interesting ones
    s[0, 2] = math.pi - 1e-7
    s[1, 2] = -math.pi + 1e-7
    return s


@pytest.mark.parametrize("s", random_states(12))
def test_motion_jacobians_match_finite_differences(s):
    rng = np.random.default_rng(int(abs(s[0]) * 1000))
    u = np.r_[rng.normal(0, [0.5, 1.0, 0.5, 1.0]), 0.2]
    _, F, G = motion_model(s, u)
    Fn = numeric_jacobian(lambda q: motion_model(q, u)[0], s, angle_last=True)
    dt = u[4]

    def of_steps(w):
        return motion_model(s, [w[0] / dt, w[1] / dt, w[2] / dt, w[3] / dt, dt])[0]

    Gn = numeric_jacobian(of_steps, u[:4] * dt, angle_last=True)
    assert np.allclose(F, Fn, atol=1e-7)
    assert np.allclose(G, Gn, atol=1e-7)


@pytest.mark.parametrize("kind", [OBSERVER, TARGET, HEADING])
def test_measurement_jacobians_match_finite_differences(kind):
    for s in random_states(10, seed=1):
        _, H = measurement_model(kind, s)
        Hn = numeric_jacobian(lambda q: measurement_model(kind, q)[0], s, angle_last=True)
        assert np.allclose(H, Hn, atol=1e-6), (kind, s)


def test_motion_model_is_se2_composition_of_both_increments():
    s = np.array([1.0, 2.0, 0.5])
    u = [0.3, 0.2, 0.4, -0.1, 0.5]
    di = np.array(increment(0.3, 0.2, 0.5))
    dj = np.array(increment(0.4, -0.1, 0.5))
    expect = compose(compose(inverse(di), s), dj)
    assert np.allclose(motion_model(s, u)[0], expect, atol=1e-12)


def test_target_measurement_is_observer_seen_from_target():
    s = np.array([1.0, 2.0, 0.5])
    inv = inverse(s)
    z, _ = measurement_model(TARGET, s)
    assert z[0] == pytest.approx(math.hypot(inv[0], inv[1]))
    assert z[1] == pytest.approx(math.atan2(inv[1], inv[0]))


def test_residual_wraps_the_angle():
    d = residual(np.array([1.0, math.pi - 0.01]), np.array([0.5, -math.pi + 0.01]))
    assert d[0] == pytest.approx(0.5)
    assert d[1] == pytest.approx(-0.02)


def test_motion_noise_grows_with_motion_and_time():
    p = RelativeEKFParams()
    still = motion_noise([0, 0, 0, 0, 0.1], p)
    moving = motion_noise([0.5, 0.5, 0.5, 0.5, 0.1], p)
    assert np.all(np.diag(moving) > np.diag(still))
    assert still[0, 0] == pytest.approx(p.q_trans * 0.1)
    assert moving[0, 0] == pytest.approx(p.alpha1 * 0.05 + p.alpha2 * 0.05 + p.q_trans * 0.1)


@pytest.mark.parametrize(
    "field, value",
    [
        ("alpha1", -0.1),
        ("range_sigma", 0.0),
        ("gate_probability", 1.5),
        ("reinit_after", -1),
        ("bearing_sigma", float("nan")),
    ],
)
def test_params_validation_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        RelativeEKFParams(**{field: value})


def test_reference_is_a_filterpy_ekf():
    f = RelativeEKF(pose=[1, 0, 0], cov=np.eye(3))
    assert isinstance(f, ExtendedKalmanFilter)
    f.predict(np.array([0.2, 0.1, 0.2, 0.1, 0.1]))  # filterpy's own entry point
    assert f.F.shape == (3, 3) and f.Q.shape == (3, 3)


def test_lean_and_filterpy_give_identical_estimates():
    rng = np.random.default_rng(3)
    p = RelativeEKFParams()
    prior = ([2.0, 1.0, 3.1], np.diag([0.01, 0.01, 0.05]))
    a, b = RelativeEKF(p, *prior), LeanRelativeEKF(p, *prior)
    kinds = [OBSERVER, TARGET, HEADING]
    statuses = []
    for k in range(1500):
        u = rng.normal(size=4) * [0.3, 0.5, 0.3, 0.5]
        a.propagate(*u, 0.1)
        b.propagate(*u, 0.1)
        if k % 3 == 0:
            kind = kinds[(k // 3) % 3]
            if kind == HEADING:
                z = np.array([3.1 + rng.normal(0, 0.05)])
            else:
                z = np.array([2.2, 0.4]) + rng.normal(0, 0.05, 2)
            ra, rb = (
                a.update_measurement(kind, z, a.time, None),
                b.update_measurement(kind, z, b.time, None),
            )
            assert ra.status == rb.status
            statuses.append(ra.status)
            assert np.allclose(a.x, b.x, atol=1e-9) and np.allclose(a.P, b.P, atol=1e-9)
    assert {"accepted", "gated"} <= set(statuses)
    assert a.stats.accepted == b.stats.accepted > 100


@pytest.mark.parametrize("cls", BOTH)
def test_prediction_only_grows_the_covariance(cls):
    f = cls(pose=[2, 0, 0], cov=np.eye(3) * 1e-4)
    traces = []
    for _ in range(50):
        f.propagate(0.3, 0.2, 0.3, -0.1, 0.1)
        traces.append(np.trace(f.P))
    assert np.all(np.diff(traces) > 0)
    assert f.time == pytest.approx(5.0)
    est = f.estimate()
    assert isinstance(est, RelativeEstimate) and est.cov.shape == (3, 3) and est.time == f.time


@pytest.mark.parametrize("cls", BOTH)
def test_gating_rejects_an_outlier_and_keeps_the_state(cls):
    f = cls(pose=[2, 0, 0], cov=np.eye(3) * 1e-3)
    x0 = f.x.copy()
    r = f.update_observer_detection([4.0, 1.0], time=0.0)
    assert r.status == "gated" and r.nis > 100
    assert np.array_equal(f.x, x0)
    good = f.update_observer_detection([2.05, 0.01], time=0.0)
    assert good.accepted and f.stats.gated == 1 and f.stats.accepted == 1


@pytest.mark.parametrize("cls", BOTH)
def test_time_policy_stale_duplicate_and_future(cls):
    f = cls(pose=[2, 0, 0], cov=np.eye(3) * 1e-2, time=10.0)
    f.propagate(0.2, 0.0, 0.2, 0.0, 1.0)
    assert f.update_observer_detection([2.0, 0.0], time=10.5).status == "stale"
    assert f.update_observer_detection([2.0, 0.0], time=11.0).accepted
    assert f.update_observer_detection([2.0, 0.0], time=11.0).status == "duplicate"
    # same time, different value (a second sensor): applied
    assert f.update_observer_detection([2.01, 0.0], time=11.0).accepted
    # newer than the filter: predicted forward with the held odometry first
    assert f.update_observer_detection([2.0, 0.0], time=12.0).accepted
    assert f.time == pytest.approx(12.0)
    assert not f.predict_to(11.5, 0, 0, 0, 0)
    assert (f.stats.stale, f.stats.duplicate, f.stats.stale_odometry) == (1, 1, 1)


@pytest.mark.parametrize("cls", BOTH)
@pytest.mark.parametrize(
    "z", [[float("nan"), 0.1], [2.0, float("inf")], [-1.0, 0.2], [0.0, 0.1], [1.0, 2.0, 3.0]]
)
def test_bad_measurements_are_counted_not_raised(cls, z):
    f = cls(pose=[2, 0, 0], cov=np.eye(3) * 1e-2)
    x0 = f.x.copy()
    assert f.update_observer_detection(z, time=0.0).status == "invalid"
    assert f.update_target_detection(z, time=0.0).status == "invalid"
    assert f.stats.invalid == 2 and np.array_equal(f.x, x0)
    assert f.update_observer_detection([2.0, 0.0], R=np.full((2, 2), np.nan)).status == "invalid"
    assert f.update_observer_detection([2.0, 0.0], R=np.eye(3)).status == "invalid"
    assert f.update_observer_detection(["far", "left"]).status == "invalid"


def test_bad_odometry_raises_value_error():
    f = LeanRelativeEKF(pose=[2, 0, 0], cov=np.eye(3))
    with pytest.raises(ValueError, match="dt"):
        f.propagate(0, 0, 0, 0, -0.1)
    with pytest.raises(ValueError, match="finite"):
        f.propagate(float("nan"), 0, 0, 0, 0.1)
    with pytest.raises(ValueError, match="positive definite"):
        f.set_prior([0, 0, 0], -np.eye(3))


@pytest.mark.parametrize("cls", BOTH)
def test_initialisation_from_first_detection_has_unknown_heading(cls):
    p = RelativeEKFParams()
    f = cls(p)
    assert not f.initialised
    with pytest.raises(ValueError, match="prior"):
        f.estimate()
    # j's detection of i alone cannot place j: refused until i sees j
    assert f.update_target_detection([2.0, 0.5], time=0.0).status == "invalid"
    assert f.update_observer_detection([2.0, math.pi / 2], time=0.0).accepted
    est = f.estimate()
    assert est.pose[:2] == pytest.approx([0.0, 2.0], abs=1e-12)
    assert est.cov[2, 2] == pytest.approx(p.init_heading_sigma**2)
    # position covariance from the polar noise: range along y, bearing along -x
    assert est.cov[1, 1] == pytest.approx(p.range_sigma**2)
    assert est.cov[0, 0] == pytest.approx((2.0 * p.bearing_sigma) ** 2)


def test_both_detections_give_the_heading():
    true = np.array([1.5, 1.0, 2.5])
    zij, _ = measurement_model(OBSERVER, true)
    zji, _ = measurement_model(TARGET, true)
    pose, cov = pose_from_detections(zij, zji)
    assert pose == pytest.approx(true, abs=1e-12)
    p = RelativeEKFParams()
    assert cov[2, 2] == pytest.approx(2 * p.bearing_sigma**2)


@pytest.mark.parametrize("cls", BOTH)
def test_reverse_detections_make_the_heading_observable(cls):
    """Standing still, i's detections alone leave the heading unknown; j's pin it down."""
    true = np.array([2.0, 1.0, -2.0])
    rng = np.random.default_rng(5)
    p = RelativeEKFParams()
    one, two = cls(p), cls(p)
    for k in range(20):
        t = 0.1 * k
        for f in (one, two):
            f.predict_to(t, 0, 0, 0, 0)
        zij = measurement_model(OBSERVER, true)[0] + rng.normal(0, 0.01, 2)
        zji = measurement_model(TARGET, true)[0] + rng.normal(0, 0.01, 2)
        one.update_observer_detection(zij, t)
        two.update_observer_detection(zij, t)
        two.update_target_detection(zji, t)
    assert math.sqrt(one.P[2, 2]) > 2.0
    assert math.sqrt(two.P[2, 2]) < 0.02
    assert abs(math.remainder(two.x[2] - true[2], 2 * math.pi)) < 0.03


@pytest.mark.parametrize("cls", BOTH)
def test_lost_track_restarts_after_repeated_gating(cls):
    p = RelativeEKFParams(reinit_after=3)
    f = cls(p, pose=[5.0, 5.0, 0.3], cov=np.eye(3) * 1e-3)
    out = [f.update_observer_detection([2.0, 0.0], time=0.0).status for _ in range(3)]
    assert out == ["gated", "gated", "reinitialised"]
    assert f.x[:2] == pytest.approx([2.0, 0.0])
    assert f.x[2] == pytest.approx(0.3)
    assert f.P[2, 2] >= p.reinit_heading_sigma**2 and f.stats.reinitialised == 1
    assert f.update_observer_detection([2.0, 0.0], time=0.0).status == "duplicate"
    assert f.update_observer_detection([2.02, 0.0], time=0.0).accepted


def test_localizer_bank_associates_unlabelled_detections():
    bank = RelativeLocalizer(RelativeEKFParams(), lean=True)
    bank.add_neighbour("left", pose=[1.0, 1.0, 0.0], cov=np.eye(3) * 0.01)
    bank.add_neighbour("right", pose=[1.0, -1.0, 0.0], cov=np.eye(3) * 0.01)
    bank.predict(0.1, (0.2, 0.0), {"left": (0.2, 0.0), "right": (0.2, 0.0)})
    cov = np.diag([0.05**2, 0.02**2])

    def det(x, y):
        return Detection(math.hypot(x, y), math.atan2(y, x), cov, np.array([x, y]), 10, 0.0)

    # order swapped and one clutter detection far from both
    res = bank.update_detections([det(1.02, -0.98), det(5.0, 0.0), det(0.98, 1.01)], time=0.1)
    assert set(res) == {"left", "right"} and all(r.accepted for r in res.values())
    est = bank.estimates()
    assert est["left"].pose[1] > 0.9 and est["right"].pose[1] < -0.9
    assert est["left"].time == pytest.approx(0.1)


def test_update_measurement_rejects_an_unknown_kind():
    f = LeanRelativeEKF(pose=[2, 0, 0], cov=np.eye(3))
    with pytest.raises(ValueError, match="unknown kind"):
        f.update_measurement("sonar", [1.0, 0.0])
    assert f.update_measurement(HEADING, 0.1).accepted


# --- robust updates, track loss -----------------------------------------------------------------

ROBUST = RelativeEKFParams(
    second_order=True,
    range_sigma=0.01,
    range_sigma_per_m=0.03,
    detection_correlation_time=0.5,
    gate_probability=0.999999,
    inflate_probability=0.95,
    lost_after=3,
    reinit_heading_sigma=math.pi,
    reinit_pair_window=1.0,
)


def test_lean_and_filterpy_agree_with_the_robust_policies():
    rng = np.random.default_rng(8)
    prior = ([2.0, 1.0, 0.5], np.diag([0.01, 0.01, 0.05]))
    a, b = RelativeEKF(ROBUST, *prior), LeanRelativeEKF(ROBUST, *prior)
    statuses = set()
    for k in range(1200):
        u = rng.normal(size=4) * [0.3, 0.5, 0.3, 0.5]
        a.propagate(*u, 0.1)
        b.propagate(*u, 0.1)
        if k % 2 == 0:
            kind = (OBSERVER, TARGET)[(k // 2) % 2]
            z = measurement_model(kind, a.x)[0] + rng.normal(0, 0.03, 2)
            if rng.uniform() < 0.08:  # outliers of every size: band, gate, loss
                z = z + rng.normal(0, [1.0, 0.5])
                z[0] = abs(z[0]) + 0.1
            ra, rb = a.update_measurement(kind, z, a.time), b.update_measurement(kind, z, b.time)
            assert ra.status == rb.status
            statuses.add(ra.status)
            assert np.allclose(a.x, b.x, atol=1e-8) and np.allclose(a.P, b.P, atol=1e-8)
    assert {"accepted", "inflated", "gated"} <= statuses
    assert a.stats.inflated == b.stats.inflated > 5


def _sim_run(params, inject=None, steps=300, seed=2):
    """Simulated pair (benchmark helpers); ``inject = (step, mahalanobis distance)`` replaces
    the observer detection of that step by one that far from the prediction (a wrong
    association). Returns per-step NEES, trace of P and the statuses of the injected update."""
    from chainscout.simulation.benchmarking import load_benchmark

    bench = load_benchmark("ekf")
    sp = bench.sim_params()
    sim = bench.simulate_pair(sp, np.random.default_rng(seed), steps=steps)
    f = LeanRelativeEKF(params, sim["truth"][0], np.diag([0.05**2, 0.05**2, 0.05**2]))
    by_step = {}
    for k, kind, z in sim["meas"]:
        by_step.setdefault(k, []).append((kind, z))
    nees, trace, injected = [], [], None
    for k in range(1, steps):
        f.predict_to(k * sim["dt"], *sim["odometry"][k - 1, :4])
        for kind, z in by_step.get(k, ()):
            if inject and k == inject[0] and kind == OBSERVER:
                zhat, S, _ = f.predicted_measurement(OBSERVER)
                z = zhat + np.linalg.cholesky(S) @ np.array([inject[1], 0.0])
                before = np.trace(f.P)
                res = f.update_measurement(kind, z, k * sim["dt"])
                injected = (res, before, float(np.trace(f.P)))
                continue
            f.update_measurement(kind, z, k * sim["dt"])
        e = sim["truth"][k] - f.x
        e[2] = math.remainder(e[2], 2 * math.pi)
        nees.append(float(e @ np.linalg.solve(f.P, e)))
        trace.append(float(np.trace(f.P)))
    return np.array(nees), np.array(trace), injected


def test_a_wrong_association_does_not_make_the_filter_inconsistent():
    from dataclasses import replace

    from chainscout.simulation.benchmarking import load_benchmark

    sp = load_benchmark("ekf").sim_params()
    robust = replace(sp, gate_probability=0.999999, inflate_probability=0.95)
    plain = replace(sp, gate_probability=0.999999)
    k0 = 100
    bound = 7.815  # chi-square 95 %, 3 dof
    clean, clean_trace, _ = _sim_run(robust)
    nees, trace, (res, before, tr) = _sim_run(robust, inject=(k0, 4.5))
    nees_p, trace_p, (res_p, _, tr_p) = _sim_run(plain, inject=(k0, 4.5))
    assert res.status == "inflated" and res_p.status == "accepted"
    # the inflated update shrinks the covariance less (floor: half the trace before it)
    assert tr >= 0.5 * before and tr > 1.3 * tr_p
    assert trace.min() >= 0.9 * clean_trace.min()  # no collapse below the clean run's floor
    # back inside the bound within 10 steps (1 s, two detections) and consistent afterwards
    after = nees[k0 - 1 :]
    assert np.argmax(after <= bound) <= 10
    assert np.mean(after[10:] <= bound) >= 0.9
    assert np.mean(nees) < 1.3 * np.mean(clean)
    # the plain filter, fooled by the same detection, ends up further from the truth
    assert nees_p[k0 - 1] > nees[k0 - 1]
    # a grossly wrong one is gated by the outer guard
    _, _, (gross, _, _) = _sim_run(robust, inject=(k0, 30.0))
    assert gross.status == "gated"


@pytest.mark.parametrize("paired", [True, False])
def test_reinitialisation_prior_contains_the_truth(paired):
    """A track started far off is lost after three gated detections and restarts from the
    next detection of j: the new prior holds the truth (NEES inside the 95 % bound about 95 %
    of the time over random geometries), with the heading from the two-way pair or unknown."""
    rng = np.random.default_rng(1 if paired else 2)
    inside, sig_h = [], []
    for _ in range(200):
        true = np.r_[rng.uniform(-4, 4, 2), rng.uniform(-math.pi, math.pi)]
        if math.hypot(*true[:2]) < 0.5:
            continue
        f = LeanRelativeEKF(ROBUST, true + [4.0, -4.0, 2.0], np.eye(3) * 1e-3)
        R = ROBUST.detection_cov(math.hypot(*true[:2]))
        sd = np.sqrt(np.diag(R))

        def det(kind, t, true=true, sd=sd):
            return measurement_model(kind, true)[0] + rng.normal(0, 1, 2) * sd

        t = 0.0
        for _ in range(20):  # j's detections of i: gated (a few may fall in the band) until lost
            f.update_measurement(TARGET, det(TARGET, t), t)
            t += 0.2
            if f.lost:
                break
        if not f.lost:  # the robust band walked the estimate back instead: no loss to test
            continue
        assert f.stats.gated >= 3
        assert f.update_measurement(TARGET, det(TARGET, t), t).status == "held"
        if paired:
            f.update_measurement(TARGET, det(TARGET, t), t + 0.1)  # still lost: held
            t += 0.1
        else:
            t += 2.0  # the last detection of i is too old to pair
            f.predict_to(t, 0, 0, 0, 0)
        assert f.update_measurement(OBSERVER, det(OBSERVER, t), t).status == "reinitialised"
        e = true - f.x
        e[2] = math.remainder(e[2], 2 * math.pi)
        inside.append(e @ np.linalg.solve(f.P, e) <= 7.815)
        sig_h.append(math.sqrt(f.P[2, 2]))
    assert len(inside) > 150 and np.mean(inside) >= 0.9
    if paired:
        assert np.median(sig_h) < 0.05
    else:
        assert min(sig_h) >= math.pi - 1e-9


def test_range_noise_grows_with_range_and_bursts_are_discounted():
    p = RelativeEKFParams(range_sigma=0.01, range_sigma_per_m=0.05, detection_correlation_time=2.0)
    assert p.detection_cov(4.0)[0, 0] == pytest.approx(0.01**2 + 0.2**2)
    pose, cov = pose_from_detections([4.0, 0.0], None, p)
    assert cov[0, 0] == pytest.approx(0.01**2 + 0.2**2)
    white = LeanRelativeEKF(RelativeEKFParams(), pose=[2, 0, 0], cov=np.eye(3) * 0.1)
    burst = LeanRelativeEKF(
        RelativeEKFParams(detection_correlation_time=2.0), pose=[2, 0, 0], cov=np.eye(3) * 0.1
    )
    for k in range(10):  # ten detections in one second: one correlated error, not ten
        for f in (white, burst):
            f.update_observer_detection([2.0, 0.0], time=0.1 * k + 0.1)
    assert burst.P[0, 0] > 4 * white.P[0, 0]


def test_second_order_term_matches_monte_carlo():
    """The term is the covariance of the quadratic part of the range/bearing expansion,
    ``1/2 d^T H_a d``, for a Gaussian position error ``d``: checked with Hessians taken by
    finite differences and 2e5 Monte-Carlo samples (to 5 %)."""
    from chainscout.estimation.relative_ekf import _second_order_term

    rng = np.random.default_rng(0)
    x = np.array([1.6, 1.2, 0.4])
    P = np.array([[0.09, 0.03, 0.01], [0.03, 0.06, 0.0], [0.01, 0.0, 0.1]])
    eps = 1e-4

    def hess(k):
        def grad(p):
            return numeric_jacobian(lambda q: measurement_model(OBSERVER, q)[0], p)[k, :2]

        return np.column_stack(
            [(grad(x + e) - grad(x - e)) / (2 * eps) for e in (np.r_[eps, 0, 0], np.r_[0, eps, 0])]
        )

    Hs = [hess(0), hess(1)]
    d = rng.multivariate_normal(np.zeros(2), P[:2, :2], size=200_000)
    q = np.column_stack([0.5 * np.einsum("ti,ij,tj->t", d, H, d) for H in Hs])
    term = _second_order_term(x, P)
    assert np.allclose(np.cov(q.T), term, rtol=0.05, atol=1e-6)
    # the target kind has the same Hessians over the position (the heading enters linearly)
    assert np.allclose(
        numeric_jacobian(lambda q: measurement_model(TARGET, q)[0], x + [0.01, 0, 0])[:, :2]
        - numeric_jacobian(lambda q: measurement_model(TARGET, q)[0], x)[:, :2],
        numeric_jacobian(lambda q: measurement_model(OBSERVER, q)[0], x + [0.01, 0, 0])[:, :2]
        - numeric_jacobian(lambda q: measurement_model(OBSERVER, q)[0], x)[:, :2],
        atol=1e-6,
    )
    f = LeanRelativeEKF(RelativeEKFParams(second_order=True), pose=x, cov=P)
    g = LeanRelativeEKF(RelativeEKFParams(), pose=x, cov=P)
    z = measurement_model(OBSERVER, x)[0] + [0.05, 0.02]
    f.update_observer_detection(z, 0.0)
    g.update_observer_detection(z, 0.0)
    assert np.trace(f.P) > np.trace(g.P)  # the wide prior's update claims less


# --- restart hypotheses, heading drift ---------------------------------------------------------


def _burst_run(misassociation, seed=3, steps=600, k0=200, quiet=300, burst=3):
    """Simulated pair: from step ``k0`` three detections of j by i read j at a wrong place
    (consistent with each other, 60 % of the range, 1 rad off in bearing), then only j's
    detections of i arrive for ``quiet`` steps (i does not see j), then both again."""
    from dataclasses import replace

    from chainscout.simulation.benchmarking import load_benchmark

    bench = load_benchmark("ekf")
    sp = bench.sim_params()
    p = replace(
        sp,
        gate_probability=0.999999,
        inflate_probability=0.95,
        second_order=True,
        reinit_heading_sigma=math.pi,
        restart_misassociation_probability=misassociation,
    )
    sim = bench.simulate_pair(sp, np.random.default_rng(seed), steps=steps)
    f = LeanRelativeEKF(p, sim["truth"][0], np.diag([0.05**2, 0.05**2, 0.05**2]))
    by_step = {}
    for k, kind, z in sim["meas"]:
        by_step.setdefault(k, []).append((kind, z))
    nees, wrong = [], 0
    for k in range(1, steps):
        f.predict_to(k * sim["dt"], *sim["odometry"][k - 1, :4])
        for kind, z in by_step.get(k, ()):
            if kind == OBSERVER and k >= k0 and wrong < burst:
                r, b = np.hypot(*sim["truth"][k][:2]), math.atan2(*sim["truth"][k][1::-1])
                z = np.array([0.6 * r, b + 1.0])
                wrong += 1
            elif kind == OBSERVER and k0 <= k < k0 + quiet:
                continue
            f.update_measurement(kind, z, k * sim["dt"])
        e = sim["truth"][k] - f.x
        e[2] = math.remainder(e[2], 2 * math.pi)
        nees.append(float(e @ np.linalg.solve(f.P, e)))
    return np.array(nees), f.stats


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_a_wrong_detection_burst_does_not_give_a_confident_wrong_estimate(seed):
    """Three consistent misreads restart the track; kept as a second hypothesis, the old track
    survives (j's detections of i favour it) and the NEES stays bounded, where replacing the
    track outright leaves a confident wrong estimate until i sees j again."""
    nees, st = _burst_run(0.5, seed)
    nees0, st0 = _burst_run(0.0, seed)
    clean, _ = _burst_run(0.5, seed, burst=0)  # the same quiet spell without the misreads
    assert st.reinitialised >= 1 and st0.reinitialised >= 1
    assert st.reverted >= 1  # the old hypothesis won
    after, after_clean = nees[199:499], clean[199:499]
    assert np.max(after) < max(30.0, 1.5 * np.max(after_clean))
    assert np.mean(after <= 7.815) >= np.mean(after_clean <= 7.815) - 0.05
    assert np.median(nees0[199:499]) > 100.0  # the plain restart: confidently wrong


def test_restart_hypotheses_agree_between_lean_and_filterpy():
    from dataclasses import replace

    p = replace(
        ROBUST,
        lost_after=0,
        restart_misassociation_probability=0.3,
        heading_drift=1e-5,
        second_order_motion=True,
    )
    prior = ([2.0, 1.0, 0.5], np.diag([0.01, 0.01, 0.05]))
    a, b = RelativeEKF(p, *prior), LeanRelativeEKF(p, *prior)
    rng = np.random.default_rng(4)
    for k in range(400):
        u = rng.normal(size=4) * [0.3, 0.3, 0.3, 0.3]
        a.propagate(*u, 0.1)
        b.propagate(*u, 0.1)
        if k % 3 == 0:
            kind = (OBSERVER, TARGET)[(k // 3) % 2]
            z = measurement_model(kind, a.x)[0] + rng.normal(0, 0.03, 2)
            if 100 <= k < 130 and kind == OBSERVER:
                z = np.array([z[0] + 2.0, z[1] + 1.0])
            ra, rb = a.update_measurement(kind, z, a.time), b.update_measurement(kind, z, b.time)
            assert ra.status == rb.status
            assert np.allclose(a.x, b.x, atol=1e-7) and np.allclose(a.P, b.P, atol=1e-7)
    assert a.stats.reinitialised == b.stats.reinitialised >= 1


def _gap_run(drift, seed, gap=150.0, dt=0.1):
    """Both robots drive the same commands; each truly turns with a constant rate error drawn
    from N(0, 1e-5 (rad/s)^2) (plus small white noise). No detections for ``gap`` s: heading
    NEES of the relative pose at the end."""
    from chainscout.core.se2 import relative

    rng = np.random.default_rng(seed)
    q = 1e-5
    p = RelativeEKFParams(alpha3=1e-4, alpha4=1e-3, q_rot=1e-6, heading_drift=drift)
    f = LeanRelativeEKF(p, [2.0, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-4]))
    bias = rng.normal(0, math.sqrt(q), 2)
    poses = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    n = int(round(gap / dt))
    for k in range(n):
        v, w = 0.2, 0.1 * math.sin(0.05 * k * dt)
        f.propagate(v, w, v, w, dt)
        for r in range(2):
            wt = w + bias[r] + rng.normal(0, 1e-3)
            dx, dy, dth = increment(v, wt, dt)
            poses[r] = compose(poses[r], np.array([dx, dy, dth]))
    truth = relative(poses[0], poses[1])
    e = math.remainder(truth[2] - f.x[2], 2 * math.pi)
    return e * e / f.P[2, 2]


def test_long_gap_heading_variance_covers_a_turn_rate_error():
    """Over a 150 s gap a constant turn-rate error grows the heading error with the square of
    time: with ``heading_drift`` at its variance the heading NEES at the end of the gap is
    inside the 95 % bound (chi-square 1 dof) about 95 % of the time; without, far less."""
    bound = 3.841
    with_drift = np.array([_gap_run(1e-5, s) for s in range(60)])
    without = np.array([_gap_run(0.0, s) for s in range(60)])
    assert np.mean(with_drift <= bound) >= 0.88
    assert np.mean(without <= bound) <= 0.6
    assert 0.5 < np.mean(with_drift) < 1.6


def _banana_run(second_order, seed, sigma=0.8):
    """Robot i stands still; j, whose relative heading is known to ``sigma`` rad, drives 6 m
    along a gentle curve with no detections: position NEES (2 dof) at the end."""
    rng = np.random.default_rng(seed)
    p = RelativeEKFParams(alpha1=1e-5, alpha3=1e-6, alpha4=1e-5, second_order_motion=second_order)
    th0 = rng.normal(0.0, sigma)
    f = LeanRelativeEKF(p, [1.0, 0.0, 0.0], np.diag([1e-4, 1e-4, sigma**2]))
    truth = np.array([1.0, 0.0, th0])
    for _ in range(300):
        f.propagate(0.0, 0.0, 0.2, 0.05, 0.1)
        truth = compose(truth, np.array(increment(0.2, 0.05, 0.1)))
    e = truth[:2] - f.x[:2]
    return float(e @ np.linalg.solve(f.P[:2, :2], e))


def test_second_order_motion_term_covers_the_heading_banana():
    """An uncertain heading bends j's displacement onto an arc; the linearised prediction only
    spreads it across the displacement. With the radial term the position NEES is inside the
    95 % bound (2 dof) about 90 % of the time (the filter keeps the arc's mode, not its
    shrunk mean) with a mean near 2; without it, far less."""
    bound = 5.991
    with_so = np.array([_banana_run(True, s) for s in range(200)])
    without = np.array([_banana_run(False, s) for s in range(200)])
    assert np.mean(with_so <= bound) >= 0.85 and np.mean(with_so) < 3.0
    assert np.mean(without <= bound) <= 0.5
