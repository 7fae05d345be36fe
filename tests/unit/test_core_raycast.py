"""``core.raycast.ray_circle_ranges``: the one ray-circle intersection shared by the scan models."""

from __future__ import annotations

import math

import numpy as np

from chainscout.core.raycast import _to_grid_frame, ray_circle_ranges


def test_ray_circle_ranges_known_values():
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [math.sqrt(0.5), math.sqrt(0.5)]])
    centres = np.array([[3.0, 0.0], [5.0, 0.0], [0.0, 2.0]])
    radii = np.array([0.5, 1.0, 0.25])
    r, k = ray_circle_ranges([0.0, 0.0], dirs, centres, radii, 10.0)
    np.testing.assert_allclose(r[:3], [2.5, 1.75, np.inf])
    np.testing.assert_array_equal(k, [0, 2, -1, -1])  # the diagonal passes between the circles
    # out of range, no circles, and a start inside a circle (range 0)
    r, k = ray_circle_ranges([0.0, 0.0], dirs[:1], centres[:1], radii[:1], 2.0)
    assert r[0] == np.inf and k[0] == -1
    r, k = ray_circle_ranges([0.0, 0.0], dirs, np.zeros((0, 2)), np.zeros(0), 10.0)
    assert np.isinf(r).all() and (k == -1).all()
    r, k = ray_circle_ranges([3.1, 0.0], dirs, centres[:1], radii[:1], 10.0)
    assert (r == 0.0).all() and (k == 0).all()


def test_ray_circle_ranges_match_brute_force_sampling():
    rng = np.random.default_rng(4)
    a = rng.uniform(-math.pi, math.pi, 200)
    dirs = np.column_stack([np.cos(a), np.sin(a)])
    centres = rng.uniform(-5, 5, (6, 2))
    centres = centres[np.hypot(*centres.T) > 1.2]
    radii = np.full(len(centres), 0.6)
    r, k = ray_circle_ranges([0.0, 0.0], dirs, centres, radii, 20.0)
    s = np.linspace(0.0, 20.0, 20001)  # 1 mm steps along each ray
    pts = s[None, :, None] * dirs[:, None, :]  # (B, S, 2)
    inside = np.linalg.norm(pts[:, :, None, :] - centres[None, None], axis=-1) <= radii
    first = np.where(inside.any(axis=(1, 2)), inside.any(axis=2).argmax(axis=1), -1)
    hit = first >= 0
    np.testing.assert_array_equal(np.isfinite(r), hit)
    np.testing.assert_allclose(r[hit], s[first[hit]], atol=1.5e-3)
    assert hit.sum() > 10


def _segment_clearance_numpy(occ, resolution, o3, a, b, margin_m) -> float:
    """The array formulation the compiled ``_segment_clearance`` replaced (its reference)."""
    ga = np.array(_to_grid_frame(a, None, o3, resolution)[:2])
    gb = np.array(_to_grid_frame(b, None, o3, resolution)[:2])
    h, w = occ.shape
    pad = margin_m / resolution + 1.0
    c0, r0 = np.floor(np.minimum(ga, gb) - pad).astype(int)
    c1, r1 = np.floor(np.maximum(ga, gb) + pad).astype(int) + 1
    r0, c0 = max(r0, 0), max(c0, 0)
    r1, c1 = min(r1, h), min(c1, w)
    if r0 >= r1 or c0 >= c1:
        return math.inf
    rows, cols = np.nonzero(occ[r0:r1, c0:c1])
    if rows.size == 0:
        return math.inf
    x0, y0 = (cols + c0).astype(float), (rows + r0).astype(float)  # lower-left corners, cells
    # distance from a point to the square [x0, x0+1] x [y0, y0+1]
    best = np.full(rows.shape, np.inf)
    for p in (ga, gb):
        ex = np.maximum(np.maximum(x0 - p[0], p[0] - (x0 + 1)), 0.0)
        ey = np.maximum(np.maximum(y0 - p[1], p[1] - (y0 + 1)), 0.0)
        best = np.minimum(best, np.hypot(ex, ey))
    d = gb - ga
    dd = float(d @ d)
    for cx, cy in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
        px, py = x0 + cx, y0 + cy
        if dd > 0:
            t = np.clip(((px - ga[0]) * d[0] + (py - ga[1]) * d[1]) / dd, 0.0, 1.0)
        else:
            t = np.zeros_like(px)
        best = np.minimum(best, np.hypot(px - (ga[0] + t * d[0]), py - (ga[1] + t * d[1])))
    return float(best.min()) * resolution


def test_compiled_segment_clearance_is_bit_identical_to_the_array_formulation():
    from chainscout.core.raycast import _segment_clearance

    rng = np.random.default_rng(17)
    occ = rng.random((60, 80)) < 0.08
    finite = 0
    for _ in range(3000):
        res = float(rng.choice([0.05, 0.1, 0.2]))
        o3 = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.choice([0.0, 0.3])))
        a = rng.uniform(-1.0, 9.0, 2)
        b = a + rng.normal(0.0, 1.5, 2) if rng.random() < 0.9 else a.copy()
        margin = float(rng.choice([0.05, 0.2, 0.6]))
        ref = _segment_clearance_numpy(occ, res, o3, a, b, margin)
        new = _segment_clearance(occ, res, o3, a, b, margin)
        assert new == ref or (math.isinf(new) and math.isinf(ref))
        finite += math.isfinite(ref)
    assert finite > 1500
