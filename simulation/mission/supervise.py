"""Chain supervision and the end of the mission: the chain supervisor turns robots into monitors,
a deadlocked convoy deploys instead of timing out, and the status is set once all stand (or at
``sim.max_time``).

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.kinematics import rollout
from chainscout.core.types import Command, State
from chainscout.simulation.mission import faults
from chainscout.simulation.mission.constants import STATUS_CHAIN_LIMIT, STATUS_TIMEOUT


def reset(m) -> None:
    """No stall yet: progress is measured from the line-up."""
    m._stopped_at = None
    m._stall_ref = m.true_poses()[:, :2].copy()
    m._stall_t = 0.0
    m.stalls = 0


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
    events = (
        []
        if repairing
        else m.chain.update(m.t, P, predictions(m), m.travelled, m._los, leader_done)
    )
    for ev in events:
        m.cmds[ev.robot] = Command.stop()
        # the robot stands now: its body velocity is zero from this instant
        s = m.world.robots[ev.robot]
        m.world.set_state(ev.robot, State(s.pose, 0.0, 0.0, 0.0))
        if m.scans[ev.robot] is not None:
            m.monitor_scans[ev.robot].append(m.scans[ev.robot])
    if not repairing:
        check_stall(m, P)
    faults.supervise(m)
    if leader_done and not m.chain.all_stopped:
        if m.t - m.leader_done_time >= m.scenario.sim.settle_time:
            for ev in m.chain.stop_all(m.t, P):
                m.world.set_state(ev.robot, State(m.world.pose(ev.robot)))
                if m.scans[ev.robot] is not None:
                    m.monitor_scans[ev.robot].append(m.scans[ev.robot])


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
    if m.chain.all_stopped and faults.pending(m) and m.t < m.scenario.sim.max_time - 1e-9:
        return  # a lost robot to notice or a repair under way first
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
