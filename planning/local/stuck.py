"""No-progress detection and recovery for local controllers.

A sampling controller can settle in a local minimum: the classic case (PythonRobotics issue
#379) is a robot facing an obstacle that lies on the straight line to the goal, where every
admissible forward motion scores worse than standing still and the robot freezes. The
:class:`StuckMonitor` watches the progress measure (distance left along the reference, see
:meth:`planning.local.base.Reference.remaining`) and, when it has not dropped by
``min_progress`` within ``window_s``, runs a recovery. A robot that has drifted off its
reference path by more than ``rejoin_distance`` (typically pressed against a corner it cut)
rejoins it: it turns in place to face the nearest path point and drives there slowly while the
way is clear. Otherwise it rotates in place towards the freer side (always collision-free for a
disc robot), then backs off if the base can reverse and the way back is clear. After
``max_attempts`` recoveries without progress it reports ``"replan-requested"`` once (braking),
clears its history and hands control back.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from chainscout.core.kinematics import KinematicLimits, rollout
from chainscout.core.validation import check_nonneg, check_positive
from chainscout.planning.local.base import (
    STATUS_REPLAN,
    STATUS_STUCK_RECOVERY,
    Obstacles,
    brake,
    control_steps,
)
from chainscout.planning.local.critics import clearance


@dataclass(frozen=True)
class StuckParams:
    """Stuck detection and recovery settings.

    Attributes
    ----------
    window_s : float
        Look-back window, s.
    min_progress : float
        Required decrease of the remaining distance over the window, m.
    rotate_s : float
        Duration of the rotate-in-place phase, s.
    backoff_s : float
        Duration of the back-off phase, s (skipped if the base cannot reverse or it is unsafe).
    backoff_speed : float
        Reverse speed magnitude, m/s.
    max_attempts : int
        Recoveries before ``"replan-requested"``.
    rejoin_distance : float
        Distance from the reference path above which a recovery first rejoins the path, m
        (0 disables rejoining).
    """

    window_s: float = 4.0
    min_progress: float = 0.15
    rotate_s: float = 1.5
    backoff_s: float = 1.0
    backoff_speed: float = 0.2
    max_attempts: int = 2
    rejoin_distance: float = 0.05

    def __post_init__(self):
        check_positive(self, "window_s", "min_progress", "rotate_s", "backoff_speed")
        check_nonneg(self, "backoff_s", "rejoin_distance")
        if int(self.max_attempts) != self.max_attempts or self.max_attempts < 0:
            raise ValueError(f"StuckParams.max_attempts must be an int >= 0: {self.max_attempts}")


class StuckMonitor:
    """Progress watchdog plus recovery state machine (one per controller).

    Parameters
    ----------
    params : StuckParams
        Settings.
    dt : float
        Control period, s (one :meth:`update` per period).
    """

    def __init__(self, params: StuckParams, dt: float):
        self.params = params
        self.dt = float(dt)
        self._n = max(2, int(round(params.window_s / dt)) + 1)
        self.reset()

    def reset(self) -> None:
        """Forget the history and any recovery in progress."""
        self._hist: deque[float] = deque(maxlen=self._n)
        self._phase: str | None = None
        self._phase_left = 0
        self._turn_sign = 1.0
        self._target: np.ndarray | None = None
        self.attempts = 0

    @property
    def recovering(self) -> bool:
        return self._phase is not None

    def observe(self, remaining: float) -> bool:
        """Record the remaining distance (m); True when the window shows no progress."""
        self._hist.append(float(remaining))
        if len(self._hist) < self._n:
            return False
        return (self._hist[0] - min(self._hist)) < self.params.min_progress

    def new_goal(self) -> None:
        """Call when the goal changes: the old distances say nothing about the new goal."""
        self._hist.clear()

    def progress_made(self) -> None:
        """Call on goal arrival: clears history and attempts."""
        self._hist.clear()
        self.attempts = 0

    def start(
        self, pose: np.ndarray, obstacles: Obstacles, robot_radius: float, reference=None
    ) -> str:
        """Begin a recovery (or return ``"replan-requested"`` when attempts are exhausted).

        ``reference`` (a :class:`planning.local.base.Reference`) enables rejoining its path.
        """
        self._hist.clear()
        if self.attempts >= self.params.max_attempts:
            self.attempts = 0
            self._phase = None
            return STATUS_REPLAN
        self.attempts += 1
        p = self.params
        self._target = None
        if reference is not None and reference.path is not None and p.rejoin_distance > 0:
            near, d = reference.nearest(pose[:2])
            if d > p.rejoin_distance:
                self._target = near
        self._phase_left = max(1, int(round(p.rotate_s / self.dt)))
        if self._target is not None:
            self._phase = "face"
            self._phase_left = -1  # set from the yaw-rate limit on the first step
        else:
            self._turn_sign = _freer_side(pose, obstacles, robot_radius)
            self._phase = "rotate"
        return STATUS_STUCK_RECOVERY

    def recovery_controls(
        self,
        pose: np.ndarray,
        u_current: np.ndarray,
        obstacles: Obstacles,
        limits: KinematicLimits,
        robot_radius: float,
    ) -> np.ndarray | None:
        """Controls of the current recovery step (model order), or None when it has ended."""
        if self._phase is None:
            return None
        u = np.asarray(u_current, dtype=float)
        if self._phase in ("face", "rejoin"):
            return self._rejoin_controls(pose, u, obstacles, limits, robot_radius)
        if self._phase == "backoff":
            target = np.zeros_like(u)
            target[0] = -min(self.params.backoff_speed, -limits.v_min)
            out = _towards(u, target, limits, self.dt)
            if not _safe(pose, out, obstacles, limits, self.dt, robot_radius):
                out = brake(u, limits, self.dt)
                self._phase_left = 0
        else:
            target = np.zeros_like(u)
            target[-1] = self._turn_sign * 0.6 * limits.omega_max
            out = _towards(u, target, limits, self.dt)
            out[:-1] = brake(u, limits, self.dt)[:-1]
        self._phase_left -= 1
        if self._phase_left <= 0:
            if self._phase == "rotate" and self.params.backoff_s > 0 and limits.v_min < 0:
                self._phase = "backoff"
                self._phase_left = max(1, int(round(self.params.backoff_s / self.dt)))
            else:
                self._phase = None
        return out

    def _rejoin_controls(self, pose, u, obstacles, limits, robot_radius) -> np.ndarray | None:
        """Face the rejoin point, then drive to it while holding the speed stays collision-free
        until arrival; the recovery ends on arrival, when blocked or when time is up."""
        from chainscout.core.angles import angle_diff

        rel = self._target - pose[:2]
        dist = float(np.hypot(*rel))
        err = float(angle_diff(np.arctan2(rel[1], rel[0]), pose[2]))
        target = np.zeros_like(u)
        if self._phase == "face":
            if self._phase_left < 0:
                # a half turn at the recovery's yaw rate, plus spin-up
                turn_s = np.pi / (0.6 * max(limits.omega_max, 1e-6)) + 1.0
                self._phase_left = max(1, int(np.ceil(max(turn_s, self.params.rotate_s) / self.dt)))
            target[-1] = np.clip(2.0 * err, -0.6 * limits.omega_max, 0.6 * limits.omega_max)
            out = _towards(u, target, limits, self.dt)
            out[:-1] = brake(u, limits, self.dt)[:-1]
            self._phase_left -= 1
            if abs(err) < 0.1 and np.allclose(out[:-1], 0.0):
                speed = min(self.params.backoff_speed, limits.v_max)
                self._phase = "rejoin"
                self._phase_left = max(1, int(np.ceil((dist / speed + 1.0) / self.dt)))
            elif self._phase_left <= 0:
                self._phase = None
            return out
        if dist < 0.02 or self._phase_left <= 0:
            self._phase = None
            return None
        # slow down on arrival (v^2 <= 2 a d) and keep the heading on the point
        speed = min(self.params.backoff_speed, limits.v_max, float(np.sqrt(limits.a_max * dist)))
        target[0] = speed * max(0.0, float(np.cos(err)))
        target[-1] = np.clip(2.0 * err, -limits.omega_max, limits.omega_max)
        out = _towards(u, target, limits, self.dt)
        horizon = min(1.0, dist / max(abs(out[0]), 1e-3))
        if not _safe(pose, out, obstacles, limits, self.dt, robot_radius, horizon_s=horizon):
            self._phase = None
            return brake(u, limits, self.dt)
        self._phase_left -= 1
        return out


def _towards(u, target, limits: KinematicLimits, dt: float) -> np.ndarray:
    step = control_steps(limits, dt)
    return u + np.clip(target - u, -step, step)


def _safe(pose, u, obstacles, limits, dt, robot_radius, horizon_s: float = 1.0) -> bool:
    """True if holding ``u`` for ``horizon_s`` keeps a positive gap, and braking to rest after
    one period of ``u`` stays clear of the walls and the predicted discs (the recovery keeps the
    controllers' passive safety)."""
    from chainscout.planning.local.passive import braking_check

    if obstacles.is_empty:
        return True
    n = max(1, int(round(horizon_s / dt)))
    controls = np.broadcast_to(u, (1, n, u.shape[0]))
    poses = rollout(pose, controls, dt, limits.model)
    if not np.all(clearance(poses, obstacles, dt, robot_radius) > 0.0):
        return False
    return bool(braking_check(pose, u[None, :], limits, dt, obstacles, robot_radius).ok[0])


def _freer_side(pose: np.ndarray, obstacles: Obstacles, robot_radius: float) -> float:
    """+1 (turn left) or -1 (turn right): the side whose obstacles in front are farther."""
    if obstacles.n_points == 0 and obstacles.n_discs == 0:
        return 1.0
    pts = np.vstack([obstacles.points, obstacles.centers])
    rel = pts - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    lx, ly = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
    near = np.hypot(lx, ly) < 3.0 + robot_radius
    left = np.sum(near & (ly > 0))
    right = np.sum(near & (ly <= 0))
    return 1.0 if left <= right else -1.0
