"""Chain supervision and the end of the mission: the chain supervisor turns robots into monitors,
a deadlocked convoy deploys instead of timing out, and the status is set once all stand (or at
``sim.max_time``).

With ``chain.placement: coverage`` the rearmost moving robot's candidate points (its last
``chain.candidates_behind`` metres and the convoy's route ahead: the leader's trail and planned
path) are scored every ``chain.score_every`` by marginal expected coverage on the known map
(:mod:`chainscout.formation.deployment`); the robot stops at the best one that keeps its link.
With ``chain.explore_in_reach`` the leader, once the last robot moving, is held (not stopped)
where its link to the last monitor is about to break; from then on it explores only the frontiers
that link reaches (:func:`enter_reach`; a step that would break the link holds it again and it
plans anew), and at the end goes back to the place of its way since it was the last robot moving
with the best expected coverage (:func:`reach_ended`).

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.kinematics import rollout
from chainscout.core.types import Command, State
from chainscout.formation.chain import link_holds, within_reach
from chainscout.formation.deployment import Candidate, CoverageScorer, choose_stop, route_candidates
from chainscout.simulation.mission import faults
from chainscout.simulation.mission.constants import STATUS_CHAIN_LIMIT, STATUS_TIMEOUT


def reset(m) -> None:
    """No stall yet: progress is measured from the line-up; no candidate scored yet."""
    m._stopped_at = None
    m._stall_ref = m.true_poses()[:, :2].copy()
    m._stall_t = 0.0
    m.stalls = 0
    c = m.scenario.chain
    m._in_reach = False
    m._reach_goal = None
    m._reach_from = None
    m.leader_holds = 0
    m._dep = {"robot": None}
    m._scorer = (
        CoverageScorer(m.scenario.lidar.max_range)
        if c.placement == "coverage" or c.explore_in_reach
        else None
    )
    m._scored_monitors = set()
    m.deploy_scoring_time = 0.0
    m._relay = None
    m._relay_queue = None
    m.relay_moves = []


def predictions(m) -> list[np.ndarray]:
    H = m.scenario.chain.horizon_steps
    out = []
    for i in range(m.n):
        c = m.cmds[i]
        u = [c.v, c.omega] if m.limits.model == "unicycle" else [c.v, c.vy, c.omega]
        traj = rollout(m.world.pose(i).as_array(), np.tile(u, (1, H, 1)), m.dt, m.limits.model)[
            0, :, :2
        ]
        # every third predicted step and the last: the motion is smooth at this scale and
        # each kept step costs one line-of-sight query
        out.append(np.vstack([traj[2::3], traj[-1:]]))
    return out


def supervise(m) -> None:
    P = m.true_poses()
    leader_done = m.leader_done_status is not None
    # while a repairer drives back to a lost monitor's place, nobody else deploys
    repairing = faults.repair_active(m)
    events = []
    c = m.scenario.chain
    if not repairing:
        if m._reach_from is None and m.chain.lowest_moving == m.n - 1:
            # the leader is the last robot moving: its places from here on are candidates
            m._reach_from = max(len(m.trails[m.n - 1]) - 1, 0)
        stop_here = coverage_advice(m, P)
        events = m.chain.update(
            m.t,
            P,
            predictions(m),
            m.travelled,
            m._los,
            leader_done,
            stop_here=stop_here,
            hold_last=c.explore_in_reach and m.leader_done_status is None,
        )
        if m.chain.held:
            hold_leader(m)
            enter_reach(m)
    for ev in events:
        m.cmds[ev.robot] = Command.stop()
        # the robot stands now: its body velocity is zero from this instant
        s = m.world.robots[ev.robot]
        m.world.set_state(ev.robot, State(s.pose, 0.0, 0.0, 0.0))
        if m.scans[ev.robot] is not None:
            m.monitor_scans[ev.robot].append(m.scans[ev.robot])
    if not repairing:
        check_stall(m, P)
        relays(m, P)
    faults.supervise(m)
    if leader_done and not m.chain.all_stopped:
        if m.t - m.leader_done_time >= m.scenario.sim.settle_time:
            for ev in m.chain.stop_all(m.t, P):
                m.world.set_state(ev.robot, State(m.world.pose(ev.robot)))
                if m.scans[ev.robot] is not None:
                    m.monitor_scans[ev.robot].append(m.scans[ev.robot])


def coverage_advice(m, P: np.ndarray) -> bool:
    """Whether the rearmost moving robot stands at its best coverage point now (see
    :func:`chainscout.formation.deployment.choose_stop`); scores its candidates every
    ``chain.score_every``."""
    import time as _time

    c = m.scenario.chain
    if c.placement != "coverage" or not c.deploy:
        return False
    k = m.chain.lowest_moving
    if k is None:
        return False
    behind = m.chain.predecessor(k)
    if behind is None or not m.chain.is_monitor(behind):
        return False
    if k == m.n - 1 and c.explore_in_reach:
        return False  # the leader uses its reach instead (enter_reach)
    st = m._dep
    if st["robot"] != k:
        st.clear()
        st.update(robot=k, best=None, cur_gain=0.0, next_t=m.t)
    if m.t + 1e-9 >= st["next_t"]:
        st["next_t"] = m.t + c.score_every
        t0 = _time.perf_counter()
        score_candidates(m, k, behind, P)
        m.deploy_scoring_time += _time.perf_counter() - t0
    best = st["best"]
    if best is None:
        return False
    res2 = m.known.resolution**2
    return choose_stop(
        [best],
        st["cur_gain"],
        min_gain=c.min_gain / res2,
        accept_fraction=c.accept_fraction,
        reach=c.arrive_radius,
        dist_to_best=math.hypot(P[k, 0] - best.xy[0], P[k, 1] - best.xy[1]),
    )


def score_candidates(m, k: int, behind: int, P: np.ndarray) -> None:
    """Score robot ``k``'s candidates (its recent positions and the route ahead that keep the
    link to ``behind``) and keep the best seen so far in ``m._dep``."""
    c = m.scenario.chain
    sc = m._scorer
    # the map changes every few ticks: cached views are renewed every two scorings, not each time
    version = int(m.t / (2.0 * c.score_every) + 1e-9)
    for i in m.chain.monitors:
        key = (i, round(float(P[i, 0]), 2), round(float(P[i, 1]), 2))
        if key not in m._scored_monitors:
            m._scored_monitors.add(key)
            sc.add_monitor(m.known, P[i, :2], version)
    parts = [convoy_route(m, P)]
    if m.leader_path is not None and len(m.leader_path):
        parts.append(np.asarray(m.leader_path, dtype=float).reshape(-1, 2))
    xy, arc = route_candidates(np.vstack(parts), P[k, :2], c.candidate_spacing, c.candidates_behind)
    st = m._dep
    old = st["best"]
    if old is not None:
        j = int(np.argmin(np.hypot(*(xy - np.asarray(old.xy)).T))) if len(xy) else 0
        xy = np.vstack([xy, np.asarray(old.xy)[None]])
        arc = np.append(arc, arc[j] if len(arc) > 1 else -1.0)
    # the robot's own place too: its gain is what stopping now would add
    xy = np.vstack([P[k, :2][None], xy])
    arc = np.concatenate([[0.0], arc])
    d = np.hypot(*(xy - P[behind, :2]).T)
    ok = (d < c.d_robot - c.distance_margin) & (d >= c.min_spacing)
    ok &= m.known.is_free(m.known.world_to_cell(xy)) & m.known.in_bounds(m.known.world_to_cell(xy))
    for j in np.flatnonzero(ok):
        ok[j] = link_holds(P[behind], xy[j][None], c, m._los)
    # ahead, the robot must get there with its link holding all the way: only the run of
    # candidates from its place up to the first one that breaks the link counts
    ahead = np.flatnonzero(arc[1:] >= 0) + 1
    order = ahead[np.argsort(arc[ahead], kind="stable")]
    broken = np.flatnonzero(~ok[order])
    if broken.size:
        # and the supervisor checks the predicted steps beyond where it stands: a point closer
        # to the break than that look-ahead would stop the robot before it gets there
        look = m.scenario.team.v_max * c.horizon_steps * m.dt
        end = arc[order[broken[0]]] - look
        ok[order[broken[0] :]] = False
        ok[order[arc[order] > end]] = False
    gains = np.zeros(len(xy))
    if ok.any():
        gains[ok] = sc.gains(m.known, xy[ok], version)
    gains = np.where(arc > 0, (1.0 + c.ahead_bonus) * gains, gains)
    st["cur_gain"] = float(gains[0]) if ok[0] else 0.0
    if not ok.any():
        st["best"] = None
        return
    j = int(np.argmax(np.where(ok, gains, -np.inf)))
    st["best"] = Candidate((float(xy[j, 0]), float(xy[j, 1])), float(gains[j]), float(arc[j]))


def convoy_route(m, P: np.ndarray) -> np.ndarray:
    """The way the convoy came: the line-up (tail to leader) and then the leader's trail up to
    where it stands, ``(N, 2)``, m."""
    lead = m.n - 1
    lineup = np.array([m.trails[i][0] for i in range(lead)], dtype=float).reshape(-1, 2)
    trail = np.asarray(m.trails[lead], dtype=float).reshape(-1, 2)
    return np.vstack([lineup, trail, P[lead, :2][None]])


def enter_reach(m) -> None:
    """The leader, the last robot moving, was held at the end of its link: from now on it explores
    only what its link to the last monitor reaches (``chain.explore_in_reach``)."""
    c = m.scenario.chain
    lead = m.n - 1
    if (
        m._in_reach
        or not (c.explore_in_reach and c.deploy)
        or m.leader_done_status is not None
        or m.chain.lowest_moving != lead
    ):
        return
    mon = m.chain.predecessor(lead)
    if mon is None or not m.chain.is_monitor(mon):
        return
    m._in_reach = True
    anchor = m.world.pose(mon).xy.copy()

    def goals_ok(cells) -> np.ndarray:
        return within_reach(anchor, m.known.cell_to_world(np.asarray(cells)), c, m._los)

    def path_ok(path) -> bool:
        pts = np.asarray(path.points, dtype=float)
        # every other point and the end: consecutive cells of a path are a cell apart
        return bool(within_reach(anchor, np.vstack([pts[::2], pts[-1:]]), c, m._los).all())

    m.planner.restrict(goals_ok, path_ok)
    m.leader_path = None
    m._replan_check = True


def reach_ended(m, status: str) -> str | None:
    """The leader's exploration in reach ended with ``status``. When a place it passed since
    (within reach of the last monitor) adds clearly more expected coverage than where it stands,
    it plans back there (``None``: keep going); otherwise, or once back, the mission's leader
    status is ``explored-in-reach``."""
    from chainscout.simulation.mission.constants import STATUS_EXPLORED_IN_REACH

    c = m.scenario.chain
    lead = m.n - 1
    if m._reach_goal is not None or m._scorer is None:
        return STATUS_EXPLORED_IN_REACH
    P = m.true_poses()
    mon = m.chain.predecessor(lead)
    trail = np.vstack([np.asarray(m.trails[lead][m._reach_from :], dtype=float).reshape(-1, 2)])
    xy = np.vstack([P[lead, :2][None], trail])
    ok = within_reach(P[mon, :2], xy, c, m._los)
    ok &= m.known.is_free(m.known.world_to_cell(xy))
    ok[0] = True
    version = ("reach", m.t)
    for i in m.chain.monitors:
        key = (i, round(float(P[i, 0]), 2), round(float(P[i, 1]), 2))
        if key not in m._scored_monitors:
            m._scored_monitors.add(key)
            m._scorer.add_monitor(m.known, P[i, :2], version)
    gains = np.full(len(xy), -np.inf)
    gains[ok] = m._scorer.gains(m.known, xy[ok], version)
    j = int(np.argmax(gains))
    if (
        j == 0
        or gains[j] * c.accept_fraction <= gains[0]
        or gains[j] * m.known.resolution**2 < (c.min_gain)
    ):
        return STATUS_EXPLORED_IN_REACH
    m._reach_goal = xy[j].copy()
    m.planner.restrict(None, None)
    m.planner.reset()
    m.leader_path = None
    m._replan_check = True
    return None


def hold_leader(m) -> None:
    """The leader's next steps would break its link: it stands (as a robot turning into a monitor
    does) and its planner gives up this local goal and chooses again."""
    lead = m.n - 1
    m.leader_holds += 1
    m.cmds[lead] = Command.stop()
    s = m.world.robots[lead]
    m.world.set_state(lead, State(s.pose, 0.0, 0.0, 0.0))
    if hasattr(m.planner, "abandon_local_goal"):
        m.planner.abandon_local_goal()
    m.leader_path = None
    m._replan_check = True


def relays(m, P: np.ndarray) -> None:
    """Relay repositioning once every robot stands: the monitors, one at a time in chain order
    from the tail (which has only its successor to keep), may move forward along the convoy's route (at most ``chain.relay_distance``) to
    a place where they add at least ``chain.min_gain`` more expected coverage than where they
    stand, keeping both links in reach (:func:`~chainscout.formation.chain.within_reach`) all the
    way; a predicted step that would break the link from behind (the full rule) or leave the
    reach of the monitor ahead, or that monitor leaving the relay's view, ends the move there."""
    c = m.scenario.chain
    if c.relay_distance <= 0 or not c.deploy or not m.chain.all_stopped:
        return
    if m._relay_queue is None:
        lost = m.lost if m.faults_on else set()
        m._relay_queue = [i for i in m.chain.order if i not in lost]
    if m._relay is not None:
        step_relay(m, P)
        return
    while m._relay_queue and m._relay is None:
        m._relay = plan_relay(m, m._relay_queue.pop(0), P)


