"""Relative EKF: predict+update cost (lean path vs filterpy), Monte-Carlo NEES/NIS, RMSE vs noise.

The time peer is filterpy's ``ExtendedKalmanFilter`` used as its documentation shows
(:class:`FilterpyPeer`): ``predict_x`` overridden with the nonlinear motion model and setting ``F``
and ``Q`` for the step, then ``predict(u)`` and ``update(z, HJacobian, Hx, R=..., residual=...)``,
with the same models and data as the project's lean filter and none of the project's policy layer
(time keeping, validation, gating, counters), which the lean filter pays for inside its time.

The simulated pairs follow the filter's own motion and measurement models with known noise, so the
filter should be consistent: the run-averaged NEES (3 dof) and NIS (2 dof) at each time should lie
inside their two-sided 95% chi-square bounds about 95% of the time. Helpers here
(:func:`simulate_pair`, :func:`run_filter`, :func:`monte_carlo`) are also used by the scenario
tests.
"""

from __future__ import annotations

import math

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="tiny run (a few seconds)")
    parser.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed")
    parser.add_argument("--runs", type=int, default=None, help="Monte-Carlo runs (default 100)")


#: Closest the simulated robots may come (two robot radii), m.
MIN_SEPARATION = 0.4


def sim_params():
    """Noise of the simulated pairs (filter and truth alike): odometry good to ~3 cm per metre and
    ~0.07 rad per radian, detections 5 cm / 0.02 rad; no gating, so NIS is not truncated."""
    from chainscout.estimation.relative_ekf import RelativeEKFParams

    return RelativeEKFParams(
        alpha1=0.001,
        alpha2=0.0005,
        alpha3=0.0005,
        alpha4=0.005,
        q_trans=1e-5,
        q_rot=1e-5,
        range_sigma=0.05,
        bearing_sigma=0.02,
        gate_probability=1.0,
    )


def scaled(params, s: float):
    """``params`` with every noise standard deviation multiplied by ``s``."""
    from dataclasses import replace

    s2 = s * s
    return replace(
        params,
        alpha1=params.alpha1 * s2,
        alpha2=params.alpha2 * s2,
        alpha3=params.alpha3 * s2,
        alpha4=params.alpha4 * s2,
        q_trans=params.q_trans * s2,
        q_rot=params.q_rot * s2,
        range_sigma=params.range_sigma * s,
        bearing_sigma=params.bearing_sigma * s,
    )


def commands(t: np.ndarray, phase: float) -> np.ndarray:
    """Smooth convoy-like commands ``(T, 2)`` ``v`` m/s, ``omega`` rad/s at times ``t``."""
    v = 0.35 + 0.1 * np.sin(0.21 * t + phase)
    w = 0.35 * np.sin(0.13 * t + 0.7 * phase) + 0.15 * np.sin(0.5 * t + phase)
    return np.column_stack([v, w])


