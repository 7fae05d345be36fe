"""World: true map, moving discs, collision checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.grid import OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.types import Pose2D, State
from chainscout.simulation.world import STATIC_ID, DiscParams, World


def _grid():
    occ = np.zeros((40, 60), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[10:30, 30] = True
    return OccupancyGrid.from_occupied(occ, 0.1)


def test_unknown_cells_are_solid():
    data = np.zeros((10, 10), np.int8)
    data[5, 5] = UNKNOWN
    w = World(OccupancyGrid(data, 0.1), [State(Pose2D(0.25, 0.25))], 0.1)
    assert w.grid.data[5, 5] == OCCUPIED and w.occupied[5, 5]
    assert w.disc_hits_static([0.55, 0.45], 0.06)  # touches the cell [0.5, 0.6] x [0.5, 0.6]
    assert not w.disc_hits_static([0.55, 0.35], 0.04)


def test_bouncing_disc_never_enters_walls_and_is_deterministic():
    rng = np.random.default_rng(5)
    discs = World.random_discs(_grid(), 3, 0.2, 1.0, rng)
    w1 = World(_grid(), [], 0.2, discs)
    w2 = World(_grid(), [], 0.2, discs)
    for _ in range(500):
        w1.step(0.05)
        w2.step(0.05)
        for k, d in enumerate(w1.disc_states):
            assert not w1.disc_hits_static(d.xy, discs[k].radius)
    for a, b in zip(w1.disc_states, w2.disc_states, strict=True):
        np.testing.assert_array_equal(a.xy, b.xy)
    assert w1.time == pytest.approx(25.0)


def test_waypoint_disc_cycles():
    d = DiscParams(0.1, 1.0, (1.0, 1.0), "waypoints", waypoints=((2.0, 1.0), (1.0, 1.0)))
    w = World(_grid(), [], 0.2, [d])
    w.step(0.5)
    np.testing.assert_allclose(w.disc_states[0].xy, [1.5, 1.0])
    w.step(1.0)  # 0.5 m to the first waypoint, 0.5 m back
    np.testing.assert_allclose(w.disc_states[0].xy, [1.5, 1.0])


def test_collisions_static_disc_robot():
    robots = [State(Pose2D(1.0, 1.0)), State(Pose2D(1.3, 1.0)), State(Pose2D(2.98, 1.5))]
    d = DiscParams(0.2, 0.0, (1.0, 1.35))
    w = World(_grid(), robots, 0.2, [d])
    assert sorted(w.collisions(0)) == [1, 3]  # robot 1 at 0.3 m (< 0.4), disc id 3 at 0.35 m
    assert STATIC_ID in w.collisions(2)  # within 0.2 m of the wall x in [3.0, 3.1]
    w.set_pose(2, Pose2D(2.5, 1.5))
    assert w.collisions(2) == []


def test_bad_discs_raise():
    with pytest.raises(ValueError):
        DiscParams(0.0, 1.0, (1.0, 1.0))
    with pytest.raises(ValueError):
        DiscParams(0.1, 1.0, (1.0, 1.0), "waypoints")
    with pytest.raises(ValueError):
        World(_grid(), [], 0.2, [DiscParams(0.3, 1.0, (3.05, 2.0))])  # inside the wall


def _disc_hits_occupied_numpy(occ, gx: float, gy: float, rc: float) -> bool:
    """The array formulation the compiled ``_disc_hits_occupied`` replaced (its reference)."""
    h, w = occ.shape
    if gx - rc < 0 or gy - rc < 0 or gx + rc > w or gy + rc > h:
        return True
    c0, c1 = int(math.floor(gx - rc)), int(math.floor(gx + rc)) + 1
    r0, r1 = int(math.floor(gy - rc)), int(math.floor(gy + rc)) + 1
    r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1, h), min(c1, w)
    rows, cols = np.nonzero(occ[r0:r1, c0:c1])
    if rows.size == 0:
        return False
    # closest point of each occupied square to the centre
    ex = np.maximum(np.maximum(cols + c0 - gx, gx - (cols + c0 + 1)), 0.0)
    ey = np.maximum(np.maximum(rows + r0 - gy, gy - (rows + r0 + 1)), 0.0)
    return bool((ex * ex + ey * ey < rc * rc).any())


def test_compiled_disc_check_matches_the_array_formulation():
    # random map, centres on and off cell edges, inside and leaving the grid, several radii
    from chainscout.simulation.world import _disc_hits_occupied

    rng = np.random.default_rng(11)
    occ = rng.random((30, 40)) < 0.3
    hits = 0
    for _ in range(4000):
        gx, gy = rng.uniform(-2.0, 42.0), rng.uniform(-2.0, 32.0)
        if rng.random() < 0.2:
            gx, gy = float(round(gx)), float(round(gy))
        rc = float(rng.choice([0.3, 0.5, 0.75, 1.0, 1.6, 2.5]))
        ref = _disc_hits_occupied_numpy(occ, gx, gy, rc)
        assert _disc_hits_occupied(occ, gx, gy, rc) == ref
        hits += ref
    assert 500 < hits < 3900  # both answers are exercised
