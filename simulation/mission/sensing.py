"""Sensing and mapping: every robot scans the TRUE world, the scans (teammates' returns removed)
enter the shared log-odds map, and the monitors track what the known map does not explain. With
``control.obstacles: tracked`` every moving robot also tracks what its OWN scans show that the
known map does not explain (one :class:`~chainscout.estimation.tracking.MultiTargetTracker`
each, detections no wider than a disc); the returns its confirmed tracks explain leave its
static scan (its controllers' static points), those of tentative and moving tracks stay out of
the map (a disc is not mapped while it is being confirmed), and its controllers get the
confirmed tracks as moving discs (:func:`own_track_discs`).

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from chainscout.core.angles import wrap_angle
from chainscout.core.grid import OCCUPIED_AT
from chainscout.core.types import LidarScan
from chainscout.formation.chain import grid_line_of_sight
from chainscout.simulation.mission import faults


def reset(m) -> None:
    """No scan taken yet, no target tracked."""
    m.scans = [None] * m.n
    m.scans_static = [None] * m.n  # teammates' returns removed
    # which scan each robot's static scan is (an object id can be reused once it is freed)
    m.scan_seq = [0] * m.n
    m._pending_scans = []
    m.monitor_scans = {i: [] for i in range(m.n)}
    m._known_dist = None
    m.track_err = []
    m.track_true_ids = set()
    m.track_false_ids = set()
    m.own_track_err = []
    m._own_track_time = [0.0] * m.n


def sense(m, force: bool = False) -> None:
    sc = m.scenario
    if force or m.k % sc.lidar.every_steps == 0:
        # the world stands still while the team scans: every robot's rays in one cast, the
        # noise drawn robot by robot as a scan each would
        raw = m.lidar.scan_all(m.world, m._rng_lidar, m.t)
        for i in range(m.n):
            s = raw[i]
            # a failing LiDAR's output, then what the robot's software accepts of it
            s = faults.sanitise(m, i, faults.corrupt_scan(m, i, s))
            m.scans[i] = s
            m.scans_static[i] = mappable(m, s, i)
            to_map = m.scans_static[i]
            if m.own_trackers is not None and not m.chain.is_monitor(i):
                m.scans_static[i], to_map = track_own(m, i)
            m.scan_seq[i] += 1
            if faults.silent(m, i):
                continue  # a lost robot's scans reach nobody
            m._pending_scans.append(to_map)
            if m.chain.is_monitor(i):
                m.monitor_scans[i].append(s)
        track_targets(m)
    if m._pending_scans and (force or m.k % sc.mapping.every_steps == 0):
        for s in m._pending_scans:
            m.mapper.update(s)
        m._pending_scans.clear()
        refresh_known(m)


def refresh_known(m) -> None:
    """Take the mapper's grid as the known map, drop what was derived from the old one and
    have the leader's planner look at it. Most refreshes change no cell's class (the log-odds
    move inside their classes): then the known map stays the same object, with its distance
    field and remembered lines of sight, which are the same numbers."""
    new = m.mapper.grid()
    old = m.known
    if (
        old is not None
        and old.resolution == new.resolution
        and old.origin == new.origin
        and np.array_equal(old.data, new.data)
    ):
        m._replan_check = True
        return
    m.known = new
    m._known_dist = None
    m._los = known_los(m)
    m._replan_check = True


def memoised_los(los, limit: int = 4096):
    """``los(a_xy, b_xy)`` remembered per pair of end points (m): a standing monitor's links
    are asked about the same two points again and again on one map. ``limit`` pairs at most
    (then it starts afresh)."""
    seen = {}

    def f(a_xy, b_xy) -> bool:
        key = (float(a_xy[0]), float(a_xy[1]), float(b_xy[0]), float(b_xy[1]))
        v = seen.get(key)
        if v is None:
            if len(seen) >= limit:
                seen.clear()
            v = seen[key] = los(a_xy, b_xy)
        return v

    return f


def known_los(m):
    """The chain's line-of-sight test on the known map (``chain.los_margin``,
    ``chain.unknown_blocks``), memoised until the map changes."""
    sc = m.scenario
    return memoised_los(grid_line_of_sight(m.known, sc.chain.los_margin, sc.chain.unknown_blocks))


def track_targets(m) -> None:
    """Monitors detect what the known static map does not explain, fuse their detections and
    track them (constant-velocity Kalman filters); errors are scored against the true discs."""
    mons = m.chain.monitors
    if m.tracker is None or not mons:
        return
    from chainscout.estimation.tracking import fuse_detections

    per = [detections(m, i, m.tracker.params) for i in mons if m.scans_static[i] is not None]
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


def detections(m, i: int, params) -> np.ndarray:
    """Detections ``(D, 2)`` (m) in robot ``i``'s latest static scan (teammates removed): what
    the known map does not explain, clustered (:func:`~chainscout.estimation.tracking.detect`)."""
    from chainscout.estimation.tracking import detect

    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    return detect(
        m.scans_static[i].points_world(), m.world.pose(i).xy, m.known, params, m._known_dist
    )


def track_radii(m, tracks) -> np.ndarray:
    """Disc radius of each track for the controllers, m: ``dynamic.radius`` plus
    ``control.track_sigmas`` standard deviations of its position (the square root of the largest
    eigenvalue of its position covariance)."""
    sc = m.scenario
    return sc.dynamic.radius + sc.control.track_sigmas * _largest_sd(tracks, slice(0, 2))


def _largest_sd(tracks, block: slice) -> np.ndarray:
    """``(K,)`` square root of the largest eigenvalue of each track's covariance ``block``
    (position ``0:2``, m; velocity ``2:4``, m/s)."""
    P = [np.asarray(t.kf.P)[block, block] for t in tracks]
    return np.array([np.sqrt(max(np.linalg.eigvalsh(b).max(), 0.0)) for b in P], dtype=float)


def track_own(m, i: int) -> tuple[LidarScan, LidarScan]:
    """Step robot ``i``'s own tracker with its latest scan.

    A track explains the returns within its disc radius (:func:`track_radii`) plus
    ``control.track_return_margin`` of its centre. Returns the static scan (without what the
    confirmed tracks explain, so a tracked disc is not also a wall) and the scan for the map
    (without what tentative tracks and confirmed tracks faster than
    ``control.track_static_speed`` explain: a disc mapped while it is being confirmed would be
    explained by the map from then on and never confirmed; a standing one is mapped)."""
    tracker = m.own_trackers[i]
    s = m.scans_static[i]
    xy = m.world.pose(i).xy
    reach = m.scenario.lidar.max_range

    def in_view(p):
        # beyond the LiDAR's range a track is unobserved, not missed
        return np.hypot(*(np.asarray(p) - xy).T) < reach

    tracker.step(detections(m, i, tracker.params), in_view)
    tracks = tracker.tracks
    m._own_track_time[i] = m.t
    truth = np.array([st.xy for st in m.world.disc_states]).reshape(-1, 2)
    for tr in tracks:
        if tr.confirmed and tr.observed and len(truth):
            d = float(np.min(np.hypot(*(truth - tr.position).T)))
            if d <= m.scenario.dynamic.track_match:
                m.own_track_err.append(d)
    if not tracks:
        return s, s
    c = m.scenario.control
    centres = np.array([t.position for t in tracks])
    reach_r = track_radii(m, tracks) + c.track_return_margin
    pts = s.points_world(hits_only=False)
    d = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    near = s.hits[:, None] & (d < reach_r[None])
    confirmed = np.array([t.confirmed for t in tracks])
    moving = ~confirmed | np.array([np.hypot(*t.velocity) >= c.track_static_speed for t in tracks])
    return _without(s, near[:, confirmed].any(axis=1)), _without(s, near[:, moving].any(axis=1))


def _without(s: LidarScan, drop: np.ndarray) -> LidarScan:
    if not drop.any():
        return s
    return LidarScan(s.ranges, s.angles, s.hits & ~drop, s.pose, s.max_range, s.time, s.labels)


def map_explained(m, i: int, points) -> np.ndarray:
    """Mask of the points (m) the known static map explains (within the tracker's
    ``static_distance`` of an occupied cell): the rest may be a disc not yet tracked."""
    from chainscout.estimation.tracking import unexplained_points

    if m._known_dist is None:
        m._known_dist = m.known.distance_to_obstacles()
    d = m.own_trackers[i].params.static_distance
    return ~unexplained_points(points, m.known, d, m._known_dist)


def track_growth(m, tracks) -> np.ndarray:
    """How fast each track's disc grows with the prediction time, m/s:
    ``control.track_velocity_sigmas`` standard deviations of its velocity (the square root of
    the largest eigenvalue of its velocity covariance)."""
    k = m.scenario.control.track_velocity_sigmas
    if k == 0.0 or not tracks:
        return np.zeros(len(tracks))
    return k * _largest_sd(tracks, slice(2, 4))


def own_track_discs(m, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Robot ``i``'s confirmed tracks as moving discs: centres ``(K, 2)`` (m, the tracker's
    estimate carried forward at its velocity to the current time), velocities ``(K, 2)``
    (m/s), radii ``(K,)`` (m, :func:`track_radii`) and radius growth ``(K,)`` (m/s,
    :func:`track_growth`), followed by the mirror images of the tracks about to bounce off a
    wall (:func:`bounce_images`)."""
    tracks = [t for t in m.own_trackers[i].tracks if t.confirmed]
    if not tracks:
        return np.empty((0, 2)), np.empty((0, 2)), np.empty(0), np.empty(0)
    age = m.t - m._own_track_time[i]
    vel = np.array([t.velocity for t in tracks])
    centres = np.array([t.position for t in tracks]) + age * vel
    radii, growth = track_radii(m, tracks), track_growth(m, tracks)
    k, c2, v2 = bounce_images(m, centres, vel)
    if len(k):
        centres, vel = np.vstack([centres, c2]), np.vstack([vel, v2])
        radii, growth = np.concatenate([radii, radii[k]]), np.concatenate([growth, growth[k]])
    return centres, vel, radii, growth


