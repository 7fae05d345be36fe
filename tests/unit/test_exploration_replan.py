"""Incremental re-planning of the exploratory A* (goal known): the kept route is reused only
while it is as short as a fresh search on the map as known now."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import NoPathFound
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.types import Pose2D
from chainscout.estimation.mapping import MapUpdate
from chainscout.planning.astar import astar
from chainscout.planning.exploration import (
    ExplorationParams,
    ExploratoryAStar,
    follow_path,
)

RES = 0.1
SQRT2 = math.sqrt(2.0)


def _pose(cell):
    return Pose2D((cell[1] + 0.5) * RES, (cell[0] + 0.5) * RES, 0.0)


def _octile(cells):
    d = np.abs(np.diff(cells, axis=0))
    diag = int(np.count_nonzero((d[:, 0] == 1) & (d[:, 1] == 1)))
    return (len(d) - diag) + SQRT2 * diag


def _cells(mask):
    return np.ascontiguousarray(np.argwhere(mask), dtype=np.int64).reshape(-1, 2)


def _change(known, new, protect):
    """Set ``known`` to ``new`` with the ``protect`` cells free; the matching MapUpdate."""
    for r, c in protect:
        new[r, c] = FREE
    occ_now, occ_was = new >= 50, known >= 50
    upd = MapUpdate(
        _cells(occ_now & ~occ_was),
        _cells((new == FREE) & (known != FREE)),
        _cells((new == UNKNOWN) & (known != UNKNOWN)),
        0,
    )
    known[:] = new
    return upd


def _run(seed, radius, use_updates, steps=400):
    """Drive a robot along the planner's paths while the known map changes at random: cells are
    revealed around the robot, new obstacles appear and some obstacles are cleared (what a
    log-odds map does with noise). At every re-plan, the rest of the kept route must be exactly
    as long as a fresh A* from the robot on the current planning grid."""
    rng = np.random.default_rng(seed)
    n = 60
    density = 0.18 if radius == 0 else 0.03
    true = np.where(rng.random((n, n)) < density, OCCUPIED, FREE).astype(np.int8)
    start, goal = (2, 2), (n - 3, n - 3)
    for r, c in (start, goal):
        true[r - 1 : r + 2, c - 1 : c + 2] = FREE
    known = np.full((n, n), UNKNOWN, np.int8)
    pl = ExploratoryAStar(
        ExplorationParams(scan_range=0.6, robot_radius=radius, goal_tolerance=0.0)
    )
    goal_xy = ((goal[1] + 0.5) * RES, (goal[0] + 0.5) * RES)
    cur = start
    checked = 0
    rr, cc = np.mgrid[:n, :n]
    for _ in range(steps):
        new = known.copy()
        near = (rr - cur[0]) ** 2 + (cc - cur[1]) ** 2 <= 8**2
        new[near] = true[near]
        if rng.random() < 0.3:  # a new obstacle, anywhere
            r, c = rng.integers(0, n, size=2)
            new[r, c] = OCCUPIED
        occ = np.argwhere(new >= 50)
        if len(occ) and rng.random() < 0.5:  # an obstacle cleared (cells get cheaper)
            r, c = occ[rng.integers(len(occ))]
            new[r, c] = FREE
        around_goal = [(goal[0] + a, goal[1] + b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
        upd = _change(known, new, protect=[cur, *around_goal])
        grid = OccupancyGrid(known.copy(), RES)
        dec = pl.step(grid, _pose(cur), goal_xy, update=upd if use_updates else None)
        if dec.done:
            break
        if dec.replanned:
            try:
                fresh = astar(pl.planning_grid(grid, cur), cur, goal, unknown="free")
            except NoPathFound:
                fresh = None  # every way to the goal is walled off: the robot explores
            if fresh is not None:
                route = pl.route.cells
                j = int(np.flatnonzero((route == cur).all(axis=1))[0])
                assert _octile(route[j:]) == pytest.approx(fresh.length_cells, abs=1e-9)
                checked += 1
        k, _ = follow_path(dec.path, dec.index, 1)
        cur = (int(dec.path.cells[k, 0]), int(dec.path.cells[k, 1]))
    return checked, pl


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("radius", [0.0, 0.15])
def test_kept_route_is_as_short_as_a_fresh_search_after_random_changes(seed, radius):
    checked, pl = _run(seed, radius, use_updates=seed % 2 == 0)
    assert checked >= 5  # the property was exercised, not skipped
    assert pl.searches >= checked // 4


def test_cleared_obstacles_are_what_triggers_the_fresh_check():
    # with obstacles cleared at random, some re-plans keep an open route that a fresh search
    # has to confirm (or replace): the verification path runs
    verified = sum(_run(seed, 0.0, use_updates=True)[1].verified for seed in range(6))
    assert verified > 0


def test_explorer_reaches_the_goal_on_a_small_map_with_an_optimal_final_route():
    from chainscout.simulation.astar_experiment import AstarExperimentParams, run_astar_experiment

    rep = run_astar_experiment(
        AstarExperimentParams(
            maps=2,
            seed=3,
            rows=40,
            cols=40,
            range=4.0,
            beams=90,
            methods="full_astar,explore_known",
        )
    )
    runs = [r for r in rep["runs"] if r["method"] == "explore_known"]
    assert [r["status"] for r in runs] == ["reached", "reached"]
    for r in runs:
        assert r["length_m"] >= r["optimal_m"] - 1e-9
        assert r["ratio"] < 3.0
        assert r["planning_time_per_100m_optimal_s"] == pytest.approx(
            100.0 * r["planning_time_s"] / r["optimal_m"]
        )


def _twin_run(seed, radius, steps=300):
    """The same random map changes as :func:`_run`, fed to two planners: one stepped as usual
    (steps that keep their path take the compiled check), one through the full step only."""
    from chainscout.planning.exploration import GridExplorer

    rng = np.random.default_rng(seed)
    n = 60
    density = 0.18 if radius == 0 else 0.03
    true = np.where(rng.random((n, n)) < density, OCCUPIED, FREE).astype(np.int8)
    start, goal = (2, 2), (n - 3, n - 3)
    for r, c in (start, goal):
        true[r - 1 : r + 2, c - 1 : c + 2] = FREE
    known = np.full((n, n), UNKNOWN, np.int8)
    params = ExplorationParams(scan_range=0.6, robot_radius=radius, goal_tolerance=0.05)
    fast, full = ExploratoryAStar(params), ExploratoryAStar(params)
    goal_xy = np.array([(goal[1] + 0.5) * RES, (goal[0] + 0.5) * RES])
    cur = start
    rr, cc = np.mgrid[:n, :n]
    quiet = 0
    for _ in range(steps):
        new = known.copy()
        near = (rr - cur[0]) ** 2 + (cc - cur[1]) ** 2 <= 8**2
        new[near] = true[near]
        if rng.random() < 0.3:
            r, c = rng.integers(0, n, size=2)
            new[r, c] = OCCUPIED
        occ = np.argwhere(new >= 50)
        if len(occ) and rng.random() < 0.5:
            r, c = occ[rng.integers(len(occ))]
            new[r, c] = FREE
        around_goal = [(goal[0] + a, goal[1] + b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
        upd = _change(known, new, protect=[cur, *around_goal])
        grid = OccupancyGrid(known.copy(), RES)
        a = fast.step(grid, _pose(cur), goal_xy, update=upd)
        b = GridExplorer.step(full, grid, _pose(cur), goal_xy, update=upd)
        assert (a.status, a.local_goal, a.index, a.replanned, a.reason) == (
            b.status,
            b.local_goal,
            b.index,
            b.replanned,
            b.reason,
        )
        if a.done:
            break
        np.testing.assert_array_equal(a.path.cells, b.path.cells)
        quiet += not a.replanned
        k, _ = follow_path(a.path, a.index, 1)
        cur = (int(a.path.cells[k, 0]), int(a.path.cells[k, 1]))
    assert fast._trail == full._trail
    np.testing.assert_array_equal(fast.inflated(grid), full.inflated(grid))
    return quiet, a


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("radius", [0.0, 0.15])
def test_compiled_quiet_step_decides_as_the_full_step(seed, radius):
    quiet, last = _twin_run(seed, radius)
    assert quiet >= 10  # steps that kept their path were compared, not only re-plans


def test_quiet_step_leaves_the_goal_tolerance_boundary_to_the_full_step():
    # robot exactly at the tolerance from the goal: the compiled check must not decide it
    from chainscout.planning.exploration import _quiet_step

    pidx = np.full((5, 5), -1, np.int32)
    pidx[2, :] = np.arange(5)
    data = np.zeros((5, 5), np.int8)
    none = np.zeros((0, 2), np.int64)
    fp = np.zeros((1, 2), np.int64)
    goal = np.array([4.5, 2.5])
    from chainscout.planning.costmap import InflationCostmap

    cm = InflationCostmap((5, 5), 0.0)
    cm.rebuild(OccupancyGrid(data.copy(), 1.0))
    arrays = (False, cm._buf, none, none)

    def call(fp, new, tol2, reach):
        qf = np.array([4.5, 2.5, tol2])
        qi = np.array([2, 4, 5, 2, 4, reach], np.int64)
        return _quiet_step(pidx, data, fp, new, goal, 1.5, 2.5, 0.0, 0.0, 1.0, qf, qi, 0, *arrays)

    tol = 3.0
    assert call(fp, none, (tol * (1.0 + 1e-9) + 1e-12) ** 2, 0)[0] == -1  # distance == tolerance
    assert call(fp, none, 2.9**2, 0) == (1, 2, 1, False)
    # a new obstacle whose footprint covers a path cell ahead (outside the lift) cuts the path
    fp3 = np.array([[a, c] for a in (-1, 0, 1) for c in (-1, 0, 1)], np.int64)
    wall = np.array([[1, 3]], np.int64)
    assert call(fp3, wall, 1.0, 0)[0] == -1
    # ... unless the robot's own footprint box lifts it (known free, within reach)
    assert call(fp3, wall, 1.0, 3)[0] == 1


def test_quiet_step_applies_the_update_as_the_costmap_would():
    from chainscout.planning.costmap import InflationCostmap
    from chainscout.planning.exploration import _quiet_step

    rng = np.random.default_rng(2)
    before = rng.choice([FREE, OCCUPIED, UNKNOWN], size=(20, 30), p=[0.6, 0.1, 0.3]).astype(np.int8)
    before[:5, :] = FREE  # around the path row; no obstacle is cleared (that case is queued)
    after = before.copy()
    after[rng.random(after.shape) < 0.05] = OCCUPIED
    unk = (before == UNKNOWN) & (rng.random(after.shape) < 0.3)
    after[unk] = FREE
    after[:5, :] = FREE
    upd = _change(before.copy(), after.copy(), protect=[])
    known = OccupancyGrid(after, RES)
    ref, got = InflationCostmap(after.shape, 1.5), InflationCostmap(after.shape, 1.5)
    for cm in (ref, got):
        cm.rebuild(OccupancyGrid(before, RES))
    ref.queue(upd)
    ref.sync(known)
    pidx = np.full(after.shape, -1, np.int32)
    pidx[2, :] = np.arange(30)
    qf, qi = np.array([29.5, 2.5, 0.01]), np.array([2, 29, 30, 2, 29, 1], np.int64)
    out = _quiet_step(
        pidx, after, got.footprint, upd.newly_occupied, np.array([29.5, 2.5]),
        0.15, 0.25, 0.0, 0.0, RES, qf, qi, 0, True, got._buf, upd.newly_free, upd.newly_unknown,
    )  # fmt: skip
    assert out == (1, 2, 1, True)
    assert len(upd.newly_occupied) > 5 and len(upd.newly_free) > 5
    np.testing.assert_array_equal(got.mask, ref.mask)
    np.testing.assert_array_equal(got._plan, ref._plan)
    np.testing.assert_array_equal(got.passability(known), ref.passability(known))
    np.testing.assert_array_equal(got.passability_bits, ref.passability_bits)
    assert got.relaxations == ref.relaxations


def test_search_on_the_kept_passability_matches_astar_on_the_planning_grid():
    from chainscout.planning.astar import astar_on_passable
    from chainscout.planning.costmap import InflationCostmap

    rng = np.random.default_rng(7)
    found = 0
    for _ in range(30):
        data = rng.choice([FREE, OCCUPIED, UNKNOWN], size=(40, 50), p=[0.6, 0.08, 0.32])
        grid = OccupancyGrid(data.astype(np.int8), RES)
        cm = InflationCostmap(grid.shape, 1.5)
        cm.rebuild(grid)
        free = np.argwhere(cm.planning_grid(grid).data < 50)
        s, g = (tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=2))
        pas = cm.passability(grid, s)
        try:
            ref = astar(cm.planning_view(grid, s), s, g, unknown="free")
        except NoPathFound:
            with pytest.raises(NoPathFound):
                astar_on_passable(grid, pas, s, g)
            with pytest.raises(NoPathFound):
                astar_on_passable(grid, pas, s, g, cm.passability_bits)
            continue
        got = astar_on_passable(grid, pas, s, g)
        # the same search with its straight scans on the kept bit rows and columns
        words = astar_on_passable(grid, pas, s, g, cm.passability_bits)
        if s == g:
            assert got is None and words is None
            continue
        found += 1
        for p in (got, words):
            np.testing.assert_array_equal(p.cells, ref.cells)
            np.testing.assert_array_equal(p.points, ref.points)
            assert p.length_cells == ref.length_cells and p.expanded == ref.expanded
    assert found >= 10
