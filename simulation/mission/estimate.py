"""Estimation: each follower's relative EKF of its predecessor, predicted from both robots' noisy
wheel odometry and updated from LiDAR detections, and the chain's world poses: the tail's
dead-reckoned pose from its surveyed start composed through the links, refined as a pose graph with
the ranges monitors measure to monitors further along the chain, and their errors and NEES against
the truth at every step.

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
    m._detections = {}
    m.detections_used = 0
    m.ekf_err = []
    make_estimators(m)
    reset_chain(m)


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
    # one scale error per robot and step on both body velocities (wheel slip and radius), one
    # additive error on the yaw rate
    scale = [
        (1 + sv * m._rng_odom.standard_normal(), sw * m._rng_odom.standard_normal())
        for _ in range(m.n)
    ]
    odo = [(P[i, 3] * scale[i][0], P[i, 5] + scale[i][1]) for i in range(m.n)]
    odo = faults.odometry(m, odo)
    dead_reckon_tail(m, (odo[0][0], P[0, 4] * scale[0][0], odo[0][1]))
    scanned = m.k % (m.scenario.lidar.every_steps * m.scenario.control.detect_every) == 0
    for i in range(m.n - 1):
        loc = m.ekf[i]
        if loc is None:
            continue
        # a link between two monitors keeps filtering: a monitor turns on the spot to face
        # its successor, which a frozen link would miss
        vy = (P[i, 4] * scale[i][0], P[i + 1, 4] * scale[i + 1][0])
        if faults.link_cut(m, i):
            faults.keep_backlog(m, i, loc, (odo[i], odo[i + 1], *vy))
            faults.predict_cut(m, i, loc, odo[i])
        else:
            back = faults.take_backlog(m, i)
            if back is not None:
                # the link is back with the odometry it could not carry: predict the filter
                # again from where the cut found it, as it would have been predicted
                loc.filters[i + 1] = back[0]
                for odo_a, odo_b, vy_a, vy_b in back[1]:
                    if m.limits.model == "mecanum":
                        lateral_step(m, loc, i, vy_a, vy_b)
                    loc.predict(m.dt, odo_a, {i + 1: odo_b})
            if m.limits.model == "mecanum":
                lateral_step(m, loc, i, *vy)
            loc.predict(m.dt, odo[i], {i + 1: odo[i + 1]})
            if scanned:
                used = m.detections_used
                if not faults.reacquire(m, i, loc):
                    detect_update(m, i, loc)
                faults.updated(m, i, m.detections_used > used)
        faults.check_estimate(m, i, loc, P)
        est = loc.estimates().get(i + 1)
        if est is not None and not (m.chain.is_monitor(i) and m.chain.is_monitor(i + 1)):
            truth = relative(P[i, :3], P[i + 1, :3])
            pose = np.asarray(est.pose)
            m.ekf_err.append(float(np.hypot(*(pose[:2] - truth[:2]))))
    if m.k % m.scenario.lidar.every_steps == 0:
        loop_detections(m)


def lateral_step(m, loc, i: int, vy_i: float, vy_j: float) -> None:
    """Move link ``i``'s relative estimate by both robots' sideways odometry (m/s) over one
    step, before its unicycle prediction: the relative EKF's motion model has no lateral
    velocity, and mecanum robots move sideways. The body-frame translations ``a = (0, vy_i dt)``
    and ``b = (0, vy_j dt)`` give ``s' = (-)a (+) s (+) b``; the noise follows the filter's own
    model per metre travelled (``alpha1`` on the travel, ``alpha3`` on the heading)."""
    f = loc.filters.get(i + 1)
    if f is None or not f.initialised:
        return
    di, dj = vy_i * m.dt, vy_j * m.dt
    if di == 0.0 and dj == 0.0:
        return
    x, y, th = (float(v) for v in f.x)
    c, s_ = math.cos(th), math.sin(th)
    # s (+) b, then (-)a (a pure translation: no rotation of the result)
    nx, ny = x - s_ * dj, y + c * dj - di
    F = np.array([[1.0, 0.0, -c * dj], [0.0, 1.0, -s_ * dj], [0.0, 0.0, 1.0]])
    # columns: travel of i, turn of i, travel of j, turn of j
    G = np.array(
        [
            [0.0, ny, -s_, 0.0],
            [-1.0, -nx, c, 0.0],
            [0.0, -1.0, 0.0, 1.0],
        ]
    )
    prm = f.params
    Q = np.diag(
        [prm.alpha1 * abs(di), prm.alpha3 * abs(di), prm.alpha1 * abs(dj), prm.alpha3 * abs(dj)]
    )
    f.set_prior([nx, ny, th], F @ f.P @ F.T + G @ Q @ G.T)


def robot_detections(m, i: int) -> list:
    """The robots robot ``i``'s latest scan detects on the known map
    (:func:`~chainscout.estimation.detection.detect_robots` with ``m._detector``), computed once
    per scan and known map: a scan serves its own link, its successor's link and the loop
    ranges. ``m._detector`` must be set; ``m.scans[i]`` must not be None."""
    from chainscout.estimation.detection import detect_robots

    s = m.scans[i]
    hit = m._detections.get(i)
    # the scan and the map themselves are kept, so their identities stay theirs
    if hit is not None and hit[0] is s and hit[1] is m.known and hit[2] is m._detector:
        return list(hit[3])
    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    dets = detect_robots(s, m._detector, grid=m.known, distance_field=m._known_dist)
    m._detections[i] = (s, m.known, m._detector, dets)
    return list(dets)


def detect_update(m, i: int, loc) -> None:
    """Update robot ``i``'s filter from the robots its latest scan detects (associated and
    gated by the filter bank)."""
    from chainscout.estimation.detection import DetectorParams

    s = m.scans[i]
    if s is None:
        return
    if m._detector is None:
        sc = m.scenario
        m._detector = DetectorParams(
            robot_radius=sc.team.radius, scan_range_sigma=max(sc.lidar.noise_std, 1e-3)
        )
    dets = robot_detections(m, i)
    if dets:
        res = loc.update_detections(dets, time=m.t)
        m.detections_used += len(res)
    # The predecessor's own detection of robot i (it reports it over the chain's link) makes
    # the relative heading observable; associated and gated the same way.
    s2 = m.scans[i + 1]
    f = loc.filters.get(i + 1)
    if s2 is None or f is None or not f.initialised:
        return
    back = robot_detections(m, i + 1)
    if not back:
        return
    from chainscout.estimation.detection import associate
    from chainscout.estimation.relative_ekf import TARGET

    zhat, S, _ = f.predicted_measurement(TARGET)
    for k, _nid in associate(back, {i + 1: (zhat, S)}, loc.params.gate_probability):
        r = loc.update(i + 1, back[k].z, TARGET, m.t, back[k].cov)
        m.detections_used += int(r.accepted)


def _filtered(m) -> bool:
    """The chain's links are relative EKFs (not the ``truth`` ablation, not a lone robot)."""
    return m.n > 1 and m.ekf[0] is not None


