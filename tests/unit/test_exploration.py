"""Exploratory A* and the frontier baseline on hand-made known maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import OutsideMap, StartOccupied
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.types import Pose2D
from chainscout.planning.exploration import (
    EXPLORED,
    MOVING,
    REACHED,
    TIMEOUT,
    UNREACHABLE,
    ExplorationParams,
    ExploratoryAStar,
    follow_path,
    footprint_offsets,
    frontier_mask,
    inflation_radius,
    make_path,
)
from chainscout.planning.frontier import FrontierCost, FrontierExplorer

RES = 0.1


def _grid(data):
    return OccupancyGrid(np.asarray(data, np.int8), RES)


def _pose(cell):
    return Pose2D((cell[1] + 0.5) * RES, (cell[0] + 0.5) * RES, 0.0)


def _params(**kw):
    # min_gain 4: the 5-cell frontiers of these corridors count as worth a trip
    base = {"robot_radius": 0.0, "scan_range": 3.0, "min_gain": 4}
    base.update(kw)
    return ExplorationParams(**base)


def _corridor(length_free=(10, 91)):
    """A 5-cell wide corridor (rows 48-52) between known walls, unknown beyond both ends."""
    d = np.full((100, 100), UNKNOWN, np.int8)
    d[47, :] = d[53, :] = OCCUPIED
    d[48:53, length_free[0] : length_free[1]] = FREE
    return d


def test_goal_known_local_goal_is_farthest_route_cell_in_range():
    g = _grid(np.zeros((100, 100)))
    pl = ExploratoryAStar(_params())
    dec = pl.step(g, _pose((50, 10)), (9.05, 5.05))
    assert dec.status == MOVING and dec.replanned
    assert dec.local_goal == (50, 40)  # exactly R = 3 m towards the goal
    assert dec.path.length_m == pytest.approx(3.0)
    assert len(dec.path) == 31


def test_goal_known_local_goal_stays_on_known_free_cells():
    d = np.full((100, 100), UNKNOWN, np.int8)
    rr, cc = np.mgrid[:100, :100]
    d[(rr - 50) ** 2 + (cc - 20) ** 2 <= 15**2] = FREE  # seen disc of 1.5 m
    pl = ExploratoryAStar(_params())
    dec = pl.step(_grid(d), _pose((50, 20)), (9.05, 5.05))
    assert dec.local_goal == (50, 35)
    vals = d[dec.path.cells[:, 0], dec.path.cells[:, 1]]
    assert np.all(vals == FREE)


def test_goal_unknown_eq21_farthest_reachable_frontier_point_in_range():
    pl = ExploratoryAStar(_params(scan_range=4.0))
    dec = pl.step(_grid(_corridor()), _pose((50, 30)), None)
    assert dec.status == MOVING
    assert dec.local_goal[1] == 10  # left end, 2 m away; the right end (6 m) is out of range
    pl = ExploratoryAStar(_params(scan_range=8.0))
    dec = pl.step(_grid(_corridor()), _pose((50, 30)), None)
    assert dec.local_goal[1] >= 88  # now the farther right end is in range and wins


def test_goal_unknown_ignores_unreachable_pockets():
    d = _corridor((10, 40))
    d[48:53, 40] = OCCUPIED  # corridor closed at col 40
    d[48:53, 41:60] = FREE  # a known-free pocket behind it with a frontier at col 60
    pl = ExploratoryAStar(_params(scan_range=4.0))
    dec = pl.step(_grid(d), _pose((50, 35)), None)
    assert dec.local_goal[1] <= 15


def test_heading_hint_prefers_that_direction():
    pl = ExploratoryAStar(_params(scan_range=8.0, heading_weight=3.0), heading_hint=math.pi)
    dec = pl.step(_grid(_corridor()), _pose((50, 30)), None)
    assert dec.local_goal[1] == 10


def test_replans_only_when_needed_and_when_the_path_is_cut():
    data = np.zeros((60, 60), np.int8)
    pl = ExploratoryAStar(_params(scan_range=2.0))
    goal = (5.55, 0.55)
    dec = pl.step(_grid(data), _pose((5, 5)), goal)
    assert dec.replanned and dec.local_goal == (5, 25)
    flags = []
    for _ in range(10):
        idx, _ = follow_path(dec.path, dec.index, 1)
        cell = tuple(dec.path.cells[idx])
        dec = pl.step(_grid(data), _pose(cell), goal)
        flags.append(dec.replanned)
    assert not any(flags)
    data[5, 20] = OCCUPIED  # a new obstacle on the rest of the path
    dec = pl.step(_grid(data), _pose(cell), goal)
    assert dec.replanned and "cut" in dec.reason
    assert not np.any((dec.path.cells[:, 0] == 5) & (dec.path.cells[:, 1] == 20))


def test_terminal_statuses():
    free = np.zeros((40, 40), np.int8)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = OCCUPIED
    # reached
    assert ExploratoryAStar(_params()).step(_grid(free), _pose((5, 5)), (0.55, 0.55)).status == (
        REACHED
    )
    # explored: everything known, nothing left
    assert ExploratoryAStar(_params()).step(_grid(free), _pose((5, 5)), None).status == EXPLORED
    # unreachable: goal boxed in by known walls, or itself occupied
    boxed = free.copy()
    boxed[20:25, 20] = boxed[20:25, 24] = boxed[20, 20:25] = boxed[24, 20:25] = OCCUPIED
    pl = ExploratoryAStar(_params())
    dec = pl.step(_grid(boxed), _pose((5, 5)), (2.25, 2.25))
    assert dec.status == UNREACHABLE and dec.done
    assert pl.step(_grid(boxed), _pose((5, 5)), (2.25, 2.25)).status == UNREACHABLE  # stays put
    dec = ExploratoryAStar(_params()).step(_grid(boxed), _pose((5, 5)), (2.05, 2.25))
    assert dec.status == UNREACHABLE
    # timeout after max_decisions steps
    pl = ExploratoryAStar(_params(max_decisions=2))
    statuses = [pl.step(_grid(free), _pose((5, 5)), (3.55, 3.55)).status for _ in range(3)]
    assert statuses == [MOVING, MOVING, TIMEOUT]


def test_bad_inputs_raise_typed_errors():
    data = np.zeros((20, 20), np.int8)
    data[5, 5] = OCCUPIED
    pl = ExploratoryAStar(_params())
    with pytest.raises(OutsideMap):
        pl.step(_grid(data), _pose((2, 2)), (5.0, 0.5))
    with pytest.raises(OutsideMap):
        pl.step(_grid(data), Pose2D(-1.0, 0.5), None)
    with pytest.raises(StartOccupied):
        pl.step(_grid(data), _pose((5, 5)), None)
    with pytest.raises(ValueError):
        ExplorationParams(scan_range=0.0)
    with pytest.raises(ValueError):
        ExplorationParams(unknown="blocked")


def test_frontier_cost_picks_as_explore_lite():
    d = np.full((100, 100), OCCUPIED, np.int8)
    d[10:91, 10:91] = FREE
    d[49:51, 9] = UNKNOWN  # small frontier (2 cells) 2 m west of the robot
    d[30:70, 91] = UNKNOWN  # large frontier (40 cells) 6 m east
    pose = _pose((50, 30))
    near = FrontierExplorer(_params()).step(_grid(d), pose, None)
    assert near.local_goal[1] == 10  # 3*2.0 - 0.2 = 5.8 < 3*6.0 - 4.0 = 14
    far = FrontierExplorer(_params(), FrontierCost(3.0, 10.0)).step(_grid(d), pose, None)
    assert far.local_goal[1] == 90  # 6 - 2 = 4 > 18 - 40 = -22
    d[49:51, 9] = d[30:70, 91] = OCCUPIED
    assert FrontierExplorer(_params()).step(_grid(d), pose, None).status == EXPLORED


def test_helpers():
    g = _grid(np.zeros((5, 5)))
    p = make_path(g, [[0, 0], [1, 1], [1, 2]])
    assert p.length_cells == pytest.approx(1 + math.sqrt(2)) and p.length_m == pytest.approx(
        0.1 + 0.1 * math.sqrt(2)
    )
    assert follow_path(p, 0, 5) == (2, pytest.approx(p.length_m))
    assert len(footprint_offsets(0.0)) == 1 and len(footprint_offsets(1.0)) == 5
    d = np.full((4, 4), UNKNOWN, np.int8)
    d[1:3, 1:3] = FREE
    d[1, 1] = OCCUPIED
    f = frontier_mask(_grid(d))
    assert f.sum() == 3 and not f[1, 1]


def test_slivers_narrower_than_min_frontier_end_exploration():
    d = np.full((64, 64), OCCUPIED, np.int8)
    d[2:62, 2:62] = FREE
    d[40, 61] = UNKNOWN  # a one-cell crack in the far wall: 3 frontier cells, 5 m away
    pose = _pose((30, 10))
    done = ExploratoryAStar(_params(min_frontier=0.4)).step(_grid(d), pose, None)
    assert done.status == EXPLORED
    go = ExploratoryAStar(_params(min_frontier=0.3)).step(_grid(d), pose, None)
    assert go.status == MOVING
    assert max(abs(go.local_goal[0] - 40), abs(go.local_goal[1] - 60)) <= 5  # within gain_radius
    # None means 1.5 robot diameters: 0.6 m for a 0.2 m radius
    assert ExploratoryAStar(_params(robot_radius=0.2)).step(_grid(d), pose, None).done
    with pytest.raises(ValueError, match="min_frontier"):
        ExplorationParams(min_frontier=-0.1)


def test_inflation_radius_keeps_the_clearance_to_wall_surfaces():
    # 0.2 m cells, a block of walls: with the half cell every cell the planner may use keeps the
    # 0.2 m asked for from the wall squares; without it the cells diagonal to the block's
    # corners stay usable 0.14 m from the corner
    res = 0.2
    d = np.zeros((30, 30), np.int8)
    d[10:20, 10:20] = OCCUPIED
    grid = OccupancyGrid(d, res)
    walls = np.argwhere(d == OCCUPIED)

    def surface_gap(cells):
        p = (cells[:, None, :] + 0.5) * res  # centres, (row, col) order in metres
        lo, hi = walls[None] * res, (walls[None] + 1) * res
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return float(np.min(np.hypot(gap[..., 0], gap[..., 1])))

    gaps = {}
    for name, radius in (("centres", 0.2), ("surfaces", inflation_radius(0.2, res))):
        pl = ExploratoryAStar(_params(robot_radius=radius, scan_range=20.0))
        assert pl.step(grid, Pose2D(1.1, 3.1, 0.0), (5.1, 4.9)).path is not None
        gaps[name] = surface_gap(np.argwhere(~pl.inflated(grid)))
    assert gaps["surfaces"] >= 0.2 - 1e-9
    assert gaps["centres"] == pytest.approx(0.1 * math.sqrt(2.0))
    assert inflation_radius(0.2, 0.2) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="resolution"):
        inflation_radius(0.2, 0.0)


def test_abandoning_a_local_goal_replans_elsewhere_but_never_fails_the_goal():
    # goal unknown: explore the corridor; a controller that gives up on the local goal makes the
    # planner mark it failed and choose another one
    pl = ExploratoryAStar(_params())
    data = _corridor()
    start = (50, 50)
    dec = pl.step(_grid(data), _pose(start), None)
    first = dec.local_goal
    assert dec.replanned and first is not None
    pl.abandon_local_goal()
    dec = pl.step(_grid(data), _pose(start), None)
    assert dec.replanned and dec.local_goal != first
    assert abs(dec.local_goal[1] - first[1]) > 10  # the other end of the corridor
    # with the goal known, its path is dropped and replanned, the goal itself kept
    pl = ExploratoryAStar(_params(scan_range=2.0))
    free = np.zeros((60, 60), np.int8)
    goal = (5.55, 0.55)
    dec = pl.step(_grid(free), _pose((5, 5)), goal)
    pl._local = pl._goal  # the local goal is the goal cell itself
    pl.abandon_local_goal()
    assert not pl._failed.any()
    dec = pl.step(_grid(free), _pose((5, 5)), goal)
    assert dec.replanned and dec.status == MOVING


def _reach_world():
    """True map: a corridor (y 2.8-3.2 m) from x = 0.2 m to 9.7 m with a room above it
    (x 1.2-3.0 m, y 3.2-5.8 m); walls elsewhere."""
    d = np.full((60, 100), OCCUPIED, np.int8)
    d[28:32, 2:97] = FREE
    d[32:58, 12:30] = FREE
    return _grid(d)


def _explore_restricted(restrict: bool, anchor=(1.0, 3.0), max_steps=400):
    """Explore the reach world from x = 1.5 m, revealing the true map within the scan range;
    returns the positions passed, the status and the reach predicate."""
    from chainscout.core.raycast import visible_cells
    from chainscout.formation.chain import ChainParams, grid_line_of_sight, within_reach

    true = _reach_world()
    known = np.full(true.shape, UNKNOWN, np.int8)
    params = ChainParams(d_robot=3.0, distance_margin=0.2, reach_margin=0.3, los_margin=0.05)
    pl = ExploratoryAStar(_params(scan_range=1.2))
    state = {}

    def goals_ok(cells):
        g = _grid(known)
        return within_reach(anchor, g.cell_to_world(cells), params, state["los"])

    def path_ok(path):
        return bool(within_reach(anchor, path.points, params, state["los"]).all())

    if restrict:
        pl.restrict(goals_ok, path_ok)
    cell = (30, 15)
    passed = [np.array([(cell[1] + 0.5) * RES, (cell[0] + 0.5) * RES])]
    status = MOVING
    for _ in range(max_steps):
        seen = visible_cells(true.occupied_mask, RES, true.origin, passed[-1], 1.2)
        known[seen] = true.data[seen]
        g = _grid(known)
        state["los"] = grid_line_of_sight(g, params.los_margin)
        dec = pl.step(g, _pose(cell), None)
        status = dec.status
        if dec.done:
            break
        k, _ = follow_path(dec.path, dec.index, 2)
        for c in dec.path.cells[dec.index + 1 : k + 1]:
            passed.append(g.cell_to_world(c))
        cell = tuple(int(v) for v in dec.path.cells[k])
    return np.array(passed), status, true, params


def test_reach_restricted_exploration_never_breaks_the_last_link():
    from chainscout.core.raycast import line_of_sight

    anchor = np.array([1.0, 3.0])
    pts, status, true, params = _explore_restricted(True)
    assert status == EXPLORED
    lim = params.d_robot - params.distance_margin - params.reach_margin
    d = np.hypot(*(pts - anchor).T)
    assert d.max() < lim
    assert all(line_of_sight(true.occupied_mask, RES, true.origin, anchor, p) for p in pts)
    # it did explore what it could reach: into the room and along the corridor to its reach
    assert pts[:, 1].max() > 4.0
    assert pts[:, 0].max() > 2.8
    assert d.max() > lim - 0.3
    # without the restriction the same planner leaves the link's reach
    free_pts, _, _, _ = _explore_restricted(False)
    assert np.hypot(*(free_pts - anchor).T).max() > lim + 1.0


def test_restrict_none_lifts_the_filters():
    pl = ExploratoryAStar(_params())
    pl.restrict(lambda cells: np.zeros(len(cells), bool), lambda path: False)
    g = _grid(_corridor())
    assert pl.step(g, _pose((50, 50)), None).status == EXPLORED
    pl2 = ExploratoryAStar(_params())
    pl2.restrict(lambda cells: np.zeros(len(cells), bool))
    pl2.restrict(None, None)
    assert pl2.step(g, _pose((50, 50)), None).status == MOVING


def test_fast_decision_is_the_constructed_one():
    import dataclasses

    from chainscout.planning.exploration import Decision, _decision_of

    args = ("moving", (3, 4), np.array([0.35, 0.45]), None, 7, True, 1.5e-5, "local goal reached")
    a, b = Decision(*args), _decision_of(*args)
    assert type(b) is Decision
    assert vars(a).keys() == vars(b).keys() == {f.name for f in dataclasses.fields(Decision)}
    for f in dataclasses.fields(Decision):
        assert getattr(a, f.name) is getattr(b, f.name)
    assert not b.done and Decision(*(("reached",) + args[1:])).done
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.index = 0
