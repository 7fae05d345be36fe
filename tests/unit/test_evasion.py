"""Pocket search for a disc coming head-on down a corridor (known map)."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.planning.evasion import EvasionParams, find_pocket, pocket_route

RES = 0.05


def _corridor(pocket: bool = True) -> OccupancyGrid:
    occ = np.ones((60, 140), dtype=bool)  # 3 m x 7 m, all wall
    occ[10:22, 0:139] = False  # corridor y 0.5-1.1 m, closed at both ends by the ring
    occ[10:22, 0] = True
    if pocket:
        occ[22:46, 26:38] = False  # a side pocket x 1.3-1.9 m, up to y 2.3 m
    return OccupancyGrid.from_occupied(occ, RES, (0.0, 0.0, 0.0))


P = EvasionParams(robot_radius=0.15, margin=0.05, speed=0.3, time_margin=1.0)


def test_finds_the_side_pocket_behind_the_robot():
    g = _corridor()
    xy = find_pocket(g, (3.0, 0.8), (6.0, 0.8), (-0.3, 0.0), 0.2, P)
    assert xy is not None
    assert 1.3 < xy[0] < 1.9  # in the pocket
    assert xy[1] > 0.8 + 0.4  # clear of the disc's band (disc + robot radius + margin)
    route = pocket_route(g, (3.0, 0.8), xy, P)
    assert np.hypot(*(route.points[-1] - xy)) < RES
    # the route stays in cells with room for the robot
    room = g.distance_to_obstacles() - 0.5 * RES
    inner = route.cells[1:-1]
    assert np.all(room[inner[:, 0], inner[:, 1]] >= 0.2 - 1e-9)


def test_no_pocket_in_a_dead_end_or_when_the_disc_is_too_close():
    assert find_pocket(_corridor(pocket=False), (3.0, 0.8), (6.0, 0.8), (-0.3, 0.0), 0.2, P) is None
    # 3.5 m: the disc reaches the pocket's mouth in 5 s, the robot needs about 7.5 s
    assert find_pocket(_corridor(), (3.0, 0.8), (3.5, 0.8), (-0.3, 0.0), 0.2, P) is None


def test_a_standing_disc_leaves_the_corridor_itself_free_away_from_it():
    xy = find_pocket(_corridor(pocket=False), (3.0, 0.8), (3.6, 0.8), (0.0, 0.0), 0.2, P)
    # nowhere is 0.4 m off the disc's position but along the corridor: the nearest such place
    assert xy is not None and abs(xy[0] - 3.0) < 0.05 and np.hypot(*(xy - [3.6, 0.8])) > 0.4


def test_params_are_validated():
    with pytest.raises(ValueError, match="speed"):
        EvasionParams(speed=0.0)


def test_threat_is_a_disc_head_on_along_the_route_or_at_the_robot_not_one_crossing_ahead():
    from chainscout.simulation.mission.evade import threat

    route = np.column_stack([np.linspace(0.0, 5.0, 26), np.zeros(26)])

    def k(centre, velocity):
        return threat(route, [centre], [velocity], [0.2], 0.15, 0.05, 8.0)

    assert k((4.0, 0.0), (-0.3, 0.0)) == 0  # coming down the route
    assert k((3.0, -1.5), (0.0, 0.3)) is None  # crossing the route ahead: the controller waits
    assert k((0.0, -1.5), (0.0, 0.3)) == 0  # coming at the robot itself
    assert k((4.0, 0.0), (0.3, 0.0)) is None  # going away
    assert k((4.0, 0.0), (-0.3, 0.0)) == 0 and k((30.0, 0.0), (-0.3, 0.0)) is None  # too far
