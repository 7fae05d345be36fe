"""Pure pursuit: the obstacle-blind path follower of the paper's A*-only baseline.

It steers towards a look-ahead point on the reference path at the top speed (slowed in sharp
turns), within the acceleration limits, and ignores every obstacle by design: the paper compares
its fused planner with a robot that follows a static A* plan and so drives into what moves.
It is a :class:`~chainscout.planning.local.base.LocalController` like the DWA and the NMPC,
so the mission can run it behind the same protocol.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from chainscout.core.angles import angle_diff
from chainscout.core.kinematics import UNICYCLE, KinematicLimits
from chainscout.core.types import Command, State
from chainscout.core.validation import check_nonneg, check_positive
from chainscout.planning.local.base import (
    STATUS_GOAL_REACHED,
    STATUS_OK,
    ControlResult,
    Obstacles,
    Reference,
    check_state,
)


@dataclass(frozen=True)
class PurePursuitParams:
    """Parameters of :class:`PurePursuit`.

    Attributes
    ----------
    dt : float
        Control period, s (> 0).
    lookahead : float
        Distance of the look-ahead point along the path, m (> 0).
    goal_tolerance : float
        Distance to the goal at which the robot brakes to rest, m (>= 0).
    min_speed_fraction : float
        Floor of the speed used in the curvature, as a fraction of ``v_max`` (>= 0), so the
        robot still turns towards a carrot behind it while it has slowed down.
    """

    dt: float = 0.1
    lookahead: float = 0.3
    goal_tolerance: float = 0.15
    min_speed_fraction: float = 0.2

    def __post_init__(self):
        check_positive(self, "dt", "lookahead")
        check_nonneg(self, "goal_tolerance", "min_speed_fraction")


def pursuit_step(pose, carrot, u_prev, limits: KinematicLimits, dt: float, floor: float = 0.2):
    """One pure-pursuit command ``[v, omega]`` towards ``carrot``, within the acceleration limits.

    Parameters
    ----------
    pose : array_like
        ``[x, y, theta]``, m and rad.
    carrot : array_like
        Look-ahead point ``(x, y)``, m.
    u_prev : array_like
        Previous ``[v, omega]``, m/s and rad/s.
    limits : KinematicLimits
        Speed and acceleration limits.
    dt : float
        Control period, s.
    floor : float
        Speed floor of the curvature term, fraction of ``v_max``.

    Returns
    -------
    numpy.ndarray
        ``[v, omega]``: curvature ``2 sin(alpha) / L`` at ``v_max cos(alpha)``.
    """
    pose = np.asarray(pose, dtype=float)
    u_prev = np.asarray(u_prev, dtype=float)
    d = np.asarray(carrot, dtype=float) - pose[:2]
    dist = float(np.hypot(*d))
    if dist < 1e-9:
        target = np.zeros(2)
    else:
        alpha = float(angle_diff(math.atan2(d[1], d[0]), pose[2]))
        v = limits.v_max * max(0.0, math.cos(alpha))
        w = 2.0 * max(v, floor * limits.v_max) * math.sin(alpha) / max(dist, 1e-6)
        target = np.array([v, np.clip(w, -limits.omega_max, limits.omega_max)])
    dv, dw = limits.a_max * dt, limits.alpha_max * dt
    return np.array(
        [
            u_prev[0] + np.clip(target[0] - u_prev[0], -dv, dv),
            u_prev[1] + np.clip(target[1] - u_prev[1], -dw, dw),
        ]
    )


class PurePursuit:
    """Obstacle-blind pure pursuit of the reference path (the A*-only baseline).

    Parameters
    ----------
    limits : KinematicLimits
        The robot's limits; a mecanum base is driven like a unicycle (no sideways speed).
    params : PurePursuitParams
        Look-ahead, goal tolerance and control period.
    """

    critics: tuple = ()  # no cost terms: it scores nothing

    def __init__(self, limits: KinematicLimits | None = None, params: PurePursuitParams = None):
        self.limits = limits if limits is not None else UNICYCLE
        self.params = params if params is not None else PurePursuitParams()
        self.dt = self.params.dt

    def reset(self) -> None:
        """Nothing is remembered between calls (the previous command is the state's)."""

    def command(self, state: State, reference: Reference, obstacles: Obstacles) -> ControlResult:
        """Steer to the look-ahead point of ``reference``; ``obstacles`` are not looked at."""
        t0 = time.perf_counter()
        pose = check_state(state)
        if not isinstance(reference, Reference) or not isinstance(obstacles, Obstacles):
            raise ValueError("command() needs a Reference and an Obstacles")
        u_prev = np.array([state.v, state.omega])
        if float(np.hypot(*(reference.goal - pose[:2]))) <= self.params.goal_tolerance:
            carrot, status = pose[:2], STATUS_GOAL_REACHED
            dv, dw = self.limits.a_max * self.dt, self.limits.alpha_max * self.dt
            u = u_prev - np.clip(u_prev, [-dv, -dw], [dv, dw])
        else:
            carrot = reference.carrot(pose[:2], self.params.lookahead)
            status = STATUS_OK
            u = pursuit_step(
                pose, carrot, u_prev, self.limits, self.dt, self.params.min_speed_fraction
            )
        u[0] = float(np.clip(u[0], self.limits.v_min, self.limits.v_max))
        return ControlResult(
            command=Command(v=float(u[0]), omega=float(u[1])),
            status=status,
            solve_time_s=time.perf_counter() - t0,
            info={"carrot": np.asarray(carrot, dtype=float)},
        )