def relays_pending(m) -> bool:
    """True while a relay moves or monitors wait for their turn to consider one."""
    c = m.scenario.chain
    if c.relay_distance <= 0 or not c.deploy:
        return False
    return m._relay is not None or m._relay_queue is None or bool(m._relay_queue)


def plan_relay(m, i: int, P: np.ndarray) -> dict | None:
    """Where monitor ``i`` moves to (``None``: it stays)."""
    c = m.scenario.chain
    a, b = m.chain.predecessor(i), m.chain.successor(i)
    xy, arc = route_candidates(convoy_route(m, P), P[i, :2], c.candidate_spacing, 0.0)
    keep = (arc > 0) & (arc <= c.relay_distance)
    xy, arc = xy[keep], arc[keep]
    if not len(xy):
        return None
    ok = np.ones(len(xy), dtype=bool) if a is None else within_reach(P[a, :2], xy, c, m._los)
    if b is not None:
        ok &= within_reach(P[b, :2], xy, c, m._los)
    ok &= m.known.is_free(m.known.world_to_cell(xy))
    # the way there keeps both links: the candidates up to the first that does not
    bad = np.flatnonzero(~ok)
    n_ok = int(bad[0]) if bad.size else len(xy)
    if n_ok == 0:
        return None
    xy = xy[:n_ok]
    # what the others see, without monitor i's own view
    sc = CoverageScorer(m.scenario.lidar.max_range)
    version = ("relay", m.t)
    for j in m.chain.monitors:
        if j != i:
            sc.add_monitor(m.known, P[j, :2], version)
    gains = sc.gains(m.known, np.vstack([P[i, :2][None], xy]), version)
    k = int(np.argmax(gains[1:])) + 1
    if (gains[k] - gains[0]) * m.known.resolution**2 < c.min_gain:
        return None
    return {
        "robot": i,
        "path": np.vstack([P[i, :2][None], xy[:k]]),
        "from": P[i, :2].copy(),
        "t0": m.t,
        "gain_m2": float((gains[k] - gains[0]) * m.known.resolution**2),
    }


