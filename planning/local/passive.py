"""Passive safety: can the robot still come to rest before anything reaches it?

A motion is *passively safe* if, after executing it for one control period, braking to rest at
the acceleration limits (every control channel at once: ``v`` and ``omega`` for a unicycle,
``vx``, ``vy`` and ``omega`` for mecanum, see :func:`planning.local.base.brake`) keeps the robot
clear of the static points and of the moving discs, each predicted at constant velocity and grown
by its uncertainty (``radius + sigma0 + growth * t``), until the robot is at rest. If a disc that
does not give way touches the robot at all, the robot is then standing still: the contact is the
disc's doing, not the robot's.

:func:`braking_check` runs that braking profile for a whole batch of constant-command samples in
one compiled pass (one extra short rollout per sample, ending at rest) and also watches the robot
at rest until ``watch_s`` for the first disc contact, the measure a controller maximises when no
motion is passively safe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from chainscout.core.kinematics import KinematicLimits
from chainscout.planning.local.base import Obstacles, control_steps

_EPS2 = 1e-12  # as the critics' gaps
_MAX_STEPS = 100_000  # guard of the compiled loop (a brake from any finite speed ends sooner)


@njit(cache=True)
def _braking_scan(
    pose, u, step, mecanum, dt, pts, radius, pt_floor, discs, sigma0, growth, watch_s, ok, ttc,
    t_rest, hit,
):  # fmt: skip  # pragma: no cover - compiled
    m = u.shape[1]
    for i in range(u.shape[0]):
        x = pose[0]
        y = pose[1]
        th = pose[2]
        c = u[i].copy()
        t = 0.0
        first = np.inf
        static = False
        rest = False
        tr = 0.0
        # how far the nearest disc was above its floor at the previous check: the contact
        # time is interpolated within the step (contacts of profiles a few cm apart would
        # otherwise tie at dt)
        g_prev = np.inf
        for j in range(discs.shape[0]):
            dx = x - discs[j, 0]
            dy = y - discs[j, 1]
            g = np.sqrt(dx * dx + dy * dy + _EPS2) - discs[j, 4] - sigma0 - radius
            g_prev = min(g_prev, g - discs[j, 6])
        for _ in range(_MAX_STEPS):
            if not rest:
                moving = False
                for j in range(m - 1):
                    if c[j] != 0.0:
                        moving = True
                if not moving:
                    rest = True
                    tr = t
            if rest and (first < np.inf or t >= watch_s or discs.shape[0] == 0):
                break
            if not rest:
                # Euler step along the heading held before it, as core.kinematics.rollout
                cs = np.cos(th)
                sn = np.sin(th)
                if mecanum:
                    x += (c[0] * cs - c[1] * sn) * dt
                    y += (c[0] * sn + c[1] * cs) * dt
                else:
                    x += c[0] * cs * dt
                    y += c[0] * sn * dt
            th += c[m - 1] * dt
            t += dt
            if not rest:
                for j in range(pts.shape[0]):
                    dx = x - pts[j, 0]
                    dy = y - pts[j, 1]
                    if np.sqrt(dx * dx + dy * dy + _EPS2) - radius <= pt_floor:
                        static = True
                        break
            if first == np.inf and discs.shape[0] > 0:
                g_now = np.inf
                for j in range(discs.shape[0]):
                    dx = x - (discs[j, 0] + t * discs[j, 2])
                    dy = y - (discs[j, 1] + t * discs[j, 3])
                    r = discs[j, 4] + sigma0 + (growth + discs[j, 5]) * t
                    g = np.sqrt(dx * dx + dy * dy + _EPS2) - r - radius
                    g_now = min(g_now, g - discs[j, 6])
                if g_now <= 0.0:
                    if g_prev > 0.0 and g_prev < np.inf:
                        first = t - dt * (0.0 - g_now) / (g_prev - g_now)
                    else:
                        first = t - dt
                g_prev = g_now
            # brake every channel by at most its acceleration limit times dt
            for j in range(m):
                d = min(max(c[j], -step[j]), step[j])
                c[j] = c[j] - d
                if abs(c[j]) < 1e-12:  # round-off of the subtraction: at rest
                    c[j] = 0.0
        ok[i] = (not static) and first > tr
        ttc[i] = first
        t_rest[i] = tr
        hit[i] = static


@dataclass(frozen=True, eq=False)
class BrakingCheck:
    """Outcome of :func:`braking_check` for ``N`` samples.

    Attributes
    ----------
    ok : numpy.ndarray
        ``(N,)`` bool: passively safe (clear of everything until at rest).
    time_to_contact : numpy.ndarray
        ``(N,)`` time of the first disc contact along the profile, at rest included up to
        ``watch_s``, s (``inf``: none seen); interpolated linearly in the gap within the step
        where it drops to the floor, so that profiles a few centimetres apart do not tie.
    rest_time : numpy.ndarray
        ``(N,)`` time at which the robot is at rest, s.
    static_hit : numpy.ndarray
        ``(N,)`` bool: the profile meets a static point before rest.
    """

    ok: np.ndarray
    time_to_contact: np.ndarray
    rest_time: np.ndarray
    static_hit: np.ndarray


def braking_check(
    pose,
    samples,
    limits: KinematicLimits,
    dt: float,
    obstacles: Obstacles,
    robot_radius: float,
    sigma0: float = 0.0,
    growth: float = 0.0,
    point_floor: float = 0.0,
    disc_floor=0.0,
    watch_s: float = 0.0,
) -> BrakingCheck:
    """Passive-safety test of constant-command samples (see the module docstring).

    Parameters
    ----------
    pose : array_like
        ``(3,)`` current pose ``[x, y, theta]``, m / rad.
    samples : array_like
        ``(N, m)`` commands in the model's control order, each held for one period ``dt``
        before braking.
    limits : KinematicLimits
        Accelerations of the brake and the kinematic model.
    dt : float
        Control period and integration step, s.
    obstacles : Obstacles
        Static points and moving discs (constant velocity), world frame.
    robot_radius : float
        Robot disc radius, m.
    sigma0, growth : float
        Disc uncertainty: radius grows to ``radius + sigma0 + (growth + g) * t`` (m, m/s), ``g``
        each disc's own :attr:`Obstacles.growth`.
    point_floor : float
        Gap at or below which a point counts as touched, m (0 normally; negative for a robot
        that is already inside its margin).
    disc_floor : float or array_like
        The same for the discs, m: one for all or ``(K,)``, one per disc (a robot inside one
        disc's margin keeps every other disc's floor at 0).
    watch_s : float
        How long the robot at rest is watched for the first disc contact, s.

    Returns
    -------
    BrakingCheck
    """
    u = np.ascontiguousarray(samples, dtype=float)
    n = u.shape[0]
    p = np.ascontiguousarray(pose, dtype=float).reshape(3)
    step = np.ascontiguousarray(control_steps(limits, dt), dtype=float)
    pts = obstacles.points
    if pts.shape[0] and n:
        # only points the brake can reach: top speed for one period, then the stopping distance
        # (plus one step of the discretisation) at the slowest linear deceleration
        s = float(np.max(np.sqrt(np.sum(u[:, :-1] ** 2, axis=1))))
        reach = s * 2.0 * dt + s * s / (2.0 * limits.a_max)
        near = np.hypot(*(pts - p[:2]).T) <= reach + robot_radius + max(point_floor, 0.0) + 1e-6
        pts = pts[near]
    discs = np.zeros((obstacles.n_discs, 7))
    discs[:, :2] = obstacles.centers
    discs[:, 2:4] = obstacles.velocities
    discs[:, 4] = obstacles.radii
    discs[:, 5] = obstacles.growth
    floor = np.asarray(disc_floor, dtype=float)
    if floor.ndim > 1 or floor.size not in (1, obstacles.n_discs) or not np.all(np.isfinite(floor)):
        raise ValueError(f"disc_floor must be finite, one or one per disc, got shape {floor.shape}")
    discs[:, 6] = floor
    ok = np.empty(n, dtype=np.bool_)
    ttc = np.empty(n)
    t_rest = np.empty(n)
    hit = np.empty(n, dtype=np.bool_)
    _braking_scan(
        p, u, step, limits.n_controls == 3, float(dt), np.ascontiguousarray(pts, dtype=float),
        float(robot_radius), float(point_floor), discs, float(sigma0), float(growth),
        float(watch_s), ok, ttc, t_rest, hit,
    )  # fmt: skip
    return BrakingCheck(ok=ok, time_to_contact=ttc, rest_time=t_rest, static_hit=hit)


__all__ = ["BrakingCheck", "braking_check"]