def bounce_images(m, centres, vel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mirror images of the discs at ``centres`` ``(K, 2)`` (m) moving at ``vel`` (m/s) that
    reach a wall of the known map within ``control.track_bounce_time``: ``(index, centres,
    velocities)`` of the images.

    A disc (radius ``dynamic.radius``) meets the wall where its centre comes within its radius
    of an occupied cell's surface (the known map's distance transform, sampled along its path
    every half cell). There the walls reflect it: the velocity's component along the wall
    normal (the distance transform's gradient) flips. The image moves at the reflected
    velocity through the bounce point at the time of the bounce, so from then on it is where
    the disc is after the bounce; before it, it stays behind the wall, where no robot is.
    """
    T = m.scenario.control.track_bounce_time
    none = np.empty(0, dtype=int), np.empty((0, 2)), np.empty((0, 2))
    speed = np.hypot(vel[:, 0], vel[:, 1])
    if T <= 0 or not np.any(speed > 0):
        return none
    g = m.known
    if m._known_dist is None:
        m._known_dist = g.distance_to_obstacles()
    dist = m._known_dist
    res = g.resolution
    reach = m.scenario.dynamic.radius + 0.5 * res  # cell centre to cell surface
    n = max(int(np.ceil(float(speed.max()) * T / (0.5 * res))), 1)
    t = np.linspace(0.0, T, n + 1)
    path = centres[:, None, :] + t[None, :, None] * vel[:, None, :]  # (K, n + 1, 2)
    cells = g.world_to_cell(path.reshape(-1, 2))
    d = _sampled(dist, cells[:, 0], cells[:, 1]).reshape(len(centres), n + 1)
    hit = (d <= reach) & (speed[:, None] > 0)
    idx = np.flatnonzero(hit.any(axis=1))
    if not len(idx):
        return none
    j = hit[idx].argmax(axis=1)
    th = t[j]
    hp = centres[idx] + th[:, None] * vel[idx]  # where the bounce happens
    # the wall normal: the distance transform's central differences at the bounce cell
    # (columns along the grid's x, rows along its y), turned into the world by the grid's yaw;
    # finite everywhere, since there is a wall to bounce off
    hc = g.world_to_cell(hp)
    r, c = hc[:, 0], hc[:, 1]
    gx = _sampled(dist, r, c + 1) - _sampled(dist, r, c - 1)
    gy = _sampled(dist, r + 1, c) - _sampled(dist, r - 1, c)
    yaw = g.origin[2]
    cy, sy = np.cos(yaw), np.sin(yaw)
    nrm = np.column_stack([cy * gx - sy * gy, sy * gx + cy * gy])
    nn = np.hypot(nrm[:, 0], nrm[:, 1])
    v = vel[idx]
    vn = np.sum(v * nrm, axis=1) / np.where(nn > 0, nn * nn, 1.0)
    # no normal to be had (a cell between walls): the disc comes straight back
    refl = np.where((nn > 0)[:, None], v - 2.0 * vn[:, None] * nrm, -v)
    return idx, hp - th[:, None] * refl, refl


def _sampled(a: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``a`` at the cells ``(r, c)``, 0 outside the grid (off the map counts as a wall)."""
    h, w = a.shape
    v = a[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)]
    return np.where((r >= 0) & (r < h) & (c >= 0) & (c < w), v, 0.0)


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