def reset_chain(m) -> None:
    """The chain's anchor: the tail's start pose as surveyed (the truth plus one draw of
    ``sim.survey_sigma``), from which the tail dead-reckons; no loop ranges yet."""
    sxy, sth = m.scenario.sim.survey_sigma
    m.survey_cov = np.diag([sxy**2, sxy**2, sth**2])
    # a child generator of its own, spawned after the mission's four, leaves their streams as
    # they were
    (rng,) = m.rng.spawn(1)
    m.tail_pose = m.true_poses()[0] + rng.multivariate_normal(np.zeros(3), m.survey_cov)
    m.tail_cov = m.survey_cov.copy()
    m.loop_ranges = {}
    m.chain_log = {}
    m._chain_cache = None


def dead_reckon_tail(m, odo) -> None:
    """Advance the tail's pose in the world frame by one step of its noisy odometry
    ``(v, vy, omega)`` (m/s, m/s, rad/s) with the simulator's kinematics (one Euler step: the
    body velocities along the heading at the start of the step), with first-order covariance
    under the simulated noise model (``sim.odometry_noise``: one relative scale error on
    ``(v, vy)``, an additive error on ``omega``)."""
    from chainscout.estimation.chain_poses import compose_jacobians

    sv, sw = m.scenario.sim.odometry_noise
    vx, vy, w = (float(a) for a in odo)
    dt = m.dt
    inc = np.array([vx * dt, vy * dt, w * dt])
    # d inc / d (scale error, yaw-rate error)
    G = np.array([[sv * inc[0], 0.0], [sv * inc[1], 0.0], [0.0, sw * dt]])
    Ja, Jb = compose_jacobians(m.tail_pose, inc)
    m.tail_cov = Ja @ m.tail_cov @ Ja.T + Jb @ (G @ G.T) @ Jb.T
    m.tail_pose = compose(m.tail_pose, inc)
    m._chain_cache = None


