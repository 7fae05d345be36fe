"""Exact 8-connected A* on occupancy grids, compiled with numba.

Moves: straight cost 1, diagonal cost sqrt(2), no corner cutting (a diagonal move needs both
orthogonal neighbours traversable). Entering cell ``n`` costs ``step * m[n]`` with the multiplier

``m[n] = 1 + cost_map[n] + (unknown_cost if n is unknown and unknown == "penalised" else 0)``.

Since ``m >= 1`` the octile distance is an admissible, consistent heuristic, so the first time the
goal leaves the open list its cost is optimal. Occupied cells (value >= 50) are never traversable;
unknown cells follow the ``unknown`` policy: ``"blocked"``, ``"free"`` or ``"penalised"``.

The search reuses preallocated work arrays between calls (stamped with a generation counter so
nothing is cleared per query); the compiled kernel holds the GIL, so calls never overlap.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from core.errors import GoalOccupied, NoPathFound, OutsideMap, StartOccupied
from core.grid import OccupancyGrid
from core.types import Path

SQRT2 = math.sqrt(2.0)
UNKNOWN_POLICIES = ("blocked", "free", "penalised")
_POLICY_CODE = {"blocked": 0, "free": 1, "penalised": 2}

__all__ = ["UNKNOWN_POLICIES", "astar", "astar_world", "cost_to_go", "octile_distance"]


# ------------------------------------------------------------------------------------------------
# compiled kernel
# ------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _passable(v, policy):
    # v: int8 cell value. Occupied >= 50; unknown < 0 is blocked only under policy 0.
    if v >= 50:
        return False
    if v < 0 and policy == 0:
        return False
    return True


@njit(cache=True, inline="always")
def _less(hf, hg, i, j):
    # Order by f, then prefer the deeper node (larger g) on ties: fewer expansions, same optimum.
    if hf[i] < hf[j]:
        return True
    if hf[i] == hf[j] and hg[i] > hg[j]:
        return True
    return False


@njit(cache=True, inline="always")
def _swap(hn, hf, hg, pos, i, j):
    ni = hn[i]
    nj = hn[j]
    hn[i] = nj
    hn[j] = ni
    tf = hf[i]
    hf[i] = hf[j]
    hf[j] = tf
    tg = hg[i]
    hg[i] = hg[j]
    hg[j] = tg
    pos[nj] = i
    pos[ni] = j


@njit(cache=True)
def _sift_up(hn, hf, hg, pos, i):
    while i > 0:
        p = (i - 1) >> 1
        if _less(hf, hg, i, p):
            _swap(hn, hf, hg, pos, i, p)
            i = p
        else:
            break


@njit(cache=True)
def _sift_down(hn, hf, hg, pos, i, size):
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        best = left
        right = left + 1
        if right < size and _less(hf, hg, right, left):
            best = right
        if _less(hf, hg, best, i):
            _swap(hn, hf, hg, pos, i, best)
            i = best
        else:
            break


@njit(cache=True)
def _search(
    occ,
    rows,
    cols,
    start,
    goal,
    policy,
    unk_cost,
    cm,
    has_cm,
    max_cost,
    g,
    parent,
    seen,
    closed,
    pos,
    hn,
    hf,
    hg,
    gen,
):
    """Best-first search from ``start``; A* towards ``goal`` or plain Dijkstra when ``goal < 0``.

    Returns ``(found, expanded)``. ``g``/``parent`` are valid where ``seen == gen``; a node is final
    where ``closed == gen``.
    """
    sqrt2 = 1.4142135623730951
    dsqrt = sqrt2 - 1.0
    use_h = goal >= 0
    gr = 0
    gc = 0
    if use_h:
        gr = goal // cols
        gc = goal % cols
    # neighbour offsets: 4 orthogonal first (their passability gates the diagonals)
    dr = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int32)
    dc = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int32)

    size = 0
    g[start] = 0.0
    parent[start] = -1
    seen[start] = gen
    h0 = 0.0
    if use_h:
        sr = start // cols
        sc = start % cols
        ar = abs(sr - gr)
        ac = abs(sc - gc)
        h0 = max(ar, ac) + dsqrt * min(ar, ac)
    hn[0] = start
    hf[0] = h0
    hg[0] = 0.0
    pos[start] = 0
    size = 1
    expanded = 0
    ok = np.zeros(4, dtype=np.bool_)
    while size > 0:
        n = hn[0]
        gn = hg[0]
        size -= 1
        if size > 0:
            hn[0] = hn[size]
            hf[0] = hf[size]
            hg[0] = hg[size]
            pos[hn[0]] = 0
            _sift_down(hn, hf, hg, pos, 0, size)
        if gn > max_cost:
            break
        closed[n] = gen
        expanded += 1
        if n == goal:
            return True, expanded
        r = n // cols
        c = n - r * cols
        for k in range(8):
            rr = r + dr[k]
            cc = c + dc[k]
            if k < 4:
                ok[k] = False
                if rr < 0 or rr >= rows or cc < 0 or cc >= cols:
                    continue
                m = rr * cols + cc
                if not _passable(occ[m], policy):
                    continue
                ok[k] = True
                step = 1.0
            else:
                # diagonal (dr, dc) needs (r+dr, c) and (r, c+dc): indices 0/1 and 2/3 in ok
                vert = 0 if dr[k] < 0 else 1
                horz = 2 if dc[k] < 0 else 3
                if not (ok[vert] and ok[horz]):
                    continue
                m = rr * cols + cc
                if not _passable(occ[m], policy):
                    continue
                step = sqrt2
            if closed[m] == gen:
                continue
            mult = 1.0
            if has_cm:
                mult += cm[m]
            if policy == 2 and occ[m] < 0:
                mult += unk_cost
            gm = gn + step * mult
            if seen[m] == gen:
                if gm >= g[m]:
                    continue
                g[m] = gm
                parent[m] = n
                i = pos[m]
                hf[i] = hf[i] - hg[i] + gm
                hg[i] = gm
                _sift_up(hn, hf, hg, pos, i)
            else:
                seen[m] = gen
                g[m] = gm
                parent[m] = n
                h = 0.0
                if use_h:
                    ar = abs(rr - gr)
                    ac = abs(cc - gc)
                    if ar > ac:
                        h = ar + dsqrt * ac
                    else:
                        h = ac + dsqrt * ar
                hn[size] = m
                hf[size] = gm + h
                hg[size] = gm
                pos[m] = size
                size += 1
                _sift_up(hn, hf, hg, pos, size - 1)
    return False, expanded


@njit(cache=True)
def _trace(parent, goal, cols, out):
    """Walk parents from ``goal``; fill ``out`` (K, 2) start-first; return K, #straight, #diag."""
    k = 0
    n = goal
    while n >= 0:
        k += 1
        n = parent[n]
    n = goal
    i = k - 1
    n_straight = 0
    n_diag = 0
    prev = -1
    while n >= 0:
        out[i, 0] = n // cols
        out[i, 1] = n % cols
        if prev >= 0:
            if (prev // cols != n // cols) and (prev % cols != n % cols):
                n_diag += 1
            else:
                n_straight += 1
        prev = n
        n = parent[n]
        i -= 1
    return k, n_straight, n_diag


@njit(cache=True)
def _final_costs(g, seen, closed, gen, out):
    for i in range(out.size):
        if closed[i] == gen and seen[i] == gen:
            out[i] = g[i]
        else:
            out[i] = np.inf


# ------------------------------------------------------------------------------------------------
# work arrays
# ------------------------------------------------------------------------------------------------


class _Workspace:
    """Per-size work arrays, valid across calls thanks to generation stamps."""

    __slots__ = ("n", "g", "parent", "seen", "closed", "pos", "hn", "hf", "hg", "path", "gen")

    def __init__(self, n: int):
        self.n = n
        self.g = np.empty(n, np.float64)
        self.parent = np.empty(n, np.int32)
        self.seen = np.zeros(n, np.int32)
        self.closed = np.zeros(n, np.int32)
        self.pos = np.empty(n, np.int32)
        self.hn = np.empty(n, np.int32)
        self.hf = np.empty(n, np.float64)
        self.hg = np.empty(n, np.float64)
        self.path = np.empty((n, 2), np.int64)
        self.gen = 0

    def next_gen(self) -> int:
        self.gen += 1
        if self.gen >= 2**31 - 1:
            self.seen[:] = 0
            self.closed[:] = 0
            self.gen = 1
        return self.gen


_WORKSPACES: dict[int, _Workspace] = {}
_EMPTY_COST = np.zeros(1, np.float64)


def _workspace(n: int) -> _Workspace:
    ws = _WORKSPACES.get(n)
    if ws is None:
        if len(_WORKSPACES) >= 8:  # bound memory when many map sizes pass through
            _WORKSPACES.clear()
        ws = _WORKSPACES[n] = _Workspace(n)
    return ws


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------


def _policy(unknown: str, unknown_cost: float) -> int:
    if unknown not in _POLICY_CODE:
        raise ValueError(f"unknown must be one of {UNKNOWN_POLICIES}, got {unknown!r}")
    if not (np.isfinite(unknown_cost) and unknown_cost >= 0):
        raise ValueError(f"unknown_cost must be finite and >= 0, got {unknown_cost!r}")
    return _POLICY_CODE[unknown]


def _cost_array(grid: OccupancyGrid, cost_map) -> tuple[np.ndarray, bool]:
    if cost_map is None:
        return _EMPTY_COST, False
    cm = np.asarray(cost_map, dtype=np.float64)
    if cm.shape != grid.shape:
        raise ValueError(f"cost_map shape {cm.shape} does not match the grid {grid.shape}")
    if not np.isfinite(cm).all():
        raise ValueError("cost_map must be finite")
    if (cm < 0).any():
        raise ValueError("cost_map must be >= 0")
    return np.ascontiguousarray(cm).ravel(), True


def _cell(grid: OccupancyGrid, rc, what: str) -> tuple[int, int]:
    a = np.asarray(rc)
    if a.shape != (2,) or not np.issubdtype(a.dtype, np.integer):
        if a.shape == (2,) and np.issubdtype(a.dtype, np.floating) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise ValueError(f"{what} must be an integer cell (row, col), got {rc!r}")
    r, c = int(a[0]), int(a[1])
    if not (0 <= r < grid.rows and 0 <= c < grid.cols):
        raise OutsideMap(
            f"{what} cell (row={r}, col={c}) is outside the {grid.rows}x{grid.cols} grid"
        )
    return r, c


def _check_endpoint(grid: OccupancyGrid, rc, what: str, policy: int, err) -> int:
    r, c = _cell(grid, rc, what)
    v = int(grid.data[r, c])
    if v >= 50:
        raise err(f"{what} cell (row={r}, col={c}) is occupied")
    if v < 0 and policy == 0:
        raise err(f"{what} cell (row={r}, col={c}) is unknown and unknown cells are blocked")
    return r * grid.cols + c


def octile_distance(a, b) -> float:
    """Octile distance between cells ``a`` and ``b`` (row, col), in cells."""
    dr = abs(int(a[0]) - int(b[0]))
    dc = abs(int(a[1]) - int(b[1]))
    return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)


