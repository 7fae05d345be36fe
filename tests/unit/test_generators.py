"""Seeded block maps: determinism, coverage, structure and a connected start/goal."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy import ndimage

from chainscout.core.generators import GeneratedMap, paper_map_150, paper_map_300, random_block_map
from chainscout.planning.astar import astar, cost_to_go


def _longest_true_run(mask: np.ndarray) -> int:
    best = 0
    for row in mask:
        edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])))
        if edges.size:
            best = max(best, int((edges[1::2] - edges[::2]).max()))
    return best


@pytest.mark.parametrize(
    "make, size, target", [(paper_map_300, 300, 0.25), (paper_map_150, 150, 0.45)]
)
def test_paper_maps_size_coverage_and_connection(make, size, target):
    for seed in range(4):
        m = make(seed)
        assert isinstance(m, GeneratedMap)
        assert m.grid.shape == (size, size) and m.grid.resolution == 0.1
        assert abs(m.coverage - target) <= 0.02
        assert m.coverage == pytest.approx(float(m.grid.occupied_mask.mean()))
        assert m.target_coverage == target and m.seed == seed
        d = cost_to_go(m.grid, m.start_cell)
        assert np.isfinite(d[m.goal_cell])
        sep = np.hypot(*np.subtract(m.start_cell, m.goal_cell))
        assert sep >= 0.5 * np.hypot(size - 1, size - 1)
        p = astar(m.grid, m.start_cell, m.goal_cell)
        assert p.length_cells == pytest.approx(d[m.goal_cell], abs=1e-9)
        np.testing.assert_allclose(m.start_xy, m.grid.cell_to_world(m.start_cell))


def test_same_seed_same_map_different_seed_different_map():
    a, b, c = paper_map_300(7), paper_map_300(7), paper_map_300(8)
    np.testing.assert_array_equal(a.grid.data, b.grid.data)
    assert (a.start_cell, a.goal_cell, a.coverage) == (b.start_cell, b.goal_cell, b.coverage)
    assert (a.grid.data != c.grid.data).mean() > 0.1


@pytest.mark.parametrize("coverage", [0.0, 0.1, 0.3, 0.55])
def test_coverage_tracks_target(coverage):
    m = random_block_map(120, 80, coverage, seed=11, resolution=0.05, origin=(1.0, -2.0))
    assert m.grid.shape == (120, 80) and m.grid.resolution == 0.05
    assert m.grid.origin == (1.0, -2.0, 0.0)
    assert abs(m.coverage - coverage) <= 0.02
    assert np.isfinite(cost_to_go(m.grid, m.start_cell)[m.goal_cell])


def test_obstacles_are_rectangles_not_salt_noise():
    m = paper_map_300(3)
    occ = m.grid.occupied_mask
    labels, n = ndimage.label(occ)
    assert occ.sum() / n >= 20  # salt noise at 25 % gives ~1.5 cells per blob
    # most occupied cells sit inside a 2x2 solid block (thin walls are the exception)
    solid = ndimage.binary_erosion(occ, np.ones((2, 2), bool), border_value=1)
    assert solid.sum() >= 0.5 * occ.sum()
    # long straight free runs (corridors) exist along rows
    assert _longest_true_run(~occ) >= 30


@pytest.mark.parametrize("radius", [0.1, 0.2])
def test_connection_survives_robot_radius(radius):
    for seed in range(3):
        m = paper_map_150(seed, robot_radius=radius)
        assert m.robot_radius == radius
        inflated = m.grid.inflate(radius)
        assert np.isfinite(cost_to_go(inflated, m.start_cell)[m.goal_cell])
        assert abs(m.coverage - 0.45) <= 0.02


def test_carved_fallback_connects_corners():
    # min_separation=1 demands the two corner cells; dense walls make chance connections rare
    m = random_block_map(
        60,
        60,
        0.45,
        seed=5,
        robot_radius=0.1,
        min_separation=1.0,
        max_attempts=1,
        wall_fraction=0.8,
    )
    assert m.carved
    assert (m.start_cell, m.goal_cell) == ((0, 0), (59, 59))
    assert np.isfinite(cost_to_go(m.grid.inflate(0.1), m.start_cell)[m.goal_cell])
    assert abs(m.coverage - 0.45) <= 0.02


def test_fast_enough():
    paper_map_300(0)  # warm the imports and caches
    times = []
    for seed in range(5):
        t0 = time.perf_counter()
        paper_map_300(seed)
        times.append(time.perf_counter() - t0)
    assert min(times) < 0.05  # the best of five is robust to a busy machine; typically ~6 ms


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"rows": 4}, "rows"),
        ({"coverage": 0.9}, "coverage"),
        ({"coverage": float("nan")}, "coverage"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"resolution": 0.0}, "resolution"),
        ({"robot_radius": -0.1}, "robot_radius"),
        ({"min_block": 9, "max_block": 3}, "min_block"),
        ({"wall_fraction": 2.0}, "wall_fraction"),
        ({"min_separation": -0.5}, "min_separation"),
        ({"max_attempts": 0}, "max_attempts"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(kw, match):
    args = {"rows": 40, "cols": 40, "coverage": 0.2, "seed": 0}
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        random_block_map(**args)