def step_relay(m, P: np.ndarray) -> None:
    """Check the moving relay's links over its predicted steps; end the move on arrival, when a
    step would break one (see :func:`relays`), or after 5 s."""
    c = m.scenario.chain
    r = m._relay
    i = r["robot"]
    a, b = m.chain.predecessor(i), m.chain.successor(i)
    target = r["path"][-1]
    done = math.hypot(*(P[i, :2] - target)) <= c.arrive_radius or m.t - r["t0"] > 5.0
    if not done:
        pts = np.vstack([P[i, :2][None], predictions(m)[i]])
        # the link from behind by the full rule (Eqs. 23-25 and line of sight, with margins);
        # the link ahead in reach over the predicted steps and in the relay's view now
        done = (a is not None and not link_holds(P[a], pts, c, m._los)) or (
            b is not None
            and not (
                within_reach(P[b, :2], pts, c, m._los).all()
                and link_holds(P[i], P[b, :2][None], c, m._los)
            )
        )
    if not done:
        return
    m.cmds[i] = Command.stop()
    s = m.world.robots[i]
    m.world.set_state(i, State(s.pose, 0.0, 0.0, 0.0))
    m.relay_moves.append(
        {
            "robot": i,
            "time_s": round(float(m.t), 3),
            "moved_m": float(math.hypot(*(P[i, :2] - r["from"]))),
            "expected_gain_m2": r["gain_m2"],
        }
    )
    m._relay = None