def unseen_walls(m, i: int, radius: float) -> np.ndarray:
    """Known-map walls within ``radius`` (m) of robot ``i`` in the directions its latest scan
    did not deliver: ``(K, 2)`` world points, m.

    A failing LiDAR loses beams (bursts missing, non-finite ranges dropped by
    :func:`~chainscout.simulation.mission.faults.sanitise`), and a wall that only those beams
    would have shown is absent from the scan: the controllers would steer into it. The walls
    the team mapped before do not move, so where a nominal beam is missing the known map's
    occupied cells stand in for its return, as a navigation stack's static layer backs its
    obstacle layer. Each occupied cell with a free or unknown neighbour gives its corners and
    edge midpoints (half a cell apart), so the wall surface, not the cell centre, is what the
    controllers keep clear of. A scan with every nominal beam gives nothing: a healthy LiDAR
    is trusted alone."""
    s = m.scans[i]
    nominal = m.lidar.params.angles()
    if s is None or len(s.angles) >= len(nominal):
        return np.empty((0, 2))
    missing = ~np.isin(nominal, s.angles)
    if not missing.any():
        return np.empty((0, 2))
    g = m.known
    res = g.resolution
    xy = np.asarray(s.pose.xy, dtype=float)
    e = radius + res
    box = g.world_to_cell(xy + np.array([[-e, -e], [-e, e], [e, -e], [e, e]]))
    r0, c0 = np.maximum(box.min(axis=0), 0)
    r1, c1 = np.minimum(box.max(axis=0) + 1, (g.rows, g.cols))
    if r0 >= r1 or c0 >= c1:
        return np.empty((0, 2))
    # one cell more on every side, so a wall cell on the window's edge knows its neighbours;
    # the surface: occupied cells with a free or unknown 4-neighbour
    a0, b0 = max(r0 - 1, 0), max(c0 - 1, 0)
    occ = g.data[a0 : r1 + 1, b0 : c1 + 1] >= OCCUPIED_AT
    surface = occ & ~ndimage.binary_erosion(occ, border_value=1)
    rows, cols = np.nonzero(surface[r0 - a0 : r1 - a0, c0 - b0 : c1 - b0])
    if rows.size == 0:
        return np.empty((0, 2))
    centres = g.cell_to_world(np.column_stack([rows + r0, cols + c0]))
    h = res / 2
    ring = np.array([[a, b] for a in (-h, 0.0, h) for b in (-h, 0.0, h) if (a, b) != (0.0, 0.0)])
    c, s_ = np.cos(g.origin[2]), np.sin(g.origin[2])
    ring = ring @ np.array([[c, s_], [-s_, c]])  # the grid's axes in the world
    pts = (centres[:, None, :] + ring[None]).reshape(-1, 2)
    pts = pts[np.hypot(*(pts - xy).T) <= radius]
    if len(pts) == 0:
        return pts
    # the nominal beam each point lies along: kept where that beam is missing
    bearing = np.arctan2(pts[:, 1] - xy[1], pts[:, 0] - xy[0]) - s.pose.theta
    k = np.abs(wrap_angle(bearing[:, None] - nominal[None, :])).argmin(axis=1)
    return pts[missing[k]]
