"""chainscout.core.angles: the one wrap helper and signed differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from chainscout.core.angles import angle_diff, wrap_angle


@pytest.mark.parametrize(
    "a, expected",
    [
        (0.0, 0.0),
        (math.pi, -math.pi),  # the interval is half-open: [-pi, pi)
        (-math.pi, -math.pi),
        (3 * math.pi / 2, -math.pi / 2),
        (-3 * math.pi / 2, math.pi / 2),
        (2 * math.pi, 0.0),
        (7.0, 7.0 - 2 * math.pi),
        (-100.0, -100.0 + 32 * math.pi),
    ],
)
def test_wrap_known_values(a, expected):
    out = wrap_angle(a)
    assert isinstance(out, float)
    assert out == pytest.approx(expected, abs=1e-12)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    k = (a - w) / (2 * math.pi)
    assert k == pytest.approx(round(k), abs=1e-9)


def test_wrap_vectorised_keeps_shape():
    a = np.linspace(-20, 20, 24).reshape(2, 3, 4)
    w = wrap_angle(a)
    assert isinstance(w, np.ndarray) and w.shape == a.shape
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert (w >= -math.pi).all() and (w < math.pi).all()


def test_angle_diff_takes_the_short_way():
    assert angle_diff(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(-20))
    assert angle_diff(math.radians(-170), math.radians(170)) == pytest.approx(math.radians(20))
    assert angle_diff(1.0, 1.0) == 0.0
    d = angle_diff(np.array([0.1, 3.0]), np.array([-0.1, -3.0]))
    np.testing.assert_allclose(d, [0.2, 6.0 - 2 * math.pi])


def test_scalar_wrap_is_bit_identical_to_the_array_formulation():
    # the scalar fast path must return the very float numpy's mod gives, signs of zero included
    rng = np.random.default_rng(3)
    special = [
        np.pi,
        -np.pi,
        0.0,
        -0.0,
        2 * np.pi,
        -3 * np.pi,
        1e-300,
        -1e6,
        np.nextafter(np.pi, 0),
    ]
    xs = np.concatenate([rng.normal(0.0, 20.0, 20000), special])
    ref = np.mod(xs + np.pi, 2.0 * np.pi) - np.pi
    fast = np.array([wrap_angle(float(x)) for x in xs])
    fast64 = np.array([wrap_angle(np.float64(x)) for x in xs])
    assert np.array_equal(ref.view(np.int64), fast.view(np.int64))
    assert np.array_equal(ref.view(np.int64), fast64.view(np.int64))
    assert type(wrap_angle(np.float64(4.0))) is float
