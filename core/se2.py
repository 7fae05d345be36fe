"""SE(2) frames as pure functions on ``(..., 3)`` arrays ``[x, y, theta]`` (metres, radians)."""

from __future__ import annotations

import numpy as np

from chainscout.core.angles import wrap_angle


def compose(a, b):
    """Pose ``a (+) b``: ``b`` expressed in ``a``'s frame, returned in the parent frame."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    if a.ndim == 1 and b.ndim == 1:
        # one pose (most calls): the same numbers without np.stack's dispatch
        return np.array([x, y, wrap_angle(a[2] + b[2])])
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a):
    """Inverse pose ``(-) a``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def relative(a, b):
    """Pose of ``b`` in ``a``'s frame: ``(-) a (+) b``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    if a.ndim == 1 and b.ndim == 1:
        return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)


def transform_points(pose, points):
    """Map points ``(M, 2)`` from ``pose``'s frame into the parent frame."""
    pose = np.asarray(pose, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.column_stack(
        [pose[0] + c * p[:, 0] - s * p[:, 1], pose[1] + s * p[:, 0] + c * p[:, 1]]
    )


def inverse_transform_points(pose, points):
    """Map points ``(M, 2)`` from the parent frame into ``pose``'s frame."""
    pose = np.asarray(pose, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    dx, dy = p[:, 0] - pose[0], p[:, 1] - pose[1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])
