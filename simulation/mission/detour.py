"""Detours in the team policy: the leader routes around a moving disc that blocks its way
(``detour:`` section), as the paper's head vehicle changes channel (section 3.1.2).

A disc that drifts slowly down a narrow passage, or bounces across it, cannot be passed and does
not leave: waiting behind it (or evading it, :mod:`.evade`) gains nothing. When the leader's
remaining route to a known goal has not shortened by ``detour.min_progress`` for
``detour.block_time`` and a disc it knows of (its tracker's confirmed tracks, or the truth with
``control.obstacles: truth``) lies on the next ``detour.look_ahead`` m of the route, the cells
around that disc become a keep-out zone for the planner
(:meth:`~chainscout.planning.exploration.GridExplorer.set_keep_out`) if a route around it exists
and is at most ``detour.max_extra`` longer
(:meth:`~chainscout.planning.exploration.GridExplorer.route_avoiding`). The zone is held for
``detour.hold_time``, or as long as the detour takes at half the top speed if that is longer,
then lifted; it is lifted at once when the planner finds no way to the goal with it (the
leader then waits behind the disc again).

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math

import numpy as np

from chainscout.planning.costmap import footprint_offsets, stamp

CHECK_EVERY = 0.5  # s between progress checks: the route's remaining length changes slowly
SEEN_WITHIN = 1.0  # s since a track's last detection for it to stand for a blocker


def reset(m) -> None:
    """No zone, no detour yet; progress counted from the start."""
    m.detours = []
    m.detours_refused = 0
    m._keep_out_until = None  # s; the zone itself is the planner's (its ``keep_out``)
    m._progress = (math.inf, 0.0)
    m._detour_check = 0.0
    m._route_cum = (None, None)


def active(m) -> bool:
    """True while the planner holds a keep-out zone."""
    return getattr(m.planner, "keep_out", None) is not None


def _nearest(route_points: np.ndarray, xy) -> tuple[int, float]:
    """Index of the route vertex nearest to ``xy`` and its distance (m)."""
    d = np.hypot(route_points[:, 0] - xy[0], route_points[:, 1] - xy[1])
    j = int(np.argmin(d))
    return j, float(d[j])


def remaining_length(route_points: np.ndarray, cum: np.ndarray, xy: np.ndarray) -> float:
    """Length (m) of a route from its vertex nearest to ``xy`` to its end, plus the distance to
    that vertex; ``cum`` holds the route's cumulative lengths."""
    j, d = _nearest(route_points, xy)
    return float(cum[-1] - cum[j] + d)


def _cumulative(m, route) -> np.ndarray:
    if m._route_cum[0] is not route:
        steps = np.hypot(*np.diff(route.points, axis=0).T)
        m._route_cum = (route, np.concatenate([[0.0], np.cumsum(steps)]))
    return m._route_cum[1]


def known_discs(m, i: int) -> tuple[np.ndarray, np.ndarray]:
    """The discs robot ``i`` knows of, as the controllers are told: centres ``(K, 2)`` (m) and
    radii ``(K,)`` (m); of its tracks, only the confirmed ones detected within the last
    ``SEEN_WITHIN`` s (a coasting track says little about where its disc is); none with
    ``control.obstacles: scan``."""
    src = m.scenario.control.obstacles
    if src == "truth" and m.world.disc_states:
        return (
            np.array([st.xy for st in m.world.disc_states]),
            np.array([d.radius for d in m.world.discs], dtype=float),
        )
    if src == "tracked":
        from chainscout.simulation.mission.sensing import track_radii

        tr = m.own_trackers[i]
        tracks = [t for t in tr.tracks if t.confirmed and tr.time - t.last_seen <= SEEN_WITHIN]
        if tracks:
            age = m.t - m._own_track_time[i]
            c = np.array([t.position + age * np.asarray(t.velocity) for t in tracks])
            return c, track_radii(m, tracks)
    return np.empty((0, 2)), np.empty(0)