# ------------------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------------------


def astar(
    grid: OccupancyGrid,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    unknown: str = "blocked",
    unknown_cost: float = 4.0,
    cost_map: np.ndarray | None = None,
) -> Path:
    """Least-cost 8-connected path between two cells.

    Parameters
    ----------
    grid : OccupancyGrid
        The map; occupied cells are never entered.
    start, goal : tuple of int
        Cells ``(row, col)``.
    unknown : {"blocked", "free", "penalised"}
        How unknown cells are treated; ``"penalised"`` adds ``unknown_cost`` to the multiplier.
    unknown_cost : float
        Extra cost multiplier (>= 0, dimensionless) for entering an unknown cell when penalised.
    cost_map : numpy.ndarray, optional
        ``(H, W)`` finite costs >= 0 (dimensionless); entering cell ``n`` costs
        ``step * (1 + cost_map[n])``.

    Returns
    -------
    Path
        Cells start-first, their centres (m), the octile length in cells and metres (geometric,
        not the weighted cost), nodes expanded and the search wall time (s).

    Raises
    ------
    OutsideMap, StartOccupied, GoalOccupied, NoPathFound
        Typed failures; ``ValueError`` for malformed arguments.
    """
    t0 = time.perf_counter()
    policy = _policy(unknown, unknown_cost)
    cm, has_cm = _cost_array(grid, cost_map)
    s = _check_endpoint(grid, start, "start", policy, StartOccupied)
    gl = _check_endpoint(grid, goal, "goal", policy, GoalOccupied)
    cols = grid.cols
    if s == gl:
        cells = np.array([[s // cols, s % cols]], dtype=np.int64)
        return Path(cells, grid.cell_to_world(cells), 0.0, 0.0, 1, time.perf_counter() - t0)
    ws = _workspace(grid.data.size)
    gen = ws.next_gen()
    found, expanded = _search(
        grid.data.reshape(-1),
        grid.rows,
        cols,
        s,
        gl,
        policy,
        float(unknown_cost),
        cm,
        has_cm,
        np.inf,
        ws.g,
        ws.parent,
        ws.seen,
        ws.closed,
        ws.pos,
        ws.hn,
        ws.hf,
        ws.hg,
        gen,
    )
    if not found:
        raise NoPathFound(
            f"no path from (row={s // cols}, col={s % cols}) to "
            f"(row={gl // cols}, col={gl % cols}) ({expanded} cells reachable)"
        )
    k, n_straight, n_diag = _trace(ws.parent, gl, cols, ws.path)
    cells = ws.path[:k].copy()
    length = n_straight + SQRT2 * n_diag
    return Path(
        cells,
        grid.cell_to_world(cells),
        float(length),
        float(length * grid.resolution),
        int(expanded),
        time.perf_counter() - t0,
    )


def astar_world(grid: OccupancyGrid, start_xy, goal_xy, **kw) -> Path:
    """:func:`astar` between world points ``(x, y)`` in metres (mapped with ``world_to_cell``)."""
    s = grid.world_to_cell(np.asarray(start_xy, dtype=float))
    g = grid.world_to_cell(np.asarray(goal_xy, dtype=float))
    if not grid.in_bounds(s):
        raise OutsideMap(f"start point {tuple(np.round(start_xy, 3))} m is outside the map")
    if not grid.in_bounds(g):
        raise OutsideMap(f"goal point {tuple(np.round(goal_xy, 3))} m is outside the map")
    return astar(grid, (int(s[0]), int(s[1])), (int(g[0]), int(g[1])), **kw)


def cost_to_go(
    grid: OccupancyGrid,
    source: tuple[int, int],
    *,
    unknown: str = "blocked",
    unknown_cost: float = 4.0,
    cost_map: np.ndarray | None = None,
    max_cost: float = math.inf,
) -> np.ndarray:
    """Least cost (cells, octile, weighted as in :func:`astar`) from ``source`` to every cell.

    Returns an ``(H, W)`` float array: ``inf`` where unreachable or beyond ``max_cost``; the source
    reads 0. Raises ``OutsideMap``/``StartOccupied`` for a bad source.
    """
    policy = _policy(unknown, unknown_cost)
    if not (max_cost >= 0):
        raise ValueError(f"max_cost must be >= 0, got {max_cost!r}")
    cm, has_cm = _cost_array(grid, cost_map)
    s = _check_endpoint(grid, source, "source", policy, StartOccupied)
    ws = _workspace(grid.data.size)
    gen = ws.next_gen()
    _search(
        grid.data.reshape(-1),
        grid.rows,
        grid.cols,
        s,
        -1,
        policy,
        float(unknown_cost),
        cm,
        has_cm,
        float(max_cost),
        ws.g,
        ws.parent,
        ws.seen,
        ws.closed,
        ws.pos,
        ws.hn,
        ws.hf,
        ws.hg,
        gen,
    )
    out = np.empty(grid.data.size, np.float64)
    _final_costs(ws.g, ws.seen, ws.closed, gen, out)
    return out.reshape(grid.shape)
