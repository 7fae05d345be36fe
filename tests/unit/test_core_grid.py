"""chainscout.core.grid: cell classes, world <-> cell conversion, distances and inflation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def test_construction_and_masks():
    data = np.array([[FREE, OCCUPIED, UNKNOWN], [30, 50, 99]])
    g = OccupancyGrid(data, resolution=0.25, origin=(1.0, 2.0))
    assert g.shape == (2, 3) and g.rows == 2 and g.cols == 3
    assert g.origin == (1.0, 2.0, 0.0) and g.data.dtype == np.int8
    assert g.width_m == 0.75 and g.height_m == 0.5
    np.testing.assert_array_equal(g.occupied_mask, [[0, 1, 0], [0, 1, 1]])
    np.testing.assert_array_equal(g.free_mask, [[1, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(g.unknown_mask, [[0, 0, 1], [0, 0, 0]])
    assert "2x3" in repr(g)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"data": np.zeros(3)}, "2-D"),
        ({"data": np.zeros((0, 3))}, "2-D"),
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": math.nan}, "resolution"),
        ({"origin": (0.0,)}, "origin"),
        ({"origin": (0.0, math.inf)}, "origin"),
    ],
)
def test_construction_errors(kwargs, match):
    args = {"data": np.zeros((2, 2)), "resolution": 1.0, "origin": (0.0, 0.0)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        OccupancyGrid(**args)


def test_cell_convention_row_is_y_col_is_x():
    g = OccupancyGrid(np.zeros((4, 6), np.int8), resolution=0.5, origin=(-1.0, 10.0))
    # cell (row=1, col=3) covers x in [0.5, 1.0), y in [10.5, 11.0)
    np.testing.assert_allclose(g.cell_to_world((1, 3)), [0.75, 10.75])
    assert g.world_to_cell([0.5, 10.5]).tolist() == [1, 3]
    assert g.world_to_cell([0.999, 10.999]).tolist() == [1, 3]
    assert g.world_to_cell([-1.0, 10.0]).tolist() == [0, 0]
    assert g.world_to_cell([-1.001, 9.999]).tolist() == [-1, -1]
    assert g.contains_world([1.9, 11.9]) and not g.contains_world([2.0, 11.0])


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.01, 2.0),
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-math.pi, math.pi),
)
def test_world_cell_round_trip_with_yaw(res, ox, oy, yaw):
    g = OccupancyGrid(np.zeros((30, 40), np.int8), resolution=res, origin=(ox, oy, yaw))
    rng = np.random.default_rng(0)
    cells = np.column_stack([rng.integers(0, 30, 200), rng.integers(0, 40, 200)])
    centres = g.cell_to_world(cells)
    assert centres.shape == (200, 2)
    np.testing.assert_array_equal(g.world_to_cell(centres), cells)
    # any point inside a cell (not only its centre) maps back to it
    off = rng.uniform(-0.45, 0.45, size=(200, 2)) * res
    c, s = math.cos(yaw), math.sin(yaw)
    jitter = np.column_stack([c * off[:, 0] - s * off[:, 1], s * off[:, 0] + c * off[:, 1]])
    np.testing.assert_array_equal(g.world_to_cell(centres + jitter), cells)


def test_vectorised_shapes_and_in_bounds():
    g = OccupancyGrid(np.zeros((3, 4), np.int8))
    pts = np.zeros((2, 5, 2))
    assert g.world_to_cell(pts).shape == (2, 5, 2)
    assert g.cell_to_world(np.zeros((7, 2), int)).shape == (7, 2)
    cells = np.array([[0, 0], [2, 3], [3, 0], [0, 4], [-1, 2]])
    np.testing.assert_array_equal(g.in_bounds(cells), [1, 1, 0, 0, 0])
    assert g.in_bounds((2, 3)) is True and g.in_bounds((3, 3)) is False


def test_value_queries_treat_outside_as_occupied():
    data = np.array([[FREE, OCCUPIED], [UNKNOWN, FREE]])
    g = OccupancyGrid(data)
    np.testing.assert_array_equal(
        g.value_at([[0, 0], [0, 1], [1, 0], [5, 5], [-1, 0]]), [0, 100, -1, 100, 100]
    )
    assert g.is_free((0, 0)) is True and g.is_free((1, 0)) is False and g.is_free((9, 9)) is False
    assert g.is_occupied_world([1.5, 0.5]) is True  # cell (0, 1)
    assert g.is_occupied_world([0.5, 0.5]) is False
    assert g.is_occupied_world([-0.5, 0.5]) is True


def test_distance_to_obstacles():
    occ = np.zeros((5, 7), bool)
    occ[2, 3] = True
    g = OccupancyGrid.from_occupied(occ, resolution=0.2)
    d = g.distance_to_obstacles()
    assert d[2, 3] == 0.0
    assert d[2, 0] == pytest.approx(0.6)
    assert d[0, 1] == pytest.approx(0.2 * math.hypot(2, 2))
    assert np.isinf(OccupancyGrid(np.zeros((3, 3))).distance_to_obstacles()).all()
    u = OccupancyGrid(np.array([[UNKNOWN, FREE, FREE]]))
    assert np.isinf(u.distance_to_obstacles()).all()
    np.testing.assert_allclose(u.distance_to_obstacles(unknown_is_obstacle=True), [[0, 1, 2]])


def test_inflate_matches_brute_force_disc():
    rng = np.random.default_rng(4)
    occ = rng.random((25, 30)) < 0.04
    data = np.where(occ, OCCUPIED, FREE)
    data[rng.random((25, 30)) < 0.05] = UNKNOWN
    data[occ] = OCCUPIED
    g = OccupancyGrid(data, resolution=0.1)
    radius = 0.25
    out = g.inflate(radius)
    rr, cc = np.nonzero(occ)
    R, C = np.mgrid[0:25, 0:30]
    d2 = np.min((R[..., None] - rr) ** 2 + (C[..., None] - cc) ** 2, axis=-1)
    expect = np.sqrt(d2) * 0.1 <= radius + 1e-9
    np.testing.assert_array_equal(out.occupied_mask, expect)
    # unknown cells stay unknown unless inflated over; free cells stay free otherwise
    keep = ~expect
    np.testing.assert_array_equal(out.data[keep], g.data[keep])
    assert out.resolution == g.resolution and out.origin == g.origin
    assert g.data is not out.data and (g.data[~occ] != OCCUPIED).all()  # input untouched


def test_inflate_exact_radius_and_zero():
    occ = np.zeros((9, 9), bool)
    occ[4, 4] = True
    g = OccupancyGrid.from_occupied(occ, resolution=0.1)
    infl = g.inflate(0.2)  # cells at exactly 2 cells are included, the (1,2) knight move is not
    assert infl.data[4, 6] == OCCUPIED and infl.data[4, 7] == FREE
    assert infl.data[5, 6] == FREE  # distance sqrt(5)*0.1 = 0.224 > 0.2
    assert infl.data[5, 5] == OCCUPIED
    assert int(infl.occupied_mask.sum()) == 13
    same = g.inflate(0.0)
    np.testing.assert_array_equal(same.data, g.data)
    assert same.data is not g.data
    with pytest.raises(ValueError, match="radius"):
        g.inflate(-0.1)


def test_inflate_unknown_as_obstacle():
    data = np.full((1, 6), FREE)
    data[0, 0] = UNKNOWN
    g = OccupancyGrid(data)
    assert g.inflate(1.0).occupied_mask.sum() == 0
    np.testing.assert_array_equal(
        g.inflate(1.0, unknown_is_obstacle=True).occupied_mask[0], [1, 1, 0, 0, 0, 0]
    )


def test_helpers_keep_geometry():
    g = OccupancyGrid(np.zeros((3, 4)), resolution=0.3, origin=(1, 2, 0.5))
    u = OccupancyGrid.unknown_like(g)
    assert u.unknown_mask.all() and u.shape == g.shape and u.origin == g.origin
    w = g.with_data(np.full((3, 4), OCCUPIED))
    assert w.occupied_mask.all() and w.resolution == 0.3
    c = g.copy()
    c.data[0, 0] = OCCUPIED
    assert g.data[0, 0] == FREE
