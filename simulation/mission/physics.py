"""Physics: the robots move by their kinematics, the discs move (turning back from robots), and
contacts and clearances are counted from the TRUE geometry.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.grid import OccupancyGrid
from chainscout.core.kinematics import step as kin_step
from chainscout.core.types import Pose2D, State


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
        c = m.cmds[i]
        p = kin_step(s.pose.as_array(), c.as_array(), m.dt, model)
        m.travelled[i] += math.hypot(p[0] - s.pose.x, p[1] - s.pose.y)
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


def count_contacts(m) -> None:
    from chainscout.simulation.world import STATIC_ID

    now = set()
    for i in range(m.n):
        for obj in m.world.collisions(i):
            key = (min(i, obj), max(i, obj)) if 0 <= obj < m.n else (i, obj)
            now.add(key)
    for key in now - m._contacts:
        a, b = key
        if b == STATIC_ID or a == STATIC_ID:
            m.collisions["static"] += 1
        elif b < m.n and a < m.n and a >= 0:
            m.collisions["robot"] += 1
        else:
            m.collisions["dynamic"] += 1
    m._contacts = now
    P = m.true_poses()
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
