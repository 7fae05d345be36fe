"""Kinematic models as pure functions, batched over ``(N, T)`` command arrays, with CasADi twins.

Two models, both integrated with the forward-Euler step the DWA literature uses (paper Eq. 10):

* unicycle / differential drive, body command ``(v, omega)``;
* mecanum / omnidirectional (paper Eq. 1), body command ``(vx, vy, omega)``.

The NMPC uses the CasADi twins so that its predictions equal the DWA rollouts to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from chainscout.core.validation import check_positive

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
        check_positive(self, "v_max", "omega_max", "a_max", "alpha_max")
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


@njit(cache=True)
def _rollout_unicycle(p, u, dt, out):  # pragma: no cover - compiled
    for i in range(u.shape[0]):
        ax = 0.0
        ay = 0.0
        aw = 0.0
        th = p[2]
        for k in range(u.shape[1]):
            v = u[i, k, 0]
            ax += v * np.cos(th)
            ay += v * np.sin(th)
            aw += u[i, k, 1]
            th = p[2] + aw * dt
            out[i, k, 0] = p[0] + ax * dt
            out[i, k, 1] = p[1] + ay * dt
            out[i, k, 2] = th


@njit(cache=True)
def _rollout_mecanum(p, u, dt, out):  # pragma: no cover - compiled
    for i in range(u.shape[0]):
        ax = 0.0
        ay = 0.0
        aw = 0.0
        th = p[2]
        for k in range(u.shape[1]):
            vx = u[i, k, 0]
            vy = u[i, k, 1]
            c = np.cos(th)
            s = np.sin(th)
            ax += vx * c - vy * s
            ay += vx * s + vy * c
            aw += u[i, k, 2]
            th = p[2] + aw * dt
            out[i, k, 0] = p[0] + ax * dt
            out[i, k, 1] = p[1] + ay * dt
            out[i, k, 2] = th


def rollout(pose, controls, dt: float, model: str = UNICYCLE) -> np.ndarray:
    """Roll a batch of command sequences forward from one pose.

    Parameters
    ----------
    pose : array_like
        ``(3,)`` start ``[x, y, theta]`` (m, m, rad).
    controls : array_like
        ``(N, T, 2)`` for a unicycle (``v, omega``) or ``(N, T, 3)`` for mecanum
        (``vx, vy, omega``); any leading shape ``(..., T, m)`` works. Each command is applied for
        ``dt``.
    dt : float
        Step, s.
    model : str
        ``"unicycle"`` or ``"mecanum"``.

    Returns
    -------
    numpy.ndarray
        ``(..., T, 3)`` poses after each step (the start pose is not included). Step ``k`` moves
        along the heading held before it (forward Euler, as :func:`step`); the sums run in step
        order, so the result equals ``T`` calls of :func:`unicycle_step` / :func:`mecanum_step`
        up to round-off in the accumulation.
    """
    u = np.asarray(controls, dtype=float)
    p = np.ascontiguousarray(pose, dtype=float).reshape(3)
    m = 2 if model == UNICYCLE else 3 if model == MECANUM else None
    if m is None:
        raise ValueError(f"unknown kinematic model {model!r}")
    if u.ndim < 2 or u.shape[-1] != m:
        raise ValueError(f"{model} controls need shape (..., T, {m}), got {u.shape}")
    lead = u.shape[:-2]
    flat = np.ascontiguousarray(u.reshape((-1,) + u.shape[-2:]))
    out = np.empty(flat.shape[:2] + (3,))
    # Compiled: one fused pass is ~10x faster than the equivalent chain of numpy cumsums (measured
    # on 2000 x 56 batches, the size of Nav2 MPPI's), and gives identical numbers.
    (_rollout_unicycle if model == UNICYCLE else _rollout_mecanum)(p, flat, float(dt), out)
    return out.reshape(lead + u.shape[-2:-1] + (3,))


def step(pose, command, dt: float, model: str = UNICYCLE) -> np.ndarray:
    """Advance one pose ``[x, y, theta]`` by one command ``[v, vy, omega]`` (``vy`` ignored for a
    unicycle). Heading is wrapped."""
    from chainscout.core.angles import wrap_angle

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
