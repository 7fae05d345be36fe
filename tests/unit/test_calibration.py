"""Noise calibration: recovery of known noise on simulated robots, and a slice of Dataset6."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.se2 import compose, relative
from chainscout.estimation.calibration import (
    CalibrationSettings,
    calibrate,
    calibrate_mrclam,
    correlation_time,
    detection_horizon,
    detection_residuals,
    fit_detection_noise,
)
from chainscout.estimation.relative_ekf import increment

DT = 0.02  # simulation and log step, s
TRUE = {"alpha1": 0.002, "alpha4": 0.02, "q_trans": 2e-5, "q_rot": 2e-4}
DELAY = 0.16


def segments(rng, duration):
    """Piecewise-constant commands over 2-4 s segments: straight, turning on the spot, arcs and
    stops, so that travel, turn and time terms are all identifiable."""
    t, rows = 0.0, []
    while t < duration:
        kind = rng.integers(4)
        v = (0.3, 0.0, 0.2, 0.0)[kind] * rng.uniform(0.5, 1.0)
        w = (0.0, 0.6, 0.3, 0.0)[kind] * rng.choice([-1, 1]) * rng.uniform(0.5, 1.0)
        n = int(rng.uniform(2, 4) / DT)
        rows += [(v, w)] * n
        t += n * DT
    return np.array(rows)


def simulate_robot(rng, duration=400.0, start=(0.0, 0.0, 0.0)):
    """Odometry log ``(N, 3)`` and ground truth ``(N, 4)``: the command logged at ``t`` acts at
    ``t + DELAY``; true steps = commanded + white noise of the filter's model with TRUE."""
    cmd = segments(rng, duration)
    n = len(cmd)
    t = DT * np.arange(n)
    lag = int(round(DELAY / DT))
    acting = np.vstack([np.zeros((lag, 2)), cmd[:-lag]])
    pose = np.array(start, dtype=float)
    gt = np.empty((n, 4))
    heading = start[2]
    for k in range(n):
        gt[k] = (t[k], pose[0], pose[1], heading)
        v, w = acting[k]
        d, p = abs(v * DT), abs(w * DT)
        dd = v * DT + rng.normal(0, math.sqrt(TRUE["alpha1"] * d + TRUE["q_trans"] * DT))
        pp = w * DT + rng.normal(0, math.sqrt(TRUE["alpha4"] * p + TRUE["q_rot"] * DT))
        pose = compose(pose, np.array(increment(dd / DT, pp / DT, DT)))
        heading += pp
    return np.column_stack([t, cmd]), gt


def simulate_detections(rng, gi, gj, sig_per_m=0.04, sig_b=0.01, tau=0.0, every=0.2):
    """Detections of robot j by i every ``every`` s: range sd ``sig_per_m * r``, bearing sd
    ``sig_b``, errors white or AR(1) with correlation time ``tau`` s."""
    idx = np.arange(0, len(gi), int(round(every / DT)))
    rel = relative(gi[idx, 1:], gj[idx, 1:])
    r = np.hypot(rel[:, 0], rel[:, 1])
    a = math.exp(-every / tau) if tau > 0 else 0.0
    u = np.empty((len(idx), 2))
    u[0] = rng.normal(size=2)
    for k in range(1, len(idx)):
        u[k] = a * u[k - 1] + math.sqrt(1 - a * a) * rng.normal(size=2)
    z = np.column_stack(
        [
            gi[idx, 0],
            r + sig_per_m * r * u[:, 0],
            np.arctan2(rel[:, 1], rel[:, 0]) + sig_b * u[:, 1],
        ]
    )
    return z


@pytest.fixture(scope="module")
def sim():
    rng = np.random.default_rng(4)
    robots = {1: simulate_robot(rng), 2: simulate_robot(rng, start=(2.0, 1.0, 0.5))}
    z = simulate_detections(rng, robots[1][1], robots[2][1])
    return robots, [(1, 2, z)]


def test_calibration_recovers_known_odometry_noise_and_delay(sim):
    robots, dets = sim
    cal = calibrate(
        robots,
        dets,
        CalibrationSettings(delay_grid=(0.0, 0.08, 0.12, 0.16, 0.2, 0.24), horizon=8.0),
    )
    assert cal.odometry_delay == pytest.approx(DELAY, abs=0.041)  # 0.04 s grid step
    # white noise: the variance of 8 s windows grows like their length, no inflation needed
    infl = cal.diagnostics["horizon_inflation"]
    assert 1.0 <= infl["travel"] < 1.3 and 1.0 <= infl["turn"] < 1.3
    # stated tolerance: 30 % on each coefficient the noise has, near zero on the others
    for name, value in TRUE.items():
        assert getattr(cal, name) == pytest.approx(value, rel=0.3), name
    assert cal.alpha2 < 0.1 * TRUE["alpha1"] / 0.6 and cal.alpha3 < 0.1 * TRUE["alpha4"]


