"""A*: exactness on every MovingAI scenario row, hand-checked small cases and typed errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import GoalOccupied, NoPathFound, OutsideMap, StartOccupied
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.mapio import load_movingai_map, load_movingai_scen
from chainscout.planning.astar import astar, astar_world, cost_to_go, octile_distance
from tests.conftest import data_path

SQ2 = math.sqrt(2.0)
MOVINGAI = [
    "den312d",
    "maze-32-32-2",
    "random-32-32-20",
    "room-64-64-8",
    "warehouse-10-20-10-2-1",
]


def _assert_valid(grid: OccupancyGrid, cells: np.ndarray) -> None:
    occ = grid.occupied_mask
    assert not occ[cells[:, 0], cells[:, 1]].any()
    d = np.abs(np.diff(cells, axis=0))
    assert (d.max(axis=1) == 1).all()
    diag = d.sum(axis=1) == 2
    a, b = cells[:-1][diag], cells[1:][diag]
    assert not (occ[a[:, 0], b[:, 1]] | occ[b[:, 0], a[:, 1]]).any()


def _grid(rows: list[str], resolution: float = 1.0) -> OccupancyGrid:
    """Rows top-first in the text are grid row 0 first: '#' occupied, '?' unknown, '.' free."""
    lut = {".": FREE, "#": OCCUPIED, "?": UNKNOWN}
    return OccupancyGrid(np.array([[lut[ch] for ch in r] for r in rows]), resolution)


@pytest.mark.parametrize("method", ["jps", "astar"])
@pytest.mark.parametrize("name", MOVINGAI)
def test_every_movingai_scenario_row_is_optimal(name, method):
    folder = data_path("movingai", name)
    grid = load_movingai_map(folder / f"{name}.map")
    scens = sorted(folder.glob("*.scen"))
    assert scens, f"no .scen files in {folder}"
    rows = 0
    worst = 0.0
    for scen in scens:
        for q in load_movingai_scen(scen):
            p = astar(grid, q.start_cell, q.goal_cell, method=method)
            err = abs(p.length_cells - q.optimal_length)
            worst = max(worst, err)
            assert err <= 1e-6, f"{scen.name}:{q.line}: {p.length_cells} vs {q.optimal_length}"
            assert tuple(p.cells[0]) == q.start_cell and tuple(p.cells[-1]) == q.goal_cell
            rows += 1
            if rows % 50 == 1:  # the full path is valid: unit steps, free cells, no corner cuts
                _assert_valid(grid, p.cells)
    assert rows >= 100
    assert worst < 1e-6


def test_open_grid_length_is_octile_and_path_is_valid():
    grid = OccupancyGrid(np.zeros((20, 30), np.int8), resolution=0.1, origin=(1.0, 2.0))
    p = astar(grid, (2, 3), (15, 25))
    assert p.length_cells == pytest.approx(22 - 13 + 13 * SQ2, abs=1e-12)
    assert p.length_m == pytest.approx(p.length_cells * 0.1, abs=1e-12)
    assert octile_distance((2, 3), (15, 25)) == pytest.approx(p.length_cells, abs=1e-12)
    steps = np.abs(np.diff(p.cells, axis=0))
    assert steps.max() == 1 and (steps.sum(axis=1) >= 1).all()
    np.testing.assert_allclose(p.points[0], [1.0 + 3.5 * 0.1, 2.0 + 2.5 * 0.1])
    np.testing.assert_allclose(p.points, grid.cell_to_world(p.cells))
    assert p.expanded >= 2 and p.time_s > 0  # jump points: start, the turn, the goal
    assert astar(grid, (2, 3), (15, 25), method="astar").expanded >= 23  # one per path cell


def test_no_corner_cutting():
    # The diagonal (0,0)->(1,1) is forbidden because (0,1) is occupied: path goes round via (1,0).
    grid = _grid([".#", ".."])
    p = astar(grid, (0, 0), (1, 1))
    assert p.cells.tolist() == [[0, 0], [1, 0], [1, 1]]
    assert p.length_cells == pytest.approx(2.0)
    # Two blocks touching only at a corner: the diagonal gap between them is closed.
    grid = _grid([".#", "#."])
    with pytest.raises(NoPathFound):
        astar(grid, (0, 0), (1, 1))


def test_wall_detour_length():
    grid = _grid(
        [
            ".....",
            ".###.",
            ".#...",
            ".#.#.",
            ".....",
        ]
    )
    p = astar(grid, (2, 2), (0, 0))
    # Every diagonal shortcut clips a wall corner, so both ways round are 8 straight steps:
    # (2,3)(2,4)(1,4)(0,4)..(0,0) or (3,2)(4,2)(4,1)(4,0)(3,0)..(0,0).
    assert p.length_cells == pytest.approx(8.0, abs=1e-12)
    assert octile_distance((2, 2), (0, 0)) == pytest.approx(2 * SQ2)
    for a, b in zip(p.cells[:-1], p.cells[1:], strict=True):
        if abs(a[0] - b[0]) == 1 and abs(a[1] - b[1]) == 1:
            assert grid.data[a[0], b[1]] == FREE and grid.data[b[0], a[1]] == FREE


def test_start_equals_goal():
    grid = OccupancyGrid(np.zeros((3, 3), np.int8), resolution=0.5)
    p = astar(grid, (1, 1), (1, 1))
    assert p.cells.tolist() == [[1, 1]]
    assert p.length_cells == 0.0 and p.length_m == 0.0
    np.testing.assert_allclose(p.points, [[0.75, 0.75]])


def test_typed_errors():
    grid = _grid(["..#", "?..", "..."])
    with pytest.raises(OutsideMap):
        astar(grid, (3, 0), (0, 0))
    with pytest.raises(OutsideMap):
        astar(grid, (0, 0), (0, -1))
    with pytest.raises(StartOccupied):
        astar(grid, (0, 2), (2, 2))
    with pytest.raises(GoalOccupied):
        astar(grid, (2, 2), (0, 2))
    with pytest.raises(StartOccupied, match="unknown"):
        astar(grid, (1, 0), (2, 2))
    assert astar(grid, (1, 0), (2, 2), unknown="free").length_cells == pytest.approx(1 + SQ2)
    with pytest.raises(ValueError, match="unknown must be"):
        astar(grid, (0, 0), (2, 2), unknown="maybe")
    with pytest.raises(ValueError, match="unknown_cost"):
        astar(grid, (0, 0), (2, 2), unknown="penalised", unknown_cost=-1.0)
    with pytest.raises(ValueError, match="integer cell"):
        astar(grid, (0.5, 0), (2, 2))
    with pytest.raises(NoPathFound):
        astar(_grid([".#.", ".#.", ".#."]), (0, 0), (0, 2))


def test_call_forms_and_edits_in_place_give_the_same_results():
    # int tuples take the short call path; lists, numpy cells and method="astar" the validated one
    grid = _grid(["....#...", ".##.#.#.", "....#.#.", "##....#.", "......#."], resolution=0.25)
    ref = astar(grid, (0, 0), (4, 7), method="astar")
    first = astar(grid, (0, 0), (4, 7))
    for s, g in [((0, 0), (4, 7)), ([0, 0], [4, 7]), (np.array([0, 0]), (np.int64(4), 7))]:
        p = astar(grid, s, g)
        np.testing.assert_array_equal(p.cells, first.cells)
        assert p.expanded == first.expanded
        assert p.length_cells == pytest.approx(ref.length_cells, abs=1e-12)
        assert p.length_m == pytest.approx(0.25 * ref.length_cells, abs=1e-12)
        np.testing.assert_allclose(p.points, grid.cell_to_world(p.cells), atol=1e-12)
        assert p.cells.dtype == np.int64 and p.points.dtype == np.float64
    # a start occupied and a goal outside: the start is reported first, as for any call form
    with pytest.raises(StartOccupied):
        astar(grid, (0, 4), (9, 9))
    # editing the cells in place is seen by the next call
    grid.data[3, 5] = OCCUPIED
    grid.data[4, 5] = OCCUPIED
    with pytest.raises(NoPathFound):
        astar(grid, (0, 0), (4, 7))
    grid.data[3, 5] = FREE
    assert astar(grid, (0, 0), (4, 7)).length_cells == pytest.approx(
        astar(grid, (0, 0), (4, 7), method="astar").length_cells, abs=1e-12
    )


def test_method_selection():
    grid = OccupancyGrid(np.zeros((6, 6), np.int8))
    jps = astar(grid, (0, 0), (5, 3))
    full = astar(grid, (0, 0), (5, 3), method="astar")
    assert jps.length_cells == pytest.approx(full.length_cells) == pytest.approx(2 + 3 * SQ2)
    assert jps.expanded < full.expanded  # only jump points reach the heap
    with pytest.raises(ValueError, match="uniform"):
        astar(grid, (0, 0), (5, 3), method="jps", cost_map=np.zeros((6, 6)))
    with pytest.raises(ValueError, match="uniform"):
        astar(grid, (0, 0), (5, 3), method="jps", unknown="penalised")
    with pytest.raises(ValueError, match="method"):
        astar(grid, (0, 0), (5, 3), method="dijkstra")


def test_cost_map_validation():
    grid = OccupancyGrid(np.zeros((4, 4), np.int8))
    with pytest.raises(ValueError, match="shape"):
        astar(grid, (0, 0), (3, 3), cost_map=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="finite"):
        astar(grid, (0, 0), (3, 3), cost_map=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=">= 0"):
        astar(grid, (0, 0), (3, 3), cost_map=-np.ones((4, 4)))


def test_cost_map_steers_path_around_expensive_cells():
    grid = OccupancyGrid(np.zeros((5, 9), np.int8))
    cm = np.zeros((5, 9))
    cm[1:4, 4] = 50.0  # a costly band across the straight line, cheap only at rows 0 and 4
    p = astar(grid, (2, 0), (2, 8), cost_map=cm)
    assert not any(cm[r, c] > 0 for r, c in p.cells)
    plain = astar(grid, (2, 0), (2, 8))
    assert plain.length_cells == pytest.approx(8.0)
    # round the band's end at (0,4) or (4,4): two octile legs of 2 + 2 sqrt2 each
    assert p.length_cells == pytest.approx(4 + 4 * SQ2, abs=1e-9)
    through = astar(grid, (2, 0), (2, 8), cost_map=np.where(cm > 0, 1.0, 0.0))
    assert through.length_cells == pytest.approx(8.0)  # cost 9 through beats 4 + 4 sqrt2 round


def test_unknown_policies():
    # A short corridor through unknown cells and a long detour through free ones.
    grid = _grid(
        [
            ".???.",
            ".###.",
            ".....",
        ]
    )
    blocked = astar(grid, (0, 0), (0, 4))
    assert blocked.length_cells == pytest.approx(8.0)  # down, along row 2, up; no corner cuts
    assert all(grid.data[r, c] != UNKNOWN for r, c in blocked.cells)
    free = astar(grid, (0, 0), (0, 4), unknown="free")
    assert free.length_cells == pytest.approx(4.0)
    # penalised: each unknown cell costs 1 + 4 = 5, so 3 * 5 + 1 = 16 > the 8-step detour
    pen = astar(grid, (0, 0), (0, 4), unknown="penalised", unknown_cost=4.0)
    assert pen.length_cells == pytest.approx(8.0)
    assert all(grid.data[r, c] != UNKNOWN for r, c in pen.cells)
    # 3 * 1.1 + 1 = 4.3 < 8: straight through
    cheap = astar(grid, (0, 0), (0, 4), unknown="penalised", unknown_cost=0.1)
    assert cheap.length_cells == pytest.approx(4.0)


def test_astar_world_converts_metres():
    grid = OccupancyGrid(np.zeros((10, 10), np.int8), resolution=0.5, origin=(-2.0, -1.0))
    p = astar_world(grid, (-1.9, -0.9), (2.9, 3.9))
    assert tuple(p.cells[0]) == (0, 0) and tuple(p.cells[-1]) == (9, 9)
    assert p.length_m == pytest.approx(9 * SQ2 * 0.5)
    with pytest.raises(OutsideMap):
        astar_world(grid, (-2.1, 0.0), (1.0, 1.0))
    with pytest.raises(OutsideMap):
        astar_world(grid, (0.0, 0.0), (3.1, 1.0))


def test_cost_to_go_matches_astar_and_marks_unreachable():
    grid = _grid(
        [
            "......#...",
            ".####.#...",
            "......#...",
        ]
    )
    d = cost_to_go(grid, (0, 0))
    assert d.shape == grid.shape
    assert d[0, 0] == 0.0
    assert np.isinf(d[:, 7:]).all() and np.isinf(d[grid.occupied_mask]).all()
    for rc in [(2, 5), (0, 5), (1, 5), (2, 0)]:
        assert d[rc] == pytest.approx(astar(grid, (0, 0), rc).length_cells, abs=1e-12)
    cut = cost_to_go(grid, (0, 0), max_cost=2.5)
    reach = np.isfinite(cut)
    assert reach.sum() == int((d <= 2.5).sum())
    np.testing.assert_allclose(cut[reach], d[reach])
    with pytest.raises(StartOccupied):
        cost_to_go(grid, (0, 6))
    with pytest.raises(OutsideMap):
        cost_to_go(grid, (5, 0))


def test_repeated_calls_do_not_leak_state():
    rng = np.random.default_rng(3)
    occ = rng.random((40, 40)) < 0.25
    occ[0, 0] = occ[39, 39] = False
    grid = OccupancyGrid.from_occupied(occ)
    d = cost_to_go(grid, (0, 0))
    for _ in range(3):
        for goal in [(39, 39), (20, 5), (0, 0)]:
            if np.isfinite(d[goal]) and not occ[goal]:
                assert astar(grid, (0, 0), goal).length_cells == pytest.approx(d[goal], abs=1e-9)


def test_heap_compaction_keeps_results_exact():
    # A heap of 40 slots on a 3 x 80 strip: every node is pushed at least once (240 pushes), so
    # the search only finishes if stale entries are compacted away, and must stay exact.
    from chainscout.planning.astar import _search, _Workspace

    rng = np.random.default_rng(5)
    rows, cols = 3, 80
    cm = rng.random((rows, cols)) * 3.0
    grid = OccupancyGrid(np.zeros((rows, cols), np.int8))
    ref = cost_to_go(grid, (1, 0), cost_map=cm)
    ws = _Workspace(rows * cols)
    cap = 40
    hf, hg, hn = np.empty(cap), np.empty(cap), np.empty(cap, np.int32)
    found, expanded = _search(
        grid.data.reshape(-1), rows, cols, cols, -1, 0, 0.0, cm.ravel(), True, np.inf,
        ws.g, ws.parent, ws.seen, ws.closed, hf, hg, hn, 1,
    )  # fmt: skip
    assert not found and expanded == rows * cols
    got = np.where(ws.closed == 1, ws.g, np.inf).reshape(rows, cols)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