def relay_command(m, i: int) -> Command | None:
    """The command of monitor ``i`` while it moves as a relay (``None`` otherwise): pure pursuit
    along the route to its new place."""
    from chainscout.simulation.mission.controllers import pursue

    r = m._relay
    if r is None or r["robot"] != i:
        return None
    sc = m.scenario
    return pursue(m.world.pose(i).as_array(), r["path"], m.limits, sc.follow.trail_lookahead)


def check_stall(m, P: np.ndarray) -> None:
    """Deadlock detection. Followers wait for each other and brake rather than touch; in a
    tight spot the convoy can hold itself still for good (the leader waiting for a follower
    that cannot pass a corner). When no moving robot has got ``sim.stall_distance`` from where
    it stood ``sim.stall_time`` ago, the rearmost mover stops and becomes a monitor (its link
    holds: the supervisor checks it every tick), which frees the robots ahead of it from
    waiting for it; repeated, the mission ends in ``chain-limit`` instead of a timeout."""
    sim = m.scenario.sim
    moving = [i for i in range(m.n) if not m.chain.is_monitor(i)]
    if not moving or not m.scenario.chain.deploy:
        # robots that do not deploy never stop as blocked monitors: they keep trying
        return
    d = np.hypot(*(P[moving, :2] - m._stall_ref[moving]).T)
    if np.any(d >= sim.stall_distance):
        m._stall_ref = P[:, :2].copy()
        m._stall_t = m.t
        return
    if m.t - m._stall_t < sim.stall_time:
        return
    ev = m.chain.stop_blocked(m.t, P)
    m.stalls += 1
    m._stall_ref = P[:, :2].copy()
    m._stall_t = m.t
    if ev is not None:
        m.cmds[ev.robot] = Command.stop()
        m.world.set_state(ev.robot, State(m.world.pose(ev.robot)))
        if m.scans[ev.robot] is not None:
            m.monitor_scans[ev.robot].append(m.scans[ev.robot])


