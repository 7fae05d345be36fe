"""Kinematic models as pure functions, batched over ``(N, T)`` command arrays, with CasADi twins.

Two models, both integrated with the forward-Euler step the DWA literature uses (paper Eq. 10):

* unicycle / differential drive, body command ``(v, omega)``;
* mecanum / omnidirectional (paper Eq. 1), body command ``(vx, vy, omega)``.

The NMPC uses the CasADi twins so that its predictions equal the DWA rollouts to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UNICYCLE = "unicycle"
MECANUM = "mecanum"
MODELS = (UNICYCLE, MECANUM)


@dataclass(frozen=True)
class KinematicLimits:
    """Velocity and acceleration limits of a robot base.

    Attributes
    ----------
    model : str
        ``"unicycle"`` or ``"mecanum"``.
    v_max : float
        Max forward speed, m/s.
    v_min : float
        Min forward speed (negative = reversing allowed), m/s.
    vy_max : float
        Max lateral speed magnitude, m/s (mecanum only; 0 for unicycle).
    omega_max : float
        Max yaw-rate magnitude, rad/s.
    a_max : float
        Max forward (and lateral) acceleration magnitude, m/s^2.
    alpha_max : float
        Max yaw acceleration magnitude, rad/s^2.
    """

    model: str = UNICYCLE
    v_max: float = 1.0
    v_min: float = 0.0
    vy_max: float = 0.0
    omega_max: float = 1.5
    a_max: float = 1.0
    alpha_max: float = 3.0

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"KinematicLimits.model must be one of {MODELS}, got {self.model!r}")
        for name in ("v_max", "omega_max", "a_max", "alpha_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"KinematicLimits.{name} must be > 0, got {v!r}")
        if not (np.isfinite(self.v_min) and self.v_min <= self.v_max):
            raise ValueError(f"KinematicLimits.v_min must be <= v_max, got {self.v_min!r}")
        if not (np.isfinite(self.vy_max) and self.vy_max >= 0):
            raise ValueError(f"KinematicLimits.vy_max must be >= 0, got {self.vy_max!r}")
        if self.model == UNICYCLE and self.vy_max != 0:
            raise ValueError("KinematicLimits.vy_max must be 0 for a unicycle")

    @property
    def n_controls(self) -> int:
        """2 for a unicycle ``(v, omega)``, 3 for mecanum ``(vx, vy, omega)``."""
        return 2 if self.model == UNICYCLE else 3


def unicycle_step(x, y, theta, v, omega, dt: float):
    """One Euler step of the unicycle; broadcasts over array inputs. Returns ``(x, y, theta)``.

    Heading is not wrapped (rollouts stay continuous); wrap with :func:`core.angles.wrap_angle`.
    """
    return (x + v * np.cos(theta) * dt, y + v * np.sin(theta) * dt, theta + omega * dt)


def mecanum_step(x, y, theta, vx, vy, omega, dt: float):
    """One Euler step of the mecanum base (body velocities rotated into the world)."""
    c, s = np.cos(theta), np.sin(theta)
    return (x + (vx * c - vy * s) * dt, y + (vx * s + vy * c) * dt, theta + omega * dt)


def rollout(pose, controls, dt: float, model: str = UNICYCLE) -> np.ndarray:
    """Roll a batch of command sequences forward from one pose.

    Parameters
    ----------
    pose : array_like
        ``(3,)`` start ``[x, y, theta]`` (m, m, rad).
    controls : array_like
        ``(N, T, 2)`` for a unicycle (``v, omega``) or ``(N, T, 3)`` for mecanum
        (``vx, vy, omega``); a ``(N, T)``-shaped command per channel, applied for ``dt`` each.
    dt : float
        Step, s.
    model : str
        ``"unicycle"`` or ``"mecanum"``.

    Returns
    -------
    numpy.ndarray
        ``(N, T, 3)`` poses after each step (the start pose is not included).
    """
    u = np.asarray(controls, dtype=float)
    p = np.asarray(pose, dtype=float)
    if model == UNICYCLE:
        if u.shape[-1] != 2:
            raise ValueError(f"unicycle controls need a last axis of 2, got {u.shape}")
        v, w = u[..., 0], u[..., 1]
        # Heading after k steps uses the yaw rates of the first k-1 steps (Euler, as the sim).
        th_after = p[2] + np.cumsum(w, axis=-1) * dt
        th_before = np.concatenate([np.full(w.shape[:-1] + (1,), p[2]), th_after[..., :-1]], -1)
        x = p[0] + np.cumsum(v * np.cos(th_before), axis=-1) * dt
        y = p[1] + np.cumsum(v * np.sin(th_before), axis=-1) * dt
    elif model == MECANUM:
        if u.shape[-1] != 3:
            raise ValueError(f"mecanum controls need a last axis of 3, got {u.shape}")
        vx, vy, w = u[..., 0], u[..., 1], u[..., 2]
        th_after = p[2] + np.cumsum(w, axis=-1) * dt
        th_before = np.concatenate([np.full(w.shape[:-1] + (1,), p[2]), th_after[..., :-1]], -1)
        c, s = np.cos(th_before), np.sin(th_before)
        x = p[0] + np.cumsum(vx * c - vy * s, axis=-1) * dt
        y = p[1] + np.cumsum(vx * s + vy * c, axis=-1) * dt
    else:
        raise ValueError(f"unknown kinematic model {model!r}")
    return np.stack([x, y, th_after], axis=-1)


def step(pose, command, dt: float, model: str = UNICYCLE) -> np.ndarray:
    """Advance one pose ``[x, y, theta]`` by one command ``[v, vy, omega]`` (``vy`` ignored for a
    unicycle). Heading is wrapped."""
    from core.angles import wrap_angle

    p = np.asarray(pose, dtype=float)
    v, vy, w = (float(c) for c in command)
    if model == UNICYCLE:
        x, y, th = unicycle_step(p[0], p[1], p[2], v, w, dt)
    elif model == MECANUM:
        x, y, th = mecanum_step(p[0], p[1], p[2], v, vy, w, dt)
    else:
        raise ValueError(f"unknown kinematic model {model!r}")
    return np.array([x, y, wrap_angle(th)])


# -- CasADi twins ---------------------------------------------------------------------------------


def casadi_step(state, control, dt: float, model: str = UNICYCLE):
    """CasADi twin of the Euler step: ``state`` is a 3-vector ``[x, y, theta]``, ``control`` is
    ``[v, omega]`` (unicycle) or ``[vx, vy, omega]`` (mecanum); SX or MX. Returns a 3-vector."""
    import casadi as ca

    th = state[2]
    if model == UNICYCLE:
        v, w = control[0], control[1]
        return ca.vertcat(
            state[0] + v * ca.cos(th) * dt, state[1] + v * ca.sin(th) * dt, th + w * dt
        )
    if model == MECANUM:
        vx, vy, w = control[0], control[1], control[2]
        c, s = ca.cos(th), ca.sin(th)
        return ca.vertcat(
            state[0] + (vx * c - vy * s) * dt, state[1] + (vx * s + vy * c) * dt, th + w * dt
        )
    raise ValueError(f"unknown kinematic model {model!r}")


def casadi_rollout(pose, controls, dt: float, model: str = UNICYCLE):
    """CasADi twin of :func:`rollout` for one sequence: ``controls`` is ``(T, m)``; returns a
    ``(T, 3)`` matrix of poses after each step."""
    import casadi as ca

    s = ca.vertcat(pose[0], pose[1], pose[2])
    out = []
    for k in range(controls.shape[0]):
        s = casadi_step(s, controls[k, :].T, dt, model)
        out.append(s.T)
    return ca.vertcat(*out)
