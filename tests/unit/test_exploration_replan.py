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
