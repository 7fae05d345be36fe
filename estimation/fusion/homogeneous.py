"""Planar poses ``[x, y, theta]`` as the 4x4 homogeneous matrices Open3D works with."""

from __future__ import annotations

import numpy as np


def se2_to_matrix(pose) -> np.ndarray:
    """4x4 homogeneous matrix of a planar pose ``[x, y, theta]`` (z = 0)."""
    x, y, th = np.asarray(pose, dtype=float).ravel()
    c, s = np.cos(th), np.sin(th)
    T = np.eye(4)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, -s, s, c
    T[0, 3], T[1, 3] = x, y
    return T


def matrix_to_se2(T) -> np.ndarray:
    """Project a 4x4 rigid transform to ``[x, y, yaw]`` (drops z, roll and pitch)."""
    T = np.asarray(T, dtype=float)
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0] - T[0, 1], T[0, 0] + T[1, 1])])
