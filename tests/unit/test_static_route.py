"""The static planner (A*-only baseline): one route on the true map, handed out to its end."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Pose2D
from chainscout.planning.static_route import StaticRoutePlanner, shortest_route


def _grid():
    occ = np.zeros((20, 30), dtype=bool)
    occ[0:14, 14:16] = True  # a wall from the bottom, gap of 6 cells at the top
    return OccupancyGrid.from_occupied(occ, 0.1, (0.0, 0.0, 0.0))


def test_shortest_route_keeps_the_room_it_is_asked_for():
    g = _grid()
    clear = g.distance_to_obstacles()
    r = shortest_route(g, clear, (0.5, 0.5), (2.5, 0.5), room=0.25)
    cells = r.cells[1:-1]
    assert np.all(clear[cells[:, 0], cells[:, 1]] > 0.25)
    # it has to go round the wall through the gap above row 14
    assert r.cells[:, 0].max() >= 16
    wide = shortest_route(g, clear, (0.5, 0.5), (2.5, 0.5), room=0.0)
    assert wide.length_m < r.length_m


def test_planner_follows_the_route_and_reports_the_goal():
    g = _grid()
    route = shortest_route(g, g.distance_to_obstacles(), (0.5, 0.5), (2.5, 0.5), room=0.15)
    p = StaticRoutePlanner(route, goal_tolerance=0.2)
    d0 = p.step(g, Pose2D(0.5, 0.5, 0.0), (2.5, 0.5))
    assert d0.status == "moving" and d0.replanned and d0.index == 0
    assert d0.path is route
    mid = route.points[len(route) // 2]
    d1 = p.step(g, Pose2D(*mid, 0.0), (2.5, 0.5))
    assert d1.index == len(route) // 2 and not d1.replanned
    # back at the start: the index never goes back along the route
    assert p.step(g, Pose2D(0.5, 0.5, 0.0), (2.5, 0.5)).index == d1.index
    d2 = p.step(g, Pose2D(2.4, 0.55, 0.0), (2.5, 0.5))
    assert d2.status == "reached" and d2.done
    with pytest.raises(ValueError, match="goal_tolerance"):
        StaticRoutePlanner(route, goal_tolerance=-1.0)
