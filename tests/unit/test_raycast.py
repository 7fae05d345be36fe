"""Ray casting against exact geometry on hand-made maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.raycast import cast_rays, line_of_sight, ray_cells, visible_cells

RES = 0.1


def _slab(p, u, lo, hi):
    """Entry distance of the ray p + t u into the box [lo, hi] (inf if it misses)."""
    t0, t1 = 0.0, math.inf
    for k in range(2):
        if u[k] == 0:
            if not (lo[k] <= p[k] <= hi[k]):
                return math.inf
            continue
        a, b = (lo[k] - p[k]) / u[k], (hi[k] - p[k]) / u[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 if t0 <= t1 else math.inf


def test_wall_ranges_match_cosine_law():
    occ = np.zeros((20, 20), bool)
    occ[:, 12] = True  # wall face at x = 1.2 m
    p = np.array([0.33, 1.07])
    ang = np.linspace(-1.0, 1.0, 41)
    r = cast_rays(occ, RES, (0, 0, 0), p, ang, 5.0)
    expected = (1.2 - p[0]) / np.cos(ang)
    y_hit = p[1] + (1.2 - p[0]) * np.tan(ang)
    inside = (y_hit >= 0) & (y_hit < 2.0)
    np.testing.assert_allclose(r[inside], expected[inside], atol=1e-9)
    assert np.all(r[~inside] == 5.0)  # the beam leaves the map: no return


def test_random_rays_match_slab_intersection_with_a_block():
    occ = np.zeros((30, 40), bool)
    occ[10:17, 22:29] = True  # block [2.2, 2.9] x [1.0, 1.7] m
    rng = np.random.default_rng(3)
    pts = rng.uniform([0, 0], [2.0, 3.0], size=(200, 2))
    ang = rng.uniform(-math.pi, math.pi, 200)
    r = cast_rays(occ, RES, (0, 0, 0), pts, ang, 10.0)
    for k in range(200):
        u = (math.cos(ang[k]), math.sin(ang[k]))
        t = _slab(pts[k], u, (2.2, 1.0), (2.9, 1.7))
        assert r[k] == pytest.approx(min(t, 10.0), abs=1e-9)


def test_max_range_zero_start_and_origin_offset():
    occ = np.zeros((10, 10), bool)
    occ[5, 5] = True
    # nothing within range -> max_range
    assert cast_rays(occ, RES, (0, 0), [0.05, 0.55], [0.0], 0.3)[0] == 0.3
    # a start inside an occupied cell reads 0
    assert cast_rays(occ, RES, (0, 0), [0.55, 0.55], [1.0], 3.0)[0] == 0.0
    # shifting the origin shifts the geometry
    r = cast_rays(occ, RES, (10.0, -2.0, 0.0), [10.05, -1.45], [0.0], 3.0)[0]
    assert r == pytest.approx(0.45, abs=1e-12)


def test_rotated_grid_origin():
    occ = np.zeros((10, 10), bool)
    occ[:, 6] = True  # grid x in [0.6, 0.7]
    yaw = math.pi / 2  # grid x axis points along world +y
    p = np.array([-0.5, 0.1])  # grid frame (0.1, 0.5)
    r = cast_rays(occ, RES, (0.0, 0.0, yaw), p, [yaw], 2.0)[0]
    assert r == pytest.approx(0.5, abs=1e-9)


def test_corner_touch_counts_as_hit():
    occ = np.zeros((10, 10), bool)
    occ[5, 6] = True  # diagonal ray through the corner (0.6, 0.5) touches only this cell
    r = cast_rays(occ, RES, (0, 0), [0.05, -0.05 + 0.0], [math.pi / 4], 3.0)
    assert r[0] == pytest.approx(math.hypot(0.55, 0.55), abs=1e-9)


def test_bad_arguments_raise():
    occ = np.zeros((4, 4), bool)
    with pytest.raises(ValueError):
        cast_rays(occ, 0.0, (0, 0), [0.1, 0.1], [0.0], 1.0)
    with pytest.raises(ValueError):
        cast_rays(occ, RES, (0, 0), [0.1, 0.1], [0.0], 0.0)
    with pytest.raises(ValueError):
        cast_rays(occ, RES, (0, 0), [0.1, 0.1], [np.nan], 1.0)
    with pytest.raises(ValueError):
        cast_rays(occ, RES, (0, 0), np.zeros((3, 2)), [0.0, 1.0], 1.0)


def test_ray_cells_stop_before_length_and_hits():
    occ = np.zeros((5, 10), bool)
    occ[2, 7] = True
    idx = ray_cells(occ, RES, (0, 0), [0.05, 0.25], [0.0], 0.5)
    # end point x = 0.55 lies in cell 5 (entered at 0.45 m < 0.5 m); cell 6 is not reached
    assert sorted(idx.tolist()) == [2 * 10 + c for c in range(6)]
    idx = ray_cells(occ, RES, (0, 0), [0.05, 0.25], [0.0], 5.0)
    assert sorted(idx.tolist()) == [2 * 10 + c for c in range(7)]  # stops at the wall


def test_visible_cells_shadow_and_range():
    occ = np.zeros((21, 21), bool)
    occ[8:13, 13] = True  # a short wall east of the sensor
    p = np.array([1.05, 1.05])  # centre of cell (10, 10)
    vis = visible_cells(occ, RES, (0, 0), p, 0.75)
    assert vis[10, 10] and vis[10, 12] and vis[10, 13]  # free cells and the wall face
    assert not vis[10, 15] and not vis[10, 16]  # shadow
    assert vis[10, 3] and not vis[10, 2]  # west: cell 3 centre at 0.7 m, cell 2 beyond range
    assert not vis[0, 0]
    # a narrow field of view facing west sees nothing to the east
    west = visible_cells(occ, RES, (0, 0), p, 0.75, fov=math.pi / 2, heading=math.pi)
    assert west[10, 5] and not west[10, 12]


def test_line_of_sight_and_exact_margin():
    occ = np.zeros((20, 20), bool)
    occ[10:20, 10] = True  # wall x in [1.0, 1.1], y in [1.0, 2.0]
    o = (0, 0, 0)
    assert not line_of_sight(occ, RES, o, [0.5, 1.5], [1.5, 1.5])
    assert line_of_sight(occ, RES, o, [0.5, 0.5], [1.5, 0.5])
    # segment passing below the wall's lower end at 0.3 m clearance
    a, b = [0.5, 0.7], [1.5, 0.7]
    assert line_of_sight(occ, RES, o, a, b, margin_m=0.29)
    assert not line_of_sight(occ, RES, o, a, b, margin_m=0.31)
    # clearance to the wall's corner (1.0, 1.0) from a diagonal-ish segment end
    assert line_of_sight(occ, RES, o, [0.2, 0.2], [0.8, 0.8], margin_m=math.hypot(0.2, 0.2) - 1e-6)
    assert not line_of_sight(
        occ, RES, o, [0.2, 0.2], [0.8, 0.8], margin_m=math.hypot(0.2, 0.2) + 1e-6
    )
    with pytest.raises(ValueError):
        line_of_sight(occ, RES, o, [0, 0], [1, 1], margin_m=-1.0)
