"""Faults in the mission: when the events of ``faults`` are active, what they do to the robots,
their sensors and links, and how the team notices and handles them.

* ``robot-loss``: the robot's commands are replaced by a stop (it stands dead), its scans reach
  neither the map nor its teammates and every relative estimate it is part of gets no update.
  Its teammates notice: each robot reports over its chain links every tick, and a robot from
  which no chain neighbour (the robots before and after it in the chain) has heard for
  ``faults.lost_window`` s is declared lost (:func:`notice`). A lost monitor is dropped from the
  chain and the chain contracts by one place (:func:`start_repair`): the robot in front of it
  drives back along its own trail to a free place near the lost robot that the robot behind sees
  (line of sight with ``chain.los_margin``, within ``chain.d_robot``); each monitor in front moves
  into the place its predecessor left, the rearmost moving robot stands as a monitor in the last
  monitor's old place and the next moving robot comes back into view. The repair is done once
  every link of the chain holds on the true geometry
  (:meth:`formation.chain.ChainSupervisor.links`); its time is counted from the loss.
* ``link-loss`` (and a lost robot's links): the follower's filter is predicted with its own
  odometry only, the predecessor standing, and its covariance grows by the motion the
  predecessor could have made (:func:`predict_cut`). The filter is kept running while the link
  is stale, also between two standing monitors, so detections bring it back once the link
  returns. A link-loss cut no longer than ``faults.backlog`` keeps both robots' odometry
  (:func:`keep_backlog`): when the link returns the filter is predicted again over the cut from
  where the cut found it (:func:`take_backlog`); after a longer cut it restarts from a mutual
  detection (:func:`reacquire`), and while a replayed covariance is still wide that mutual
  detection updates it. The mission does not end while a cut link is down or has just
  returned (:func:`pending`).
* Staleness (:func:`check_estimate`): an estimate is stale when its filter has had no accepted
  update for ``faults.stale_after`` s while predicted, or the trace of its position covariance
  exceeds ``faults.stale_trace``. With faults configured, the fusion refuses the views of
  monitors whose chain pose passes through a stale link.
* ``lidar-dropout``: :func:`corrupt_scan` removes bursts of beams, writes NaN/+inf ranges and
  spurious no-returns; :func:`sanitise` (on every scan, at the sensing boundary) drops every
  beam whose range is not finite, and while the LiDAR is suspect (a non-finite range within
  ``faults.suspect_window`` s) also drops its no-returns, so the mapper clears space only along
  beams that returned (a spurious max-range return would otherwise clear cells behind a wall).
  Where a scan lacks nominal beams, the controllers take the known map's walls in those
  directions in their place
  (:func:`~chainscout.simulation.mission.sensing.unseen_walls`): a wall only the lost beams
  would have shown is still kept clear of.
* ``odometry-slip``: the odometry the filters receive is scaled and biased.
* ``solver-failure``: an NMPC (local or follower) has ``inject_failure`` set and falls back;
  another controller's answer is replaced by a failed solve (the mission's own fallback: the
  follower law yields to the local controller, the local controller to path pursuit with the
  last-step check). Each control tick of an affected robot counts one fallback.
* ``stall``: the robot does not move whatever it is commanded; the controllers' stuck monitors
  and the convoy's deadlock logic (:func:`~chainscout.simulation.mission.supervise.check_stall`)
  handle it.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from chainscout.core.types import Command, LidarScan
from chainscout.simulation.faults import (
    LIDAR_DROPOUT,
    LINK_LOSS,
    ODOMETRY_SLIP,
    ROBOT_LOSS,
    SOLVER_FAILURE,
    STALL,
    stale,
)

NEES_BOUND = 11.34
"""Chi-square 99 % quantile with 3 degrees of freedom: the NEES bound of a relative pose."""

LINK_SETTLE_S = 6.0
"""Time (s) after a cut link returns during which the mission does not end: the NEES of its
estimate is judged over the 5 s after the return plus the one second it must stay in bound."""

FAILED = "solver-failure"
"""Status a failed solve of a controller without a solver is given."""


def reset(m) -> None:
    """The events of the scenario, none active yet; every link fresh."""
    cfg = m.scenario.faults
    m.fault_cfg = cfg
    m.faults_on = cfg.enabled
    m.fault_log = [
        {"event": ev, "begun_s": None, "ended_s": None, "counts": {}} for ev in cfg.expanded()
    ]
    m._fault_rng = np.random.default_rng([m.scenario.sim.seed, 0xFA17])
    m.lost = set()  # robots silent and standing dead now
    m.lost_noticed = {}  # robot -> time its loss was noticed
    m._heard = np.zeros(m.n)  # when each robot was last heard by a chain neighbour
    m._stalled = set()
    m._cut = set()  # links i (robot i's filter of i + 1) with no data now
    m._slip = {}  # robot -> event
    m._dropout = {}  # robot -> event
    m._failing = {}  # robot -> event
    m._suspect_until = np.full(m.n, -math.inf)
    m.fallbacks = 0
    m._fallback_ticks = set()
    m.repairs = []
    m._repair = None
    n_links = max(m.n - 1, 0)
    m._last_update = np.zeros(n_links)
    m.stale_now = [False] * n_links
    m.stale_log = []  # per stale episode: link, start, end
    m._stale_since = [None] * n_links
    m._recovering = set()  # links kept estimating after a cut until fresh again
    m._replayed = set()  # recovering links whose prior was predicted again over their cut
    m._cut_since = {}  # link -> when its current cut began
    m._linkloss = set()  # links cut by a link-loss (not by a lost robot)
    m._backlog = {}  # link -> the filter as the cut found it and the odometry kept since
    watched = {ev.robots[0] for ev in m.scenario.faults.expanded() if ev.kind == LINK_LOSS}
    watched |= {min(ev.robots) for ev in m.scenario.faults.expanded() if ev.kind == LINK_LOSS}
    m.nees_log = {i: [] for i in sorted(watched) if i < n_links}


def _on(m, kind: str, i: int) -> bool:
    return any(e["event"].kind == kind and i in e["event"].robots and _live(e) for e in m.fault_log)


def _live(e) -> bool:
    return e["begun_s"] is not None and e["ended_s"] is None


def tick(m) -> None:
    """Begin and end the events at this step's time; set the solver flags."""
    if not m.faults_on:
        return
    t = m.k * m.dt
    for e in m.fault_log:
        ev = e["event"]
        if e["begun_s"] is None and ev.start <= t < ev.end:
            if ev.kind == ROBOT_LOSS and ev.once_monitor and not m.chain.is_monitor(ev.robots[0]):
                continue
            e["begun_s"] = t
        elif _live(e) and t >= ev.end:
            e["ended_s"] = t
    m.lost = {
        r
        for e in m.fault_log
        if e["event"].kind == ROBOT_LOSS and _live(e)
        for r in e["event"].robots
    }
    m._stalled = {
        r for e in m.fault_log if e["event"].kind == STALL and _live(e) for r in e["event"].robots
    }
    m._cut = set()
    for e in m.fault_log:
        ev = e["event"]
        if ev.kind == LINK_LOSS and _live(e) and abs(ev.robots[0] - ev.robots[1]) == 1:
            m._cut.add(min(ev.robots))
    for r in m.lost:
        m._cut.update(i for i in (r - 1, r) if 0 <= i < m.n - 1)
    m._linkloss = set(m._cut) - {i for r in m.lost for i in (r - 1, r)}
    for i in list(m._cut_since):
        if i not in m._cut:
            del m._cut_since[i]
    m._slip = _by_robot(m, ODOMETRY_SLIP)
    m._dropout = _by_robot(m, LIDAR_DROPOUT)
    m._failing = _by_robot(m, SOLVER_FAILURE)
    for i in range(m.n):
        ev = m._failing.get(i)
        if hasattr(m.local[i], "inject_failure"):
            m.local[i].inject_failure = ev is not None and ev.solver in ("local", "both")
        if hasattr(m.followers[i], "inject_failure"):
            m.followers[i].inject_failure = ev is not None and ev.solver in ("follower", "both")