def test_calibration_recovers_detection_noise_white_and_correlated():
    rng = np.random.default_rng(9)
    gi = simulate_robot(rng, 400.0)[1]
    gj = simulate_robot(rng, 400.0, start=(2.5, -1.0, 1.0))[1]
    robots = {1: (None, gi), 2: (None, gj)}
    for tau in (0.0, 2.0):
        z = simulate_detections(rng, gi, gj, sig_per_m=0.04, sig_b=0.01, tau=tau)
        det = detection_residuals(robots, [(1, 2, z)])
        r0, k, b, bins = fit_detection_noise(det, 6)
        assert len(bins) == 6
        # the fitted spread at the bins' ranges is the true 4 % of the range within 15 %
        for row in bins:
            rr = row["range_m"]
            assert math.hypot(r0, k * rr) == pytest.approx(0.04 * rr, rel=0.15), row
        assert b == pytest.approx(0.01, rel=0.15)
        t, _ = correlation_time(det, r0, k, b, (0.2, 0.4, 0.8, 1.6, 3.2, 6.4, 12.8))
        if tau == 0:
            assert t < 0.2
        else:
            assert t == pytest.approx(tau, rel=0.35)


def test_detection_horizon_is_the_time_weighted_quantile():
    # one gap of 10 s and ten of 1 s: time since the last detection is uniform inside each gap
    t = np.concatenate([np.arange(11.0), [20.0]])
    z = np.column_stack([t, np.ones_like(t), np.zeros_like(t)])
    h = detection_horizon([(1, 2, z)], quantile=0.5)
    # P(tau > x) = (10 - x + 10 (1 - x)) / 20 below 1 s -> 0.5 at x = 10 / 11;
    # (10 - x) / 20 above it -> 0.1 at x = 8
    assert h == pytest.approx(10 / 11, abs=1e-6)
    assert detection_horizon([(1, 2, z)], quantile=0.9) == pytest.approx(8.0, abs=1e-6)


@pytest.mark.parametrize(
    "field, value", [("base_window", 0.0), ("horizon", -1.0), ("horizon_quantile", 1.0)]
)
def test_settings_validation_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        CalibrationSettings(**{field: value})


def test_dataset6_first_half_calibration_is_close_to_the_shipped_one():
    """The leave-out calibration (first half of Dataset6) lands near the full-data numbers."""
    from chainscout.estimation.datasets.mrclam import (
        MRCLAM_ODOMETRY_DELAY,
        MRCLAM_PARAMS,
        load_mrclam,
    )
    from tests.conftest import data_path

    ds = load_mrclam(data_path("mrclam", "MRCLAM_Dataset6"))
    t0 = min(log.groundtruth[0, 0] for log in ds.robots.values())
    cal = calibrate_mrclam(
        ds,
        settings=CalibrationSettings(delay_grid=(0.1, 0.15, 0.2, 0.25, 0.3)),
        t_range=(t0, t0 + 450),
    )
    assert cal.odometry_delay == pytest.approx(MRCLAM_ODOMETRY_DELAY, abs=0.051)
    for name in ("range_sigma_per_m", "bearing_sigma", "alpha4", "detection_correlation_time"):
        ratio = getattr(cal, name) / getattr(MRCLAM_PARAMS, name)
        assert 0.5 < ratio < 2.0, (name, ratio)


def test_heading_drift_fit_recovers_a_turn_rate_error():
    """Windows of 150 s whose turn error is white (known variance) plus a constant rate error
    of variance q: the quantile match finds q; no rate error gives 0."""
    from chainscout.estimation.calibration import heading_drift_fit

    rng = np.random.default_rng(5)
    W, q = 150.0, 1e-5
    v = rng.uniform(0.02, 0.08, 4000)
    white = rng.normal(0, np.sqrt(v))
    e = white + W * rng.normal(0, math.sqrt(q), v.size)
    assert heading_drift_fit(e, v, W) == pytest.approx(q, rel=0.15)
    assert heading_drift_fit(white, v, W) < 0.05 * q
