"""Sensing and mapping: every robot scans the TRUE world, the scans (teammates' returns removed)
enter the shared log-odds map, and the monitors track what the known map does not explain.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import numpy as np

from chainscout.core.types import LidarScan
from chainscout.formation.chain import grid_line_of_sight


def reset(m) -> None:
    """No scan taken yet, no target tracked."""
    m.scans = [None] * m.n
    m.scans_static = [None] * m.n  # teammates' returns removed
    m._pending_scans = []
    m.monitor_scans = {i: [] for i in range(m.n)}
    m._known_dist = None
    m.track_err = []
    m.track_true_ids = set()
    m.track_false_ids = set()


def sense(m, force: bool = False) -> None:
    sc = m.scenario
    if force or m.k % sc.lidar.every_steps == 0:
        for i in range(m.n):
            s = m.lidar.scan(m.world, i, m._rng_lidar, m.t)
            m.scans[i] = s
            m.scans_static[i] = mappable(m, s, i)
            m._pending_scans.append(m.scans_static[i])
            if m.chain.is_monitor(i):
                m.monitor_scans[i].append(s)
        track_targets(m)
    if m._pending_scans and (force or m.k % sc.mapping.every_steps == 0):
        for s in m._pending_scans:
            m.mapper.update(s)
        m._pending_scans.clear()
        m.known = m.mapper.grid()
        m._known_dist = None
        m._los = grid_line_of_sight(m.known, sc.chain.los_margin, sc.chain.unknown_blocks)
        m._replan_check = True


def track_targets(m) -> None:
    """Monitors detect what the known static map does not explain, fuse their detections and
    track them (constant-velocity Kalman filters); errors are scored against the true discs."""
    mons = m.chain.monitors
    if m.tracker is None or not mons:
        return
    from chainscout.estimation.tracking import detect, fuse_detections

    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    per = [
        detect(
            m.scans_static[i].points_world(),
            m.world.pose(i).xy,
            m.known,
            m.tracker.params,
            m._known_dist,
        )
        for i in mons
        if m.scans_static[i] is not None
    ]
    m.tracker.step(fuse_detections(per, m.tracker.params.merge_distance))
    truth = np.array([st.xy for st in m.world.disc_states])
    for tr in m.tracker.tracks:
        if tr.confirmed and tr.observed and len(truth):
            d = float(np.min(np.hypot(*(truth - tr.position).T)))
            if d <= m.scenario.dynamic.track_match:
                m.track_err.append(d)
                m.track_true_ids.add(tr.id)
            else:
                m.track_false_ids.add(tr.id)


def mappable(m, s: LidarScan, i: int) -> LidarScan:
    """The scan without returns on objects whose positions the team knows: teammates always,
    the moving discs too when the controllers are told their truth (``control.obstacles``)."""
    if m.scenario.control.obstacles == "truth":
        from chainscout.simulation.lidar import STATIC_LABEL

        known = s.hits & (s.labels != STATIC_LABEL)
    else:
        others = np.delete(m.true_poses()[:, :2], i, axis=0)
        if len(others) == 0:
            return s
        pts = s.points_world(hits_only=False)
        d = np.min(
            np.hypot(pts[:, None, 0] - others[None, :, 0], pts[:, None, 1] - others[None, :, 1]),
            axis=1,
        )
        known = s.hits & (d < m.scenario.team.radius + m.scenario.mapping.teammate_margin)
    if not known.any():
        return s
    return LidarScan(s.ranges, s.angles, s.hits & ~known, s.pose, s.max_range, s.time, s.labels)
