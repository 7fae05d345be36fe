"""Property tests: A* and cost_to_go against scipy's Dijkstra on an explicitly built graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from chainscout.core.errors import NoPathFound
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.planning.astar import astar, cost_to_go

SQ2 = math.sqrt(2.0)


def _reference_graph(data, policy, unknown_cost, cm):
    """Edge list of the 8-connected, no-corner-cutting grid graph with entry costs."""
    rows, cols = data.shape
    passable = data < 50
    if policy == "blocked":
        passable &= data >= 0
    mult = 1.0 + (cm if cm is not None else 0.0)
    if policy == "penalised":
        mult = mult + np.where(data < 0, unknown_cost, 0.0)
    mult = np.broadcast_to(mult, data.shape)
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if not passable[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if dr == dc == 0:
                        continue
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < rows and 0 <= cc < cols) or not passable[rr, cc]:
                        continue
                    if dr and dc and not (passable[r + dr, c] and passable[r, c + dc]):
                        continue
                    src.append(r * cols + c)
                    dst.append(rr * cols + cc)
                    w.append((SQ2 if dr and dc else 1.0) * mult[rr, cc])
    n = rows * cols
    return csr_matrix((w, (src, dst)), shape=(n, n)), passable


def _path_cost(path_cells, data, policy, unknown_cost, cm):
    cost = 0.0
    for a, b in zip(path_cells[:-1], path_cells[1:], strict=True):
        step = SQ2 if (a[0] != b[0] and a[1] != b[1]) else 1.0
        m = 1.0 + (cm[b[0], b[1]] if cm is not None else 0.0)
        if policy == "penalised" and data[b[0], b[1]] < 0:
            m += unknown_cost
        cost += step * m
    return cost


@st.composite
def problems(draw):
    rows = draw(st.integers(1, 9))
    cols = draw(st.integers(1, 9))
    p_occ = draw(st.floats(0.0, 0.5))
    p_unk = draw(st.floats(0.0, 0.4))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    u = rng.random((rows, cols))
    data = np.where(u < p_occ, OCCUPIED, np.where(u < p_occ + p_unk, UNKNOWN, FREE))
    policy = draw(st.sampled_from(["blocked", "free", "penalised"]))
    unknown_cost = draw(st.floats(0.0, 6.0))
    cm = None
    if draw(st.booleans()):
        cm = rng.random((rows, cols)) * draw(st.floats(0.0, 5.0))
        cm[rng.random((rows, cols)) < 0.5] = 0.0
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    data[start] = FREE
    data[goal] = FREE
    return data.astype(np.int8), policy, unknown_cost, cm, start, goal


@settings(max_examples=300, deadline=None)
@given(problems(), st.sampled_from(["auto", "astar", "jps"]))
def test_astar_cost_equals_dijkstra(problem, method):
    data, policy, unknown_cost, cm, start, goal = problem
    if method == "jps" and (cm is not None or (policy == "penalised" and unknown_cost > 0)):
        method = "astar"  # jump point search is only defined for uniform step costs
    grid = OccupancyGrid(data)
    graph, passable = _reference_graph(data, policy, unknown_cost, cm)
    cols = data.shape[1]
    ref = dijkstra(graph, directed=True, indices=start[0] * cols + start[1])
    best = ref[goal[0] * cols + goal[1]]
    if not np.isfinite(best):
        with pytest.raises(NoPathFound):
            astar(grid, start, goal, unknown=policy, unknown_cost=unknown_cost, cost_map=cm)
        return
    p = astar(
        grid, start, goal, unknown=policy, unknown_cost=unknown_cost, cost_map=cm, method=method
    )
    cells = p.cells
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    assert all(passable[r, c] for r, c in cells)
    steps = np.abs(np.diff(cells, axis=0))
    assert (steps.max(axis=1) == 1).all() if len(cells) > 1 else True
    for a, b in zip(cells[:-1], cells[1:], strict=True):
        if a[0] != b[0] and a[1] != b[1]:
            assert passable[a[0], b[1]] and passable[b[0], a[1]], "corner cut"
    cost = _path_cost(cells, data, policy, unknown_cost, cm)
    assert cost == pytest.approx(best, rel=1e-9, abs=1e-9)
    n_diag = int((steps.sum(axis=1) == 2).sum()) if len(cells) > 1 else 0
    assert p.length_cells == pytest.approx(len(cells) - 1 - n_diag + SQ2 * n_diag, abs=1e-12)
    if cm is None and policy != "penalised":
        assert p.length_cells == pytest.approx(best, rel=1e-12, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(problems(), st.sampled_from([math.inf, 0.0, 1.5, 4.0]))
def test_cost_to_go_equals_dijkstra(problem, max_cost):
    data, policy, unknown_cost, cm, start, _ = problem
    grid = OccupancyGrid(data)
    graph, _ = _reference_graph(data, policy, unknown_cost, cm)
    cols = data.shape[1]
    ref = dijkstra(graph, directed=True, indices=start[0] * cols + start[1]).reshape(data.shape)
    ref[ref > max_cost] = np.inf
    got = cost_to_go(
        grid, start, unknown=policy, unknown_cost=unknown_cost, cost_map=cm, max_cost=max_cost
    )
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-9)
