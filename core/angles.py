"""The one angle-wrapping helper of the project (radians)."""

from __future__ import annotations

import numpy as np

_PI = float(np.pi)
_TWO_PI = 2.0 * float(np.pi)


def wrap_angle(a):
    """Wrap angles to [-pi, pi).

    Parameters
    ----------
    a : float or array_like
        Angles in radians.

    Returns
    -------
    float or numpy.ndarray
        Same shape as ``a``; a Python float for scalar input.
    """
    if isinstance(a, float):
        # scalars (most calls; numpy's float64 is a float) skip the array round trip: Python's
        # float ``%`` is numpy's ``mod`` (fmod, then the divisor's sign), the same float
        return (float(a) + _PI) % _TWO_PI - _PI
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return float(w) if np.ndim(w) == 0 else w


def angle_diff(a, b):
    """Signed smallest difference ``a - b`` in [-pi, pi), radians."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
