"""Jump point search with its straight scans on bit rows and columns of the passability: the same
searches as the cell-by-cell scans, and the costmap keeps the words current with the cells."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.estimation.mapping import MapUpdate
from chainscout.planning.astar import (
    _bits_of,
    _build_passable,
    _jps_query,
    _jps_query_bits,
    _put_pas,
    _workspace,
    pas_bits_size,
)
from chainscout.planning.costmap import InflationCostmap


def _words(pas, rows, cols):
    bits = np.zeros(pas_bits_size(rows, cols), np.uint64)
    _bits_of(pas, bits, rows + 2, cols + 2)
    return bits


def _random_grid(rng, rows, cols):
    dens = rng.random() * 0.45
    occ = rng.random((rows, cols)) < dens
    unk = rng.random((rows, cols)) < 0.3
    return np.where(occ, OCCUPIED, np.where(unk, UNKNOWN, FREE)).astype(np.int8)


# sizes on both sides of the 64-cell word boundaries (padded lines of 63..66 and 127..130 cells)
SIZES = [(1, 2), (3, 3), (61, 62), (62, 63), (63, 64), (64, 61), (126, 40), (40, 128), (90, 130)]


@pytest.mark.parametrize("rows,cols", SIZES)
def test_word_scans_search_as_the_cell_scans(rows, cols):
    rng = np.random.default_rng(rows * 1000 + cols)
    ws = _workspace((rows + 2) * (cols + 2))
    compared = 0
    for _ in range(12):
        occ = _random_grid(rng, rows, cols)
        pas = np.zeros((rows + 2) * (cols + 2), np.uint8)
        _build_passable(occ, -128, pas)
        bits = _words(pas, rows, cols)
        free = np.argwhere(occ < 50)
        if len(free) < 2:
            continue
        for _ in range(8):
            s, g = free[rng.integers(len(free), size=2)]
            si, gi = int(s[0] * cols + s[1]), int(g[0] * cols + g[1])
            if si == gi:
                continue
            ref = _jps_query(occ, -128, si, gi, 0.1, 1.0, -2.0, pas, ws.fbuf, ws.ibuf,
                             ws.next_gen(), False)  # fmt: skip
            got = _jps_query_bits(occ, si, gi, 0.1, 1.0, -2.0, pas, bits, ws.fbuf, ws.ibuf,
                                  ws.next_gen())  # fmt: skip
            assert got[:3] == ref[:3]
            np.testing.assert_array_equal(got[3], ref[3])
            np.testing.assert_array_equal(got[4], ref[4])
            compared += 1
    assert compared >= 20


def test_open_map_scans_cross_many_words():
    # a nearly empty map (the optimistic map of an explorer): scans run over several words
    rows, cols = 150, 200
    occ = np.full((rows, cols), UNKNOWN, np.int8)
    occ[70:80, 100] = OCCUPIED
    occ[20, 30:160] = OCCUPIED
    pas = np.zeros((rows + 2) * (cols + 2), np.uint8)
    _build_passable(occ, -128, pas)
    bits = _words(pas, rows, cols)
    ws = _workspace(pas.shape[0])
    for s, g in (((1, 1), (148, 198)), ((75, 99), (75, 101)), ((140, 5), (3, 190))):
        si, gi = s[0] * cols + s[1], g[0] * cols + g[1]
        ref = _jps_query(occ, -128, si, gi, 0.1, 0.0, 0.0, pas, ws.fbuf, ws.ibuf, ws.next_gen())
        got = _jps_query_bits(occ, si, gi, 0.1, 0.0, 0.0, pas, bits, ws.fbuf, ws.ibuf,
                              ws.next_gen())  # fmt: skip
        assert got[0] == 1 and got[:3] == ref[:3]
        np.testing.assert_array_equal(got[3], ref[3])


def test_put_pas_keeps_the_words_of_the_cells():
    rng = np.random.default_rng(3)
    rows, cols = 70, 130
    h2, w = rows + 2, cols + 2
    pas = np.zeros(h2 * w, np.uint8)
    bits = np.zeros(pas_bits_size(rows, cols), np.uint64)
    for _ in range(3000):
        r, c = rng.integers(1, h2 - 1), rng.integers(1, w - 1)
        _put_pas(pas, bits, w, h2, int(r * w + c), int(rng.integers(0, 2)))
    np.testing.assert_array_equal(bits, _words(pas, rows, cols))


@pytest.mark.parametrize("radius", [0.0, 1.5])
def test_costmap_keeps_the_words_current_through_updates_and_clears(radius):
    rng = np.random.default_rng(11)
    rows, cols = 50, 70
    known = _random_grid(rng, rows, cols)
    cm = InflationCostmap((rows, cols), radius)
    cm.rebuild(OccupancyGrid(known.copy(), 0.1))
    for step in range(60):
        new = known.copy()
        flip = rng.random(new.shape) < 0.02
        new[flip] = rng.choice([FREE, OCCUPIED, UNKNOWN], size=int(flip.sum()))
        occ_now, occ_was = new >= 50, known >= 50
        upd = MapUpdate(
            np.argwhere(occ_now & ~occ_was).astype(np.int64),
            np.argwhere((new == FREE) & (known != FREE)).astype(np.int64),
            np.argwhere((new == UNKNOWN) & (known != UNKNOWN)).astype(np.int64),
            0,
        )
        known = new
        grid = OccupancyGrid(known.copy(), 0.1)
        cm.queue(upd)
        if step % 3 == 0:
            cm.queue(MapUpdate(*(np.zeros((0, 2), np.int64),) * 3, 0))
        pas = cm.passability(grid)
        if pas is None:
            continue
        np.testing.assert_array_equal(cm.passability_bits, _words(pas, rows, cols))
    assert cm.relaxations > 1  # obstacles were cleared (the box re-inflation ran)
