"""Physics: the robots move by their kinematics, the discs move (turning back from robots), and
contacts and clearances are counted from the TRUE geometry.

Contact accounting. A contact event is the onset of an overlap (a contact that lasts several
steps is one event). Events with something that moves (a disc or a teammate) are classified when
they begin (:func:`classify_contact`): ``active`` when the robot itself was closing on the
obstacle (its own velocity component towards it above ``sim.contact_speed`` at some step of the
``sim.contact_window`` before the contact), ``passive`` when it stood or moved away and the
obstacle ran into it (a standing monitor hit by a disc is passive). A contact between two robots
is active when either was closing on the other. Wall contacts are not split: walls do not move,
so every wall contact is active. The minimum time to collision (:func:`time_to_collision`)
between each moving robot and each disc under constant velocities is logged every step.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from chainscout.core.grid import OccupancyGrid
from chainscout.core.kinematics import step as kin_step
from chainscout.core.types import Pose2D, State
from chainscout.simulation.mission import faults


def reset(m) -> None:
    """Nothing travelled or touched yet; the true clearance map for the clearance log."""
    poses = m.true_poses()
    m.travelled = np.zeros(m.n)
    m.trails = [[poses[i, :2].copy()] for i in range(m.n)]
    m._contacts = set()
    m.collisions = {"static": 0, "dynamic": 0, "robot": 0}
    m.clearance_min = np.full(m.n, np.inf)
    m.clear_log = []
    m.disc_yields = 0
    m.contacts_active = 0
    m.contacts_passive = 0
    m.contact_events = []
    m.min_ttc = math.inf
    # what the contact classification looks back on: per step the robots' positions, the
    # velocities they moved with over that step, and the discs' positions
    keep = max(1, math.ceil(m.scenario.sim.contact_window / m.dt - 1e-9))
    m._motion = deque(maxlen=keep)
    m._step_vel = np.zeros((m.n, 2))
    g = m.true_grid
    m._clearance_map = OccupancyGrid.from_occupied(
        m.world.occupied, g.resolution, g.origin
    ).distance_to_obstacles()


def move(m) -> None:
    """Each robot takes its command for one ``sim.dt`` (its true trail grows every
    ``follow.trail_spacing``), then the discs move."""
    model = m.limits.model
    spacing = m.scenario.follow.trail_spacing
    for i in range(m.n):
        s = m.world.robots[i]
        c = faults.applied_command(m, i)
        p = kin_step(s.pose.as_array(), c.as_array(), m.dt, model)
        m.travelled[i] += math.hypot(p[0] - s.pose.x, p[1] - s.pose.y)
        # the world velocity of this step (forwards, backwards or sideways alike)
        m._step_vel[i] = (p[:2] - s.pose.xy) / m.dt
        m.world.set_state(i, State(Pose2D(*p), c.v, c.omega, c.vy))
        if math.hypot(*(p[:2] - m.trails[i][-1])) >= spacing:
            m.trails[i].append(p[:2].copy())
    step_discs(m)


def step_discs(m) -> None:
    """Move the discs. With ``dynamic.behaviour: yield``, a disc whose step would bring it into
    contact with a robot does not take it and turns back (it bounces off robots as off walls):
    the discs play pedestrians who do not walk into people, so a standing monitor is never run
    over. ``indifferent`` discs keep their course whatever is in the way."""
    before = [(st.xy.copy(), st.velocity.copy(), st.waypoint) for st in m.world.disc_states]
    m.world.step(m.dt)
    if m.scenario.dynamic.behaviour == "indifferent":
        return
    P = m.true_poses()[:, :2]
    r = m.scenario.team.radius
    gap = m.scenario.dynamic.yield_gap
    for k, st in enumerate(m.world.disc_states):
        rad = m.world.discs[k].radius
        xy0, v0, wp0 = before[k]
        d_new = np.hypot(*(P - st.xy).T)
        d_old = np.hypot(*(P - xy0).T)
        if np.any((d_new < rad + r + gap) & (d_new < d_old)):
            st.xy, st.waypoint = xy0, wp0
            st.velocity = -v0 if m.world.discs[k].mode == "bounce" else v0
            m.disc_yields += 1


ACTIVE = "active"
PASSIVE = "passive"


def closing_speeds(robot_xy, robot_vel, obstacle_xy) -> np.ndarray:
    """The robot's own velocity component towards the obstacle, m/s, at each time.

    Parameters
    ----------
    robot_xy, robot_vel, obstacle_xy : array_like
        ``(K, 2)`` (or ``(2,)``) robot positions (m), robot world velocities (m/s) and obstacle
        centres (m) at the same times.

    Returns
    -------
    numpy.ndarray
        ``(K,)``; positive while the robot moves towards the obstacle.
    """
    d = np.asarray(obstacle_xy, dtype=float) - np.asarray(robot_xy, dtype=float)
    n = np.maximum(np.hypot(d[..., 0], d[..., 1]), 1e-12)
    v = np.asarray(robot_vel, dtype=float)
    return np.atleast_1d((v[..., 0] * d[..., 0] + v[..., 1] * d[..., 1]) / n)


def classify_contact(robot_xy, robot_vel, obstacle_xy, speed: float = 0.02) -> str:
    """``"active"`` when the robot closed on the obstacle faster than ``speed`` (m/s) at any of
    the times given (the steps before the contact began), else ``"passive"`` (it stood or moved
    away: the obstacle ran into it). Arguments as :func:`closing_speeds`."""
    return (
        ACTIVE
        if bool(np.any(closing_speeds(robot_xy, robot_vel, obstacle_xy) > speed))
        else PASSIVE
    )


def time_to_collision(rel_xy, rel_vel, radius) -> np.ndarray:
    """Time until two discs touch if both keep their velocities, s.

    Parameters
    ----------
    rel_xy : array_like
        ``(..., 2)`` obstacle centre minus robot centre, m.
    rel_vel : array_like
        ``(..., 2)`` obstacle velocity minus robot velocity, m/s.
    radius : float or array_like
        Sum of the two radii, m.

    Returns
    -------
    numpy.ndarray
        ``(...)``: 0 while they overlap, ``inf`` when they are not closing or pass each other.
    """
    p = np.asarray(rel_xy, dtype=float)
    w = np.asarray(rel_vel, dtype=float)
    r = np.asarray(radius, dtype=float)
    a = np.sum(w * w, axis=-1)
    b = np.sum(p * w, axis=-1)
    c = np.sum(p * p, axis=-1) - r * r
    disc = b * b - a * c
    hit = (b < 0) & (disc >= 0) & (a > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0.0))) / np.where(a > 0, a, 1.0), np.inf)
    return np.where(c <= 0, 0.0, np.maximum(t, 0.0))


def count_contacts(m) -> None:
    """New contact events by kind and class, the minimum time to collision and the clearances
    of this step (see the module docstring)."""
    from chainscout.simulation.world import STATIC_ID

    P = m.true_poses()
    discs = np.array([st.xy for st in m.world.disc_states]).reshape(-1, 2)
    m._motion.append((P[:, :2].copy(), m._step_vel.copy(), discs.copy()))
    now = set()
    for i, objs in enumerate(m.world.all_collisions()):
        for obj in objs:
            key = (min(i, obj), max(i, obj)) if 0 <= obj < m.n else (i, obj)
            now.add(key)
    for key in sorted(now - m._contacts):
        a, b = key
        if b == STATIC_ID or a == STATIC_ID:
            m.collisions["static"] += 1
            continue
        if b < m.n and a < m.n and a >= 0:
            m.collisions["robot"] += 1
            kind = "robot"
            pair = (_classify(m, a, _ROBOTS, b), _classify(m, b, _ROBOTS, a))
            cls = ACTIVE if ACTIVE in pair else PASSIVE
        else:
            m.collisions["dynamic"] += 1
            kind = "dynamic"
            cls = _classify(m, a, _DISCS, b - m.n)
        if cls == ACTIVE:
            m.contacts_active += 1
        else:
            m.contacts_passive += 1
        m.contact_events.append(
            {"time_s": m.t, "robot": int(a), "other": int(b), "kind": kind, "class": cls}
        )
    m._contacts = now
    if len(discs):
        speed = np.hypot(*m._step_vel.T)
        moving = np.flatnonzero(speed > m.scenario.sim.contact_speed)
        if len(moving):
            dvel = np.array([st.velocity for st in m.world.disc_states])
            drad = np.array([d.radius for d in m.world.discs])
            ttc = time_to_collision(
                discs[None] - P[moving, None, :2],
                dvel[None] - m._step_vel[moving, None],
                drad[None] + m.scenario.team.radius,
            )
            m.min_ttc = min(m.min_ttc, float(ttc.min()))
    rc = m.true_grid.world_to_cell(P[:, :2])
    ok = m.true_grid.in_bounds(rc)
    rr = np.clip(rc[:, 0], 0, m.true_grid.rows - 1)
    cc = np.clip(rc[:, 1], 0, m.true_grid.cols - 1)
    clear = np.where(ok, m._clearance_map[rr, cc], 0.0) - m.scenario.team.radius
    if m.world.disc_states:
        dxy = np.array([st.xy for st in m.world.disc_states])
        drad = np.array([d.radius for d in m.world.discs])
        dd = np.hypot(P[:, None, 0] - dxy[None, :, 0], P[:, None, 1] - dxy[None, :, 1]) - drad
        clear = np.minimum(clear, dd.min(axis=1) - m.scenario.team.radius)
    m.clearance_min = np.minimum(m.clearance_min, clear)
    m.clear_log.append(clear)


_ROBOTS, _DISCS = 0, 2  # where a step record keeps the robots' and the discs' centres


def _classify(m, i: int, table: int, k: int) -> str:
    """Class of a contact of robot ``i`` with robot or disc ``k`` (``table`` :data:`_ROBOTS` or
    :data:`_DISCS`) that begins now, from the recorded steps."""
    hist = list(m._motion)
    return classify_contact(
        np.array([h[0][i] for h in hist]),
        np.array([h[1][i] for h in hist]),
        np.array([h[table][k] for h in hist]),
        m.scenario.sim.contact_speed,
    )