def _by_robot(m, kind: str) -> dict:
    return {
        r: e["event"]
        for e in m.fault_log
        if e["event"].kind == kind and _live(e)
        for r in e["event"].robots
    }


def _count(m, kind: str, robot: int, what: str, n: int = 1) -> None:
    for e in m.fault_log:
        if e["event"].kind == kind and robot in e["event"].robots and _live(e):
            e["counts"][what] = e["counts"].get(what, 0) + n


def _count_link(m, i: int, what: str) -> None:
    """Count ``what`` on the latest link-loss of link ``i`` that has begun (it may have ended:
    what happens when the link returns belongs to it)."""
    for e in reversed(m.fault_log):
        ev = e["event"]
        if ev.kind == LINK_LOSS and min(ev.robots) == i and e["begun_s"] is not None:
            e["counts"][what] = e["counts"].get(what, 0) + 1
            return


# -- physics -------------------------------------------------------------------------------------
def applied_command(m, i: int) -> Command:
    """The command robot ``i``'s wheels execute: none while it is lost or stalled."""
    if m.faults_on and (i in m.lost or i in m._stalled):
        return Command.stop()
    return m.cmds[i]


# -- sensing -------------------------------------------------------------------------------------
def corrupt_scan(m, i: int, s: LidarScan) -> LidarScan:
    """Robot ``i``'s scan as a failing LiDAR delivers it (``lidar-dropout``): bursts of beams
    missing, NaN/+inf ranges and spurious no-returns at the maximum range."""
    ev = m._dropout.get(i) if m.faults_on else None
    if ev is None:
        return s
    rng = m._fault_rng
    B = len(s.ranges)
    keep = np.ones(B, dtype=bool)
    n_miss = int(round(ev.missing * B))
    if n_miss:
        # bursts of neighbouring beams, one in each of ``bursts`` equal sectors from a random
        # offset (they never overlap, so exactly ``missing`` of the beams go)
        sizes = np.full(ev.bursts, n_miss // ev.bursts)
        sizes[: n_miss % ev.bursts] += 1
        sector = B // ev.bursts
        a0 = int(rng.integers(B))
        for j, size in enumerate(sizes):
            a = a0 + j * sector + int(rng.integers(max(sector - size, 0) + 1))
            keep[(a + np.arange(size)) % B] = False
    ranges = s.ranges.astype(float).copy()
    hits = s.hits.copy()
    idx = np.flatnonzero(keep)
    k_bad = int(round(ev.nan_inf * B))
    k_spur = int(round(ev.spurious * B))
    pick = rng.permutation(idx)[: k_bad + k_spur]
    bad, spur = pick[:k_bad], pick[k_bad:]
    ranges[bad] = np.where(rng.random(len(bad)) < 0.5, np.nan, np.inf)
    ranges[spur] = s.max_range
    hits[spur] = False
    _count(m, LIDAR_DROPOUT, i, "beams_missing", int((~keep).sum()))
    _count(m, LIDAR_DROPOUT, i, "ranges_nan_inf", len(bad))
    _count(m, LIDAR_DROPOUT, i, "spurious_no_returns", len(spur))
    labels = None if s.labels is None else s.labels[keep]
    return LidarScan(ranges[keep], s.angles[keep], hits[keep], s.pose, s.max_range, s.time, labels)


def sanitise(m, i: int, s: LidarScan) -> LidarScan:
    """The scan as the robot's software accepts it: beams with a non-finite (or negative) range
    dropped, and while the LiDAR is suspect its no-returns too (see the module docstring). A
    clean scan of a healthy LiDAR is returned as it is."""
    r = s.ranges
    bad = ~np.isfinite(r)
    if bad.any():
        bad |= ~bad & (np.where(bad, 0.0, r) < 0)
        m._suspect_until[i] = m.t + m.fault_cfg.suspect_window
    elif not (r < 0).any() and m.t >= m._suspect_until[i]:
        return s
    else:
        bad = r < 0
    drop = bad | (~s.hits if m.t < m._suspect_until[i] else False)
    keep = ~drop
    labels = None if s.labels is None else s.labels[keep]
    return LidarScan(r[keep], s.angles[keep], s.hits[keep], s.pose, s.max_range, s.time, labels)


def silent(m, i: int) -> bool:
    """Robot ``i``'s data reach nobody (it is lost)."""
    return m.faults_on and i in m.lost


# -- estimation ----------------------------------------------------------------------------------
def odometry(m, odo: list) -> list:
    """The odometry the filters receive, with ``odometry-slip`` applied."""
    if not m.faults_on or not m._slip:
        return odo
    out = list(odo)
    for i, ev in m._slip.items():
        v, w = out[i]
        out[i] = (ev.scale * v + ev.bias_v, ev.scale * w + ev.bias_omega)
    return out


def link_cut(m, i: int) -> bool:
    """No data flow on link ``i`` (robot ``i``'s filter of ``i + 1``) now."""
    return m.faults_on and i in m._cut


def predict_cut(m, i: int, loc, odo_i) -> None:
    """Predict link ``i``'s filter without its predecessor's odometry and grow its covariance
    by the motion the predecessor could have made.

    The predecessor is predicted standing; its unknown displacement after ``tau`` s of silence
    is taken as a zero-mean error of standard deviation ``v_max tau / 2`` per axis (heading
    ``omega_max tau / 2``, at most pi): it grows linearly in time, as a drift does, not as a
    random walk."""
    loc.predict(m.dt, odo_i, {i + 1: (0.0, 0.0)})
    f = loc.filters.get(i + 1)
    if f is None or not f.initialised:
        return
    if i not in m._cut_since:
        m._cut_since[i] = m.t - m.dt
    tau = m.t - m._cut_since[i]
    grow = tau**2 - max(tau - m.dt, 0.0) ** 2
    lim = m.limits
    P = np.array(f.P, dtype=float)
    P[0, 0] += (lim.v_max / 2) ** 2 * grow
    P[1, 1] += (lim.v_max / 2) ** 2 * grow
    P[2, 2] = min(P[2, 2] + (lim.omega_max / 2) ** 2 * grow, math.pi**2)
    f.P = P
    m._recovering.add(i)
    m._replayed.discard(i)  # until a replay of this cut says otherwise


def keep_backlog(m, i: int, loc, step: tuple) -> None:
    """During a link-loss cut of link ``i``, keep what the link could not carry: the filter as
    the cut found it and, per step, ``step = (odo_i, odo_j, vy_i, vy_j)``, the odometry of both
    robots (each robot still has its own). A cut longer than ``faults.backlog`` drops it."""
    if i not in m._linkloss or m.fault_cfg.backlog <= 0:
        return
    b = m._backlog.get(i)
    if b is None:
        f = loc.filters.get(i + 1)
        if f is None or not f.initialised:
            return
        # called before this step's prediction: the filter as the link left it
        b = m._backlog[i] = {"filter": copy.deepcopy(f), "steps": [], "since": m.t}
    if b["steps"] is None:
        return
    if m.t - b["since"] > m.fault_cfg.backlog:
        b["steps"] = None  # overflow: the filter waits for a mutual detection instead
        return
    b["steps"].append(step)


def take_backlog(m, i: int):
    """When link ``i`` is back: the filter as the cut found it and the odometry of the cut
    (the caller predicts it again over those steps), or ``None``. The link stays in
    re-acquisition (:func:`reacquire`) while the predicted covariance is still wide: ten
    seconds of odometry leave the prior some decimetres wide, and the ordinary nearest-neighbour
    association would take a teammate beside the predecessor for it. The mutual pair it waits
    for then updates the replayed prior instead of replacing it."""
    b = m._backlog.pop(i, None)
    if b is None or b["steps"] is None:
        return None
    m._replayed.add(i)
    _count_link(m, i, "backlog_replayed")
    return b["filter"], b["steps"]


def reacquire(m, i: int, loc) -> bool:
    """After a cut, restart link ``i``'s widely uncertain filter from a mutual detection.

    With the covariance a cut leaves, the usual association would take whatever detection
    comes first (another robot, a disc) and lock onto it. Instead, while the filter's position
    covariance trace exceeds ``faults.stale_trace``, the filter waits for a pair of detections
    that agree: one of robot ``i + 1`` in robot ``i``'s scan and one of robot ``i`` in robot
    ``i + 1``'s (shared again now), with ranges within 0.15 m of each other and the relative
    pose they give inside the filter's 99.7 % region; the nearest-agreeing pair restarts the
    filter (:meth:`~chainscout.estimation.relative_ekf.LeanRelativeEKF.initialise_from_detections`),
    or, when the cut was replayed (:func:`take_backlog`), updates it as two ordinary gated
    detections. Returns True when the filter was restarted, updated or is still waiting (no
    ordinary update then)."""
    if not m.faults_on or i not in m._recovering or i in m._cut:
        return False
    f = loc.filters.get(i + 1)
    if f is None or not f.initialised or float(f.P[0, 0] + f.P[1, 1]) <= m.fault_cfg.stale_trace:
        return False
    from chainscout.estimation.detection import DetectorParams
    from chainscout.estimation.relative_ekf import pose_from_detections
    from chainscout.simulation.mission.estimate import robot_detections

    s, s2 = m.scans[i], m.scans[i + 1]
    if s is None or s2 is None:
        return True
    if m._detector is None:
        sc = m.scenario
        m._detector = DetectorParams(
            robot_radius=sc.team.radius, scan_range_sigma=max(sc.lidar.noise_std, 1e-3)
        )
    dets, back = robot_detections(m, i), robot_detections(m, i + 1)
    dets, back = _unexplained(m, i, i + 1, dets), _unexplained(m, i + 1, i, back)
    # the pair whose pose puts the most teammates beyond the link on detections, then the one
    # leaving the fewest detections unexplained, then the nearest-agreeing one
    best = None
    Pinv = np.linalg.inv(np.asarray(f.P, dtype=float))
    for a in dets:
        for b in back:
            dr = abs(float(a.z[0]) - float(b.z[0]))
            if dr > 0.15:
                continue
            pose, _ = pose_from_detections(a.z, b.z, loc.params)
            e = np.asarray(pose, dtype=float) - np.asarray(f.x, dtype=float)
            e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
            if float(e @ Pinv @ e) > 14.16:
                continue
            n, left = _support(m, i, np.asarray(pose, dtype=float), (a, b), dets, back)
            if n == 0 and left > 0:
                # nothing beyond the link confirms it and other robots are in view that could
                # have made the pair: wait for a clearer view
                continue
            key = (-n, left, dr)
            if best is None or key < best[0]:
                best = (key, a, b)
    if best is None:
        return True
    if i in m._replayed:
        # a prior predicted over the cut from both robots' odometry is informative: the pair
        # updates it (gated as usual) rather than replacing it, so a pair that is slightly off
        # pulls the estimate instead of making it confident where the pair says
        from chainscout.estimation.relative_ekf import OBSERVER, TARGET

        for d, kind in ((best[1], OBSERVER), (best[2], TARGET)):
            m.detections_used += int(loc.update(i + 1, d.z, kind, m.t, d.cov).accepted)
    else:
        f.initialise_from_detections(best[1].z, best[2].z, time=m.t)
        m.detections_used += 2
    _count_link(m, i, "reacquired")
    return True


def _side(m, k: int, j: int) -> list:
    """The teammates on robot ``k``'s side of the link to ``j``, as the healthy (uncut, not
    stale) chain links from ``k`` outwards place them in ``k``'s frame: a list of
    ``(robot, pose (3,), position sigma m)``, up to the first link that is not healthy."""
    from chainscout.core.se2 import compose, inverse

    out = []
    step = -1 if j > k else 1
    pose, var, x = np.zeros(3), 0.0, k
    while 0 <= x + step < m.n:
        y = x + step
        link = min(x, y)
        f = m.ekf[link].filters.get(link + 1) if m.ekf[link] is not None else None
        if f is None or not f.initialised or link in m._cut or m.stale_now[link]:
            break
        rel = np.asarray(f.x, dtype=float)
        pose = compose(pose, rel if link == x else inverse(rel))
        P = np.asarray(f.P, dtype=float)
        var += max(P[0, 0] + P[1, 1], 0.0)
        out.append((y, np.asarray(pose, dtype=float), math.sqrt(var)))
        x = y
    return out


def _gate(m, sigma: float) -> float:
    return max(2 * m.scenario.team.radius, 3 * sigma)


def _unexplained(m, k: int, j: int, dets: list) -> list:
    """Robot ``k``'s detections less those its own side of the cut link explains: teammates
    the healthy links from ``k`` away from ``j`` place (:func:`_side`), within
    ``max(2 team.radius, 3 sigma)`` of their position. (Two robots at the same distance from
    the two ends of the cut link, say its far neighbours, otherwise make a pair of detections
    that agree in range, and a filter restarted from it is confident and wrong for good.)"""
    for _, pose, sig in _side(m, k, j):
        g = _gate(m, sig)
        dets = [d for d in dets if math.hypot(*(np.asarray(d.centre) - pose[:2])) > g]
    return dets


def _support(m, i: int, pose, pair, dets, back) -> tuple[int, int]:
    """What a candidate relative pose ``pose`` (of ``i + 1`` in ``i``'s frame, from the
    detections ``pair``) explains: how many teammates beyond the cut link it puts on a
    detection (robot ``i + 1``'s side seen by ``i``, robot ``i``'s side seen by ``i + 1``), and
    how many detections (each side's own teammates already left out) neither the pair nor
    those teammates explain."""
    from chainscout.core.se2 import compose, inverse

    n, left = 0, 0
    for src, own, other, T in ((dets, pair[0], i + 1, pose), (back, pair[1], i, inverse(pose))):
        hit = set()
        for _, q, sig in _side(m, other, i if other == i + 1 else i + 1):
            xy = np.asarray(compose(T, q), dtype=float)[:2]
            g = _gate(m, sig)
            near = [k for k, d in enumerate(src) if math.hypot(*(np.asarray(d.centre) - xy)) <= g]
            n += bool(near)
            hit.update(near)
        left += sum(1 for k, d in enumerate(src) if d is not own and k not in hit)
    return n, left


def updated(m, i: int, accepted: bool) -> None:
    """Link ``i``'s filter took (or did not take) a detection this round."""
    if accepted:
        m._last_update[i] = m.t


def check_estimate(m, i: int, loc, P) -> None:
    """Flag link ``i`` stale or fresh (see the module docstring) and log its NEES when it is
    watched."""
    f = loc.filters.get(i + 1)
    if f is None or not f.initialised:
        return
    cov = np.asarray(f.P)
    now = stale(m.t - m._last_update[i], float(cov[0, 0] + cov[1, 1]), m.fault_cfg)
    if now and not m.stale_now[i]:
        m._stale_since[i] = m.t
    elif not now and m.stale_now[i]:
        m.stale_log.append({"link": [i, i + 1], "from_s": m._stale_since[i], "to_s": m.t})
        m._stale_since[i] = None
    m.stale_now[i] = now
    if not now and not link_cut(m, i):
        m._recovering.discard(i)
        m._replayed.discard(i)
    if i in m.nees_log:
        from chainscout.core.se2 import relative

        truth = relative(P[i, :3], P[i + 1, :3])
        e = truth - np.asarray(f.x, dtype=float)
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        try:
            nees = float(e @ np.linalg.solve(cov, e))
        except np.linalg.LinAlgError:
            nees = math.inf
        m.nees_log[i].append((m.t, nees, now))


def stale_views(m) -> set:
    """Monitors whose chain pose passes through a stale link (composed from the tail)."""
    out, broken = set(), False
    for i in range(m.n):
        if i > 0 and m.stale_now[i - 1]:
            broken = True
        if broken:
            out.add(i)
    return out


# -- control -------------------------------------------------------------------------------------
def solved(m, i: int, which: str, res):
    """A controller's answer for robot ``i`` under ``solver-failure`` (``which``: ``local`` or
    ``follower``): an NMPC already fell back (its flag is set); another controller's answer
    becomes a failed solve. Counts one fallback per control tick of the robot."""
    ev = m._failing.get(i) if m.faults_on else None
    if ev is None or ev.solver not in (which, "both"):
        return res
    if (m.k, i) not in m._fallback_ticks:
        m._fallback_ticks.add((m.k, i))
        m.fallbacks += 1
        _count(m, SOLVER_FAILURE, i, "fallbacks")
    if getattr(m.local[i] if which == "local" else m.followers[i], "inject_failure", False):
        return res
    from dataclasses import replace

    from chainscout.simulation.mission.policy import stop_command

    # no solution: brake (what an NMPC does when its fallback finds nothing either)
    return replace(res, command=stop_command(m, i), status=FAILED)


REPAIR_REPLANS = 2
"""Fresh paths a repairer that makes no progress plans before it stands where it is."""


def repairing(m, i: int) -> bool:
    """Robot ``i`` is driving to its place in a chain repair."""
    rep = m._repair if m.faults_on else None
    return rep is not None and rep["arrived_s"] is None and rep["robots"][rep["move"]] == i


def repair_command(m, i: int, obs) -> Command:
    """The repairer's command: the local controller along its path to the repair place
    (path pursuit when the controller has no admissible answer)."""
    from chainscout.planning.local import Reference
    from chainscout.simulation.mission.controllers import path_window, pursue

    state = m.world.robots[i]
    path = m._repair["path"]
    seg = path_window(path, state.pose.xy, m.scenario.control.path_window, 0.5)
    look = m.scenario.follow.trail_lookahead
    chase = pursue(state.pose.as_array(), seg, m.limits, look)
    if chase.v < 0.5 * min(m.limits.v_max, 0.3):
        # the path starts behind or beside the robot: turn towards it first (the local
        # controllers' heading terms hold a robot facing away from its goal)
        return chase
    ref = Reference(goal=seg[-1], path=seg if len(seg) >= 2 else None)
    res = m.local[i].command(state, ref, obs)
    if res.status in ("ok", "goal-reached") and abs(res.command.v) >= 0.02:
        return res.command
    return chase


def escape_turn(m, i: int, obs) -> Command:
    """Robot ``i`` stands against a perceived obstacle and the last one-step check refused its
    step: turn on the spot (within the yaw-rate and yaw-acceleration limits) towards the mean
    of the direction away from the nearest obstacle point and the direction of its repair
    path, so the next forward step both leaves the obstacle and follows the path. (The
    refused command's own turn rate can be nil: the repairer would stand for good.)"""
    from chainscout.core.angles import wrap_angle

    pose = m.world.pose(i)
    lim = m.limits
    w_now = m.world.robots[i].omega
    dw = lim.alpha_max * m.dt_control
    want = None
    if obs.n_points:
        d = np.hypot(*(obs.points - pose.xy).T)
        k = int(np.argmin(d))
        away = (pose.xy - obs.points[k]) / max(float(d[k]), 1e-9)
        path = m._repair["path"]
        j = int(np.argmin(np.hypot(*(path - pose.xy).T)))
        ahead = path[min(j + 3, len(path) - 1)] - pose.xy
        n = float(np.hypot(*ahead))
        along = ahead / n if n > 1e-6 else np.zeros(2)
        want = away + along
        if float(np.hypot(*want)) < 1e-3:
            want = away
    if want is None:
        return Command(0.0, float(np.clip(0.0, w_now - dw, w_now + dw)), 0.0)
    err = wrap_angle(math.atan2(want[1], want[0]) - pose.theta)
    w = float(np.clip(2.0 * err, -lim.omega_max, lim.omega_max))
    return Command(0.0, float(np.clip(w, w_now - dw, w_now + dw)), 0.0)


# -- supervision ---------------------------------------------------------------------------------
def supervise(m) -> None:
    """Notice lost robots, start and finish chain repairs, measure when the chain holds."""
    if not m.faults_on:
        return
    for r in range(m.n):
        if r not in m.lost and not _isolated(m, r):
            m._heard[r] = m.t
    notice(m)
    if m._repair is not None:
        step_repair(m)


def _isolated(m, r: int) -> bool:
    """Every link of ``r`` to a chain neighbour is cut by a ``link-loss`` (so nobody hears it;
    a lost neighbour does not silence it: its reports reach the robots beyond over the
    radio)."""
    links = [i for i in (r - 1, r) if 0 <= i < m.n - 1]
    return bool(links) and all(i in m._linkloss for i in links)


def notice(m) -> None:
    """Declare robots lost that no chain neighbour heard for ``faults.lost_window`` s; a lost
    monitor starts a repair."""
    for r in range(m.n):
        if r in m.lost_noticed or m.t - m._heard[r] < m.fault_cfg.lost_window:
            continue
        m.lost_noticed[r] = m.t
        for e in m.fault_log:
            if (
                e["event"].kind == ROBOT_LOSS
                and r in e["event"].robots
                and e["begun_s"] is not None
            ):
                e["noticed_s"] = m.t
        if m.chain.is_monitor(r) and r in m.chain.order:
            start_repair(m, r)
        elif r in m.chain.order:
            m.chain.drop(r)
            m.repairs.append(
                {"lost": r, "noticed_s": m.t, "repairer": None, "note": "lost while moving"}
            )


def start_repair(m, r: int) -> None:
    """Drop lost monitor ``r`` from the chain and plan the repair: the chain contracts by one
    place. The robot in front of ``r`` moves back to a place near ``r`` that the robot behind
    ``r`` sees; each monitor in front of it moves into the place its predecessor left, and the
    rearmost moving robot (if any) into the place of the last monitor, where it stands as a
    monitor; the moving robot in front of that one takes the place it left and moves on with
    the convoy from there. Every robot moves back along space the team has just travelled and seen, one chain
    hop at most, and one at a time, so none has to pass another."""
    a, b = m.chain.drop(r)
    rep = {
        "lost": r,
        "lost_s": _loss_time(m, r),
        "noticed_s": m.t,
        "behind": a,
        "ahead": b,
        "repairer": None,
        "arrived_s": None,
        "restored_s": None,
    }
    m.repairs.append(rep)
    if b is None:
        rep["note"] = "the lost robot was the front of the chain: no link to restore"
        return
    order = m.chain.order
    seq = []
    for x in order[order.index(b) :]:
        seq.append(x)
        if not m.chain.is_monitor(x):
            break
    # the moving robot in front of the last one to stand takes the place that one left, so the
    # convoy resumes in view of the new last monitor (it stays a moving robot)
    onward = not m.chain.is_monitor(seq[-1]) and m.chain.successor(seq[-1]) is not None
    if onward:
        seq.append(m.chain.successor(seq[-1]))
    P = m.true_poses()
    nxt = P[seq[0], :2] if len(seq) > 1 else None
    # no such place: relax, in turn, the view of the next robot's place, the line of sight's
    # margin (a monitor stopped as blocked may stand closer to a wall than it) and the view
    # from behind; the final link check on the true geometry judges the result
    first = repair_place(m, r, a, nxt, seq[0])
    if first is None and nxt is not None:
        first = repair_place(m, r, a, None, seq[0])
    if first is None:
        first = repair_place(m, r, a, None, seq[0], los_margin=0.0)
    if first is None:
        first = repair_place(m, r, None, None, seq[0])
    if first is None:
        rep["note"] = "no place near the lost robot keeps both links"
        return
    goals = [first] + [P[x, :2].copy() for x in seq[:-1]]
    rep.update(
        repairer=seq[0],
        robots=list(seq),
        goal=[float(first[0]), float(first[1])],
        goals=goals,
        onward=onward,
        move=0,
        path=None,
        started_s=m.t,
    )
    m._repair = rep
    _plan_move(m)


def _plan_move(m) -> None:
    rep = m._repair
    k, goal = rep["robots"][rep["move"]], rep["goals"][rep["move"]]
    rep["path"] = repair_path(m, k, goal)
    if rep["path"] is None:
        rep["path"] = np.vstack([m.world.pose(k).xy, goal])  # straight; the checks still apply


def _loss_time(m, r: int):
    for e in m.fault_log:
        if e["event"].kind == ROBOT_LOSS and r in e["event"].robots and e["begun_s"] is not None:
            return e["begun_s"]
    return None


def repair_place(m, r: int, behind, ahead_xy, k: int, los_margin: float | None = None):
    """A free known cell near lost robot ``r`` (within ``chain.d_robot`` of it) that robot
    ``behind`` sees and that sees the point ``ahead_xy`` (line of sight on the known map with
    the chain's margin, within ``chain.d_robot`` less its margin), with room for a robot and
    clear of the other robots: the nearest to ``r``, then to robot ``k``. None when there is
    none. ``los_margin`` (m) replaces ``chain.los_margin``."""
    from chainscout.simulation.mission.setup import clearance_with_border

    sc = m.scenario
    P = m.true_poses()
    g = m.known
    clear = clearance_with_border(g)
    room = sc.team.radius + sc.team.safety_margin + sc.team.passage_margin
    cells = np.argwhere(g.free_mask & (clear > room))
    if len(cells) == 0:
        return None
    xy = g.cell_to_world(cells)
    d_r = np.hypot(*(xy - P[r, :2]).T)
    others = [j for j in range(m.n) if j != k]
    d_o = np.min(np.hypot(xy[:, None, 0] - P[others, 0], xy[:, None, 1] - P[others, 1]), axis=1)
    reach = sc.chain.d_robot - sc.chain.distance_margin
    ok = (d_r < sc.chain.d_robot) & (d_o > 2 * sc.team.radius + sc.team.safety_margin + 0.1)
    if behind is not None:
        ok &= np.hypot(*(xy - P[behind, :2]).T) < reach
    if ahead_xy is not None:
        ok &= np.hypot(*(xy - np.asarray(ahead_xy)).T) < reach
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return None
    order = idx[np.lexsort((np.hypot(*(xy[idx] - P[k, :2]).T), np.round(d_r[idx], 1)))]
    los = m._los
    if los_margin is not None:
        from chainscout.formation.chain import grid_line_of_sight

        los = grid_line_of_sight(g, los_margin, sc.chain.unknown_blocks)
    for c in order[:400]:
        p = xy[c]
        if behind is not None and not los(P[behind, :2], p):
            continue
        if ahead_xy is not None and not los(p, np.asarray(ahead_xy)):
            continue
        return p
    return None


def repair_path(m, k: int, goal, retrace: bool = True):
    """The way back for robot ``k`` to ``goal``: its own trail retraced from where it stands to
    the trail point nearest ``goal``, then the goal (the convoy came this way: the places of
    the robots behind a robot lie on its trail); when the trail does not pass within
    ``0.5 m`` of the goal, the shortest path on the known map through cells with room for a
    robot (unknown cells count as walls); only that path when ``retrace`` is false. None when
    neither exists."""
    from chainscout.core.errors import PlanningError
    from chainscout.planning.static_route import shortest_route
    from chainscout.simulation.mission.setup import clearance_with_border

    here = m.world.pose(k).xy
    goal = np.asarray(goal, dtype=float)
    trail = np.asarray(m.trails[k], dtype=float)
    d = np.hypot(*(trail - goal).T)
    j = int(np.argmin(d))
    if retrace and d[j] <= 0.5:
        return np.vstack([here[None], trail[j:][::-1], goal[None]])
    sc = m.scenario
    clear = clearance_with_border(m.known)
    room = sc.team.radius + sc.exploration.inflation_margin
    try:
        path = shortest_route(m.known, clear, here, goal, room)
    except PlanningError:
        return None
    return np.vstack([np.asarray(path.points, dtype=float), goal[None]])


def step_repair(m) -> None:
    """Advance the repair: a robot at its place (within ``max(control.goal_tolerance,
    0.15 m)``) stands, the next one sets off; the rearmost mover stands as a monitor. The
    repair is done when every chain link holds on the true geometry."""
    from functools import partial

    from chainscout.core.types import State
    from chainscout.simulation.mission.telemetry import true_los

    rep = m._repair
    if rep["arrived_s"] is None:
        k, goal = rep["robots"][rep["move"]], rep["goals"][rep["move"]]
        d = math.hypot(*(m.world.pose(k).xy - np.asarray(goal)))
        last = rep["move"] == len(rep["robots"]) - 1
        there = d <= max(m.scenario.control.goal_tolerance, 0.15)
        if last and rep["onward"] and not there:
            # the robot that moves on only has to be back in view of the last monitor
            from chainscout.formation.chain import link_holds

            behind = m.chain.predecessor(k)
            P = m.true_poses()
            there = behind is not None and link_holds(
                P[behind], P[k, :2][None], m.scenario.chain, m._los, with_margins=False
            )
        if not there:
            # a robot that has not come 5 cm closer for 5 s plans a fresh way from where it
            # stands (the way it had may lead through a spot it cannot pass); after
            # REPAIR_REPLANS of those it stands where it is (the supervisor and the link check
            # judge the result)
            best = rep.setdefault("best", (d, m.t))
            if d < best[0] - 0.05:
                rep["best"] = (d, m.t)
            elif m.t - best[1] > 5.0:
                tries = rep.setdefault("replans", {})
                if tries.get(k, 0) < REPAIR_REPLANS:
                    tries[k] = tries.get(k, 0) + 1
                    path = repair_path(m, k, goal, retrace=False)
                    if path is not None:
                        rep["path"] = path
                    rep["best"] = (d, m.t)
                else:
                    there = True
                    rep.setdefault("gave_up", []).append(k)
        if there:
            m.cmds[k] = Command.stop()
            m.world.set_state(k, State(m.world.pose(k)))
            if not m.chain.is_monitor(k) and not (last and rep["onward"]):
                m.chain.move_to(k, m.chain.predecessor(k), m.t, m.world.pose(k).as_array())
            rep["move"] += 1
            rep.pop("best", None)
            if rep["move"] == len(rep["robots"]):
                rep["arrived_s"] = m.t
            else:
                _plan_move(m)
                return
        elif m.t - rep["noticed_s"] > m.fault_cfg.repair_timeout:
            rep["note"] = "repair timed out"
            m._repair = None
            return
        else:
            return
    links = m.chain.links(m.true_poses(), partial(true_los, m))
    if all(ls is None or ls.ok for ls in links):
        rep["restored_s"] = m.t
        m._repair = None
    elif m.t - rep["noticed_s"] > m.fault_cfg.repair_timeout:
        rep["note"] = "links not restored in time"
        m._repair = None


# -- report --------------------------------------------------------------------------------------
def summary(m) -> dict:
    """The summary's fault fields: ``faults`` (events as run, with what happened),
    ``chain_repairs``, ``stale_estimates`` and ``fallbacks``."""
    events = []
    for e in m.fault_log:
        ev = e["event"]
        d = ev.as_dict()
        d["end"] = None if math.isinf(ev.end) else ev.end
        d.update(
            begun_s=e["begun_s"],
            ended_s=e["ended_s"],
            **{k: v for k, v in e["counts"].items()},
        )
        if ev.kind == ROBOT_LOSS:
            d["noticed_s"] = e.get("noticed_s")
            rep = next((r for r in m.repairs if r["lost"] in ev.robots), None)
            if rep is not None:
                d["repair"] = _repair_dict(rep)
        if ev.kind == LINK_LOSS:
            d.update(_link_loss_outcome(m, ev, e))
        events.append(d)
    done = [r for r in m.repairs if r.get("restored_s") is not None and r.get("lost_s") is not None]
    open_stale = [
        {"link": [i, i + 1], "from_s": m._stale_since[i], "to_s": None}
        for i in range(len(m.stale_now))
        if m.stale_now[i]
    ]
    return {
        "faults": events,
        "chain_repairs": {
            "count": len(done),
            "times_s": [r["restored_s"] - r["lost_s"] for r in done],
            "attempts": [_repair_dict(r) for r in m.repairs],
        },
        "stale_estimates": {
            "episodes": len(m.stale_log) + len(open_stale),
            "stale_at_end": [s["link"] for s in open_stale],
            "log": m.stale_log + open_stale,
        },
        "fallbacks": m.fallbacks,
    }


def _repair_dict(r: dict) -> dict:
    keys = ("lost", "lost_s", "noticed_s", "robots", "goal", "started_s", "arrived_s")
    out = {k: r.get(k) for k in keys}
    out["restored_s"] = r.get("restored_s")
    out["time_to_repair_s"] = (
        r["restored_s"] - r["lost_s"]
        if r.get("restored_s") is not None and r.get("lost_s") is not None
        else None
    )
    if "note" in r:
        out["note"] = r["note"]
    return out


def _link_loss_outcome(m, ev, e) -> dict:
    """Stale during the cut; after the link returned, the time until the NEES of the estimate
    was in bound (:data:`NEES_BOUND`) and stayed so for a second (``nees_back_s``), and until
    it was also fresh again, i.e. a detection had been accepted (``fresh_back_s``)."""
    i = min(ev.robots)
    log = m.nees_log.get(i, [])
    if e["begun_s"] is None or not log:
        return {"stale_during": None, "nees_back_s": None, "fresh_back_s": None}
    t0, t1 = e["begun_s"], e["ended_s"] if e["ended_s"] is not None else math.inf
    during = [s for t, _, s in log if t0 <= t < t1]
    out = {"stale_during": bool(during) and any(during)}
    if math.isinf(t1):
        out.update(nees_back_s=None, fresh_back_s=None)
        return out
    after = [(t, v, s) for t, v, s in log if t >= t1]

    def first(fresh: bool):
        for j, (t, _v, _s) in enumerate(after):
            window = [(w, st) for tt, w, st in after[j:] if tt <= t + 1.0]
            if all(w <= NEES_BOUND and not (fresh and st) for w, st in window):
                return t - t1
        return None

    out["nees_back_s"] = first(False)
    out["fresh_back_s"] = first(True)
    out["nees_max_after"] = max((v for t, v, _ in after if t <= t1 + 5.0), default=None)
    return out


def pending(m) -> bool:
    """A fault the team has still to handle: a robot lost and not yet noticed, a repair on its
    way, or a cut link that has not yet returned (or returned less than
    :data:`LINK_SETTLE_S` ago). The mission does not end on everyone standing while one is: a
    monitor lost as the last robot stood would otherwise never be noticed, and a chain whose
    link is down has not yet been seen to recover its estimate."""
    if not m.faults_on:
        return False
    if any(r not in m.lost_noticed for r in m.lost) or repair_active(m):
        return True
    return any(_link_settling(m, e) for e in m.fault_log if e["event"].kind == LINK_LOSS)


def _link_settling(m, e) -> bool:
    """Link-loss event ``e`` has begun and its link is still cut, or came back within
    :data:`LINK_SETTLE_S`. A cut without end (``end: .inf``) does not hold the mission."""
    if e["begun_s"] is None or math.isinf(e["event"].end):
        return False
    if e["ended_s"] is None:
        return True
    return m.t - e["ended_s"] < LINK_SETTLE_S


def repair_active(m) -> bool:
    """A repairer is on its way (or the links it restores do not hold yet)."""
    return m.faults_on and m._repair is not None and m._repair.get("arrived_s") is None
