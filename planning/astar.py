"""Exact 8-connected A* on occupancy grids, compiled with numba.

Moves: straight cost 1, diagonal cost sqrt(2), no corner cutting (a diagonal move needs both
orthogonal neighbours traversable). Entering cell ``n`` costs ``step * m[n]`` with the multiplier

``m[n] = 1 + cost_map[n] + (unknown_cost if n is unknown and unknown == "penalised" else 0)``.

Since ``m >= 1`` the octile distance is an admissible, consistent heuristic, so the first time the
goal leaves the open list its cost is optimal. Occupied cells (value >= 50) are never traversable;
unknown cells follow the ``unknown`` policy: ``"blocked"``, ``"free"`` or ``"penalised"``.

When every step costs its plain length (no cost map, no unknown penalty) the search runs as jump
point search (Harabor and Grastien 2011) in its no-corner-cutting form: straight scans stop where a
side cell is open but the cell behind it is blocked (a forced neighbour), diagonal scans stop where a
straight scan finds something, and diagonal moves have no forced neighbours. It returns the same
optimal lengths as plain A* while pushing only jump points on the heap. Every other case runs
plain A* over all eight neighbours.

The search reuses preallocated work arrays between calls (stamped with a generation counter so
nothing is cleared per query); the compiled kernel holds the GIL, so calls never overlap. Nothing
derived from a grid is kept between calls: passability is rebuilt by the compiled call (well under
a microsecond on small maps, cheaper than checking the cells for changes), so grids edited in place
are always searched as they are now. :func:`astar_on_passable` searches a passability its owner
keeps current instead (the exploration costmap), and with its bit rows and columns also kept, its
straight scans test 64 cells per step: the same jump points, so the same paths.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.extending import intrinsic

from chainscout.core.errors import GoalOccupied, NoPathFound, OutsideMap, StartOccupied
from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Path, filled

SQRT2 = math.sqrt(2.0)
UNKNOWN_POLICIES = ("blocked", "free", "penalised")
_POLICY_CODE = {"blocked": 0, "free": 1, "penalised": 2}
_UNIFORM_LO = {"blocked": 0, "free": -128}  # lowest traversable cell value per uniform policy
_INF = math.inf
_clock = time.perf_counter

__all__ = [
    "UNKNOWN_POLICIES",
    "astar",
    "astar_on_passable",
    "astar_world",
    "cost_to_go",
    "octile_distance",
    "warm_up",
]


# ------------------------------------------------------------------------------------------------
# compiled kernel
# ------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _heap_push(hf, hg, hn, size, f, g, n):
    """Sift ``(f, g, n)`` up from slot ``size``; ties on f go to the larger g (deeper node)."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if f < hf[p] or (f == hf[p] and g > hg[p]):
            hf[i] = hf[p]
            hg[i] = hg[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    hf[i] = f
    hg[i] = g
    hn[i] = n


@njit(cache=True, inline="always", error_model="numpy")
def _heap_pop(hf, hg, hn, size):
    """Remove the root of a heap of ``size`` entries (``size`` > 0); return the new size."""
    size -= 1
    if size == 0:
        return 0
    lf = hf[size]
    lg = hg[size]
    ln = hn[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        b = left
        right = left + 1
        if right < size and (
            hf[right] < hf[left] or (hf[right] == hf[left] and hg[right] > hg[left])
        ):
            b = right
        if hf[b] < lf or (hf[b] == lf and hg[b] > lg):
            hf[i] = hf[b]
            hg[i] = hg[b]
            hn[i] = hn[b]
            i = b
        else:
            break
    hf[i] = lf
    hg[i] = lg
    hn[i] = ln
    return size


@njit(cache=True, error_model="numpy")
def _heap_compact(hf, hg, hn, size, g, closed, gen):
    """Drop stale entries (closed nodes, superseded costs) and rebuild the heap; return its size."""
    k = 0
    for i in range(size):
        n = hn[i]
        if closed[n] != gen and hg[i] == g[n]:
            hf[k] = hf[i]
            hg[k] = hg[i]
            hn[k] = n
            k += 1
    size = 0
    for i in range(k):
        f = hf[i]
        gg = hg[i]
        n = hn[i]
        _heap_push(hf, hg, hn, size, f, gg, n)
        size += 1
    return size


@njit(cache=True)
def _search(
    occ, rows, cols, start, goal, lo, unk_cost, cm, has_cm, max_cost,
    g, parent, seen, closed, hf, hg, hn, gen,
):  # fmt: skip
    """Best-first search from ``start``: A* to ``goal``, or plain Dijkstra when ``goal < 0``.

    ``occ`` holds int8 cell values; a cell is traversable when ``lo <= v < 50`` (``lo`` is 0 when
    unknown cells are blocked, -128 otherwise). ``unk_cost`` is added to the multiplier of unknown
    cells (0 unless penalised). The heap is lazy (a node may sit in it more than once; stale
    entries are skipped) and is compacted when full. Returns ``(found, expanded)``; ``g`` and
    ``parent`` are valid where ``seen == gen``, final where ``closed == gen``.
    """
    sqrt2 = 1.4142135623730951
    dsq = sqrt2 - 1.0
    use_h = goal >= 0
    weighted = has_cm or unk_cost > 0.0
    cap = hn.shape[0]
    gr = 0
    gc = 0
    if use_h:
        gr = goal // cols
        gc = goal - gr * cols
    g[start] = 0.0
    seen[start] = gen
    parent[start] = -1
    h0 = 0.0
    if use_h:
        sr = start // cols
        ar = abs(sr - gr)
        ac = abs(start - sr * cols - gc)
        h0 = max(ar, ac) + dsq * min(ar, ac)
    hf[0] = h0
    hg[0] = 0.0
    hn[0] = start
    size = 1
    expanded = 0
    while size > 0:
        n = hn[0]
        gn = hg[0]
        size = _heap_pop(hf, hg, hn, size)
        if closed[n] == gen:
            continue
        if gn > max_cost:
            break
        closed[n] = gen
        expanded += 1
        if n == goal:
            return True, expanded
        if size + 8 > cap:
            size = _heap_compact(hf, hg, hn, size, g, closed, gen)
        r = n // cols
        c = n - r * cols
        # orthogonal neighbours first: their passability also gates the diagonals (no corner cut)
        up = r > 0 and lo <= occ[n - cols] < 50
        dn = r < rows - 1 and lo <= occ[n + cols] < 50
        lf = c > 0 and lo <= occ[n - 1] < 50
        rt = c < cols - 1 and lo <= occ[n + 1] < 50
        for k in range(8):
            if k == 0:
                if not up:
                    continue
                m = n - cols
                step = 1.0
                rr = r - 1
                cc = c
            elif k == 1:
                if not dn:
                    continue
                m = n + cols
                step = 1.0
                rr = r + 1
                cc = c
            elif k == 2:
                if not lf:
                    continue
                m = n - 1
                step = 1.0
                rr = r
                cc = c - 1
            elif k == 3:
                if not rt:
                    continue
                m = n + 1
                step = 1.0
                rr = r
                cc = c + 1
            elif k == 4:
                if not (up and lf):
                    continue
                m = n - cols - 1
                step = sqrt2
                rr = r - 1
                cc = c - 1
            elif k == 5:
                if not (up and rt):
                    continue
                m = n - cols + 1
                step = sqrt2
                rr = r - 1
                cc = c + 1
            elif k == 6:
                if not (dn and lf):
                    continue
                m = n + cols - 1
                step = sqrt2
                rr = r + 1
                cc = c - 1
            else:
                if not (dn and rt):
                    continue
                m = n + cols + 1
                step = sqrt2
                rr = r + 1
                cc = c + 1
            v = occ[m]
            if k >= 4 and not (lo <= v < 50):
                continue
            if closed[m] == gen:
                continue
            if weighted:
                mult = 1.0
                if has_cm:
                    mult += cm[m]
                if v < 0:
                    mult += unk_cost
                gm = gn + step * mult
            else:
                gm = gn + step
            if seen[m] == gen and gm >= g[m]:
                continue
            seen[m] = gen
            g[m] = gm
            parent[m] = n
            fm = gm
            if use_h:
                ar = abs(rr - gr)
                ac = abs(cc - gc)
                if ar > ac:
                    fm = gm + ar + dsq * ac
                else:
                    fm = gm + ac + dsq * ar
            _heap_push(hf, hg, hn, size, fm, gm, m)
            size += 1
    return False, expanded


@njit(cache=True, inline="always", error_model="numpy")
def _build_passable(occ, lo, out):
    """Passability (1/0) of every cell of the 2-D ``occ``, padded by one blocked cell each side."""
    rows, cols = occ.shape
    w = cols + 2
    out[:w] = 0
    out[(rows + 1) * w :] = 0
    for r in range(rows):
        base = (r + 1) * w
        out[base] = 0
        out[base + w - 1] = 0
        for c in range(cols):
            v = occ[r, c]
            out[base + 1 + c] = 1 if (lo <= v and v < 50) else 0


@njit(cache=True, inline="always", error_model="numpy")
def _scan(pas, i, d, s, goal):
    """Straight jump from padded index ``i`` by step ``d`` (sides at +-``s``); -1 if it dies."""
    while True:
        i += d
        if pas[i] == 0:
            return -1
        if i == goal:
            return i
        # pas holds 0/1, so "open side, blocked behind it" is a > b; | avoids unpredictable branches
        if (pas[i - s] > pas[i - s - d]) | (pas[i + s] > pas[i + s - d]):
            return i


@njit(cache=True, inline="always", error_model="numpy")
def _scan_diag(pas, i, dv, dh, goal, w):
    """Diagonal jump by ``dv + dh`` (``dv`` = +-w rows, ``dh`` = +-1 cols); -1 if it dies."""
    d = dv + dh
    while True:
        if (pas[i + dv] & pas[i + dh] & pas[i + d]) == 0:
            return -1
        i += d
        if i == goal:
            return i
        if _scan(pas, i, dv, 1, goal) >= 0 or _scan(pas, i, dh, w, goal) >= 0:
            return i


@njit(cache=True, inline="always", error_model="numpy")
def _relax_jump(m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen):
    if m < 0 or closed[m] == gen:
        return size
    dsq = 0.41421356237309515
    mr = m // w
    mc = m - mr * w
    ar = abs(mr - r)
    ac = abs(mc - c)
    gm = gn + (ar + dsq * ac if ar > ac else ac + dsq * ar)
    if seen[m] == gen and gm >= g[m]:
        return size
    seen[m] = gen
    g[m] = gm
    parent[m] = n
    ar = abs(mr - gr)
    ac = abs(mc - gc)
    fm = gm + (ar + dsq * ac if ar > ac else ac + dsq * ar)
    _heap_push(hf, hg, hn, size, fm, gm, m)
    return size + 1


@njit(cache=True, inline="always", error_model="numpy")
def _jps(pas, w, start, goal, g, parent, seen, closed, hf, hg, hn, gen):
    """Jump point search on padded passability ``pas`` (row stride ``w``); ``(found, expanded)``."""
    dsq = 0.41421356237309515
    gr = goal // w
    gc = goal - gr * w
    sr = start // w
    sc = start - sr * w
    g[start] = 0.0
    seen[start] = gen
    parent[start] = -1
    ar = abs(sr - gr)
    ac = abs(sc - gc)
    hf[0] = max(ar, ac) + dsq * min(ar, ac)
    hg[0] = 0.0
    hn[0] = start
    size = 1
    cap = hn.shape[0]
    expanded = 0
    while size > 0:
        n = hn[0]
        gn = hg[0]
        size = _heap_pop(hf, hg, hn, size)
        if closed[n] == gen:
            continue
        closed[n] = gen
        expanded += 1
        if n == goal:
            return True, expanded
        if size + 16 > cap:
            size = _heap_compact(hf, hg, hn, size, g, closed, gen)
        r = n // w
        c = n - r * w
        p = parent[n]
        if p < 0:  # the start: all eight directions
            for dv in (-w, 0, w):
                for dh in (-1, 0, 1):
                    if dv != 0 and dh != 0:
                        m = _scan_diag(pas, n, dv, dh, goal, w)
                    elif dv != 0:
                        m = _scan(pas, n, dv, 1, goal)
                    elif dh != 0:
                        m = _scan(pas, n, dh, w, goal)
                    else:
                        continue
                    size = _relax_jump(
                        m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
            continue
        pr = p // w
        pc = p - pr * w
        dv = ((r > pr) - (r < pr)) * w
        dh = (c > pc) - (c < pc)
        if dv != 0 and dh != 0:  # diagonal arrival: natural neighbours only
            m = _scan(pas, n, dv, 1, goal)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            m = _scan(pas, n, dh, w, goal)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            m = _scan_diag(pas, n, dv, dh, goal, w)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
        else:  # straight arrival: keep going, plus each forced side and the diagonal past it
            d = dv + dh
            s = 1 if dv != 0 else w
            m = _scan(pas, n, d, s, goal)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            for side in (-s, s):
                if pas[n + side] > pas[n + side - d]:
                    if dv != 0:
                        m = _scan(pas, n, side, w, goal)
                        m2 = _scan_diag(pas, n, dv, side, goal, w)
                    else:
                        m = _scan(pas, n, side, 1, goal)
                        m2 = _scan_diag(pas, n, side, dh, goal, w)
                    size = _relax_jump(
                        m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
                    size = _relax_jump(
                        m2, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
    return False, expanded


@njit(cache=True, inline="always", error_model="numpy")
def _trace_jumps(parent, goal, w):
    """Cells ``(K, 2)`` (unpadded, start first) through the jump points to ``goal``.

    Returns the cells, the number of straight steps and the number of diagonal steps.
    """
    k = 1
    n = goal
    n_straight = 0
    n_diag = 0
    while parent[n] >= 0:
        p = parent[n]
        ar = abs(n // w - p // w)
        ac = abs(n % w - p % w)
        k += max(ar, ac)
        if ar == ac:
            n_diag += ar
        else:
            n_straight += max(ar, ac)
        n = p
    out = np.empty((k, 2), np.int64)
    i = k - 1
    n = goal
    r = n // w
    c = n % w
    out[i, 0] = r - 1
    out[i, 1] = c - 1
    while parent[n] >= 0:
        p = parent[n]
        pr = p // w
        pc = p % w
        sr = (pr > r) - (pr < r)
        sc = (pc > c) - (pc < c)
        while r != pr or c != pc:
            r += sr
            c += sc
            i -= 1
            out[i, 0] = r - 1
            out[i, 1] = c - 1
        n = p
    return out, n_straight, n_diag


@njit(cache=True, error_model="numpy")
def _jps_query(occ, lo, start, goal, res, ox, oy, pas, fbuf, ibuf, gen, build=True):
    """Endpoint check, passability, search, path and cell centres (grid yaw 0) in one call.

    ``occ`` is the 2-D grid, ``start``/``goal`` are unpadded flat indices already in bounds;
    ``fbuf``/``ibuf`` hold the work arrays laid out as in :class:`_Workspace`. With ``build``
    False, ``pas`` already holds the padded passability of ``occ`` for ``lo`` (kept current by
    its owner) and is only read. Returns ``(status, expanded, length_cells, cells, points)``:
    status 1 found, 0 not connected, -1 start or -2 goal not traversable (nothing searched).
    """
    cols = occ.shape[1]
    sr = start // cols
    sc = start - sr * cols
    gr = goal // cols
    gc = goal - gr * cols
    v = occ[sr, sc]
    if not (lo <= v and v < 50):
        return -1, 0, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    v = occ[gr, gc]
    if not (lo <= v and v < 50):
        return -2, 0, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    n = pas.shape[0]
    cap = 2 * n + 8
    g = fbuf[:n]
    hf = fbuf[n : n + cap]
    hg = fbuf[n + cap :]
    parent = ibuf[:n]
    seen = ibuf[n : 2 * n]
    closed = ibuf[2 * n : 3 * n]
    hn = ibuf[3 * n :]
    if build:
        _build_passable(occ, lo, pas)
    w = cols + 2
    sp = (sr + 1) * w + sc + 1
    gp = (gr + 1) * w + gc + 1
    found, expanded = _jps(pas, w, sp, gp, g, parent, seen, closed, hf, hg, hn, gen)
    if not found:
        return 0, expanded, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    cells, n_straight, n_diag = _trace_jumps(parent, gp, w)
    k = cells.shape[0]
    pts = np.empty((k, 2), np.float64)
    for i in range(k):
        pts[i, 0] = (cells[i, 1] + 0.5) * res + ox
        pts[i, 1] = (cells[i, 0] + 0.5) * res + oy
    return 1, expanded, n_straight + 1.4142135623730951 * n_diag, cells, pts


# ------------------------------------------------------------------------------------------------
# word-parallel straight scans (passability kept as bit rows and bit columns)
# ------------------------------------------------------------------------------------------------
# A straight jump reads one cell per step along a row or a column until a cell is blocked, is the
# goal, or has a forced neighbour. On a map that is mostly open (the optimistic map of an explorer,
# unknown cells free) the scans run for hundreds of cells, and a diagonal jump starts two of them
# at every step, so the scans are nearly all of a search's time. With the padded passability also
# held as 64-cell words, one word per row segment (``bits[R * nw + C // 64]``, bit ``C % 64``) and
# one per column segment (``bits[(H + 2) * nw + C * nh + R // 64]``, bit ``R % 64``), a scan tests
# 64 cells per step for the same stop rule: the first cell past the start that is blocked, is the
# goal, or has a side cell open whose predecessor along the scan is blocked. The jump points, hence
# the search and its path, are the same; the owner of the passability keeps the words current.

_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U63 = np.uint64(63)
_UALL = np.uint64(0xFFFFFFFFFFFFFFFF)


@intrinsic
def _ctz(typingctx, x):
    """Trailing zero bits of a non-zero uint64 (LLVM ``cttz``)."""
    if x != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], llvm_ir.Constant(llvm_ir.IntType(1), 1))

    return types.int64(types.uint64), codegen


@intrinsic
def _clz(typingctx, x):
    """Leading zero bits of a non-zero uint64 (LLVM ``ctlz``)."""
    if x != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.ctlz(args[0], llvm_ir.Constant(llvm_ir.IntType(1), 1))

    return types.int64(types.uint64), codegen


def pas_bits_size(rows: int, cols: int) -> int:
    """Length of the uint64 word array holding the bit rows and bit columns of the padded
    passability of a ``rows x cols`` grid (see :func:`_put_pas`)."""
    nw = (cols + 2 + 63) >> 6
    nh = (rows + 2 + 63) >> 6
    return (rows + 2) * nw + (cols + 2) * nh


@njit(cache=True, inline="always", error_model="numpy")
def _put_pas(pas, bits, w, h2, k, v):
    """``pas[k] = v`` (0/1, padded flat index ``k``, row stride ``w``, ``h2`` padded rows) and
    the same bit in the row and column words."""
    pas[k] = v
    nw = (w + 63) >> 6
    nh = (h2 + 63) >> 6
    r = k // w
    c = k - r * w
    i = r * nw + (c >> 6)
    j = h2 * nw + c * nh + (r >> 6)
    mr = _U1 << np.uint64(c & 63)
    mc = _U1 << np.uint64(r & 63)
    if v:
        bits[i] |= mr
        bits[j] |= mc
    else:
        bits[i] &= ~mr
        bits[j] &= ~mc


@njit(cache=True, error_model="numpy")
def _bits_of(pas, bits, h2, w):
    """All row and column words from the padded passability ``pas`` (``h2`` rows, stride ``w``)."""
    nw = (w + 63) >> 6
    nh = (h2 + 63) >> 6
    bits[:] = 0
    cb = h2 * nw
    for r in range(h2):
        base = r * w
        rw = r * nw
        col = cb + (r >> 6)
        mc = np.uint64(r & 63)
        acc = _U0
        for c in range(w):
            v = np.uint64(pas[base + c])
            acc |= v << np.uint64(c & 63)
            bits[col + c * nh] |= v << mc
            if (c & 63) == 63:
                bits[rw + (c >> 6)] = acc
                acc = _U0
        if (w & 63) != 0:
            bits[rw + (w >> 6)] = acc


@njit(cache=True, inline="always", error_model="numpy")
def _line_fwd(bits, line, sa, sb, x0, gx):
    """First position past ``x0`` (increasing) on the bit line starting at word ``line`` that is
    blocked, is ``gx`` or has a forced neighbour on the side lines ``sa``/``sb``; -1 if blocked."""
    k = (x0 + 1) >> 6
    keep = _UALL << np.uint64((x0 + 1) & 63)
    ca = _U0
    cb = _U0
    if k > 0:
        ca = bits[sa + k - 1] >> _U63
        cb = bits[sb + k - 1] >> _U63
    while True:
        lw = bits[line + k]
        aw = bits[sa + k]
        bw = bits[sb + k]
        stop = ~lw | (aw & ~((aw << _U1) | ca)) | (bw & ~((bw << _U1) | cb))
        if (gx >> 6) == k:
            stop |= _U1 << np.uint64(gx & 63)
        stop &= keep
        if stop != _U0:
            b = _ctz(stop)
            if (lw >> np.uint64(b)) & _U1:
                return (k << 6) + b
            return -1
        keep = _UALL
        ca = aw >> _U63
        cb = bw >> _U63
        k += 1


@njit(cache=True, inline="always", error_model="numpy")
def _line_bwd(bits, line, sa, sb, x0, gx, nwords):
    """:func:`_line_fwd` towards decreasing positions (lines of ``nwords`` words)."""
    k = (x0 - 1) >> 6
    keep = _UALL >> np.uint64(63 - ((x0 - 1) & 63))
    ca = _U0
    cb = _U0
    if k + 1 < nwords:
        ca = bits[sa + k + 1] << _U63
        cb = bits[sb + k + 1] << _U63
    while True:
        lw = bits[line + k]
        aw = bits[sa + k]
        bw = bits[sb + k]
        stop = ~lw | (aw & ~((aw >> _U1) | ca)) | (bw & ~((bw >> _U1) | cb))
        if (gx >> 6) == k:
            stop |= _U1 << np.uint64(gx & 63)
        stop &= keep
        if stop != _U0:
            b = 63 - _clz(stop)
            if (lw >> np.uint64(b)) & _U1:
                return (k << 6) + b
            return -1
        keep = _UALL
        ca = aw << _U63
        cb = bw << _U63
        k -= 1


@njit(cache=True, inline="always", error_model="numpy")
def _scan_row(bits, r, c, dh, gr, gc, nw):
    """Straight scan along padded row ``r`` from column ``c`` by ``dh`` (+-1) on the bit rows:
    the column it stops at, or -1 (goal at padded ``(gr, gc)``)."""
    gx = gc if gr == r else -1
    if dh > 0:
        return _line_fwd(bits, r * nw, (r - 1) * nw, (r + 1) * nw, c, gx)
    return _line_bwd(bits, r * nw, (r - 1) * nw, (r + 1) * nw, c, gx, nw)


@njit(cache=True, inline="always", error_model="numpy")
def _scan_col(bits, r, c, sv, gr, gc, nh, cb):
    """:func:`_scan_row` along padded column ``c`` by ``sv`` (+-1 rows) on the bit columns
    (from word ``cb`` on): the row it stops at, or -1."""
    gx = gr if gc == c else -1
    if sv > 0:
        return _line_fwd(bits, cb + c * nh, cb + (c - 1) * nh, cb + (c + 1) * nh, r, gx)
    return _line_bwd(bits, cb + c * nh, cb + (c - 1) * nh, cb + (c + 1) * nh, r, gx, nh)


@njit(cache=True, inline="always", error_model="numpy")
def _scan_bits(bits, i, d, goal, w, h2):
    """:func:`_scan` from padded index ``i`` by ``d`` (+-1 along a row, +-``w`` along a column)
    on the bit rows and columns: the same cell, or -1."""
    r = i // w
    c = i - r * w
    gr = goal // w
    gc = goal - gr * w
    nw = (w + 63) >> 6
    if d == 1 or d == -1:
        x = _scan_row(bits, r, c, d, gr, gc, nw)
        return -1 if x < 0 else r * w + x
    nh = (h2 + 63) >> 6
    x = _scan_col(bits, r, c, 1 if d > 0 else -1, gr, gc, nh, h2 * nw)
    return -1 if x < 0 else x * w + c


@njit(cache=True, inline="always", error_model="numpy")
def _row_bit(bits, nw, r, c):
    """Passability (0/1) of padded cell ``(r, c)`` from the bit rows."""
    return (bits[r * nw + (c >> 6)] >> np.uint64(c & 63)) & _U1


@njit(cache=True, inline="always", error_model="numpy")
def _scan_diag_bits(pas, bits, i, dv, dh, goal, w, h2):
    """:func:`_scan_diag` on the bit rows and columns only: the corner and target cells of each
    step are read from the row words the straight scans read next, instead of from ``pas``
    (a diagonal walks a new row of it at every step). The same cell, or -1."""
    nw = (w + 63) >> 6
    nh = (h2 + 63) >> 6
    cb = h2 * nw
    r = i // w
    c = i - r * w
    gr = goal // w
    gc = goal - gr * w
    sv = 1 if dv > 0 else -1
    while True:
        rn = r + sv
        cn = c + dh
        if (
            _row_bit(bits, nw, rn, c) & _row_bit(bits, nw, r, cn) & _row_bit(bits, nw, rn, cn)
        ) == _U0:
            return -1
        r = rn
        c = cn
        if r == gr and c == gc:
            return r * w + c
        if (
            _scan_col(bits, r, c, sv, gr, gc, nh, cb) >= 0
            or _scan_row(bits, r, c, dh, gr, gc, nw) >= 0
        ):
            return r * w + c


@njit(cache=True, inline="always", error_model="numpy")
def _jps_bits(pas, bits, w, h2, start, goal, g, parent, seen, closed, hf, hg, hn, gen):
    """:func:`_jps` with the straight scans on the bit rows and columns ``bits`` of ``pas``
    (``h2`` padded rows): the same jump points in the same order, so the same search."""
    # A copy of _jps's loop with the other scans, on purpose: one body choosing its scans by a
    # test on ``bits`` made the plain queries of `bench astar` 6-15 % slower.
    dsq = 0.41421356237309515
    gr = goal // w
    gc = goal - gr * w
    sr = start // w
    sc = start - sr * w
    g[start] = 0.0
    seen[start] = gen
    parent[start] = -1
    ar = abs(sr - gr)
    ac = abs(sc - gc)
    hf[0] = max(ar, ac) + dsq * min(ar, ac)
    hg[0] = 0.0
    hn[0] = start
    size = 1
    cap = hn.shape[0]
    expanded = 0
    while size > 0:
        n = hn[0]
        gn = hg[0]
        size = _heap_pop(hf, hg, hn, size)
        if closed[n] == gen:
            continue
        closed[n] = gen
        expanded += 1
        if n == goal:
            return True, expanded
        if size + 16 > cap:
            size = _heap_compact(hf, hg, hn, size, g, closed, gen)
        r = n // w
        c = n - r * w
        p = parent[n]
        if p < 0:  # the start: all eight directions
            for dv in (-w, 0, w):
                for dh in (-1, 0, 1):
                    if dv != 0 and dh != 0:
                        m = _scan_diag_bits(pas, bits, n, dv, dh, goal, w, h2)
                    elif dv != 0:
                        m = _scan_bits(bits, n, dv, goal, w, h2)
                    elif dh != 0:
                        m = _scan_bits(bits, n, dh, goal, w, h2)
                    else:
                        continue
                    size = _relax_jump(
                        m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
            continue
        pr = p // w
        pc = p - pr * w
        dv = ((r > pr) - (r < pr)) * w
        dh = (c > pc) - (c < pc)
        if dv != 0 and dh != 0:  # diagonal arrival: natural neighbours only
            m = _scan_bits(bits, n, dv, goal, w, h2)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            m = _scan_bits(bits, n, dh, goal, w, h2)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            m = _scan_diag_bits(pas, bits, n, dv, dh, goal, w, h2)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
        else:  # straight arrival: keep going, plus each forced side and the diagonal past it
            d = dv + dh
            s = 1 if dv != 0 else w
            m = _scan_bits(bits, n, d, goal, w, h2)
            size = _relax_jump(
                m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
            )
            for side in (-s, s):
                if pas[n + side] > pas[n + side - d]:
                    if dv != 0:
                        m = _scan_bits(bits, n, side, goal, w, h2)
                        m2 = _scan_diag_bits(pas, bits, n, dv, side, goal, w, h2)
                    else:
                        m = _scan_bits(bits, n, side, goal, w, h2)
                        m2 = _scan_diag_bits(pas, bits, n, side, dh, goal, w, h2)
                    size = _relax_jump(
                        m, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
                    size = _relax_jump(
                        m2, n, r, c, gn, w, gr, gc, g, parent, seen, closed, hf, hg, hn, size, gen
                    )
    return False, expanded


@njit(cache=True, error_model="numpy")
def _jps_query_bits(occ, start, goal, res, ox, oy, pas, bits, fbuf, ibuf, gen):
    """:func:`_jps_query` with unknown cells free on the kept passability ``pas`` and its bit
    rows and columns ``bits`` (both current, only read): the same status, path and cells."""
    cols = occ.shape[1]
    sr = start // cols
    sc = start - sr * cols
    gr = goal // cols
    gc = goal - gr * cols
    if occ[sr, sc] >= 50:
        return -1, 0, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    if occ[gr, gc] >= 50:
        return -2, 0, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    n = pas.shape[0]
    cap = 2 * n + 8
    g = fbuf[:n]
    hf = fbuf[n : n + cap]
    hg = fbuf[n + cap :]
    parent = ibuf[:n]
    seen = ibuf[n : 2 * n]
    closed = ibuf[2 * n : 3 * n]
    hn = ibuf[3 * n :]
    w = cols + 2
    h2 = occ.shape[0] + 2
    sp = (sr + 1) * w + sc + 1
    gp = (gr + 1) * w + gc + 1
    found, expanded = _jps_bits(pas, bits, w, h2, sp, gp, g, parent, seen, closed, hf, hg, hn, gen)
    if not found:
        return 0, expanded, 0.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.float64)
    cells, n_straight, n_diag = _trace_jumps(parent, gp, w)
    k = cells.shape[0]
    pts = np.empty((k, 2), np.float64)
    for i in range(k):
        pts[i, 0] = (cells[i, 1] + 0.5) * res + ox
        pts[i, 1] = (cells[i, 0] + 0.5) * res + oy
    return 1, expanded, n_straight + 1.4142135623730951 * n_diag, cells, pts


@njit(cache=True)
def _trace(parent, goal, cols):
    """Cells ``(K, 2)`` start-first by walking parents from ``goal``; plus #straight, #diagonal."""
    k = 0
    n = goal
    while n >= 0:
        k += 1
        n = parent[n]
    out = np.empty((k, 2), np.int64)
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
    return out, n_straight, n_diag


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

    __slots__ = (
        "n", "fbuf", "ibuf", "g", "parent", "seen", "closed", "hn", "hf", "hg", "pas", "gen",
    )  # fmt: skip

    def __init__(self, n: int):
        self.n = n
        # lazy heap: at most one live entry per node, so 2n + 8 slots leave room to compact.
        # Two flat buffers (float: g | hf | hg, int32: parent | seen | closed | hn) keep the
        # compiled call's argument list short; the named arrays are views into them.
        cap = 2 * n + 8
        self.fbuf = np.empty(n + 2 * cap, np.float64)
        self.ibuf = np.zeros(3 * n + cap, np.int32)
        self.g = self.fbuf[:n]
        self.hf = self.fbuf[n : n + cap]
        self.hg = self.fbuf[n + cap :]
        self.parent = self.ibuf[:n]
        self.seen = self.ibuf[n : 2 * n]
        self.closed = self.ibuf[2 * n : 3 * n]
        self.hn = self.ibuf[3 * n :]
        self.pas = np.empty(n, np.uint8)
        self.gen = 0

    def next_gen(self) -> int:
        self.gen += 1
        if self.gen >= 2**31 - 1:
            self.seen[:] = 0
            self.closed[:] = 0
            self.gen = 1
        return self.gen


_WORKSPACES: dict[int, _Workspace] = {}

# Path is a frozen dataclass whose generated __init__ only stores its six fields, one guarded
# attribute write each; filling the instance dict directly gives the same object in half the time
# (a measurable share of a small query). Used only while Path keeps exactly that shape.
_PATH_FIELDS = ("cells", "points", "length_cells", "length_m", "expanded", "time_s")
_DIRECT_PATH = (
    tuple(f.name for f in dataclasses.fields(Path)) == _PATH_FIELDS
    and not hasattr(Path, "__post_init__")
    and "__slots__" not in Path.__dict__
)


def _make_path(cells, points, length_cells, length_m, expanded, time_s) -> Path:
    if not _DIRECT_PATH:
        return Path(cells, points, length_cells, length_m, expanded, time_s)
    return filled(
        Path,
        cells=cells,
        points=points,
        length_cells=length_cells,
        length_m=length_m,
        expanded=expanded,
        time_s=time_s,
    )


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
    try:
        ok = math.isfinite(unknown_cost) and unknown_cost >= 0
    except TypeError:
        ok = False
    if not ok:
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
    if type(rc) is tuple and len(rc) == 2 and type(rc[0]) is int and type(rc[1]) is int:
        r, c = rc  # the common case, without an array round trip
    else:
        a = _cell_array(rc, what)
        r, c = int(a[0]), int(a[1])
    rows, cols = grid.data.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise OutsideMap(f"{what} cell (row={r}, col={c}) is outside the {rows}x{cols} grid")
    return r, c


def _cell_array(rc, what: str) -> np.ndarray:
    if isinstance(rc, bool) or (isinstance(rc, (tuple, list)) and any(type(v) is bool for v in rc)):
        raise ValueError(f"{what} must be an integer cell (row, col), got {rc!r}")
    a = np.asarray(rc)
    if a.shape != (2,) or not np.issubdtype(a.dtype, np.integer):
        if a.shape == (2,) and np.issubdtype(a.dtype, np.floating) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise ValueError(f"{what} must be an integer cell (row, col), got {rc!r}")
    return a


def _check_endpoint(grid: OccupancyGrid, rc, what: str, policy: int, err) -> int:
    r, c = _cell(grid, rc, what)
    v = int(grid.data.item(r, c))
    if v >= 50:
        raise err(f"{what} cell (row={r}, col={c}) is occupied")
    if v < 0 and policy == 0:
        raise err(f"{what} cell (row={r}, col={c}) is unknown and unknown cells are blocked")
    return r * grid.data.shape[1] + c


def _centres(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    """Cell centres, m; same numbers as ``grid.cell_to_world`` with a shortcut for yaw = 0."""
    ox, oy, yaw = grid.origin
    if yaw != 0.0:
        return grid.cell_to_world(cells)
    res = grid.resolution
    out = np.empty((cells.shape[0], 2))
    out[:, 0] = (cells[:, 1] + 0.5) * res + ox
    out[:, 1] = (cells[:, 0] + 0.5) * res + oy
    return out


def _run(grid, s, goal, policy, unknown_cost, cm, has_cm, max_cost):
    ws = _workspace(grid.data.size)
    gen = ws.next_gen()
    found, expanded = _search(
        grid.data.reshape(-1), grid.rows, grid.cols, s, goal,
        0 if policy == 0 else -128, float(unknown_cost) if policy == 2 else 0.0,
        cm, has_cm, max_cost, ws.g, ws.parent, ws.seen, ws.closed, ws.hf, ws.hg, ws.hn, gen,
    )  # fmt: skip
    return found, expanded, ws


def warm_up() -> None:
    """Load (or compile, once per machine) the search kernel so later calls time only the search."""
    tiny = OccupancyGrid(np.zeros((2, 2), np.int8))
    astar(tiny, (0, 0), (1, 1))
    astar(tiny, (0, 0), (1, 1), method="astar")
    pas = np.zeros(16, np.uint8)
    _build_passable(tiny.data, -128, pas)
    astar_on_passable(tiny, pas, (0, 0), (1, 1))
    bits = np.zeros(pas_bits_size(2, 2), np.uint64)
    _bits_of(pas, bits, 4, 4)
    astar_on_passable(tiny, pas, (0, 0), (1, 1), bits)
    _put_pas(pas, bits, 4, 4, 5, 1)
    cost_to_go(tiny, (0, 0))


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
    method: str = "auto",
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
    method : {"auto", "jps", "astar"}
        ``"auto"`` runs jump point search when all step costs are plain lengths (no cost map and
        no unknown penalty) and A* otherwise; ``"astar"`` forces A* over all neighbours; ``"jps"``
        demands jump point search and is refused for weighted costs. Both are exact.

    Returns
    -------
    Path
        Cells start-first, their centres (m), the octile length in cells and metres (geometric,
        not the weighted cost), nodes expanded (jump points under jump point search) and the
        search wall time (s).

    Raises
    ------
    OutsideMap, StartOccupied, GoalOccupied, NoPathFound
        Typed failures; ``ValueError`` for malformed arguments.
    """
    t0 = _clock()
    data = grid.data
    rows, cols = data.shape
    # Fast path for the common query (uniform costs, plain int cells inside the map): everything
    # the compiled call checks itself (endpoint traversability) is not re-checked here, and any
    # other argument form goes through the full validation below, which raises the typed errors.
    lo = _UNIFORM_LO.get(unknown) if type(unknown) is str else None
    if (
        lo is not None
        and cost_map is None
        and (method == "auto" or method == "jps")
        and type(unknown_cost) is float
        and 0.0 <= unknown_cost < _INF
        and type(start) is tuple
        and type(goal) is tuple
        and len(start) == 2
        and len(goal) == 2
    ):
        sr, sc = start
        gr, gc = goal
        if (
            type(sr) is int
            and type(sc) is int
            and type(gr) is int
            and type(gc) is int
            and 0 <= sr < rows
            and 0 <= sc < cols
            and 0 <= gr < rows
            and 0 <= gc < cols
            and (sr != gr or sc != gc)
        ):
            s = sr * cols + sc
            gl = gr * cols + gc
            ox, oy, yaw = grid.origin
            res = grid.resolution
            n = (rows + 2) * (cols + 2)
            ws = _WORKSPACES.get(n) or _workspace(n)
            status, expanded, length, cells, points = _jps_query(
                data, lo, s, gl, res, ox, oy, ws.pas, ws.fbuf, ws.ibuf, ws.next_gen()
            )
            if status == 1:
                if yaw != 0.0:
                    points = grid.cell_to_world(cells)
                return _make_path(cells, points, length, length * res, expanded, _clock() - t0)
            if status == 0:
                raise _not_connected(s, gl, cols)
            # an endpoint is not traversable: the full path below raises the matching error
    return _astar_checked(grid, start, goal, unknown, unknown_cost, cost_map, method, t0)


def astar_on_passable(
    grid: OccupancyGrid,
    pas: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    bits: np.ndarray | None = None,
) -> Path | None:
    """:func:`astar` with ``unknown="free"`` on ``grid`` whose padded passability ``pas`` the
    caller keeps current (see :meth:`planning.costmap.InflationCostmap.passability`).

    The same jump point search on the same passability as :func:`astar` builds, so the same
    path; it only skips rebuilding the passability of every cell per query. With ``bits``, the
    passability's bit rows and columns kept current with it (:func:`pas_bits_size` words, as
    :meth:`planning.costmap.InflationCostmap.passability_bits`), its straight scans test 64
    cells per step (the same jump points, so the same search and path). Returns None when
    an endpoint is not traversable or outside the map, or when the grid is rotated (call
    :func:`astar` for its typed error or its general path); raises :class:`NoPathFound` as
    :func:`astar` does when the endpoints are not connected.
    """
    t0 = _clock()
    data = grid.data
    rows, cols = data.shape
    sr, sc = start
    gr, gc = goal
    ox, oy, yaw = grid.origin
    n = (rows + 2) * (cols + 2)
    if (
        yaw != 0.0
        or pas.shape[0] != n
        or not (0 <= sr < rows and 0 <= sc < cols and 0 <= gr < rows and 0 <= gc < cols)
        or (sr == gr and sc == gc)
    ):
        return None
    s = sr * cols + sc
    gl = gr * cols + gc
    res = grid.resolution
    ws = _WORKSPACES.get(n) or _workspace(n)
    if bits is not None and bits.shape[0] == pas_bits_size(rows, cols):
        status, expanded, length, cells, points = _jps_query_bits(
            data, s, gl, res, ox, oy, pas, bits, ws.fbuf, ws.ibuf, ws.next_gen()
        )
    else:
        status, expanded, length, cells, points = _jps_query(
            data, -128, s, gl, res, ox, oy, pas, ws.fbuf, ws.ibuf, ws.next_gen(), False
        )
    if status == 1:
        return _make_path(cells, points, length, length * res, expanded, _clock() - t0)
    if status == 0:
        raise _not_connected(s, gl, cols)
    return None


def _not_connected(s: int, gl: int, cols: int) -> NoPathFound:
    return NoPathFound(
        f"no path from (row={s // cols}, col={s % cols}) to "
        f"(row={gl // cols}, col={gl % cols}): they are not connected"
    )


def _astar_checked(grid, start, goal, unknown, unknown_cost, cost_map, method, t0) -> Path:
    """:func:`astar` with every argument validated (any argument form, any cost model)."""
    policy = _policy(unknown, unknown_cost)
    cm, has_cm = _cost_array(grid, cost_map)
    uniform = not has_cm and (policy != 2 or unknown_cost == 0.0)
    if method not in ("auto", "jps", "astar"):
        raise ValueError(f"method must be 'auto', 'jps' or 'astar', got {method!r}")
    if method == "jps" and not uniform:
        raise ValueError("method='jps' needs uniform step costs (no cost_map, no unknown penalty)")
    s = _check_endpoint(grid, start, "start", policy, StartOccupied)
    gl = _check_endpoint(grid, goal, "goal", policy, GoalOccupied)
    rows, cols = grid.data.shape
    if s == gl:
        cells = np.array([[s // cols, s % cols]], dtype=np.int64)
        return Path(cells, grid.cell_to_world(cells), 0.0, 0.0, 1, time.perf_counter() - t0)
    if uniform and method != "astar":
        ws = _workspace((rows + 2) * (cols + 2))
        ox, oy, yaw = grid.origin
        status, expanded, length, cells, points = _jps_query(
            grid.data, 0 if policy == 0 else -128, s, gl, grid.resolution, ox, oy,
            ws.pas, ws.fbuf, ws.ibuf, ws.next_gen(),
        )  # fmt: skip
        if status != 1:
            raise _not_connected(s, gl, cols)
        if yaw != 0.0:
            points = grid.cell_to_world(cells)
    else:
        found, expanded, ws = _run(grid, s, gl, policy, unknown_cost, cm, has_cm, math.inf)
        if not found:
            raise _not_connected(s, gl, cols)
        cells, n_straight, n_diag = _trace(ws.parent, gl, cols)
        points = _centres(grid, cells)
        length = float(n_straight + SQRT2 * n_diag)
    return Path(
        cells,
        points,
        length,
        float(length * grid.resolution),
        int(expanded),
        time.perf_counter() - t0,
    )


def astar_world(grid: OccupancyGrid, start_xy, goal_xy, **kw) -> Path:
    """:func:`astar` between world points ``(x, y)`` in metres (mapped with ``world_to_cell``).

    Raises
    ------
    ValueError
        A point is not two finite numbers.
    OutsideMap
        A point lies outside the grid.
    """
    cells = []
    for name, xy in (("start", start_xy), ("goal", goal_xy)):
        p = np.asarray(xy, dtype=float)
        text = ", ".join(f"{v:.3f}" for v in p.ravel())
        if p.shape != (2,) or not np.isfinite(p).all():
            raise ValueError(f"{name} point ({text}) must be two finite numbers (x, y) in m")
        rc = grid.world_to_cell(p)
        if not grid.in_bounds(rc):
            raise OutsideMap(f"{name} point ({text}) m is outside the map")
        cells.append((int(rc[0]), int(rc[1])))
    return astar(grid, cells[0], cells[1], **kw)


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
    _, _, ws = _run(grid, s, -1, policy, unknown_cost, cm, has_cm, float(max_cost))
    out = np.empty(grid.data.size, np.float64)
    _final_costs(ws.g, ws.seen, ws.closed, ws.gen, out)
    return out.reshape(grid.shape)