def blocking_disc(route_points, cum, xy, centres, radii, robot_radius, look_ahead, start=None):
    """Index of the disc nearest along the route among those within their band (disc radius +
    robot radius) of the route's next ``look_ahead`` m from the vertex nearest ``xy`` (or from
    the vertex ``start``, when the caller has it), or None."""
    if len(centres) == 0:
        return None
    j = _nearest(route_points, xy)[0] if start is None else int(start)
    ahead = route_points[j:][cum[j:] - cum[j] <= look_ahead]
    pts = np.vstack([xy, ahead])
    gap = np.hypot(pts[None, :, 0] - centres[:, None, 0], pts[None, :, 1] - centres[:, None, 1])
    hit = gap <= (radii + robot_radius)[:, None]
    if not hit.any():
        return None
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), np.iinfo(np.int64).max)
    return int(np.argmin(first))


def zone_mask(known, centre, radius: float) -> np.ndarray:
    """Cells of ``known`` whose centres lie within ``radius`` (m) of the centre of the cell
    holding ``centre`` (m), cut at the map's edge."""
    mask = np.zeros(known.shape, dtype=bool)
    cell = known.world_to_cell(np.asarray(centre, dtype=float)).reshape(1, 2)
    stamp(mask, cell, footprint_offsets(radius / known.resolution))
    return mask


def lift(m, reason: str, gave_up: bool = False) -> None:
    """Drop the keep-out zone (the planner plans afresh without it). ``gave_up``: the planner
    ended ``unreachable`` under the zone, so its state (the failed local goals and blocked
    cells of that search as well) is reset, as after a recovery."""
    if not active(m):
        m._keep_out_until = None  # a recovery's planner reset dropped the zone already
        return
    if gave_up:
        m.planner.reset()
        m.decision = None
    else:
        m.planner.set_keep_out(m.known, None)
    if m.detours:
        m.detours[-1]["lifted_s"] = round(m.t, 3)
        m.detours[-1]["lifted"] = reason
    m._keep_out_until = None
    m._progress = (math.inf, m.t)
    m._replan_check = True


def update(m) -> None:
    """Check the leader's progress; take, keep or lift a detour (once per ``CHECK_EVERY``)."""
    cfg = m.scenario.detour
    planner = m.planner
    if (
        not cfg.enabled
        or m.goal_xy is None
        or m.scenario.exploration.mode != "goal-known"
        or m._in_reach
        or not hasattr(planner, "route_avoiding")
    ):
        return
    if m._keep_out_until is not None and m.t >= m._keep_out_until:
        lift(m, "held its time")
    if m.t < m._detour_check:
        return
    m._detour_check = m.t + CHECK_EVERY
    route = getattr(planner, "route", None)
    if route is None or len(route.points) < 2:
        return
    lead = m.n - 1
    pose = m.world.pose(lead)
    xy = pose.xy
    cum = _cumulative(m, route)
    j, d = _nearest(route.points, xy)
    remaining = float(cum[-1] - cum[j] + d)
    best, since = m._progress
    if remaining < best - cfg.min_progress or best == math.inf:
        m._progress = (remaining, m.t)
        return
    if m.t - since < cfg.block_time or active(m):
        return
    if m.evading[lead] is not None:
        return  # a disc coming head-on is waited out in a pocket, not detoured
    centres, radii = known_discs(m, lead)
    r_robot = m.scenario.team.radius
    k = blocking_disc(route.points, cum, xy, centres, radii, r_robot, cfg.look_ahead, start=j)
    if k is None or radii[k] > cfg.max_radius:
        return
    # the zone may not reach the robot: it must be able to leave it
    gap = float(np.hypot(*(centres[k] - xy)))
    radius = min(float(radii[k]) + cfg.margin, gap - r_robot - m.known.resolution)
    m._progress = (remaining, m.t)  # whatever the answer, ask again after another block_time
    if radius < float(radii[k]):
        m.detours_refused += 1
        return
    mask = zone_mask(m.known, centres[k], radius)
    alt = planner.route_avoiding(m.known, pose, m.goal_xy, mask)
    if alt is None or alt.length_m > remaining + cfg.max_extra:
        m.detours_refused += 1
        return
    planner.set_keep_out(m.known, mask)
    hold = max(cfg.hold_time, alt.length_m / (0.5 * m.scenario.team.v_max))
    m._keep_out_until = m.t + hold
    m.detours.append(
        {
            "time_s": round(m.t, 3),
            "centre": [round(float(v), 3) for v in centres[k]],
            "radius_m": round(radius, 3),
            "blocked_m": round(remaining, 3),
            "detour_m": round(alt.length_m, 3),
        }
    )
    m._progress = (math.inf, m.t)
    m._replan_check = True
