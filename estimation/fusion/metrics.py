"""Evaluation of a fusion: crispness of the merged views, pose errors against a reference."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from chainscout.core.angles import wrap_angle
from chainscout.core.se2 import compose, inverse


def crispness(world_points: Sequence[np.ndarray], cap: float = 0.5) -> float:
    """Mean distance from each point to the nearest point of ANY OTHER view, m.

    Only distances below ``cap`` count (points outside the views' overlap have no partner). A
    well-registered set of views of the same walls scores near the scan noise; misregistration
    doubles walls and raises it.

    Parameters
    ----------
    world_points : sequence of numpy.ndarray
        Per view, its ``(M, 2)`` points in the world frame, m.
    cap : float
        Overlap cut-off, m.
    """
    pts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in world_points]
    if len(pts) < 2:
        return float("nan")
    dists = []
    for i, p in enumerate(pts):
        others = [q for j, q in enumerate(pts) if j != i and len(q)]
        if not len(p) or not others:
            continue
        d, _ = cKDTree(np.concatenate(others)).query(p, distance_upper_bound=cap)
        dists.append(d[np.isfinite(d)])
    d = np.concatenate(dists) if dists else np.zeros(0)
    return float(d.mean()) if len(d) else float("nan")


def best_fit_se2(src_xy: np.ndarray, dst_xy: np.ndarray) -> np.ndarray:
    """Rigid planar transform ``[x, y, theta]`` minimising ``sum |T(src) - dst|^2`` (Kabsch)."""
    a = np.asarray(src_xy, dtype=float).reshape(-1, 2)
    b = np.asarray(dst_xy, dtype=float).reshape(-1, 2)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if len(a) < 2:
        return np.array([*(cb - ca), 0.0])
    H = (a - ca).T @ (b - cb)
    th = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    c, s = np.cos(th), np.sin(th)
    t = cb - np.array([[c, -s], [s, c]]) @ ca
    return np.array([t[0], t[1], th])


def pose_errors(estimated, reference, align: str = "rigid") -> tuple[np.ndarray, np.ndarray]:
    """Per-view translation (m) and absolute heading (rad) errors of estimated poses.

    Parameters
    ----------
    estimated, reference : array_like
        ``(K, 3)`` poses.
    align : str
        How the gauge freedom is removed before comparing: ``"rigid"`` (best-fit planar rigid
        transform of the estimated positions onto the reference ones), ``"first"`` (the first
        view's estimate mapped onto its reference pose) or ``"none"``.
    """
    e = np.asarray(estimated, dtype=float).reshape(-1, 3)
    r = np.asarray(reference, dtype=float).reshape(-1, 3)
    if e.shape != r.shape:
        raise ValueError(f"pose_errors: shapes differ {e.shape} vs {r.shape}")
    if align == "rigid":
        T = best_fit_se2(e[:, :2], r[:, :2])
    elif align == "first":
        T = compose(r[0], inverse(e[0])) if len(e) else np.zeros(3)
    elif align == "none":
        T = np.zeros(3)
    else:
        raise ValueError(f"pose_errors: align must be 'rigid', 'first' or 'none', got {align!r}")
    a = compose(T, e)
    return np.linalg.norm(a[:, :2] - r[:, :2], axis=1), np.abs(wrap_angle(a[:, 2] - r[:, 2]))
