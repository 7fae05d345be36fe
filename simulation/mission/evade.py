"""Evasion in the team policy: the leader leaves the way of a disc that comes head-on in a passage
too narrow to pass it (``evasion:`` section).

A disc the controllers know of (``control.obstacles: truth`` or ``tracked``; LiDAR points carry
no velocity) is a threat when it closes on the robot and its swept band (its radius plus the
robot's plus ``evasion.margin`` around its predicted ray) covers the robot or its route ahead
within ``evasion.trigger_time``. In a passage whose clearance at the robot is less than that
band, no local motion passes the disc: the leader then drives to the nearest pocket off the
disc's way that it reaches in time (:func:`chainscout.planning.evasion.find_pocket`), waits there
while the threat lasts, and resumes its route (at most ``evasion.max_time``).

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chainscout.planning.evasion import EvasionParams, find_pocket, pocket_route


@dataclass(frozen=True, eq=False)
class Evasion:
    """One evasion under way: when it started (s), the pocket (m) and the reference there."""

    start: float
    pocket: np.ndarray
    reference: object


def reset(m) -> None:
    """Nobody evading."""
    m.evading = [None] * m.n
    m.evasions = []
    m._known_room = (None, None)


def _room(m) -> np.ndarray:
    """Clearance (m, cell centre to the nearest occupied or unknown cell) of the known map."""
    if m._known_room[0] is not m.known:
        m._known_room = (m.known, m.known.distance_to_obstacles(unknown_is_obstacle=True))
    return m._known_room[1]


def threat(
    points,
    centres,
    velocities,
    radii,
    robot_radius: float,
    margin: float,
    horizon: float,
    head_on: bool = True,
):
    """Index of the most urgent disc threatening ``points`` (the robot's position first, then its
    route ahead), or None.

    A disc threatens when it closes on the robot (its velocity has a component of more than
    0.05 m/s towards ``points[0]``) and, within ``horizon`` s, its band (disc radius + robot
    radius + margin) around its predicted ray covers the robot, or covers a route point where it
    comes head-on, against the route's direction (more than 60 degrees from square across it).
    A disc that crosses the route ahead is left to the local controller: waiting for it to
    pass costs less than retreating. With ``head_on=False`` any route point in the band counts
    (the test for whether a threat that started an evasion has gone by).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    tangent = np.zeros_like(pts)
    if len(pts) >= 2:
        d = np.gradient(pts, axis=0)
        tangent = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    best, best_t = None, np.inf
    for k in range(len(centres)):
        c, v = np.asarray(centres[k]), np.asarray(velocities[k])
        speed = float(np.hypot(*v))
        rel = pts[0] - c
        dist = float(np.hypot(*rel))
        if speed < 1e-6 or dist < 1e-9 or float(v @ rel) / dist <= 0.05:
            continue
        u = v / speed
        band = float(radii[k]) + robot_radius + margin
        along = (pts - c) @ u
        lateral = np.abs((pts - c) @ np.array([-u[1], u[0]]))
        hit = (along > -band) & (lateral < band)
        if head_on:
            hit[1:] &= tangent[1:] @ u < -0.5
        if not hit.any():
            continue
        t = float(np.min(np.maximum(along[hit] - band, 0.0))) / speed
        if t <= horizon and t < best_t:
            best, best_t = k, t
    return best


def reference(m, i: int, state, ref, obs):
    """``ref``, or while robot ``i`` evades a disc, the reference to its pocket."""
    from chainscout.planning.local import Reference

    sc = m.scenario
    cfg = sc.evasion
    if not cfg.enabled:
        return ref
    teammates = m.n - 1  # obstacles list the teammates first, then the known discs
    centres = obs.centers[teammates:]
    if len(centres) == 0:
        m.evading[i] = None
        return ref
    vel, radii = obs.velocities[teammates:], obs.radii[teammates:]
    r = sc.team.radius + sc.team.safety_margin
    xy = state.pose.xy
    route = ref.polyline()
    pts = np.vstack([xy, route])
    ev = m.evading[i]
    if ev is not None:
        # an evasion lasts until no disc threatens the way back at all (hysteresis: resuming
        # as soon as the disc turns a little would send the robot back into its way)
        k = threat(pts, centres, vel, radii, r, cfg.margin, cfg.trigger_time, head_on=False)
        if k is None or m.t - ev.start > cfg.max_time:
            m.evading[i] = None  # the disc has gone by (or it takes too long): resume
            return ref
        return ev.reference
    k = threat(pts, centres, vel, radii, r, cfg.margin, cfg.trigger_time)
    if k is None:
        return ref
    room = _room(m)
    rc = m.known.world_to_cell(xy)
    clear = float(room[rc[0], rc[1]]) if m.known.in_bounds(rc) else 0.0
    band = float(radii[k]) + r + cfg.margin
    # the passage is about twice the clearance wide; robot and disc pass side by side in 2 bands
    if clear - 0.5 * m.known.resolution >= band:
        return ref  # room to let it pass beside the robot: the local controller's job
    params = EvasionParams(
        robot_radius=r,
        margin=cfg.margin,
        speed=0.5 * sc.team.v_max,
        time_margin=cfg.time_margin,
        max_distance=cfg.max_distance,
    )
    pocket = find_pocket(m.known, xy, centres[k], vel[k], float(radii[k]), params, room)
    if pocket is None:
        return ref
    path = pocket_route(m.known, xy, pocket, params, room).points
    evasion = Evasion(m.t, pocket, Reference(goal=pocket, path=path if len(path) >= 2 else None))
    m.evading[i] = evasion
    m.evasions.append({"time_s": m.t, "robot": i, "pocket": [float(v) for v in pocket]})
    return evasion.reference
