"""core.se2: composition, inverse, relative poses and point transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.se2 import (
    compose,
    inverse,
    inverse_transform_points,
    relative,
    transform_points,
)


def _random_poses(rng, n):
    return np.column_stack(
        [rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-math.pi, math.pi, n)]
    )


def test_compose_known_value():
    a = np.array([1.0, 2.0, math.pi / 2])
    b = np.array([3.0, 0.0, math.pi / 2])
    # b's x axis points along a's heading (+y in the world): 3 m up, then another quarter turn
    np.testing.assert_allclose(compose(a, b), [1.0, 5.0, -math.pi], atol=1e-12)


def test_inverse_and_identity():
    rng = np.random.default_rng(0)
    p = _random_poses(rng, 50)
    ident = compose(p, inverse(p))
    np.testing.assert_allclose(ident, np.zeros_like(p), atol=1e-12)
    ident2 = compose(inverse(p), p)
    np.testing.assert_allclose(ident2, np.zeros_like(p), atol=1e-12)


def test_relative_round_trip_and_associativity():
    rng = np.random.default_rng(1)
    a, b, c = _random_poses(rng, 20), _random_poses(rng, 20), _random_poses(rng, 20)
    r = relative(a, b)
    back = compose(a, r)
    np.testing.assert_allclose(back[:, :2], b[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(back[:, 2] - b[:, 2]), 1.0, atol=1e-12)
    lhs = compose(compose(a, b), c)
    rhs = compose(a, compose(b, c))
    np.testing.assert_allclose(lhs[:, :2], rhs[:, :2], atol=1e-10)
    np.testing.assert_allclose(np.sin(lhs[:, 2] - rhs[:, 2]), 0.0, atol=1e-10)
    assert (np.abs(r[:, 2]) <= math.pi).all()


def test_transform_points_round_trip_and_distances():
    rng = np.random.default_rng(2)
    pose = np.array([0.5, -1.5, 2.2])
    pts = rng.normal(size=(30, 2))
    world = transform_points(pose, pts)
    np.testing.assert_allclose(inverse_transform_points(pose, world), pts, atol=1e-12)
    # a rigid motion keeps distances and moves the origin to the pose's position
    d0 = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
    d1 = np.linalg.norm(world[1:] - world[:-1], axis=1)
    np.testing.assert_allclose(d0, d1, atol=1e-12)
    np.testing.assert_allclose(transform_points(pose, [[0.0, 0.0]]), [[0.5, -1.5]])
    np.testing.assert_allclose(
        transform_points([0, 0, math.pi / 2], [[1.0, 0.0]]), [[0.0, 1.0]], atol=1e-12
    )


def test_points_agree_with_pose_composition():
    rng = np.random.default_rng(3)
    pose = np.array([2.0, 1.0, -0.7])
    pts = rng.normal(size=(10, 2))
    as_poses = np.column_stack([pts, np.zeros(10)])
    np.testing.assert_allclose(compose(pose, as_poses)[:, :2], transform_points(pose, pts))
    np.testing.assert_allclose(relative(pose, compose(pose, as_poses))[:, :2], pts, atol=1e-12)


def test_single_pose_shapes():
    out = compose([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    assert out.shape == (3,)
    assert inverse([1.0, 2.0, 0.0]).tolist() == pytest.approx([-1.0, -2.0, 0.0])


def test_single_pose_path_is_bit_identical_to_the_stacked_formulation():
    from chainscout.core.angles import wrap_angle
    from chainscout.core.se2 import compose, relative

    rng = np.random.default_rng(9)
    A = rng.normal(0.0, 5.0, (3000, 3))
    B = rng.normal(0.0, 5.0, (3000, 3))
    A[::7, 2] = np.pi  # on the wrap
    c, s = np.cos(A[:, 2]), np.sin(A[:, 2])
    ref_c = np.stack(
        [
            A[:, 0] + c * B[:, 0] - s * B[:, 1],
            A[:, 1] + s * B[:, 0] + c * B[:, 1],
            wrap_angle(A[:, 2] + B[:, 2]),
        ],
        axis=-1,
    )
    dx, dy = B[:, 0] - A[:, 0], B[:, 1] - A[:, 1]
    ref_r = np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(B[:, 2] - A[:, 2])], axis=-1)
    one_c = np.array([compose(a, b) for a, b in zip(A, B, strict=True)])
    one_r = np.array([relative(a, b) for a, b in zip(A, B, strict=True)])
    assert np.array_equal(one_c, ref_c) and np.array_equal(one_r, ref_r)
    assert np.array_equal(compose(A, B), ref_c) and np.array_equal(relative(A, B), ref_r)
    assert compose(A[0], B[0]).shape == (3,) and compose(A[0], B[0]).dtype == np.float64