def simulate_pair(
    params,
    rng: np.random.Generator,
    steps: int = 300,
    dt: float = 0.1,
    meas_every: int = 5,
    noise_scale: float = 1.0,
    start=(1.5, 0.4, 0.0),
    reverse: bool = True,
    extra_starts=(),
):
    """Truth, odometry and detections of a robot pair moving together.

    Robots' true steps are the commanded ones plus Gaussian noise drawn from the filter's odometry
    model scaled by ``noise_scale`` (standard deviations); detections carry the filter's range and
    bearing noise times ``noise_scale``. ``extra_starts`` adds more followers (no detections
    generated for them) for multi-neighbour scenarios.

    Returns
    -------
    dict
        ``world_i``, ``world_j`` ``(T, 3)`` true world poses, ``truth`` ``(T, 3)`` relative pose,
        ``odometry`` ``(T-1, 5)`` ``v_i, w_i, v_j, w_j, dt`` (commanded), ``meas`` list of
        ``(step, kind, z)``, ``world_extra``, ``truth_extra``, ``odometry_extra`` lists for the
        extra followers.
    """
    from chainscout.core.se2 import compose, relative
    from chainscout.estimation.relative_ekf import OBSERVER, TARGET, increment, measurement_model

    t = dt * np.arange(steps)
    ci = commands(t, 0.0)
    starts = [start, *extra_starts]
    # followers roughly repeat the leader's commands, so the team stays apart (a convoy)
    cmds = [ci] + [
        ci + np.column_stack([0.05 * np.sin(0.4 * t + m), 0.1 * np.cos(0.3 * t + m)])
        for m in range(len(starts))
    ]
    worlds = [np.zeros((steps, 3)) for _ in cmds]
    for w, st in zip(worlds[1:], starts, strict=True):
        w[0] = compose(worlds[0][0], np.asarray(st, dtype=float))
    s2 = noise_scale**2
    for k in range(steps - 1):
        for world, c in zip(worlds, cmds, strict=True):
            v, w = c[k]
            d, p = abs(v * dt), abs(w * dt)
            var_d = params.alpha1 * d + params.alpha2 * p + params.q_trans * dt
            var_p = params.alpha3 * d + params.alpha4 * p + params.q_rot * dt
            dd = v * dt + rng.normal(0.0, math.sqrt(s2 * var_d))
            pp = w * dt + rng.normal(0.0, math.sqrt(s2 * var_p))
            world[k + 1] = compose(world[k], np.array(increment(dd / dt, pp / dt, dt)))
    wi = worlds[0]
    truths = [relative(wi, w) for w in worlds[1:]]
    odos = [np.column_stack([ci, c, np.full(steps, dt)])[:-1] for c in cmds[1:]]
    truth = truths[0]
    sig = noise_scale * np.array([params.range_sigma, params.bearing_sigma])
    meas = []
    for k in range(meas_every, steps, meas_every):
        kinds = (OBSERVER, TARGET) if reverse else (OBSERVER,)
        for kind in kinds:
            zhat, _ = measurement_model(kind, truth[k])
            z = zhat + rng.normal(0.0, 1.0, 2) * sig
            meas.append((k, kind, z))
    return {
        "world_i": wi,
        "world_j": worlds[1],
        "truth": truth,
        "odometry": odos[0],
        "meas": meas,
        "dt": dt,
        "world_extra": worlds[2:],
        "truth_extra": truths[1:],
        "odometry_extra": odos[1:],
    }


def filterpy_peer_class():
    """:class:`FilterpyPeer` (built on first use: filterpy is imported lazily)."""
    global FilterpyPeer
    if FilterpyPeer is None:
        from filterpy.kalman import ExtendedKalmanFilter

        from chainscout.estimation.relative_ekf import motion_model, motion_noise

        class _Peer(ExtendedKalmanFilter):
            """filterpy's EKF with the relative-pose models, driven as filterpy documents it.

            ``u = (v_i, omega_i, v_j, omega_j, dt, params)``; ``predict_x`` sets ``F`` and ``Q`` at
            the pre-step state, as ``ExtendedKalmanFilter.predict`` then applies them to ``P``.
            """

            def predict_x(self, u=0):
                x_new, F, G = motion_model(self.x, u[:5])
                self.F = F
                self.Q = G @ motion_noise(u[:5], u[5]) @ G.T
                self.x = x_new

        FilterpyPeer = _Peer
    return FilterpyPeer


#: filterpy's ``ExtendedKalmanFilter`` subclass of :func:`filterpy_peer_class` (None until built).
FilterpyPeer = None


def peer_hx(x, kind):
    """``Hx`` for filterpy's ``update``: predicted measurement of ``kind``."""
    from chainscout.estimation.relative_ekf import measurement_model

    return measurement_model(kind, x)[0]


def peer_hjacobian(x, kind):
    """``HJacobian`` for filterpy's ``update``: measurement Jacobian of ``kind``."""
    from chainscout.estimation.relative_ekf import measurement_model

    return measurement_model(kind, x)[1]


