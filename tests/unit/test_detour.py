"""Keep-out zones in the exploratory A* and the detour rules of the team policy."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import FREE, OCCUPIED, OccupancyGrid
from chainscout.core.types import Pose2D
from chainscout.planning.exploration import MOVING, ExplorationParams, ExploratoryAStar
from chainscout.simulation.mission.detour import (
    blocking_disc,
    remaining_length,
    zone_mask,
)

RES = 0.1


def _loop():
    """Two corridors joined at both ends: the upper one (rows 30-34) is the short way from the
    west end to the east end, the lower one (rows 10-14) the long way round."""
    d = np.full((45, 100), OCCUPIED, np.int8)
    d[30:35, 5:95] = FREE  # upper corridor, y 3.0-3.5 m
    d[10:15, 5:95] = FREE  # lower corridor, y 1.0-1.5 m
    d[10:35, 5:10] = FREE  # west link
    d[10:35, 90:95] = FREE  # east link
    return OccupancyGrid(d, RES)


def _pose(x, y):
    return Pose2D(x, y, 0.0)


START, GOAL = (1.5, 3.25), (8.5, 3.25)


def _planner():
    return ExploratoryAStar(ExplorationParams(robot_radius=0.1, scan_range=20.0))


def test_route_avoiding_goes_round_the_zone_and_changes_nothing():
    g = _loop()
    pl = _planner()
    dec = pl.step(g, _pose(*START), GOAL)
    assert dec.status == MOVING
    short = pl.route.length_m
    assert short == pytest.approx(7.0, abs=0.3)
    zone = zone_mask(g, (5.0, 3.25), 0.3)
    alt = pl.route_avoiding(g, _pose(*START), GOAL, zone)
    assert alt is not None
    # round by the lower corridor: down and up the 2 m links, out to them and back (about
    # 0.75 m each way at both ends), never through the zone
    assert alt.length_m == pytest.approx(short + 7.0, abs=1.0)
    assert alt.points[:, 1].min() < 1.6
    assert not zone[alt.cells[:, 0], alt.cells[:, 1]].any()
    # a question only: the planner keeps its route and has no zone
    assert pl.keep_out is None
    assert pl.route.length_m == pytest.approx(short)


def test_route_avoiding_is_none_when_the_zone_closes_the_only_way():
    g = _loop()
    pl = _planner()
    pl.step(g, _pose(*START), GOAL)
    zone = zone_mask(g, (5.0, 3.25), 0.3) | zone_mask(g, (5.0, 1.25), 0.3)
    assert pl.route_avoiding(g, _pose(*START), GOAL, zone) is None
    # nor is there one when the robot itself stands in the inflated zone
    assert pl.route_avoiding(g, _pose(*START), GOAL, zone_mask(g, START, 0.2)) is None


def test_a_keep_out_zone_sends_the_route_round_until_lifted():
    g = _loop()
    pl = _planner()
    pl.step(g, _pose(*START), GOAL)
    short = pl.route.length_m
    pl.set_keep_out(g, zone_mask(g, (5.0, 3.25), 0.3))
    assert pl.keep_out is not None
    dec = pl.step(g, _pose(*START), GOAL)
    assert dec.status == MOVING and dec.replanned
    assert pl.route.length_m > short + 3.0
    assert pl.route.points[:, 1].min() < 1.6
    pl.set_keep_out(g, None)
    assert pl.keep_out is None
    pl.step(g, _pose(*START), GOAL)
    assert pl.route.length_m == pytest.approx(short)


def test_remaining_length_counts_from_the_nearest_vertex():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    cum = np.array([0.0, 1.0, 2.0, 3.0])
    assert remaining_length(pts, cum, np.array([1.1, 0.2])) == pytest.approx(
        2.0 + np.hypot(0.1, 0.2)
    )
    assert remaining_length(pts, cum, np.array([2.0, 1.0])) == pytest.approx(0.0)


def test_blocking_disc_is_the_first_one_on_the_route_ahead():
    pts = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    cum = pts[:, 0].copy()
    xy = np.array([1.0, 0.0])
    centres = np.array([[3.5, 0.1], [2.0, 0.2], [2.0, 1.5], [0.0, 0.0]])
    radii = np.full(4, 0.2)
    # the disc behind the robot (index 3) and the one off the route (2) do not block; of the
    # two on it, the nearer along the route does
    assert blocking_disc(pts, cum, xy, centres[[0, 1, 2]], radii[:3], 0.15, 3.0) == 1
    assert blocking_disc(pts, cum, xy, centres[[0, 2]], radii[:2], 0.15, 3.0) == 0
    # beyond the look-ahead, or off the route, nothing blocks
    assert blocking_disc(pts, cum, xy, centres[[0]], radii[:1], 0.15, 2.0) is None
    assert blocking_disc(pts, cum, xy, centres[[2]], radii[:1], 0.15, 3.0) is None
    assert blocking_disc(pts, cum, xy, np.empty((0, 2)), np.empty(0), 0.15, 3.0) is None


def test_zone_mask_holds_the_cells_within_the_radius():
    g = OccupancyGrid(np.zeros((20, 20), np.int8), RES)
    z = zone_mask(g, (1.05, 1.05), 0.25)
    assert z[10, 10] and z[10, 12] and z[12, 10]
    assert not z[10, 13] and not z[13, 10] and not z[12, 12]
    assert z.sum() == 21  # the cells whose centres lie within 2.5 cells of a cell centre
    # a zone at the map's edge is cut, not shifted
    assert zone_mask(g, (0.05, 0.05), 0.15).sum() == 4
