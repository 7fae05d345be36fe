"""Shared pieces of the follower controllers: result type, input checks, limits, memory."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chainscout.core.kinematics import MECANUM, KinematicLimits
from chainscout.core.se2 import relative
from chainscout.core.types import Command, State
from chainscout.formation.dynamics import FollowerReference, tracking_reference, virtual_velocity
from chainscout.formation.virtual import FormationOffset
from chainscout.planning.local.base import Obstacles, build_params, check_nonneg, check_positive

__all__ = [
    "FollowerBase",
    "FollowerResult",
    "as_obstacles",
    "build_params",
    "check_nonneg",
    "positive",
]


@dataclass(frozen=True, eq=False)
class FollowerResult:
    """What a follower controller returns for one tick.

    Attributes
    ----------
    command : Command
        Body-frame command within the follower's limits.
    status : str
        ``"ok"`` or a degraded mode (see :mod:`formation.control`).
    errors : numpy.ndarray
        ``(3,)`` ``[e_x, e_y, e_theta]`` (m, m, rad) of the follower relative to the reference it
        tracks, in the follower frame (for mecanum followers and straight motion these are the
        paper's Eqs. 4-6 errors).
    info : dict
        Diagnostics: ``V`` (Lyapunov function value), ``errors_virtual`` (errors with the paper's
        ``theta_V = theta_L``), ``reference`` (``[x, y, theta, v, vy, omega]``), ``solve_time_s``, ...
    """

    command: Command
    status: str
    errors: np.ndarray
    info: dict = field(default_factory=dict)


positive = check_positive  # the formation parameter sets' name for the shared check


def as_obstacles(obstacles) -> Obstacles:
    """A :class:`planning.local.Obstacles` from ``None`` (none), an ``Obstacles`` (as is) or
    ``(M, 2)`` world points, m (ValueError if malformed or not finite)."""
    if obstacles is None:
        return Obstacles.empty()
    if isinstance(obstacles, Obstacles):
        return obstacles
    return Obstacles(points=np.asarray(obstacles, dtype=float).reshape(-1, 2))


class FollowerBase:
    """Input checks, reference computation, leader-acceleration memory and command limiting.

    Parameters
    ----------
    limits : KinematicLimits
        Follower base limits; ``limits.model`` selects the law.
    accel_limits : bool
        Clip the change of each command channel to ``a_max dt`` / ``alpha_max dt``.
    leader_filter_tau : float
        Time constant of a first-order low-pass filter on the received leader command, s
        (0 = none). Against noisy leader velocities: the course reference of a unicycle depends on
        ``omega_L`` and on its derivative.
    """

    name = "base"

    def __init__(
        self, limits: KinematicLimits, accel_limits: bool = True, leader_filter_tau: float = 0.0
    ):
        self.limits = limits
        self.model = limits.model
        self.accel_limits = bool(accel_limits)
        self.leader_filter_tau = float(leader_filter_tau)
        self.reset()

    def reset(self) -> None:
        self._prev_leader_cmd = None
        self._filtered_cmd = None
        self._direction = 1

    def filter_leader(self, leader_cmd: Command, dt: float) -> Command:
        """The leader command through the low-pass filter (identity for ``tau = 0``)."""
        if self.leader_filter_tau <= 0:
            return leader_cmd
        u = leader_cmd.as_array()
        if self._filtered_cmd is None:
            self._filtered_cmd = u
        else:
            a = dt / (self.leader_filter_tau + dt)
            self._filtered_cmd = self._filtered_cmd + a * (u - self._filtered_cmd)
        f = self._filtered_cmd
        return Command(float(f[0]), float(f[2]), float(f[1]))

    # -- inputs -------------------------------------------------------------------------------
    @staticmethod
    def check_inputs(follower, leader, leader_cmd, offset, dt) -> float:
        if not isinstance(follower, State):
            raise TypeError(f"follower must be a core.types.State, got {type(follower).__name__}")
        if not isinstance(leader, State):
            raise TypeError(f"leader must be a core.types.State, got {type(leader).__name__}")
        if not isinstance(leader_cmd, Command):
            raise TypeError(f"leader_cmd must be a Command, got {type(leader_cmd).__name__}")
        if not isinstance(offset, FormationOffset):
            raise TypeError(f"offset must be a FormationOffset, got {type(offset).__name__}")
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt!r}")
        return dt

    def leader_acc(self, leader_cmd: Command, dt: float) -> np.ndarray:
        """Finite-difference estimate of the leader's body acceleration ``[v', vy', omega']``."""
        u = leader_cmd.as_array()
        acc = np.zeros(3) if self._prev_leader_cmd is None else (u - self._prev_leader_cmd) / dt
        self._prev_leader_cmd = u
        return acc

    def direction(self, leader_cmd: Command, offset: FormationOffset, hysteresis: float) -> int:
        """Travel direction of the virtual robot, with a hysteresis band (m/s) against chatter."""
        uv = float(virtual_velocity(leader_cmd, offset)[0])
        if self._direction == 1 and uv < -hysteresis:
            self._direction = -1
        elif self._direction == -1 and uv > hysteresis:
            self._direction = 1
        return self._direction

    def reference(
        self, leader: State, leader_cmd: Command, offset, acc, direction
    ) -> FollowerReference:
        return tracking_reference(
            leader.pose.as_array(), leader_cmd, offset, self.model, acc, direction
        )

    @staticmethod
    def errors_to(ref: FollowerReference, follower: State) -> np.ndarray:
        """Follower-frame errors ``[e_x, e_y, e_theta]`` of the reference pose."""
        return relative(follower.pose.as_array(), ref.pose)

    # -- outputs ------------------------------------------------------------------------------
    def limit(self, v: float, vy: float, omega: float, follower: State, dt: float):
        """Clip a command to the velocity (and optionally acceleration) limits.

        Returns ``(Command, saturated: bool)``.
        """
        lim = self.limits
        lo_v, hi_v = lim.v_min, lim.v_max
        lo_w, hi_w = -lim.omega_max, lim.omega_max
        lo_y, hi_y = -lim.vy_max, lim.vy_max
        if self.accel_limits:
            dv, dw = lim.a_max * dt, lim.alpha_max * dt
            lo_v, hi_v = max(lo_v, follower.v - dv), min(hi_v, follower.v + dv)
            lo_w, hi_w = max(lo_w, follower.omega - dw), min(hi_w, follower.omega + dw)
            lo_y, hi_y = max(lo_y, follower.vy - dv), min(hi_y, follower.vy + dv)
            # A state outside the limits (e.g. after a limit change) must still give a valid box.
            lo_v, hi_v = min(lo_v, lim.v_max), max(hi_v, lim.v_min)
            lo_w, hi_w = min(lo_w, lim.omega_max), max(hi_w, -lim.omega_max)
            lo_y, hi_y = min(lo_y, lim.vy_max), max(hi_y, -lim.vy_max)
        vc = min(max(float(v), lo_v), hi_v)  # scalar clip (np.clip is slow on scalars)
        wc = min(max(float(omega), lo_w), hi_w)
        yc = min(max(float(vy), lo_y), hi_y) if self.model == MECANUM else 0.0
        sat = abs(vc - v) > 1e-9 or abs(wc - omega) > 1e-9
        if self.model == MECANUM:
            sat = sat or abs(yc - vy) > 1e-9
        return Command(vc, wc, yc), sat

    @staticmethod
    def base_info(ref: FollowerReference, leader: State, follower: State, offset) -> dict:
        lp = leader.pose
        a = offset.phi_lv + lp.theta
        virtual = np.array(
            [lp.x + offset.d_lv * np.cos(a), lp.y + offset.d_lv * np.sin(a), lp.theta]
        )  # Eq. 2 (inputs already validated)
        return {
            "reference": np.array([*ref.pose, ref.v, ref.vy, ref.omega]),
            "errors_virtual": relative(follower.pose.as_array(), virtual),
        }