def make_peer(params, pose, cov):
    """A :class:`FilterpyPeer` at ``pose``/``cov`` with the detection noise of ``params``."""
    f = filterpy_peer_class()(dim_x=3, dim_z=2)
    f.x = np.array(pose, dtype=float)
    f.P = np.array(cov, dtype=float)
    f.R = params.detection_cov()
    return f


def _start(sim: dict, prior_sigma):
    """The prior covariance and the simulated measurements grouped by step, for one run."""
    cov0 = np.diag([prior_sigma[0] ** 2, prior_sigma[0] ** 2, prior_sigma[1] ** 2])
    by_step = {}
    for k, kind, z in sim["meas"]:
        by_step.setdefault(k, []).append((kind, z))
    return cov0, by_step


def run_peer(sim: dict, params, prior_sigma=(0.05, 0.05)):
    """:func:`run_filter` with filterpy's EKF driven as documented (no gating); ``x``, ``P``."""
    truth, odo, dt = sim["truth"], sim["odometry"], sim["dt"]
    cov0, by_step = _start(sim, prior_sigma)
    f = make_peer(params, truth[0], cov0)
    T = len(truth)
    xs, Ps = np.empty((T, 3)), np.empty((T, 3, 3))
    xs[0], Ps[0] = f.x, f.P
    for k in range(1, T):
        u = (*odo[k - 1, :4], dt)
        f.predict(u=(*u, params))
        for kind, z in by_step.get(k, ()):
            peer_step_update(f, kind, z)
        xs[k], Ps[k] = f.x, f.P
    return {"x": xs, "P": Ps, "filter": f}


def peer_step_update(f, kind, z):
    """filterpy ``update`` of one detection of ``kind``, heading wrapped after it."""
    from chainscout.core.angles import wrap_angle
    from chainscout.estimation.relative_ekf import residual

    f.update(z, peer_hjacobian, peer_hx, args=(kind,), hx_args=(kind,), residual=residual)
    f.x[2] = wrap_angle(f.x[2])


def run_filter(sim: dict, params, lean: bool = True, prior_sigma=(0.05, 0.05)):
    """Run a relative filter over a simulated pair from the true start with ``prior_sigma``.

    Returns
    -------
    dict
        ``x`` ``(T, 3)``, ``P`` ``(T, 3, 3)``, ``nis`` list of ``(step, value)``, ``filter``.
    """
    from chainscout.estimation.relative_ekf import LeanRelativeEKF, RelativeEKF

    truth, odo, dt = sim["truth"], sim["odometry"], sim["dt"]
    cls = LeanRelativeEKF if lean else RelativeEKF
    cov0, by_step = _start(sim, prior_sigma)
    f = cls(params, truth[0], cov0, 0.0)
    T = len(truth)
    xs, Ps = np.empty((T, 3)), np.empty((T, 3, 3))
    xs[0], Ps[0] = f.x, f.P
    nis = []
    for k in range(1, T):
        f.predict_to(k * dt, *odo[k - 1, :4])
        for kind, z in by_step.get(k, ()):
            r = f.update_measurement(kind, z, k * dt, None)
            if r.accepted:
                nis.append((k, r.nis))
        xs[k], Ps[k] = f.x, f.P
    return {"x": xs, "P": Ps, "nis": nis, "filter": f}


def nees(truth: np.ndarray, x: np.ndarray, P: np.ndarray) -> np.ndarray:
    """NEES per step ``(T,)`` with the heading error wrapped."""
    from chainscout.core.angles import wrap_angle

    e = np.column_stack([truth[:, :2] - x[:, :2], wrap_angle(truth[:, 2] - x[:, 2])])
    return np.einsum("ti,ti->t", e, np.linalg.solve(P, e[:, :, None])[:, :, 0])


