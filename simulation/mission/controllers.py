"""Steering primitives the team policy is built from: the tuned local controllers, pure pursuit,
the path window handed to a controller, obstacle-point cropping and the virtual robot on a trail."""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.types import Command
from chainscout.simulation.scenario import ControlConfig, Scenario


def crop_points(points: np.ndarray, xy, radius: float, voxel: float) -> np.ndarray:
    """Obstacle points within ``radius`` (m) of ``xy``, one per ``voxel``-sized square (m).

    A local controller can only run into what it can reach within its horizon, and beams that hit
    one wall a few centimetres apart say the same thing twice; both cuts shrink the controllers'
    clearance computations without changing their answers at that resolution.
    """
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return p.reshape(0, 2)
    near = p[np.hypot(*(p - np.asarray(xy)[:2]).T) <= radius]
    if len(near) == 0:
        return near
    key = np.floor(near / voxel).astype(np.int64)
    # one integer per voxel (row-major over the keys' box; injective), so the first point of
    # each voxel comes from a 1-D unique instead of the slower unique of rows
    lo = key.min(axis=0)
    span = key[:, 1].max() - lo[1] + 1
    flat = (key[:, 0] - lo[0]) * span + (key[:, 1] - lo[1])
    _, first = np.unique(flat, return_index=True)
    return near[np.sort(first)]


def trail_virtual(trail: np.ndarray, spacing: float) -> tuple[np.ndarray, int]:
    """The point ``spacing`` metres back along a trail from its end, with the trail's heading there.

    Parameters
    ----------
    trail : numpy.ndarray
        ``(K, 2)`` positions, oldest first, the last one the robot's current position, m.
    spacing : float
        Arc length behind the end, m.

    Returns
    -------
    pose : numpy.ndarray
        ``[x, y, theta]`` of the virtual robot.
    index : int
        Index of the last trail vertex at or before the virtual robot's place (-1 if the trail
        had to be extended back beyond its first point).
    """
    t = np.asarray(trail, dtype=float)
    n = len(t)
    # the answer lies within ``spacing`` of the end: look at the last few segments first (the
    # trail keeps hundreds), the whole trail only when they are shorter than the spacing
    w = _TRAIL_WINDOW
    while w < n - 1:
        hit = _virtual_in(t[n - 1 - w :], spacing)
        if hit is not None:
            return hit[0], hit[1] + n - 1 - w
        w *= 4
    return trail_virtual_whole(t, spacing)


def trail_virtual_of(points: list, end: np.ndarray, spacing: float) -> np.ndarray:
    """``trail_virtual(np.vstack([points, end]), spacing)[0]`` without stacking all of
    ``points`` (a list of ``(2,)`` positions, oldest first): only its last few when they
    reach ``spacing`` back from ``end``."""
    n = len(points) + 1
    w = _TRAIL_WINDOW
    while w < n - 1:
        hit = _virtual_in(np.vstack([points[-w:], end[None, :2]]), spacing)
        if hit is not None:
            return hit[0]
        w *= 4
    return trail_virtual_whole(np.vstack([points, end[None, :2]]), spacing)[0]


#: Segments of a trail looked at first (4 times more on each retry).
_TRAIL_WINDOW = 16


def _virtual_in(t: np.ndarray, spacing: float):
    """:func:`trail_virtual_whole` of the last segments ``t`` of a longer trail when they are
    longer than ``spacing`` (then the earlier ones change nothing: the arc lengths from the end
    are the same running sums from the end, and the place lies among these), else None."""
    seg = np.hypot(*np.diff(t, axis=0).T)
    back = np.concatenate([[0.0], np.cumsum(seg[::-1])])[::-1]
    if back[0] <= spacing:
        return None
    return _virtual_at(t, seg, back, spacing)


def _virtual_at(t, seg, back, spacing):
    k = int(np.searchsorted(-back, -spacing, side="left")) - 1  # back[k] >= spacing > back[k+1]
    k = min(max(k, 0), len(t) - 2)
    f = (back[k] - spacing) / max(seg[k], 1e-12)
    p = t[k] + f * (t[k + 1] - t[k])
    d = t[k + 1] - t[k]
    return np.array([p[0], p[1], math.atan2(d[1], d[0])]), k


def trail_virtual_whole(t: np.ndarray, spacing: float) -> tuple[np.ndarray, int]:
    """:func:`trail_virtual` from the arc lengths of the whole trail (its reference)."""
    t = np.asarray(t, dtype=float)
    if len(t) == 1:
        return np.array([t[0, 0], t[0, 1], 0.0]), 0
    seg = np.hypot(*np.diff(t, axis=0).T)
    back = np.concatenate([[0.0], np.cumsum(seg[::-1])])[::-1]  # arc length from each to the end
    if back[0] <= spacing:
        # trail shorter than the spacing: extend it straight back from its first point
        d = t[1] - t[0]
        u = d / max(np.hypot(*d), 1e-12)
        p = t[0] - u * (spacing - back[0])
        return np.array([p[0], p[1], math.atan2(u[1], u[0])]), -1
    return _virtual_at(t, seg, back, spacing)


