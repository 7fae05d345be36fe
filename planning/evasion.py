"""Evasion of a moving obstacle that comes head-on in a narrow passage.

A disc that keeps its course down a corridor cannot be passed: the robot has to leave the disc's
way. :func:`find_pocket` looks, on the KNOWN map, for the nearest place off the disc's predicted
line (a side pocket, a junction, a wider part of the corridor) that the robot can reach before
the disc does; :func:`pocket_route` is the path there. Leaving that place, the robot resumes its
route once the disc has gone by. Cells (row, col) and metres are kept apart: inputs and outputs
are in metres, the search runs on cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chainscout.core.errors import PlanningError
from chainscout.core.grid import OccupancyGrid
from chainscout.core.validation import check_nonneg, check_positive


@dataclass(frozen=True)
class EvasionParams:
    """Parameters of the pocket search.

    Attributes
    ----------
    robot_radius : float
        Body radius the robot needs around it, m (> 0).
    margin : float
        Extra gap kept from walls and from the disc's swept band, m (>= 0).
    speed : float
        Speed the robot is assumed to reach the pocket at, m/s (> 0).
    time_margin : float
        The robot must be in the pocket this long before the disc arrives there, s (>= 0).
    max_distance : float
        Farthest pocket looked for, path length from the robot, m (> 0).
    """

    robot_radius: float = 0.15
    margin: float = 0.05
    speed: float = 0.3
    time_margin: float = 1.0
    max_distance: float = 6.0

    def __post_init__(self):
        check_positive(self, "robot_radius", "speed", "max_distance")
        check_nonneg(self, "margin", "time_margin")


def _band_distance(xy: np.ndarray, disc_xy: np.ndarray, disc_vel: np.ndarray) -> np.ndarray:
    """Distance (m) of points ``(K, 2)`` from the disc's predicted ray (its position onwards
    along its velocity; its position alone when it stands)."""
    speed = float(np.hypot(*disc_vel))
    rel = xy - disc_xy
    if speed < 1e-9:
        return np.hypot(rel[:, 0], rel[:, 1])
    u = disc_vel / speed
    along = np.maximum(rel @ u, 0.0)
    foot = disc_xy + along[:, None] * u
    return np.hypot(*(xy - foot).T)


def _passable(grid: OccupancyGrid, p: EvasionParams, room: np.ndarray | None) -> np.ndarray:
    """Cells with room for the robot: ``robot_radius + margin`` (m) from the surface of the
    nearest occupied or unknown cell. ``room`` is the grid's clearance with unknown cells as
    obstacles (:meth:`OccupancyGrid.distance_to_obstacles`), computed here when not given."""
    if room is None:
        room = grid.distance_to_obstacles(unknown_is_obstacle=True)
    # cell-centre distances: half a cell more is the distance to the wall's surface
    return room - 0.5 * grid.resolution >= p.robot_radius + p.margin


def _free_grid(grid: OccupancyGrid, ok: np.ndarray, *cells) -> OccupancyGrid:
    """``grid`` with the passable cells free and the rest occupied; ``cells`` let through."""
    free = grid.with_data(np.where(ok, 0, 100).astype(np.int8))
    for c in cells:
        free.data[c] = 0
    return free


def find_pocket(
    grid: OccupancyGrid,
    robot_xy,
    disc_xy,
    disc_vel,
    disc_radius: float,
    params: EvasionParams | None = None,
    room: np.ndarray | None = None,
) -> np.ndarray | None:
    """The nearest place off a moving disc's way that the robot reaches in time, or None.

    A candidate cell is known free with room for the robot (``robot_radius + margin`` to the
    nearest occupied or unknown cell), lies farther than ``disc_radius + robot_radius + margin``
    from the disc's predicted ray, and is reached along free cells at ``speed`` at least
    ``time_margin`` before the disc reaches it at its own speed. Among them, the nearest by path.

    Parameters
    ----------
    grid : OccupancyGrid
        The known map.
    robot_xy, disc_xy, disc_vel : array_like
        Robot and disc positions (m) and the disc's velocity (m/s), world frame.
    disc_radius : float
        Disc radius, m.
    params : EvasionParams, optional
        Search parameters.
    room : numpy.ndarray, optional
        The grid's clearance with unknown cells as obstacles, m, when the caller keeps it.

    Returns
    -------
    numpy.ndarray or None
        ``(x, y)`` of the pocket's cell centre, m.
    """
    from chainscout.planning.astar import cost_to_go

    p = params if params is not None else EvasionParams()
    robot_xy = np.asarray(robot_xy, dtype=float)[:2]
    disc_xy = np.asarray(disc_xy, dtype=float)[:2]
    disc_vel = np.asarray(disc_vel, dtype=float)[:2]
    ok = _passable(grid, p, room)
    rc = grid.world_to_cell(robot_xy)
    if not grid.in_bounds(rc):
        raise PlanningError(f"robot at {tuple(robot_xy)} m is outside the map")
    start = (int(rc[0]), int(rc[1]))
    cost = cost_to_go(_free_grid(grid, ok, start), start, max_cost=p.max_distance / grid.resolution)
    cand = np.argwhere(np.isfinite(cost) & ok)
    if cand.size == 0:
        return None
    xy = grid.cell_to_world(cand)
    d_robot = cost[cand[:, 0], cand[:, 1]] * grid.resolution
    clear_band = disc_radius + p.robot_radius + p.margin
    off_way = _band_distance(xy, disc_xy, disc_vel) > clear_band
    disc_speed = float(np.hypot(*disc_vel))
    if disc_speed > 1e-9:
        # the disc comes within the band of the cell's nearest point on its ray no earlier than
        # (distance along the ray - band) / speed
        u = disc_vel / disc_speed
        along = np.maximum((xy - disc_xy) @ u - clear_band, 0.0)
        t_disc = along / disc_speed
    else:
        t_disc = np.full(len(xy), math.inf)
    in_time = d_robot / p.speed + p.time_margin <= t_disc
    good = off_way & in_time
    if not good.any():
        return None
    j = int(np.argmin(np.where(good, d_robot, np.inf)))
    return xy[j]


def pocket_route(
    grid: OccupancyGrid,
    robot_xy,
    pocket_xy,
    params: EvasionParams | None = None,
    room: np.ndarray | None = None,
):
    """Shortest path (a :class:`~chainscout.core.types.Path`) from the robot to a pocket through
    known free cells with room for the robot (see :func:`find_pocket`, also for ``room``)."""
    from chainscout.planning.astar import astar

    p = params if params is not None else EvasionParams()
    s = tuple(int(v) for v in grid.world_to_cell(robot_xy))
    g = tuple(int(v) for v in grid.world_to_cell(pocket_xy))
    return astar(_free_grid(grid, _passable(grid, p, room), s, g), s, g)
