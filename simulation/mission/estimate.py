"""Estimation: each follower's relative EKF of its predecessor, predicted from both robots' noisy
wheel odometry and updated from LiDAR detections, and the chain's world poses composed from it.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.se2 import compose, relative
from chainscout.simulation.mission import faults


def reset(m) -> None:
    """One filter per follower (none in the ``truth`` ablation), seeded with the line-up."""
    m._detector = None
    m.detections_used = 0
    m.ekf_err = []
    make_estimators(m)


def make_estimators(m):
    from chainscout.estimation.relative_ekf import RelativeLocalizer

    m.ekf = [None] * m.n
    if m.scenario.control.localisation != "ekf":
        return
    poses = m.true_poses()
    for i in range(m.n - 1):
        loc = RelativeLocalizer(lean=True)
        prior = relative(poses[i], poses[i + 1])
        loc.add_neighbour(i + 1, prior, np.diag([0.02**2, 0.02**2, 0.02**2]), 0.0)
        m.ekf[i] = loc


def predecessor_estimate(m, i: int) -> np.ndarray:
    """World pose of robot ``i + 1`` as robot ``i`` believes it (EKF or truth)."""
    P = m.true_poses()
    loc = m.ekf[i]
    if loc is None:
        return P[i + 1]
    est = loc.estimates().get(i + 1)
    if est is None:
        return P[i + 1]
    return compose(P[i], np.asarray(est.pose))


def estimate(m) -> None:
    if m.scenario.control.localisation != "ekf":
        return
    P = m.true_states()
    sv, sw = m.scenario.sim.odometry_noise
    odo = [
        (
            P[i, 3] * (1 + sv * m._rng_odom.standard_normal()),
            P[i, 5] + sw * m._rng_odom.standard_normal(),
        )
        for i in range(m.n)
    ]
    odo = faults.odometry(m, odo)
    scanned = m.k % (m.scenario.lidar.every_steps * m.scenario.control.detect_every) == 0
    for i in range(m.n - 1):
        loc = m.ekf[i]
        if loc is None or (
            m.chain.is_monitor(i) and m.chain.is_monitor(i + 1) and not faults.keep_estimating(m, i)
        ):
            continue
        if faults.link_cut(m, i):
            faults.predict_cut(m, i, loc, odo[i])
        else:
            loc.predict(m.dt, odo[i], {i + 1: odo[i + 1]})
            if scanned:
                used = m.detections_used
                if not faults.reacquire(m, i, loc):
                    detect_update(m, i, loc)
                faults.updated(m, i, m.detections_used > used)
        faults.check_estimate(m, i, loc, P)
        est = loc.estimates().get(i + 1)
        if est is not None:
            truth = relative(P[i, :3], P[i + 1, :3])
            pose = np.asarray(est.pose)
            m.ekf_err.append(float(np.hypot(*(pose[:2] - truth[:2]))))


def detect_update(m, i: int, loc) -> None:
    """Update robot ``i``'s filter from the robots its latest scan detects (associated and
    gated by the filter bank)."""
    from chainscout.estimation.detection import DetectorParams, detect_robots

    s = m.scans[i]
    if s is None:
        return
    if m._detector is None:
        sc = m.scenario
        m._detector = DetectorParams(
            robot_radius=sc.team.radius, scan_range_sigma=max(sc.lidar.noise_std, 1e-3)
        )
    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    dets = detect_robots(s, m._detector, grid=m.known, distance_field=m._known_dist)
    if dets:
        res = loc.update_detections(dets, time=m.t)
        m.detections_used += len(res)
    # The predecessor's own detection of robot i (it reports it over the chain's link) makes
    # the relative heading observable; associated and gated the same way.
    s2 = m.scans[i + 1]
    f = loc.filters.get(i + 1)
    if s2 is None or f is None or not f.initialised:
        return
    back = detect_robots(s2, m._detector, grid=m.known, distance_field=m._known_dist)
    if not back:
        return
    from chainscout.estimation.detection import associate
    from chainscout.estimation.relative_ekf import TARGET

    zhat, S, _ = f.predicted_measurement(TARGET)
    for k, _nid in associate(back, {i + 1: (zhat, S)}, loc.params.gate_probability):
        r = loc.update(i + 1, back[k].z, TARGET, m.t, back[k].cov)
        m.detections_used += int(r.accepted)


def chain_pose_estimates(m, with_covariance: bool = False):
    """World poses of the robots as the chain knows them: the tail's true pose (the entrance
    is surveyed) composed link by link with the relative EKF estimates (truth in the
    ablation).

    With ``with_covariance``, also their ``(n, 3, 3)`` covariances, propagated link by link
    to first order (``J_a C_i J_a^T + J_b R_i J_b^T`` of the composition, ``R_i`` the EKF's
    covariance of the link; ``sim.survey_sigma`` for the tail and the truth links)."""
    P = m.true_poses()
    est = P.copy()
    sxy, sth = m.scenario.sim.survey_sigma
    survey = np.diag([sxy**2, sxy**2, sth**2])
    cov = np.repeat(survey[None], m.n, axis=0)
    for i in range(m.n - 1):
        loc = m.ekf[i]
        e = loc.estimates().get(i + 1) if loc is not None else None
        rel = np.asarray(e.pose) if e is not None else relative(P[i], P[i + 1])
        R = np.asarray(e.cov) if e is not None else survey
        est[i + 1] = compose(est[i], rel)
        c, s_ = math.cos(est[i, 2]), math.sin(est[i, 2])
        Ja = np.array(
            [
                [1.0, 0.0, -s_ * rel[0] - c * rel[1]],
                [0.0, 1.0, c * rel[0] - s_ * rel[1]],
                [0.0, 0.0, 1.0],
            ]
        )
        Jb = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        cov[i + 1] = Ja @ cov[i] @ Ja.T + Jb @ R @ Jb.T
    return (est, cov) if with_covariance else est
