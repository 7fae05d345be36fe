"""Telemetry: what each step records (states, roles, links, formation error, animation frames),
the mission's metrics and the end-of-mission products and summary.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import time as _time
from functools import partial

import numpy as np

from chainscout.formation.switching import MODES, blended_virtual
from chainscout.formation.virtual import virtual_pose_of
from chainscout.simulation.mission import estimate, faults, sensing
from chainscout.simulation.mission.controllers import trail_virtual_of


def reset(m) -> None:
    """Empty records and clocks."""
    m.times = []
    m.states = []
    m.roles = []
    m.disc_tracks = []
    m.link_log = []
    m.form_err_sq = []
    m.form_err_mode = []
    m.form_err_moving = []
    from chainscout.simulation.mission import outputs

    outputs.reset_frames(m)
    m.planning_time = 0.0
    m.control_time = 0.0
    m._wall0 = _time.perf_counter()
    m._wall = 0.0
    m._final = None
    m._reach = None
    m.coverage_curve = []
    m._cov_next = 0.0
    m._cov_true = None


COVERAGE_EVERY_S = 1.0
"""Mission time between two samples of the coverage curve, s."""


def _monitor_items(m, P: np.ndarray, digits: int = 3) -> list:
    mons = m.chain.monitors
    if m.faults_on:
        mons = [i for i in mons if i not in m.lost]
    # a monitor's view is cast again only when it stands somewhere else (a relay that moved)
    return [((i, *np.round(P[i], digits).tolist()), P[i]) for i in mons]


def sample_coverage(m) -> None:
    """One point of the coverage curve: the monitors' coverage of the reachable TRUE free area
    (views cached per place) and of the free part of the KNOWN map (cast on the map as it is
    now), ``[t, true_fraction, known_fraction]``."""
    from chainscout.estimation.coverage import CoverageTracker

    sc = m.scenario
    P = m.true_poses()
    if m._cov_true is None:
        m._cov_true = CoverageTracker(m.true_grid, sc.lidar.max_range, sc.lidar.fov)
    items = _monitor_items(m, P)
    true_f = m._cov_true.fraction(items, reachable(m)) if items else 0.0
    known_f = 0.0
    if items:
        kt = CoverageTracker(m.known, sc.lidar.max_range, sc.lidar.fov)
        known_f = kt.fraction(items, m.known.free_mask)
    m.coverage_curve.append([round(float(m.t), 3), true_f, known_f])


def curve_t90(curve, final: float | None) -> float | None:
    """First time (s) the true coverage reached 90 % of ``final`` (``None`` without one)."""
    if not curve or final is None or final <= 0:
        return None
    for t, f, _ in curve:
        if f >= 0.9 * final - 1e-12:
            return float(t)
    return None


def record(m) -> None:
    sc = m.scenario
    S = m.true_states()
    m.times.append(m.t)
    m.states.append(S)
    m.roles.append(list(m.chain.roles))
    if m.t + 1e-9 >= m._cov_next:
        sample_coverage(m)
        m._cov_next += COVERAGE_EVERY_S
    if m.world.disc_states:
        m.disc_tracks.append(np.array([st.xy for st in m.world.disc_states]))
    links = m.chain.links(S[:, :3], partial(true_los, m))
    m.link_log.append([None if ls is None else ls.ok for ls in links])
    estimate.record_chain_poses(m)

    for i in range(m.n - 1):
        if not m.chain.is_monitor(i) and not m.chain.is_monitor(i + 1):
            # against the virtual robot the follower tracks (its mode's, or on the way between
            # the trail and the rigid place), on the true poses
            st = m.formation_state[i]
            if st.weight == 1.0:
                v = virtual_pose_of(S[i + 1, :3], m.rigid_offsets[i])
            else:
                v = trail_virtual_of(m.trails[i + 1], S[i + 1, :2], sc.team.spacing)
                if st.weight > 0.0:
                    rigid = virtual_pose_of(S[i + 1, :3], m.rigid_offsets[i])
                    v = blended_virtual(v, rigid, st.weight)
            mode = st.mode
            m.form_err_sq.append(float(np.sum((S[i, :2] - v[:2]) ** 2)))
            m.form_err_mode.append(mode)
            waiting = getattr(m, "_waiting", ())
            m.form_err_moving.append(not any(waiting[k] for k in (i, i + 1) if k < len(waiting)))
    from chainscout.simulation.mission import outputs

    outputs.record_frame(m, S, links)


def formation_error(m) -> dict:
    """``mode`` (``control.formation``), and per follower mode (``rigid``, ``trail``) the RMS
    follower-to-virtual distance (``rms_m``, m, None when never in it), the same over the samples
    where neither robot of the pair was waiting for the one behind (``rms_moving_m``) and the
    fraction of the samples (one per moving follower-predecessor pair and step) in the mode."""
    e2 = np.asarray(m.form_err_sq)
    modes = np.asarray(m.form_err_mode)
    moving = np.asarray(m.form_err_moving, bool)
    rms, rms_moving, frac = {}, {}, {}
    for k in MODES:
        sel = modes == k
        rms[k] = float(np.sqrt(np.mean(e2[sel]))) if sel.any() else None
        mv = sel & moving
        rms_moving[k] = float(np.sqrt(np.mean(e2[mv]))) if mv.any() else None
        frac[k] = float(np.mean(sel)) if len(modes) else None
    return {
        "mode": m.scenario.control.formation,
        "rms_m": rms,
        "rms_moving_m": rms_moving,
        "time_fraction": frac,
    }


def true_los(m, a, b) -> bool:
    """Line of sight between ``a`` and ``b`` (m) on the true map, remembered per pair of points
    for the mission (the true map does not change)."""
    if m._true_los is None:
        from chainscout.core.raycast import line_of_sight
        from chainscout.simulation.mission.sensing import memoised_los

        occ, g = m.world.occupied, m.true_grid

        def los(a_xy, b_xy) -> bool:
            return bool(line_of_sight(occ, g.resolution, g.origin, a_xy, b_xy, 0.0))

        m._true_los = memoised_los(los)
    return m._true_los(a, b)


def explored_fraction(m) -> float:
    """Known-free cells over the true free cells reachable from the start."""
    reach = reachable(m)
    known_free = m.known.free_mask & reach
    return float(known_free.sum() / max(reach.sum(), 1))


def reachable(m) -> np.ndarray:
    if m._reach is None:
        from scipy import ndimage

        free = ~m.world.occupied
        lab, _ = ndimage.label(free)
        rc = m.true_grid.world_to_cell(m.start_xy)
        m._reach = lab == lab[rc[0], rc[1]]
    return m._reach


def finish(m) -> dict:
    """End-of-mission products, computed once: the monitors' coverage of the true free space,
    their views fused into one point cloud at the chain's estimated poses (with Open3D
    registration), and the pose error of those estimates before and after registration."""
    if m._final is not None:
        return m._final
    from chainscout.estimation.coverage import coverage
    from chainscout.estimation.fusion import FusionInputError, FusionParams, View, fuse_views

    t0 = _time.perf_counter()
    sc = m.scenario
    out = {"coverage": None, "coverage_mask": None, "fusion": None, "fusion_summary": None}
    mons = m.chain.monitors
    refused = []
    if m.faults_on:
        # a lost robot monitors nothing; views placed through a stale link are refused
        mons = [i for i in mons if i not in m.lost]
        stale = faults.stale_views(m)
        refused = [i for i in mons if i in stale]
    out["views_refused"] = refused
    P = m.true_poses()
    if mons:
        cov = coverage(
            m.true_grid,
            P[mons],
            sc.lidar.max_range,
            start_xy=m.start_xy,
            fov=sc.lidar.fov,
        )
        out["coverage"] = cov
        out["coverage_mask"] = cov.seen
    est, est_cov = estimate.chain_pose_estimates(m, with_covariance=True)
    views = []
    mons = [j for j in mons if j not in refused]
    for i in mons:
        s = sensing.mappable(m, m.lidar.scan(m.world, i, m._rng_lidar, m.t), i)
        views.append(
            View(
                s.points_sensor(),
                est[i],
                sensor_height=0.2,
                name=f"robot {i}",
                covariance=est_cov[i],
            )
        )
    if len(views) >= 1:
        try:
            # the chain's estimates are composed link by link, hence correlated: each
            # registered set of views keeps its best-known view where the chain put it
            res = fuse_views(views, FusionParams(gauge="best-view"))
        except FusionInputError as e:
            out["fusion_error"] = str(e)
        else:
            out["fusion"] = res
            before = np.hypot(*(res.poses_initial[:, :2] - P[mons, :2]).T)
            after = np.hypot(*(res.poses[:, :2] - P[mons, :2]).T)
            out["fusion_summary"] = {
                "status": res.status,
                "views": len(views),
                "points": int(len(res.cloud)),
                "pose_error_before_m": float(np.median(before)),
                "pose_error_after_m": float(np.median(after)),
                "corrections_rejected": len(res.rejected),
            }
    m._final = out
    m._wall += _time.perf_counter() - t0
    return out


def curve(m) -> list:
    """The coverage curve with a last point at the end of the mission."""
    c = [list(p) for p in m.coverage_curve]
    if not c or c[-1][0] < round(float(m.t), 3):
        sample_coverage(m)
        c.append(list(m.coverage_curve.pop()))
    return c


def coverage_caption(m) -> str:
    """Second line of map.png's title: final coverage and when 90 % of it was reached."""
    fin = finish(m)
    if fin["coverage"] is None:
        return ""
    f = fin["coverage"].fraction
    t90 = curve_t90(curve(m), f)
    when = "" if t90 is None else f", 90 % of it by t = {t90:.0f} s"
    return f"\ncoverage {100 * f:.1f} % of the reachable area{when}"