def chain_links(m) -> tuple[np.ndarray, np.ndarray]:
    """``(n - 1, 3)`` link estimates (robot ``i + 1`` in robot ``i``'s frame) and their
    covariances: the relative EKFs, or the truth with the survey covariance in the ablation."""
    P = m.true_poses()
    rels = np.empty((m.n - 1, 3))
    covs = np.empty((m.n - 1, 3, 3))
    for i in range(m.n - 1):
        loc = m.ekf[i]
        e = loc.estimates().get(i + 1) if loc is not None else None
        rels[i] = np.asarray(e.pose) if e is not None else relative(P[i], P[i + 1])
        covs[i] = np.asarray(e.cov) if e is not None else m.survey_cov
    return rels, covs


def chain_poses(m):
    """World poses of all robots as the chain knows them, with covariances
    (:class:`~chainscout.estimation.chain_poses.ChainPoses`): the tail's dead-reckoned pose from
    its surveyed start composed link by link with the relative EKF estimates, refined as a pose
    graph with the ranges monitors measured to monitors further along the chain
    (:func:`loop_detections`). In the ``truth`` ablation: the true poses with the survey
    covariance. Cached per step."""
    from chainscout.estimation.chain_poses import (
        ChainPoses,
        RangeFactor,
        chain_factors,
        compose_chain,
        refine_chain,
    )

    if m._chain_cache is not None and m._chain_cache[0] == m.k:
        return m._chain_cache[1]
    if not _filtered(m):
        P = m.true_poses()
        cov = np.repeat(m.survey_cov[None], m.n, axis=0)
        joint = np.kron(np.eye(m.n), m.survey_cov)
        out = ChainPoses(P, cov, joint)
    else:
        rels, covs = chain_links(m)
        out = compose_chain(m.tail_pose, m.tail_cov, rels, covs)
        if m.loop_ranges:
            loops = [
                RangeFactor(i, j, r, var) for (i, j), (r, var) in sorted(m.loop_ranges.items())
            ]
            out = refine_chain(
                m.tail_pose, m.tail_cov, [*chain_factors(rels, covs), *loops], initial=out.poses
            )
    m._chain_cache = (m.k, out)
    return out


