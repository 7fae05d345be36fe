"""Trajectory quality metrics shared by every experiment (one function: :func:`trajectory_metrics`).

Smoothness follows the paper's Eq. 12 summed over a run: for each control step ``k >= 1``
``(v_k - v_(k-1))^2 + (omega_k - omega_(k-1))^2`` (+ ``(vy_k - vy_(k-1))^2`` for mecanum), in the
raw units m^2/s^2 and rad^2/s^2, *not* divided by the step: it measures how much the commands
jump per control period, so runs are only comparable at the same period ``dt``. The rate form
``smoothness_rate`` divides each squared change by ``dt^2`` (units of squared acceleration) and
averages over steps, which is comparable across periods. ``smoothness_normalised`` divides each
channel's change by the largest change the acceleration limits allow in one period (``a_max*dt``,
``alpha_max*dt``) when limits are given, as :class:`planning.local.critics.SmoothnessCritic` does.
"""

from __future__ import annotations

import numpy as np


def _arr(name: str, a, shape_tail: tuple[int, ...] | None = None) -> np.ndarray:
    x = np.asarray(a, dtype=float)
    if shape_tail is not None and (x.ndim != 1 + len(shape_tail) or x.shape[1:] != shape_tail):
        raise ValueError(
            f"{name} must have shape (T, {', '.join(map(str, shape_tail))}), got {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite")
    return x


def trajectory_metrics(
    times,
    poses,
    commands,
    clearances=None,
    collisions=None,
    goal=None,
    goal_tolerance: float = 0.2,
    limits=None,
) -> dict:
    """Quality metrics of one run.

    Parameters
    ----------
    times : array_like
        ``(T,)`` strictly increasing time stamps, s.
    poses : array_like
        ``(T, 3)`` poses ``[x, y, theta]`` (m, m, rad) at ``times``.
    commands : array_like
        ``(T, 3)`` commands ``[v, vy, omega]`` applied from each time (``core.types.Command``
        order of :meth:`Command.as_array`), m/s and rad/s.
    clearances : array_like, optional
        ``(T,)`` true gap from the robot to the nearest obstacle surface at each time, m
        (negative = overlap). Omitted -> ``min_clearance`` is NaN.
    collisions : array_like or int, optional
        ``(T,)`` bool flags of contact, or a count. Omitted -> counted from ``clearances < 0``
        (0 without clearances).
    goal : array_like, optional
        ``(2,)`` goal, m; gives ``time_to_goal`` (first time within ``goal_tolerance``, NaN if
        never) and ``final_goal_distance``.
    goal_tolerance : float
        Goal radius, m.
    limits : core.kinematics.KinematicLimits, optional
        Enables ``smoothness_normalised``.

    Returns
    -------
    dict
        ``smoothness`` (sum of squared command changes per step, see the module docstring),
        ``smoothness_rate``, ``smoothness_normalised`` (NaN without limits), ``path_length`` (m),
        ``duration`` (s), ``time_to_goal`` (s from ``times[0]``), ``reached`` (bool),
        ``final_goal_distance`` (m), ``min_clearance`` (m), ``collisions`` (count of steps in
        contact), ``mean_abs_omega`` (rad/s), ``mean_speed`` (m/s), ``steps``.
    """
    t = _arr("times", times).ravel()
    p = _arr("poses", poses, (3,))
    u = _arr("commands", commands, (3,))
    n = t.shape[0]
    if p.shape[0] != n or u.shape[0] != n:
        raise ValueError(
            f"times, poses and commands must have the same length, got {n}, "
            f"{p.shape[0]}, {u.shape[0]}"
        )
    if n == 0:
        raise ValueError("trajectory_metrics needs at least one sample")
    if n > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("times must be strictly increasing")
    if not (np.isfinite(goal_tolerance) and goal_tolerance >= 0):
        raise ValueError(f"goal_tolerance must be >= 0, got {goal_tolerance!r}")

    du = np.diff(u, axis=0)
    smooth = float(np.sum(du**2))
    dts = np.diff(t)
    rate = float(np.mean(np.sum(du**2, axis=1) / dts**2)) if n > 1 else 0.0
    if limits is not None and n > 1:
        scale = np.array([limits.a_max, limits.a_max, limits.alpha_max])[None] * dts[:, None]
        norm = float(np.sum((du / scale) ** 2))
    else:
        norm = float("nan")

    seg = np.hypot(*np.diff(p[:, :2], axis=0).T) if n > 1 else np.zeros(0)
    out = {
        "smoothness": smooth,
        "smoothness_rate": rate,
        "smoothness_normalised": norm,
        "path_length": float(np.sum(seg)),
        "duration": float(t[-1] - t[0]),
        "mean_abs_omega": float(np.mean(np.abs(u[:, 2]))),
        "mean_speed": float(np.mean(np.hypot(u[:, 0], u[:, 1]))),
        "steps": int(n),
    }

    if clearances is not None:
        c = np.asarray(clearances, dtype=float).ravel()
        if c.shape[0] != n or np.any(np.isnan(c)):
            raise ValueError("clearances must be (T,) and not NaN")
        out["min_clearance"] = float(np.min(c))
    else:
        c = None
        out["min_clearance"] = float("nan")
    if collisions is None:
        out["collisions"] = int(np.sum(c < 0.0)) if c is not None else 0
    elif np.ndim(collisions) == 0:
        if int(collisions) != collisions or collisions < 0:
            raise ValueError(f"collisions must be a count >= 0 or (T,) flags, got {collisions!r}")
        out["collisions"] = int(collisions)
    else:
        col = np.asarray(collisions, dtype=bool).ravel()
        if col.shape[0] != n:
            raise ValueError("collisions must be (T,) or a count")
        out["collisions"] = int(np.sum(col))

    if goal is not None:
        g = _arr("goal", goal).ravel()
        if g.shape != (2,):
            raise ValueError("goal must be (2,)")
        d = np.hypot(p[:, 0] - g[0], p[:, 1] - g[1])
        hit = np.nonzero(d <= goal_tolerance)[0]
        out["reached"] = bool(hit.size)
        out["time_to_goal"] = float(t[hit[0]] - t[0]) if hit.size else float("nan")
        out["final_goal_distance"] = float(d[-1])
    else:
        out["reached"] = False
        out["time_to_goal"] = float("nan")
        out["final_goal_distance"] = float("nan")
    return out


__all__ = ["trajectory_metrics"]