def check_done(m) -> None:
    busy = faults.pending(m) or relays_pending(m)
    if m.chain.all_stopped and busy and m.t < m.scenario.sim.max_time - 1e-9:
        return  # a lost robot to notice, a repair or a relay move under way first
    if m.chain.all_stopped and turning_monitors(m):
        # everyone stands; monitors still turning towards their successors get up to
        # sim.settle_time more to do so (they only rotate on the spot)
        if m._stopped_at is None:
            m._stopped_at = m.t
        if m.t - m._stopped_at < m.scenario.sim.settle_time:
            return
    if m.chain.all_stopped:
        if m.leader_done_status is not None:
            m.status = m.leader_done_status
        else:
            m.status = STATUS_CHAIN_LIMIT
    elif m.t >= m.scenario.sim.max_time - 1e-9:
        m.status = STATUS_TIMEOUT


def turning_monitors(m) -> bool:
    """True while some monitor does not yet have its successor inside its field of view."""
    P = m.true_poses()
    tv = m.scenario.chain.theta_view
    order = m.chain.order
    for i, j in zip(order[:-1], order[1:], strict=True):
        d = P[j, :2] - P[i, :2]
        if abs(wrap_angle(math.atan2(d[1], d[0]) - P[i, 2])) >= tv:
            return True
    return False