def pursue(pose, path: np.ndarray, limits, lookahead: float) -> Command:
    """Pure pursuit of the point ``lookahead`` metres along ``path`` (m), within ``limits``.

    The body turns toward the carrot at up to ``omega_max`` and moves forward in proportion to
    how well it is facing it (a mecanum base also slides toward it)."""
    p = np.asarray(pose, dtype=float)
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    d = np.hypot(*(pts - p[:2]).T)
    ahead = pts[d >= lookahead]
    c = ahead[0] if len(ahead) else pts[-1]
    dx, dy = c - p[:2]
    err = wrap_angle(math.atan2(dy, dx) - p[2])
    dist = math.hypot(dx, dy)
    w = float(np.clip(2.0 * err, -limits.omega_max, limits.omega_max))
    v = float(np.clip(min(limits.v_max, dist) * max(math.cos(err), 0.0) ** 2, 0.0, limits.v_max))
    vy = 0.0
    if limits.model == "mecanum":
        vy = float(np.clip(dist * math.sin(err), -limits.vy_max, limits.vy_max))
    return Command(v, w, vy)


def path_window(
    path: np.ndarray, xy, length: float = ControlConfig.path_window, spacing: float = 0.5
) -> np.ndarray:
    """The part of a polyline from the vertex nearest to ``xy`` onwards, cut after ``length``
    metres: the local controllers only need what lies within their horizon, and scoring against
    a whole route costs time proportional to its length. Vertices are thinned to about one per
    ``spacing`` metres (0 keeps them all)."""
    p = np.asarray(path, dtype=float)
    if len(p) <= 2:
        return p
    i0 = int(np.argmin(np.hypot(*(p - np.asarray(xy)[:2]).T)))
    seg = p[i0:]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(seg, axis=0).T))])
    seg = seg[: int(np.searchsorted(cum, length, side="right")) + 1]
    if spacing <= 0:
        return seg
    # vertices every ~0.5 m are plenty for the path-distance critic (its cost grows with them)
    step = max(
        1,
        int(round(spacing / max(float(np.median(np.diff(cum))) if len(cum) > 1 else 0.5, 1e-6))),
    )
    return np.vstack([seg[:-1:step], seg[-1:]])


def make_local_controller(
    sc: Scenario, dt: float, goal_tolerance: float, name: str | None = None, like=None
):
    """A local controller tuned for the mission's narrow passages, from the scenario.

    The body radius it protects is ``team.radius + team.safety_margin``; its tuning is the
    section ``control.<name>`` (:meth:`~chainscout.simulation.scenario.ControlConfig.tuning`),
    and ``control.critics``, when given, is passed on as ``critics``.

    Parameters
    ----------
    sc : Scenario
        The scenario (team limits and radius, control tuning).
    dt : float
        Control period, s.
    goal_tolerance : float
        Goal tolerance, m; it must put the robot inside the cell of its local goal, which is how
        the exploration planner recognises arrival.
    name : str, optional
        ``dwa``, ``dwa-classic`` or ``mpc`` (default ``control.local``).
    like : LocalController, optional
        A controller made by this function from the same scenario: an NMPC shares its built
        problem (``problem_of``) instead of building its own; other controllers ignore it.
    """
    from chainscout.planning.local import make_controller

    c = sc.control
    name = c.local if name is None else name
    tuning = c.tuning(name)
    kw = {
        "dt": dt,
        "robot_radius": sc.team.radius + sc.team.safety_margin,
        "goal_tolerance": goal_tolerance,
        **tuning.overrides(sc.team.safety_margin),
    }
    if c.critics is not None:
        kw["critics"] = [spec.as_dict() for spec in c.critics]
    if name == "mpc" and like is not None:
        kw["problem_of"] = like
    return make_controller(name, sc.team.limits(), **kw)


def make_team_controllers(sc: Scenario, n: int, dt: float, goal_tolerance: float) -> list:
    """One local controller per robot (:func:`make_local_controller`), ready to run: NMPCs
    share one built problem and have both its variants built before the first step."""
    first = make_local_controller(sc, dt, goal_tolerance)
    if hasattr(first, "prepare"):
        first.prepare()
    return [first] + [
        make_local_controller(sc, dt, goal_tolerance, like=first) for _ in range(n - 1)
    ]