def monte_carlo(
    params, runs: int, seed: int, steps: int = 300, noise_scale: float = 1.0, lean: bool = True
) -> dict:
    """NEES/NIS consistency and RMSE over ``runs`` simulated pairs (seeded).

    Runs in which the robots would come closer than :data:`MIN_SEPARATION` (a collision) are
    drawn again and counted in ``redrawn``.

    Returns
    -------
    dict
        ``nees_mean``, ``nees_in_bounds`` (fraction of steps whose run-averaged NEES lies in the
        two-sided 95% bounds), ``nees_bounds``, the same for ``nis``, ``ekf_position_rmse_m``,
        ``ekf_heading_rmse_rad``, ``odometry_position_rmse_m``.
    """
    from scipy.stats import chi2

    from chainscout.core.angles import wrap_angle
    from chainscout.core.se2 import relative
    from chainscout.estimation.datasets.mrclam import dead_reckon

    rng = np.random.default_rng(seed)
    all_nees, all_nis = [], []
    pos2, head2, dr2 = [], [], []
    redrawn = 0
    for _ in range(runs):
        sim = simulate_pair(params, rng, steps=steps, noise_scale=noise_scale)
        # robots 0.2 m in radius cannot pass through each other: draw such runs again
        while np.min(np.hypot(sim["truth"][:, 0], sim["truth"][:, 1])) < MIN_SEPARATION:
            redrawn += 1
            sim = simulate_pair(params, rng, steps=steps, noise_scale=noise_scale)
        # the filter knows the noise level: consistency at every level
        out = run_filter(sim, scaled(params, noise_scale), lean=lean)
        truth, x = sim["truth"], out["x"]
        all_nees.append(nees(truth, x, out["P"]))
        all_nis.append([v for _, v in out["nis"]])
        pos2.append(np.sum((truth[:, :2] - x[:, :2]) ** 2, axis=1))
        head2.append(wrap_angle(truth[:, 2] - x[:, 2]) ** 2)
        odo = sim["odometry"]
        step = odo[:, 4]
        di = dead_reckon(np.zeros(3), odo[:, 0], odo[:, 1], step)
        dj = dead_reckon(truth[0], odo[:, 2], odo[:, 3], step)
        dr2.append(np.sum((truth[:, :2] - relative(di, dj)[:, :2]) ** 2, axis=1))
    E = np.array(all_nees)[:, 1:]  # the prior step is exact by construction
    n_nis = min(len(v) for v in all_nis)
    N = np.array([v[:n_nis] for v in all_nis])
    nees_b = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    nis_b = chi2.ppf([0.025, 0.975], 2 * runs) / runs
    nees_t = E.mean(axis=0)
    nis_t = N.mean(axis=0)
    return {
        "runs": runs,
        "redrawn": redrawn,
        "steps": steps,
        "noise_scale": noise_scale,
        "nees_mean": float(E.mean()),
        "nees_in_bounds": float(np.mean((nees_t >= nees_b[0]) & (nees_t <= nees_b[1]))),
        "nees_bounds": [float(nees_b[0]), float(nees_b[1])],
        "nis_mean": float(N.mean()),
        "nis_in_bounds": float(np.mean((nis_t >= nis_b[0]) & (nis_t <= nis_b[1]))),
        "nis_bounds": [float(nis_b[0]), float(nis_b[1])],
        "ekf_position_rmse_m": float(np.sqrt(np.mean(pos2))),
        "ekf_heading_rmse_rad": float(np.sqrt(np.mean(head2))),
        "odometry_position_rmse_m": float(np.sqrt(np.mean(dr2))),
    }


