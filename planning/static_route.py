"""A route planned once, beforehand, and followed to its end: the planner of the A*-only
baseline (the robot is handed the shortest path on the true map and never re-plans).

It answers the same ``step(grid, pose, goal) -> Decision`` calls as the exploratory A*, so the
mission drives it like any other planner.
"""

from __future__ import annotations

import time

import numpy as np

from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Path, Pose2D
from chainscout.core.validation import check_nonneg
from chainscout.planning.astar import astar
from chainscout.planning.exploration import MOVING, REACHED, Decision


def shortest_route(grid: OccupancyGrid, clearance: np.ndarray, start_xy, goal_xy, room: float):
    """Shortest 8-connected path on ``grid`` through cells whose ``clearance`` (m, distance to
    the nearest wall surface, per cell) exceeds ``room`` (m); the start and goal cells are let
    through whatever their clearance.

    Raises
    ------
    NoPathFound
        No such path joins them.
    """
    safe = grid.with_data(np.where(clearance > room, 0, 100).astype(np.int8))
    s = tuple(int(v) for v in grid.world_to_cell(start_xy))
    g = tuple(int(v) for v in grid.world_to_cell(goal_xy))
    safe.data[s] = safe.data[g] = 0
    return astar(safe, s, g)


class StaticRoutePlanner:
    """Hands out one fixed route; ``reached`` once the robot is within ``goal_tolerance`` (m)
    of the goal.

    Parameters
    ----------
    route : Path
        The route, start first.
    goal_tolerance : float
        Distance to the goal that counts as reached, m (>= 0).
    """

    def __init__(self, route: Path, goal_tolerance: float):
        self.route = route
        self.goal_tolerance = float(goal_tolerance)
        check_nonneg(self, "goal_tolerance")
        self._index = 0
        self._issued = False

    def reset(self) -> None:
        """Back to the start of the route."""
        self._index = 0
        self._issued = False

    def step(self, grid: OccupancyGrid, pose: Pose2D, goal) -> Decision:
        """The route from the vertex nearest to the robot on (never behind the last one).

        ``grid`` is not looked at: the route was planned on the true map beforehand.
        """
        t0 = time.perf_counter()
        pts = self.route.points
        xy = np.array([pose.x, pose.y])
        target = pts[-1] if goal is None else np.asarray(goal, dtype=float)
        ahead = pts[self._index :]
        self._index += int(np.argmin(np.sum((ahead - xy) ** 2, axis=1)))
        replanned = not self._issued
        self._issued = True
        done = float(np.hypot(*(target - xy))) <= self.goal_tolerance
        return Decision(
            status=REACHED if done else MOVING,
            local_goal=tuple(int(v) for v in self.route.cells[-1]),
            local_goal_xy=pts[-1].copy(),
            path=self.route,
            index=self._index,
            replanned=replanned,
            planning_time=time.perf_counter() - t0,
            reason="goal within tolerance" if done else "following the static route",
        )
