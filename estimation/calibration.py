"""Noise calibration of the relative EKF from residuals against ground truth.

The procedure (:func:`calibrate`, run on MRCLAM by :func:`calibrate_mrclam` and by
``chainscout ekf --mrclam DIR --calibrate --out FILE.json``):

1. **Odometry delay.** Logged commands act on the robot some time later. For each candidate delay
   on a grid (``delay_grid``, s) the commanded turn of every ``delay_window`` window is compared
   with the ground-truth turn; the delay with the smallest median absolute turn residual over all
   robots is kept (the turn is the cleaner signal: travel errors carry a slow scale bias).
2. **Odometry shape.** On ``base_window`` windows (short, so that errors are close to white) the
   travel residual ``e_d`` (ground-truth chord minus commanded chord, m) and the turn residual
   ``e_phi`` (rad) are modelled as zero-mean with variances linear in the window's motion,
   ``var(e_d) = alpha1 sum|d| + alpha2 sum|phi| + q_trans W`` and
   ``var(e_phi) = alpha3 sum|d| + alpha4 sum|phi| + q_rot W``
   (the filter's model summed over the steps of the window). The coefficients are a Gaussian
   maximum-likelihood fit by iteratively reweighted non-negative least squares, with windows
   beyond the 99 % chi-square quantile of the current fit left out (heavy tails), then scaled so
   that 90 % of the normalised residuals lie inside +-1.645 (quantile matching: the spread the
   filter's 95 % bound is judged on, not the far tail).
3. **Time correlation.** Odometry errors are not white (a slowly varying scale error), so the
   variance of longer windows grows faster than their length. The same quantile match is done on
   windows of the *horizon* ``W_h``, the median time since the last detection of a pair (how long
   the filter typically runs on odometry alone), and the base coefficients are inflated by the
   ratio (never deflated): a variance per unit time valid at the horizon rather than per sample.
   The ratio at every length of ``window_ladder`` is reported.
3b. **Heading drift over long gaps.** Past the horizon the turn variance still grows faster
   than linearly (a turn-rate error that holds for minutes). On windows of the *long horizon*
   ``W_L`` (the ``long_horizon_quantile`` quantile of the time since the last detection, the
   long gaps) the turn residual is quantile-matched once more against the inflated model plus
   ``heading_drift W_L^2`` (the variance of a constant turn-rate error over the window),
   solving for ``heading_drift >= 0`` (0 when the inflated model already covers them).
4. **Detections.** Range and bearing residuals of every robot-robot detection against the ground
   truth relative geometry at its time: per range bin (``range_bins`` equal-count bins) the
   quantile-matched spread about the median, then ``range_sigma^2 + (range_sigma_per_m r)^2``
   fitted to the bins' variances (non-negative least squares on relative errors); the bearing
   spread is pooled.

Everything is robust to the few wrong associations in real detection logs (0.1 % of MRCLAM's are
metres off): medians, quantiles and trimming, never plain means of squares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import nnls
from scipy.stats import chi2

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ConfigError
from chainscout.core.se2 import relative

#: Half-width of the two-sided 90 % interval of a unit Gaussian.
_Z90 = 1.6448536269514722


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of :func:`calibrate`.

    Attributes
    ----------
    delay_grid : tuple of float
        Candidate odometry delays, s.
    delay_window : float
        Window of the delay search, s.
    base_window : float
        Window of the odometry shape fit, s.
    window_ladder : tuple of float
        Window lengths at which the growth of the odometry variance is reported, s.
    substep : float
        Integration step of the commanded motion inside a window, s.
    range_bins : int
        Number of equal-count range bins of the detection fit.
    horizon : float or None
        Odometry horizon, s; ``None`` takes the ``horizon_quantile`` quantile of the time since
        the last detection of a pair.
    horizon_quantile : float
        Quantile of the time since the last detection that sets the horizon, in (0, 1).
    correlation_lags : tuple of float
        Lags at which the autocorrelation of detection residuals is measured, s (increasing).
    long_horizon_quantile : float
        Quantile of the time since the last detection that sets the long horizon of the heading
        drift fit, in (``horizon_quantile``, 1).
    """

    delay_grid: tuple = tuple(round(0.01 * k, 2) for k in range(51))
    delay_window: float = 0.5
    base_window: float = 1.0
    window_ladder: tuple = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
    substep: float = 0.02
    range_bins: int = 6
    horizon: float | None = None
    horizon_quantile: float = 0.9
    correlation_lags: tuple = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
    long_horizon_quantile: float = 0.99

    def __post_init__(self):
        for name in ("delay_window", "base_window", "substep"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"CalibrationSettings.{name} must be > 0, got {v!r}")
        if not self.delay_grid or any(not (math.isfinite(d) and d >= 0) for d in self.delay_grid):
            raise ConfigError("CalibrationSettings.delay_grid must hold finite delays >= 0")
        if self.horizon is not None and not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ConfigError(f"CalibrationSettings.horizon must be > 0, got {self.horizon!r}")
        if not (0 < self.horizon_quantile < 1):
            raise ConfigError(
                f"CalibrationSettings.horizon_quantile must be in (0, 1), got "
                f"{self.horizon_quantile!r}"
            )
        if not (self.horizon_quantile < self.long_horizon_quantile < 1):
            raise ConfigError(
                "CalibrationSettings.long_horizon_quantile must be in (horizon_quantile, 1), got "
                f"{self.long_horizon_quantile!r}"
            )
        if not (isinstance(self.range_bins, int) and self.range_bins >= 2):
            raise ConfigError("CalibrationSettings.range_bins must be an int >= 2")


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`: the noise model and the statistics it came from.

    Attributes
    ----------
    odometry_delay : float
        Lag from a logged command to the motion, s.
    alpha1, alpha2, alpha3, alpha4, q_trans, q_rot : float
        Odometry coefficients in the units of :class:`RelativeEKFParams`, inflated to the horizon.
    range_sigma : float
        Range standard deviation at zero range, m.
    range_sigma_per_m : float
        Growth of the range standard deviation with range, m/m.
    bearing_sigma : float
        Bearing standard deviation, rad.
    detection_correlation_time : float
        Integral time scale of the detection residuals' autocorrelation, s.
    horizon : float
        Odometry horizon used for the inflation, s.
    heading_drift : float
        Variance of a robot's turn-rate error that holds over long gaps, (rad/s)^2.
    long_horizon : float
        Window of the heading drift fit, s.
    diagnostics : dict
        Samples used, delay curve, base coefficients, variance growth over the ladder, detection
        residual spreads per range bin (JSON-ready).
    """

    odometry_delay: float
    alpha1: float
    alpha2: float
    alpha3: float
    alpha4: float
    q_trans: float
    q_rot: float
    range_sigma: float
    range_sigma_per_m: float
    bearing_sigma: float
    detection_correlation_time: float
    horizon: float
    heading_drift: float = 0.0
    long_horizon: float = math.nan
    diagnostics: dict = field(default_factory=dict, compare=False)

    def apply(self, params):
        """``params`` (a :class:`RelativeEKFParams`) with the calibrated noise fields."""
        return replace(
            params,
            alpha1=self.alpha1,
            alpha2=self.alpha2,
            alpha3=self.alpha3,
            alpha4=self.alpha4,
            q_trans=self.q_trans,
            q_rot=self.q_rot,
            range_sigma=self.range_sigma,
            range_sigma_per_m=self.range_sigma_per_m,
            bearing_sigma=self.bearing_sigma,
            detection_correlation_time=self.detection_correlation_time,
            heading_drift=self.heading_drift,
        )

    def as_dict(self) -> dict:
        """The fields as a JSON-ready dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


# --- odometry residuals -------------------------------------------------------------------------


def _held(samples: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order-held values ``(T, C)`` of ``samples`` (rows ``t, value...``) at times ``t``."""
    k = np.clip(np.searchsorted(samples[:, 0], t, side="right") - 1, 0, len(samples) - 1)
    return samples[k, 1:]


def _interp_pose(gt: np.ndarray, t: np.ndarray) -> np.ndarray:
    th = np.interp(t, gt[:, 0], np.unwrap(gt[:, 3]))
    return np.column_stack([np.interp(t, gt[:, 0], gt[:, 1]), np.interp(t, gt[:, 0], gt[:, 2]), th])


def odometry_residuals(
    odometry: np.ndarray,
    groundtruth: np.ndarray,
    window: float,
    delay: float = 0.0,
    substep: float = 0.02,
    stride: float | None = None,
    t_range: tuple | None = None,
) -> dict:
    """Residuals of commanded motion against ground truth over windows of one robot.

    Parameters
    ----------
    odometry : numpy.ndarray
        ``(N, 3)`` ``t`` s, ``v`` m/s, ``omega`` rad/s (each row holds until the next).
    groundtruth : numpy.ndarray
        ``(K, 4)`` ``t`` s, ``x`` m, ``y`` m, ``theta`` rad.
    window : float
        Window length, s.
    delay : float
        The command of log time ``t`` acts at ``t + delay``, s.
    substep : float
        Integration step of the commands, s.
    stride : float, optional
        Spacing of window starts, s (default ``window``; smaller overlaps them).
    t_range : (float, float), optional
        Only windows inside this absolute time range, s.

    Returns
    -------
    dict
        ``e_d`` travel residual (ground-truth minus commanded chord, m), ``e_phi`` turn residual
        (rad), ``sum_d`` commanded travel (m), ``sum_phi`` commanded absolute turn (rad) and
        ``window`` (s), arrays over the windows.
    """
    stride = window if stride is None else stride
    t0 = max(groundtruth[0, 0], odometry[0, 0] + delay)
    t1 = min(groundtruth[-1, 0], odometry[-1, 0] + delay)
    if t_range is not None:
        t0, t1 = max(t0, t_range[0]), min(t1, t_range[1])
    n = int(math.floor((t1 - t0 - window) / stride)) + 1 if t1 - t0 >= window else 0
    if n <= 0:
        empty = np.zeros(0)
        return {"e_d": empty, "e_phi": empty, "sum_d": empty, "sum_phi": empty, "window": window}
    m = max(1, int(round(window / substep)))
    h = window / m
    starts = t0 + stride * np.arange(n)
    mids = starts[:, None] + h * (np.arange(m)[None, :] + 0.5)
    u = _held(odometry, (mids - delay).ravel()).reshape(n, m, 2)
    d = u[..., 0] * h
    p = u[..., 1] * h
    th = np.concatenate([np.zeros((n, 1)), np.cumsum(p, axis=1)], axis=1)
    mid = th[:, :-1] + 0.5 * p
    cx, cy = np.sum(d * np.cos(mid), axis=1), np.sum(d * np.sin(mid), axis=1)
    a, b = _interp_pose(groundtruth, starts), _interp_pose(groundtruth, starts + window)
    vic = relative(a, b)
    turn = b[:, 2] - a[:, 2]  # unwrapped: windows may turn more than pi
    sign = np.where(np.sum(d, axis=1) < 0, -1.0, 1.0)
    return {
        "e_d": sign * (np.hypot(vic[:, 0], vic[:, 1]) - np.hypot(cx, cy)),
        "e_phi": turn - th[:, -1],
        "sum_d": np.sum(np.abs(d), axis=1),
        "sum_phi": np.sum(np.abs(p), axis=1),
        "window": window,
    }


def _concat(parts: list[dict]) -> dict:
    out = {k: np.concatenate([p[k] for p in parts]) for k in ("e_d", "e_phi", "sum_d", "sum_phi")}
    out["W"] = np.concatenate([np.full(len(p["e_d"]), p["window"]) for p in parts])
    return out


def fit_variance_model(e: np.ndarray, A: np.ndarray, iterations: int = 8) -> np.ndarray:
    """Non-negative ``c`` with ``var(e_k) = A_k c``: robust Gaussian ML, then a 90 % quantile match.

    Parameters
    ----------
    e : numpy.ndarray
        ``(K,)`` zero-mean residuals.
    A : numpy.ndarray
        ``(K, P)`` non-negative regressors of each residual's variance.
    iterations : int
        Reweighting passes.

    Returns
    -------
    numpy.ndarray
        ``(P,)`` coefficients.
    """
    e2 = e * e
    keep = np.ones(len(e), bool)
    w = np.ones(len(e))
    scale = np.sqrt(np.mean(A * A, axis=0)) + 1e-300  # column equilibration for NNLS
    As = A / scale
    c = np.zeros(A.shape[1])
    cut = chi2.ppf(0.99, 1)
    for _ in range(iterations):
        # E[e^2] = A c with var(e^2) = 2 v^2: weights 1/v (sqrt of the information)
        cs, _ = nnls(As[keep] * w[keep, None], e2[keep] * w[keep])
        c = cs / scale
        v = np.maximum(A @ c, 1e-12)
        w = 1.0 / v
        keep = e2 / v <= cut
    v = np.maximum(A @ c, 1e-300)
    return c * quantile_scale(e / np.sqrt(v))


def quantile_scale(z: np.ndarray) -> float:
    """Variance factor that puts 90 % of ``z`` inside the unit Gaussian's 90 % interval."""
    z = np.abs(np.asarray(z, dtype=float))
    if z.size == 0:
        return 1.0
    return float((np.quantile(z, 0.9) / _Z90) ** 2)


def _design(r: dict, travel: bool) -> tuple[np.ndarray, np.ndarray]:
    A = np.column_stack([r["sum_d"], r["sum_phi"], r["W"]])
    return (r["e_d"] if travel else r["e_phi"]), A


def calibrate(
    robots: dict,
    detections: list,
    settings: CalibrationSettings | None = None,
    t_range: tuple | None = None,
) -> Calibration:
    """Calibrate odometry delay, odometry noise and detection noise (procedure in the module doc).

    Parameters
    ----------
    robots : dict
        ``{id: (odometry (N, 3), groundtruth (K, 4))}`` as in :func:`odometry_residuals`.
    detections : list of tuple
        ``(observer id, target id, (L, 3) t, range, bearing)`` robot-robot detections.
    settings : CalibrationSettings, optional
    t_range : (float, float), optional
        Use only data inside this absolute time range, s (leave-out protocols).

    Returns
    -------
    Calibration
    """
    s = settings or CalibrationSettings()
    if not robots:
        raise ValueError("calibrate: no robots")
    # 1. delay
    curve = []
    for delay in s.delay_grid:
        res = [
            odometry_residuals(o, g, s.delay_window, delay, s.substep, t_range=t_range)["e_phi"]
            for o, g in robots.values()
        ]
        curve.append(float(np.median(np.abs(np.concatenate(res)))))
    delay = float(s.delay_grid[int(np.argmin(curve))])

    def pooled(window, stride=None):
        return _concat(
            [
                odometry_residuals(o, g, window, delay, s.substep, stride, t_range)
                for o, g in robots.values()
            ]
        )

    # 2. shape on short windows
    base = pooled(s.base_window)
    c_d = fit_variance_model(*_design(base, True))
    c_p = fit_variance_model(*_design(base, False))

    def growth(window):
        r = pooled(window, stride=min(window, max(s.base_window, window / 4)))
        out = []
        for c, travel in ((c_d, True), (c_p, False)):
            e, A = _design(r, travel)
            out.append(quantile_scale(e / np.sqrt(np.maximum(A @ c, 1e-300))))
        return out, len(r["e_d"])

    # 3. horizon inflation
    horizon = (
        s.horizon
        if s.horizon is not None
        else detection_horizon(detections, t_range, s.horizon_quantile)
    )
    (g_d, g_p), n_h = growth(horizon)
    k_d, k_p = max(1.0, g_d), max(1.0, g_p)
    # 3b. heading drift on the long gaps
    long_h = (
        detection_horizon(detections, t_range, s.long_horizon_quantile)
        if s.horizon is None
        else s.horizon * 2.5
    )
    r_long = pooled(long_h, stride=long_h / 4)
    e_l, A_l = _design(r_long, False)
    drift = heading_drift_fit(e_l, np.maximum(A_l @ (c_p * k_p), 1e-300), long_h)
    ladder = {}
    for w in s.window_ladder:
        (a, b), n = growth(w)
        ladder[str(w)] = {"travel": a, "turn": b, "windows": n}
    # 4. detections
    det = detection_residuals(robots, detections, t_range)
    r0, k_r, b_sig, bins = fit_detection_noise(det, s.range_bins)
    tau, rho = correlation_time(det, r0, k_r, b_sig, s.correlation_lags)
    diag = {
        "robots": sorted(int(k) for k in robots),
        "t_range": list(t_range) if t_range is not None else None,
        "delay_curve": dict(zip((str(d) for d in s.delay_grid), curve, strict=True)),
        "base_window_s": s.base_window,
        "base_windows": int(len(base["e_d"])),
        "base_travel_coefficients": [float(x) for x in c_d],
        "base_turn_coefficients": [float(x) for x in c_p],
        "horizon_windows": n_h,
        "horizon_inflation": {"travel": k_d, "turn": k_p},
        "long_horizon_windows": int(len(e_l)),
        "long_horizon_turn_ratio": quantile_scale(
            e_l / np.sqrt(np.maximum(A_l @ (c_p * k_p), 1e-300))
        ),
        "variance_growth_over_base": ladder,
        "detections": int(len(det["e_r"])),
        "detection_bias": {
            "range_m": float(np.median(det["e_r"])) if len(det["e_r"]) else math.nan,
            "bearing_rad": float(np.median(det["e_b"])) if len(det["e_b"]) else math.nan,
        },
        "detection_bins": bins,
        "detection_autocorrelation": rho,
    }
    return Calibration(
        odometry_delay=delay,
        alpha1=float(c_d[0] * k_d),
        alpha2=float(c_d[1] * k_d),
        alpha3=float(c_p[0] * k_p),
        alpha4=float(c_p[1] * k_p),
        q_trans=float(c_d[2] * k_d),
        q_rot=float(c_p[2] * k_p),
        range_sigma=r0,
        range_sigma_per_m=k_r,
        bearing_sigma=b_sig,
        detection_correlation_time=tau,
        horizon=float(horizon),
        heading_drift=float(drift),
        long_horizon=float(long_h),
        diagnostics=diag,
    )


def heading_drift_fit(e: np.ndarray, v: np.ndarray, window: float) -> float:
    """The ``q >= 0`` with 90 % of ``e / sqrt(v + q window^2)`` inside the unit 90 % interval.

    Parameters
    ----------
    e : numpy.ndarray
        Turn residuals of windows of length ``window``, rad.
    v : numpy.ndarray
        Their variance under the (inflated) white model, rad^2.
    window : float
        Window length, s.

    Returns
    -------
    float
        Turn-rate error variance, (rad/s)^2; 0 when the white model already covers them.
    """
    if len(e) == 0 or quantile_scale(e / np.sqrt(v)) <= 1.0:
        return 0.0
    lo, hi = 0.0, float(np.quantile(e * e, 0.9)) / window**2 / _Z90**2 * 4 + 1e-12
    for _ in range(60):  # the quantile ratio falls monotonically as q grows
        mid = 0.5 * (lo + hi)
        if quantile_scale(e / np.sqrt(v + mid * window**2)) > 1.0:
            lo = mid
        else:
            hi = mid
    return hi


def detection_horizon(
    detections: list, t_range: tuple | None = None, quantile: float = 0.5
) -> float:
    """Quantile over time of the time since the last detection of a pair (either direction), s.

    Every ordered pair's detections and its reverse pair's are merged; the time since the last
    one, sampled uniformly over the span between the first and the last detection, is pooled
    over the pairs.
    """
    by_pair: dict = {}
    for i, j, z in detections:
        t = np.asarray(z, dtype=float)[:, 0]
        if t_range is not None:
            t = t[(t >= t_range[0]) & (t <= t_range[1])]
        by_pair.setdefault(frozenset((i, j)), []).append(t)
    gaps, weights = [], []
    for ts in by_pair.values():
        t = np.unique(np.concatenate(ts))
        g = np.diff(t)
        gaps.append(g)
        weights.append(g)
    if not gaps or sum(len(g) for g in gaps) == 0:
        raise ValueError("calibrate: no detections to set the odometry horizon")
    g = np.concatenate(gaps)
    # within a gap of length G the time since the last detection is uniform on [0, G]
    order = np.argsort(g)
    g = g[order]
    # P(tau > x) = sum over gaps of max(G - x, 0) / sum G; solve P = 1 - quantile
    total = g.sum()
    lo, hi = 0.0, float(g[-1])
    for _ in range(60):
        x = 0.5 * (lo + hi)
        if np.sum(np.maximum(g - x, 0.0)) / total > 1.0 - quantile:
            lo = x
        else:
            hi = x
    return 0.5 * (lo + hi)


# --- detection residuals --------------------------------------------------------------------------


def detection_residuals(robots: dict, detections: list, t_range: tuple | None = None) -> dict:
    """Range and bearing residuals of detections against the ground-truth relative geometry.

    Returns
    -------
    dict
        ``e_r`` (m), ``e_b`` (rad), the true range ``r`` (m), the time ``t`` (s) and ``pair``
        (index into ``detections``), arrays over the detections inside both robots' ground
        truth.
    """
    er, eb, rr, tt, pp = [], [], [], [], []
    for k, (i, j, z) in enumerate(detections):
        z = np.asarray(z, dtype=float)
        if t_range is not None:
            z = z[(z[:, 0] >= t_range[0]) & (z[:, 0] <= t_range[1])]
        gi, gj = robots[i][1], robots[j][1]
        inside = (z[:, 0] >= max(gi[0, 0], gj[0, 0])) & (z[:, 0] <= min(gi[-1, 0], gj[-1, 0]))
        z = z[inside]
        if len(z) == 0:
            continue
        rel = relative(_interp_pose(gi, z[:, 0]), _interp_pose(gj, z[:, 0]))
        r = np.hypot(rel[:, 0], rel[:, 1])
        er.append(z[:, 1] - r)
        eb.append(wrap_angle(z[:, 2] - np.arctan2(rel[:, 1], rel[:, 0])))
        rr.append(r)
        tt.append(z[:, 0])
        pp.append(np.full(len(z), k))
    if not er:
        empty = np.zeros(0)
        return {"e_r": empty, "e_b": empty, "r": empty, "t": empty, "pair": empty}
    return {
        "e_r": np.concatenate(er),
        "e_b": np.concatenate(eb),
        "r": np.concatenate(rr),
        "t": np.concatenate(tt),
        "pair": np.concatenate(pp),
    }


def fit_detection_noise(det: dict, bins: int = 6) -> tuple[float, float, float, list]:
    """Quantile-matched range spread per range bin, ``sigma_r(r)^2 = a^2 + (k r)^2``; bearing pooled.

    Returns
    -------
    tuple
        ``(a m, k m/m, bearing sigma rad, per-bin rows)``.
    """
    r, er, eb = det["r"], det["e_r"], det["e_b"]
    if len(r) < 2 * bins:
        raise ValueError(f"calibrate: {len(r)} detections are too few for {bins} range bins")
    edges = np.quantile(r, np.linspace(0, 1, bins + 1))
    rows, mid, var = [], [], []
    for k in range(bins):
        m = (r >= edges[k]) & (r <= edges[k + 1])
        e = er[m] - np.median(er[m])
        sig = float(np.quantile(np.abs(e), 0.9) / _Z90)
        rm = float(np.median(r[m]))
        b = eb[m] - np.median(eb[m])
        rows.append(
            {
                "range_m": rm,
                "n": int(m.sum()),
                "range_sigma_m": sig,
                "bearing_sigma_rad": float(np.quantile(np.abs(b), 0.9) / _Z90),
            }
        )
        mid.append(rm)
        var.append(sig * sig)
    A = np.column_stack([np.ones(bins), np.square(mid)])
    v = np.maximum(np.asarray(var), 1e-12)
    c, _ = nnls(A / v[:, None], np.ones(bins))  # relative errors: every bin counts alike
    bearing = float(np.quantile(np.abs(eb - np.median(eb)), 0.9) / _Z90)
    return float(math.sqrt(max(c[0], 1e-8))), float(math.sqrt(c[1])), bearing, rows


def correlation_time(det: dict, r0: float, k_r: float, b_sig: float, lags) -> tuple:
    """Integral time scale of the detection residuals' autocorrelation, s.

    Residuals are normalised by the fitted spreads; pairs of detections of the same ordered
    pair whose time difference falls in a band about each lag (``[lag / 1.5, lag * 1.5]``) give
    the correlation at that lag (range and bearing averaged; residuals beyond 4 sigma, the wrong
    associations, left out). The correlation is taken as 1 at lag 0 and integrated by the
    trapezoid rule up to the first lag where it is no longer positive.

    Returns
    -------
    tuple
        ``(time scale s, {lag: [range, bearing] correlation})``.
    """
    zr = det["e_r"] / np.sqrt(r0**2 + (k_r * det["r"]) ** 2)
    zb = det["e_b"] / b_sig
    ok = (np.abs(zr) < 4) & (np.abs(zb) < 4)
    t, zr, zb, pair = det["t"][ok], zr[ok], zb[ok], det["pair"][ok]
    rho = {}
    curve = [1.0]
    for lag in lags:
        pr, pb = [], []
        for p in np.unique(pair):
            m = pair == p
            tp = t[m]
            dt = tp[None, :] - tp[:, None]
            a, b = np.nonzero((dt > lag / 1.5) & (dt <= lag * 1.5))
            pr.append(np.column_stack([zr[m][a], zr[m][b]]))
            pb.append(np.column_stack([zb[m][a], zb[m][b]]))
        R, B = np.concatenate(pr), np.concatenate(pb)
        if len(R) < 10:
            break
        c = [float(np.corrcoef(R.T)[0, 1]), float(np.corrcoef(B.T)[0, 1])]
        rho[str(lag)] = c
        curve.append(0.5 * (c[0] + c[1]))
        if curve[-1] <= 0:
            break
    x = np.concatenate([[0.0], np.asarray(lags[: len(curve) - 1], dtype=float)])
    y = np.maximum(np.asarray(curve), 0.0)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))), rho


def calibrate_mrclam(
    ds, robots=None, settings: CalibrationSettings | None = None, t_range=None
) -> Calibration:
    """:func:`calibrate` on a loaded MRCLAM dataset (robots 1-5 unless ``robots`` is given)."""
    ids = sorted(ds.robots) if robots is None else sorted(int(r) for r in robots)
    missing = [r for r in ids if r not in ds.robots]
    if missing:
        raise ValueError(f"calibrate_mrclam: robots {missing} not loaded")
    logs = {r: (ds.robots[r].odometry, ds.robots[r].groundtruth) for r in ids}
    dets = [
        (i, j, ds.robots[i].detections_of(j))
        for i in ids
        for j in ids
        if i != j and len(ds.robots[i].detections_of(j))
    ]
    return calibrate(logs, dets, settings, t_range)