def run(args) -> list[dict]:
    from chainscout.estimation.relative_ekf import (
        OBSERVER,
        LeanRelativeEKF,
        RelativeEKF,
        RelativeEKFParams,
    )
    from chainscout.simulation.benchmarking import result, time_calls

    quick = bool(getattr(args, "quick", False))
    seed = int(getattr(args, "seed", 0))
    runs = getattr(args, "runs", None) or (10 if quick else 100)
    rows = []
    # --- cost of one predict + one update, one neighbour -------------------------------------
    p = RelativeEKFParams(gate_probability=1.0)  # the peer does not gate
    n = 300 if quick else 3000
    reps = 3 if quick else 7
    z = np.array([2.2, 0.45])
    u = (0.3, 0.1, 0.25, -0.1, 0.1)
    per = {}
    for name, cls in (("lean", LeanRelativeEKF), ("project filterpy", RelativeEKF)):
        f = cls(p, [2.0, 1.0, 0.3], np.eye(3) * 0.01, 0.0)

        def cycle(f=f):
            for _ in range(n):
                f.propagate(*u[:4], u[4])
                f.update_observer_detection(z, f.time)

        def predict_only(f=f):
            for _ in range(n):
                f.propagate(*u[:4], u[4])

        per[name] = (
            float(np.min(time_calls(cycle, reps, 1))) / n * 1e6,
            float(np.min(time_calls(predict_only, reps, 1))) / n * 1e6,
        )
    peer = make_peer(p, [2.0, 1.0, 0.3], np.eye(3) * 0.01)
    up = (*u, p)

    def peer_cycle(f=peer):
        for _ in range(n):
            f.predict(u=up)
            peer_step_update(f, OBSERVER, z)

    def peer_predict(f=peer):
        for _ in range(n):
            f.predict(u=up)

    per["peer"] = (
        float(np.min(time_calls(peer_cycle, reps, 1))) / n * 1e6,
        float(np.min(time_calls(peer_predict, reps, 1))) / n * 1e6,
    )
    peer_name = "filterpy ExtendedKalmanFilter, as documented"
    ratio = per["lean"][0] / per["peer"][0]
    rows.append(
        result(
            "predict+update, 1 neighbour",
            "time_per_update",
            per["lean"][0],
            "us",
            peer_name,
            per["peer"][0],
            target_ratio=0.3,
            meets_target=ratio <= 0.3,
            target_us=50.0,
            meets_target_us=per["lean"][0] <= 50.0,
        )
    )
    rows.append(
        result(
            "predict only, 1 neighbour",
            "time_per_predict",
            per["lean"][1],
            "us",
            peer_name,
            per["peer"][1],
        )
    )
    rows.append(
        result(
            "predict+update, project class",
            "time_per_update",
            per["project filterpy"][0],
            "us",
            peer_name,
            per["peer"][0],
            note="the project's RelativeEKF (filterpy core plus the policy layer)",
        )
    )
    # --- consistency and accuracy against the noise level ------------------------------------
    pm = sim_params()
    steps = 200 if quick else 300
    for scale in (0.5, 1.0, 2.0):
        mc = monte_carlo(pm, runs, seed, steps=steps, noise_scale=scale)
        case = f"monte carlo, noise x{scale:g}"
        # consistency at every noise level (the filter is told the level)
        rows.append(
            result(
                case,
                "nees_mean",
                mc["nees_mean"],
                "-",
                expected=3.0,
                in_bounds_fraction=mc["nees_in_bounds"],
                bounds=mc["nees_bounds"],
                runs=runs,
                redrawn=mc["redrawn"],
                steps=steps,
            )
        )
        rows.append(
            result(
                case,
                "nis_mean",
                mc["nis_mean"],
                "-",
                expected=2.0,
                in_bounds_fraction=mc["nis_in_bounds"],
                bounds=mc["nis_bounds"],
                runs=runs,
            )
        )
        rows.append(
            result(
                case,
                "position_rmse",
                mc["ekf_position_rmse_m"],
                "m",
                "odometry dead reckoning",
                mc["odometry_position_rmse_m"],
                heading_rmse_rad=mc["ekf_heading_rmse_rad"],
                range_sigma_m=scale * pm.range_sigma,
                bearing_sigma_rad=scale * pm.bearing_sigma,
            )
        )
    return rows