def summary(m) -> dict:
    """Every metric of the run (see the CLI docs); JSON-ready."""
    from chainscout.core.metrics import trajectory_metrics

    fin = finish(m)
    S = np.array(m.states)
    T = np.array(m.times)
    sim_time = float(T[-1])
    robots = []
    C = np.array(m.clear_log)
    # commands applied from each recorded time: the velocities the next state moved with
    U = np.vstack([S[1:, :, 3:6], np.zeros((1, m.n, 3))])
    for i in range(m.n):
        tm = trajectory_metrics(T, S[:, i, :3], U[:, i], clearances=C[:, i], limits=m.limits)
        robots.append(
            {
                "robot": i,
                "role": m.chain.roles[i],
                "path_length_m": tm["path_length"],
                "smoothness_cost": tm["smoothness"],
                "smoothness_normalised": tm["smoothness_normalised"],
                "mean_abs_omega": tm["mean_abs_omega"],
                "min_clearance_m": tm["min_clearance"],
                "steps_in_contact": tm["collisions"],
                "final_pose": [float(v) for v in S[-1, i, :3]],
            }
        )
    links = [x for row in m.link_log for x in row if x is not None]
    stop = {e.robot: e for e in m.chain.events}
    for r in robots:
        e = stop.get(r["robot"])
        r["stop_time_s"] = None if e is None else e.time
        r["stop_reason"] = None if e is None else e.reason
    wall = m._wall
    return {
        "scenario": m.scenario.name,
        "status": m.status,
        "seed": m.scenario.sim.seed,
        "controller": m.scenario.control.local,
        "follower": m.scenario.control.follower,
        "localisation": m.scenario.control.localisation,
        "n_robots": m.n,
        "sim_time_s": sim_time,
        "wall_time_s": wall,
        "realtime_factor": sim_time / wall if wall > 0 else None,
        "collisions": int(sum(m.collisions.values())),
        "collisions_by_kind": dict(m.collisions),
        # contacts with what moves (discs and teammates), split by who closed in (see
        # physics); wall contacts are all active (walls do not move) and are not split
        "collisions_dynamic": int(m.contacts_active + m.contacts_passive),
        "contacts_active": int(m.contacts_active),
        "contacts_passive": int(m.contacts_passive),
        "min_time_to_collision_s": float(m.min_ttc) if np.isfinite(m.min_ttc) else None,
        "coverage_fraction": None if fin["coverage"] is None else fin["coverage"].fraction,
        # every COVERAGE_EVERY_S and at the end: [t, true fraction, known-map fraction]
        "coverage_curve": curve(m),
        "coverage_t90_s": curve_t90(
            curve(m), None if fin["coverage"] is None else fin["coverage"].fraction
        ),
        "deployment": {
            "placement": m.scenario.chain.placement,
            "coverage_stops": sum(e.reason == "coverage-best" for e in m.chain.events),
            "explore_in_reach": bool(m._in_reach),
            "leader_holds": int(m.leader_holds),
            "returned_to_best": m._reach_goal is not None,
        },
        "relay_moves": len(m.relay_moves),
        "relay_distance_m": float(sum(r["moved_m"] for r in m.relay_moves)),
        "relays": list(m.relay_moves),
        "explored_fraction": explored_fraction(m),
        "los_link_fraction": float(np.mean(links)) if links else None,
        "formation_error_rms_m": float(np.sqrt(np.mean(m.form_err_sq))) if m.form_err_sq else None,
        "formation_error": formation_error(m),
        "smoothness_cost": float(sum(r["smoothness_cost"] for r in robots)),
        "ekf_error_rms_m": float(np.sqrt(np.mean(np.square(m.ekf_err)))) if m.ekf_err else None,
        "tracking_error_rms_m": float(np.sqrt(np.mean(np.square(m.track_err))))
        if m.track_err
        else None,
        # with control.obstacles: tracked, the error of the robots' own confirmed tracks
        "own_tracking_error_rms_m": float(np.sqrt(np.mean(np.square(m.own_track_err))))
        if m.own_track_err
        else None,
        "tracks": None
        if m.tracker is None
        else {
            "targets": len(m.world.discs),
            "tracks_on_targets": len(m.track_true_ids),
            "false_tracks": len(m.track_false_ids - m.track_true_ids),
        },
        "monitors": m.chain.monitors,
        "chain_events": [
            {"time_s": e.time, "robot": e.robot, "reason": e.reason, "pose": list(e.pose)}
            for e in m.chain.events
        ],
        # every monitor's chain pose against the truth (see estimate.chain_summary)
        "chain_poses": estimate.chain_summary(m),
        "fusion": fin["fusion_summary"],
        "control_modes": dict(m.mode_counts),
        "local_controller_status": dict(m.local_status),
        "follower_status": dict(m.follower_status),
        "replans": m.replans,
        "planner_recoveries": list(m.planner_recoveries),
        "disc_yields": m.disc_yields,
        "evasions": list(m.evasions),
        "detours": list(m.detours),
        "detours_refused": m.detours_refused,
        "stalls": m.stalls,
        "planning_time_s": m.planning_time,
        "control_time_s": m.control_time,
        "robots": robots,
        **faults.summary(m),
        "views_refused_stale": fin["views_refused"],
    }