def loop_detections(m) -> None:
    """Ranges between monitors that are not neighbours in the chain, from the monitors' latest
    scans: detections associated (gated, global nearest neighbour) against every other robot's
    predicted range and bearing from the chain poses, kept for the pairs of monitors two or more
    links apart (the latest per ordered pair). Monitors stand still, so a range stays valid
    while they turn on the spot; a bearing would not."""
    from chainscout.estimation.chain_poses import relative_jacobians
    from chainscout.estimation.detection import associate
    from chainscout.estimation.relative_ekf import OBSERVER, measurement_model

    mons = m.chain.monitors
    if len(mons) < 3 or m._detector is None or not _filtered(m):
        return
    cp = chain_poses(m)
    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    gate = m.ekf[0].params.gate_probability
    changed = False
    for i in mons:
        far = [j for j in mons if abs(i - j) >= 2]
        s = m.scans[i]
        if not far or s is None:
            continue
        dets = robot_detections(m, i)
        if not dets:
            continue
        preds = {}
        for j in range(m.n):
            if j == i:
                continue
            u, Ja, Jb = relative_jacobians(cp.poses[i], cp.poses[j])
            J = np.hstack([Ja, Jb])
            idx = np.r_[3 * i : 3 * i + 3, 3 * j : 3 * j + 3]
            C = J @ cp.joint[np.ix_(idx, idx)] @ J.T
            try:
                zhat, H = measurement_model(OBSERVER, u)
            except ValueError:
                continue
            preds[j] = (zhat, H @ C @ H.T)
        for k, j in associate(dets, preds, gate):
            if j in far:
                m.loop_ranges[(i, j)] = (float(dets[k].range), float(dets[k].cov[0, 0]))
                changed = True
    if changed:
        m._chain_cache = None


def record_chain_poses(m) -> None:
    """Errors and NEES of every monitor's chain pose against the truth at this step."""
    from chainscout.estimation.chain_poses import nees, pose_errors

    if not _filtered(m):
        return
    mons = m.chain.monitors
    if not mons:
        return
    cp = chain_poses(m)
    P = m.true_poses()
    e = pose_errors(cp.poses[mons], P[mons])
    q = nees(cp.poses[mons], P[mons], cp.covs[mons])
    for r, ei, qi in zip(mons, e, q, strict=True):
        m.chain_log.setdefault(r, []).append(
            (float(np.hypot(ei[0], ei[1])), abs(float(ei[2])), float(qi))
        )


def chain_summary(m) -> dict | None:
    """The chain poses' report of the summary (``None`` without relative EKFs): per monitor,
    the final position and heading error of its chain pose, their RMS and the NEES over the
    steps it stood as a monitor (mean, fraction inside the 95 % chi-square bound of 3 dof), and
    the same figures as lists by chain index (``None`` where a robot never stood)."""
    from chainscout.estimation.chain_poses import NEES_BOUND_95

    if not m.chain_log:
        return None
    rows = []
    for r in sorted(m.chain_log):
        a = np.array(m.chain_log[r])
        rows.append(
            {
                "robot": r,
                "chain_index": r,
                "steps": len(a),
                "position_error_m": float(a[-1, 0]),
                "heading_error_rad": float(a[-1, 1]),
                "position_error_rms_m": float(np.sqrt(np.mean(a[:, 0] ** 2))),
                "heading_error_rms_rad": float(np.sqrt(np.mean(a[:, 1] ** 2))),
                "nees_mean": float(np.mean(a[:, 2])),
                "nees_inside_fraction": float(np.mean(a[:, 2] <= NEES_BOUND_95)),
            }
        )
    by = {r["chain_index"]: r for r in rows}
    keys = ("position_error_m", "heading_error_rad", "nees_mean", "nees_inside_fraction")
    return {
        "nees_bound": NEES_BOUND_95,
        "loop_ranges": len(m.loop_ranges),
        "monitors": rows,
        "by_chain_index": {k: [by[i][k] if i in by else None for i in range(m.n)] for k in keys},
        "nees_inside_fraction_min": min(r["nees_inside_fraction"] for r in rows),
    }


def chain_pose_estimates(m, with_covariance: bool = False):
    """World poses ``(n, 3)`` of the robots as the chain knows them (see :func:`chain_poses`),
    with their marginal covariances ``(n, 3, 3)`` when ``with_covariance``."""
    cp = chain_poses(m)
    return (cp.poses.copy(), cp.covs.copy()) if with_covariance else cp.poses.copy()
