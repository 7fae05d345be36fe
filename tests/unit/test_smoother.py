"""Batch MAP smoother: models against the EKF's, exact marginals, Monte-Carlo consistency, accuracy
against the EKF, the scipy cross-check, and a slice of real data; evo metrics; the filterpy peer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from chainscout.benchmarks import ekf as bench
from chainscout.core.errors import ConfigError
from chainscout.estimation.relative_ekf import (
    OBSERVER,
    TARGET,
    measurement_model,
    motion_model,
    motion_noise,
)
from chainscout.estimation.smoother import (
    SmootherParams,
    _Problem,
    _to_banded,
    block_marginals,
    jacobian,
    measurement_batch,
    motion_batch,
    motion_noise_batch,
    smooth,
)
from chainscout.estimation.trajectory_metrics import pose_errors, sample_every, se2_trajectory
from tests.conftest import data_path

PRIOR_SIGMA = 0.05
COV0 = np.eye(3) * PRIOR_SIGMA**2


def _sim(rng, steps=300):
    p = bench.sim_params()
    while True:  # robots 0.2 m in radius do not pass through each other
        sim = bench.simulate_pair(p, rng, steps=steps)
        if np.min(np.hypot(sim["truth"][:, 0], sim["truth"][:, 1])) >= bench.MIN_SEPARATION:
            return sim


def _smooth(sim, loss="none", **kw):
    p = bench.sim_params()
    ekf = bench.run_filter(sim, p, lean=True, prior_sigma=(PRIOR_SIGMA, PRIOR_SIGMA))
    res = smooth(
        sim["odometry"],
        sim["meas"],
        sim["truth"][0],
        COV0,
        p,
        SmootherParams(loss=loss, **kw),
        initial=ekf["x"],
    )
    return res, ekf


def test_vectorised_models_equal_the_ekf_models():
    rng = np.random.default_rng(0)
    S = rng.normal(0.0, 2.0, (40, 3))
    U = np.column_stack([rng.normal(0.0, 0.5, (40, 4)), rng.uniform(0.0, 0.3, 40)])
    p = bench.sim_params()
    Sn, F, G = motion_batch(S, U)
    M = motion_noise_batch(U, p)
    for k in range(40):
        s1, F1, G1 = motion_model(S[k], U[k])
        assert Sn[k] == pytest.approx(s1, abs=1e-12)
        assert F[k] == pytest.approx(F1, abs=1e-12) and G[k] == pytest.approx(G1, abs=1e-12)
        assert np.diag(motion_noise(U[k], p)) == pytest.approx(M[k], abs=1e-15)
    for kind in (OBSERVER, TARGET):
        z, H = measurement_batch(kind, S)
        for k in range(40):
            z1, H1 = measurement_model(kind, S[k])
            assert z[k] == pytest.approx(z1, abs=1e-12) and H[k] == pytest.approx(H1, abs=1e-12)


def test_jacobian_normal_equations_and_marginals_are_exact():
    rng = np.random.default_rng(1)
    sim = _sim(rng, steps=40)
    p = bench.sim_params()
    prob = _Problem(sim["odometry"], sim["meas"], sim["truth"][0], COV0, p, SmootherParams("none"))
    X = sim["truth"] + rng.normal(0.0, 0.05, sim["truth"].shape)
    prob.set_linearisation(X)
    x = X.ravel()
    J = jacobian(prob, x).toarray()
    h = 1e-6
    Jn = np.column_stack(
        [(prob.residuals(x + h * e) - prob.residuals(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    )
    assert np.max(np.abs(J - Jn)) < 1e-6
    r = prob.residuals(x)
    D, B, g, cost, _ = prob.normal_equations(X)
    assert cost == pytest.approx(0.5 * r @ r, rel=1e-12)
    assert g.ravel() == pytest.approx(J.T @ r, abs=1e-9)
    T = len(X)
    A = np.zeros((3 * T, 3 * T))
    for k in range(T):
        A[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = D[k]
    for k in range(T - 1):
        A[3 * k + 3 : 3 * k + 6, 3 * k : 3 * k + 3] = B[k]
        A[3 * k : 3 * k + 3, 3 * k + 3 : 3 * k + 6] = B[k].T
    assert np.max(np.abs(A - J.T @ J)) <= 1e-12 * np.max(np.abs(A))
    from scipy.linalg import cholesky_banded

    Z = np.linalg.inv(A)
    marg = block_marginals(cholesky_banded(_to_banded(D, B), lower=False), T)
    for k in range(T):
        blk = Z[3 * k : 3 * k + 3, 3 * k : 3 * k + 3]
        assert marg[k] == pytest.approx(blk, rel=1e-9, abs=1e-15)


def test_monte_carlo_nees_is_chi_square_3():
    """Mean NEES near 3 and 95 % of steps inside the chi-square(3) bound. A covariance off by a
    factor of 1.5 either way moves the mean NEES to 2 or 4.5 and out of these tolerances."""
    rng = np.random.default_rng(7)
    all_nees = []
    for _ in range(40):
        sim = _sim(rng)
        res, _ = _smooth(sim)
        assert res.converged
        all_nees.append(bench.nees(sim["truth"], res.x, res.cov))
    E = np.array(all_nees)
    assert 2.8 < E.mean() < 3.2
    inside = np.mean(E <= chi2.ppf(0.95, 3))
    assert 0.93 < inside < 0.97
    # the same numbers with the covariance scaled 1.5x fail the test
    assert not 2.8 < (E / 1.5).mean() < 3.2 and not 2.8 < (E * 1.5).mean() < 3.2


def test_smoother_beats_the_ekf_on_simulated_runs():
    rng = np.random.default_rng(3)
    e_b, e_f = [], []
    for _ in range(10):
        sim = _sim(rng)
        res, ekf = _smooth(sim, loss="huber")
        t = sim["truth"]
        e_b.append(np.sum((t[:, :2] - res.x[:, :2]) ** 2, axis=1))
        e_f.append(np.sum((t[:, :2] - ekf["x"][:, :2]) ** 2, axis=1))
        # the batch's marginal covariance is never larger than the filter's (equal at the last
        # step in theory; the two linearise at different estimates, hence 2 %)
        tr_b = np.trace(res.cov, axis1=1, axis2=2)
        tr_f = np.trace(ekf["P"], axis1=1, axis2=2)
        assert np.all(tr_b <= 1.02 * tr_f) and np.mean(tr_b) < 0.8 * np.mean(tr_f)
    rmse_b, rmse_f = math.sqrt(np.mean(e_b)), math.sqrt(np.mean(e_f))
    assert rmse_b < 0.85 * rmse_f


def test_scipy_least_squares_reaches_the_same_minimum():
    rng = np.random.default_rng(4)
    sim = _sim(rng, steps=80)
    a, _ = _smooth(sim, loss="none")
    b, _ = _smooth(sim, loss="none", solver="scipy")
    assert b.x == pytest.approx(a.x, abs=2e-4)
    assert b.cost == pytest.approx(a.cost, rel=1e-5)


def test_robust_loss_resists_a_wrong_detection():
    rng = np.random.default_rng(5)
    sim = _sim(rng, steps=200)
    k = 100
    z_true = measurement_model(OBSERVER, sim["truth"][k])[0]
    wrong = [(k, OBSERVER, z_true + np.array([3.0, 1.0]))]  # another robot, 3 m further
    bad = dict(sim, meas=sim["meas"] + wrong)
    clean, _ = _smooth(sim, loss="huber")
    plain, _ = _smooth(bad, loss="none")
    robust, _ = _smooth(bad, loss="huber")
    err = {
        n: np.linalg.norm(r.x[k, :2] - sim["truth"][k, :2])
        for n, r in (("clean", clean), ("plain", plain), ("robust", robust))
    }
    assert err["plain"] > 3 * err["robust"] and err["robust"] < 2 * err["clean"] + 0.02
    assert robust.downweighted >= 1 and clean.downweighted == 0


def test_bad_inputs_and_options():
    with pytest.raises(ConfigError):
        SmootherParams(loss="l1")
    with pytest.raises(ConfigError):
        SmootherParams(max_iterations=0)
    with pytest.raises(ConfigError):
        SmootherParams(loss_scale=-1.0)
    odo = np.tile([0.2, 0.0, 0.2, 0.0, 0.1], (5, 1))
    with pytest.raises(ValueError, match="step 9"):
        smooth(odo, [(9, OBSERVER, [1.0, 0.0])], [1.0, 0.0, 0.0], COV0)
    with pytest.raises(ValueError, match="kind"):
        smooth(odo, [(1, "lidar", [1.0, 0.0])], [1.0, 0.0, 0.0], COV0)
    with pytest.raises(ValueError, match="positive definite"):
        smooth(odo, [], [1.0, 0.0, 0.0], np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="scipy"):
        smooth(odo, [], [1.0, 0.0, 0.0], COV0, options=SmootherParams(solver="scipy"))
    # no detections: the batch is dead reckoning with the odometry-grown covariance
    res = smooth(odo, [], [1.0, 0.0, 0.0], COV0)
    assert res.x[-1] == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)
    assert np.all(np.diff(res.cov[:, 2, 2]) > 0)


# --- evo trajectory metrics --------------------------------------------------------------------


def test_evo_metrics_match_closed_forms():
    from evo.core import metrics

    rng = np.random.default_rng(6)
    t = 0.1 * np.arange(200)
    ref = np.column_stack(
        [np.cumsum(rng.normal(0, 0.1, (200, 2)), axis=0), rng.uniform(-3, 3, 200)]
    )
    est = ref + rng.normal(0.0, [0.2, 0.2, 0.3], (200, 3))
    out = pose_errors(t, ref, est, rpe_delta_s=1.0)
    assert out["ape_trans_rmse_m"] == pytest.approx(
        math.sqrt(np.mean(np.sum((ref[:, :2] - est[:, :2]) ** 2, axis=1))), rel=1e-12
    )
    # the closed-form heading error is evo's APE rotation angle
    ape = metrics.APE(metrics.PoseRelation.rotation_angle_rad)
    ape.process_data((se2_trajectory(t, ref), se2_trajectory(t, est)))
    assert out["ape_rot_rmse_rad"] == pytest.approx(
        ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-9
    )
    idx = sample_every(t, 1.0)
    assert idx.tolist() == list(range(0, 200, 10)) and out["rpe_pairs"] == 19
    # RPE of planar poses in closed form: the error of the relative motion over each pair
    from chainscout.core.se2 import relative

    dr, de = relative(ref[idx[:-1]], ref[idx[1:]]), relative(est[idx[:-1]], est[idx[1:]])
    err = relative(dr, de)
    assert out["rpe_trans_rmse_m"] == pytest.approx(
        math.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))), rel=1e-9
    )
    assert out["rpe_rot_rmse_rad"] == pytest.approx(math.sqrt(np.mean(err[:, 2] ** 2)), rel=1e-9)
    short = pose_errors(t[:5], ref[:5], est[:5], rpe_delta_s=1.0)
    assert short["rpe_pairs"] == 0 and math.isnan(short["rpe_trans_rmse_m"])


# --- the filterpy peer of bench ekf -------------------------------------------------------------


def test_filterpy_peer_gives_the_lean_filters_estimates():
    p = bench.sim_params()
    sim = _sim(np.random.default_rng(8))
    lean = bench.run_filter(sim, p, lean=True)
    peer = bench.run_peer(sim, p)
    assert np.max(np.abs(lean["x"] - peer["x"])) < 1e-9
    assert np.max(np.abs(lean["P"] - peer["P"])) < 1e-12
    assert type(peer["filter"]).__mro__[1].__name__ == "ExtendedKalmanFilter"


# --- real data -----------------------------------------------------------------------------------


def test_batch_on_a_dataset6_slice_beats_dead_reckoning():
    from chainscout.estimation.datasets.mrclam import load_mrclam, run_pair

    ds = load_mrclam(data_path("mrclam", "MRCLAM_Dataset6"))
    r = run_pair(ds, 5, 2, duration=300.0, lean=True)
    # measured: batch 0.23 m, EKF 0.32 m, dead reckoning 1.11 m
    assert math.isfinite(r.batch_position_rmse_m) and math.isfinite(r.batch_heading_rmse_rad)
    assert r.batch_position_rmse_m < 0.5 * r.odometry_position_rmse_m
    assert r.batch_heading_rmse_rad < r.odometry_heading_rmse_rad
    assert r.batch_position_rmse_m < r.ekf_position_rmse_m
    for name in ("ekf", "batch", "odometry"):
        assert set(r.evo[name]) >= {"ape_trans_rmse_m", "rpe_trans_rmse_m", "rpe_rot_rmse_rad"}
    assert r.evo["ekf"]["ape_trans_rmse_m"] == r.ekf_position_rmse_m
    off = run_pair(ds, 5, 2, duration=60.0, lean=True, batch=False)
    assert off.batch_position_rmse_m is None and "batch" not in off.evo
    assert r.batch_nees_mean < 6.0  # the batch uses the EKF's whole noise model


def test_the_batch_keeps_the_robots_apart_at_detections_on_dataset6_pair_4_2():
    """On 4 -> 2 a misread range (3.8 m with the robots 1 m apart, 167 s in) pulls the
    estimate into the robots' bodies, where the bearing's Jacobian grows as 1 / range."""
    from chainscout.estimation.datasets.mrclam import load_mrclam, run_pair

    ds = load_mrclam(data_path("mrclam", "MRCLAM_Dataset6"))

    def batch(min_separation):
        opts = SmootherParams(min_separation=min_separation)
        r, tr = run_pair(
            ds, 4, 2, duration=300.0, lean=True, smoother_options=opts, return_traces=True
        )
        steps = np.searchsorted(
            tr["time"],
            np.concatenate(
                [ds.robots[4].detections_of(2)[:, 0], ds.robots[2].detections_of(4)[:, 0]]
            ),
        )
        steps = steps[steps < len(tr["time"])]
        return r, float(np.min(np.hypot(*tr["batch"][steps, :2].T)))

    r, closest = batch(0.1)
    # measured: closest 0.100 m (on the bound), batch mean NEES 7.9, position RMSE 0.88 m
    # (EKF 0.83); unguarded: 7e-9 m, mean NEES 7.5e12
    assert r.batch_error is None and closest >= 0.1
    assert r.batch_nees_mean < 20.0 and r.batch_position_rmse_m < 1.5 * r.ekf_position_rmse_m
    r, closest = batch(1e-9)  # without the guard: the robots coincide at a detection
    assert closest < 1e-4 and r.batch_nees_mean > 1e6


def test_a_failed_batch_is_reported_on_the_pair_and_the_ekf_figures_stand(monkeypatch):
    from chainscout.core.errors import SolverFailed
    from chainscout.estimation import smoother
    from chainscout.estimation.datasets.mrclam import load_mrclam, run_pair

    ds = load_mrclam(data_path("mrclam", "MRCLAM_Dataset6"))
    ok = run_pair(ds, 5, 2, duration=40.0, lean=True, batch=False)

    def fail(*a, **k):
        raise SolverFailed("smoother: information matrix not positive definite")

    monkeypatch.setattr(smoother, "smooth", fail)
    r = run_pair(ds, 5, 2, duration=40.0, lean=True)
    assert r.batch_position_rmse_m is None and "positive definite" in r.batch_error
    assert r.ekf_position_rmse_m == ok.ekf_position_rmse_m


def test_cli_plot_and_no_batch(tmp_path, capsys):
    import json

    from chainscout.simulation.cli import main

    folder = str(data_path("mrclam", "MRCLAM_Dataset6"))
    png = tmp_path / "fig" / "pair.png"
    args = ["ekf", "--mrclam", folder, "--pair", "5", "2", "--duration", "40", "--lean"]
    assert main([*args, "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    p = out["pairs"][0]
    assert p["batch_position_rmse_m"] < p["odometry_position_rmse_m"]
    assert out["rpe_delta_s"] == 1.0 and p["evo"]["batch"]["rpe_pairs"] == 40
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert main([*args, "--no-batch", "--json"]) == 0
    p = json.loads(capsys.readouterr().out)["pairs"][0]
    assert p["batch_position_rmse_m"] is None and set(p["evo"]) == {
        "rpe_delta_s",
        "ekf",
        "odometry",
    }
    assert main(["ekf", "--mrclam", folder, "--plot", str(png)]) == 2
    assert "--plot needs --pair" in capsys.readouterr().err
