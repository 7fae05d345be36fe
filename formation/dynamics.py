"""Follower error dynamics, derived exactly (the corrected form of the paper's Eq. 7).

Notation (see ``docs/formation.md`` for the derivation by hand). The leader moves with body
velocity ``(v_L, vy_L)`` and yaw rate ``omega_L`` (``vy_L = 0`` for a unicycle leader); the virtual
robot is the rigid offset ``d_LV (cos phi_LV, sin phi_LV)`` in the leader frame, so its body-frame
velocity is

    u_V = v_L - omega_L d_LV sin(phi_LV),     w_V = vy_L + omega_L d_LV cos(phi_LV),

and it turns with ``omega_L``. With ``e = R(-theta_F) (p_V - p_F)``, ``e_theta = theta_L - theta_F``
and follower body velocity ``(v_F, vy_F, omega_F)`` (``vy_F = 0`` for a unicycle):

    e_x' = v_L cos e_theta - omega_L d_LV sin(phi_LV + e_theta) - v_F + omega_F e_y   (+ vy_L term)
    e_y' = v_L sin e_theta + omega_L d_LV cos(phi_LV + e_theta) - vy_F - omega_F e_x  (+ vy_L term)
    e_theta' = omega_L - omega_F

The paper's Eq. 7 has ``phi_LF`` where ``phi_LV`` belongs, the wrong sign on the ``omega_L`` term of
``e_x'`` and drops ``+omega_F e_y`` from ``e_x'``.

Tracking reference. A unicycle cannot hold ``theta_F = theta_L`` at a point moving sideways in the
leader frame (``w_V != 0``, e.g. a follower straight behind a turning leader). Unicycle controllers
therefore track the virtual robot's position with the heading of its velocity (course angle
``theta_L + beta``, ``beta = atan2(s w_V, s u_V)``, ``s`` = travel direction): in that frame the
virtual robot is itself a unicycle with signed speed ``v_r`` and yaw rate ``omega_r = omega_L +
beta'``, and the errors obey the classic unicycle tracking dynamics
(:func:`tracking_error_rates`). For ``w_V = 0`` (straight motion, or a purely lateral offset) the two
headings agree. Mecanum followers track ``theta_L`` itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.kinematics import MECANUM, MODELS, UNICYCLE
from chainscout.formation.virtual import FormationOffset, virtual_pose_of


def _model(model: str) -> str:
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    return model


def _cmd3(name: str, cmd) -> np.ndarray:
    """``[v, vy, omega]`` from a Command, a 3-vector, or a unicycle 2-vector ``[v, omega]``."""
    if hasattr(cmd, "as_array"):
        a = cmd.as_array()
    else:
        a = np.asarray(cmd, dtype=float)
        if a.shape[-1:] == (2,):
            a = np.stack([a[..., 0], np.zeros_like(a[..., 0]), a[..., 1]], axis=-1)
    if a.shape[-1:] != (3,):
        raise ValueError(f"{name} must be [v, vy, omega] (or [v, omega]), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    return a


def virtual_velocity(leader_cmd, offset: FormationOffset) -> np.ndarray:
    """Body-frame velocity ``(..., 3)`` ``[u_V, w_V, omega_V]`` of the virtual robot (m/s, rad/s).

    ``leader_cmd`` is ``[v_L, vy_L, omega_L]`` (or a :class:`core.types.Command`).
    """
    u = _cmd3("leader_cmd", leader_cmd)
    d, phi = offset.d_lv, offset.phi_lv
    return np.stack(
        [
            u[..., 0] - u[..., 2] * d * np.sin(phi),
            u[..., 1] + u[..., 2] * d * np.cos(phi),
            u[..., 2],
        ],
        axis=-1,
    )


def error_rates(errors, follower_cmd, leader_cmd, offset: FormationOffset, model: str = UNICYCLE):
    """Exact time derivative of the follower-frame errors (Eqs. 4-6; corrected Eq. 7).

    Parameters
    ----------
    errors : array_like
        ``(..., 3)`` ``[e_x, e_y, e_theta]`` with ``e_theta = theta_L - theta_F``.
    follower_cmd, leader_cmd : array_like or Command
        ``[v, vy, omega]`` body velocities (``vy`` of a unicycle follower is ignored).
    offset : FormationOffset
        The virtual robot's offset.
    model : str
        The follower's kinematic model.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` ``[e_x', e_y', e_theta']``, m/s and rad/s.
    """
    e = np.asarray(errors, dtype=float)
    uf = _cmd3("follower_cmd", follower_cmd)
    vel = virtual_velocity(leader_cmd, offset)
    vy_f = uf[..., 1] if _model(model) == MECANUM else 0.0
    uv, wv, wl = vel[..., 0], vel[..., 1], vel[..., 2]
    c, s = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack(
        [
            uv * c - wv * s - uf[..., 0] + uf[..., 2] * e[..., 1],
            uv * s + wv * c - vy_f - uf[..., 2] * e[..., 0],
            wl - uf[..., 2],
        ],
        axis=-1,
    )


def paper_eq7_rates(leader_pose, follower_pose, follower_cmd, leader_cmd, offset: FormationOffset):
    """The error rates as printed in the paper's Eq. 7 (kept to show and test where it is wrong).

    ``phi_LF`` is the follower's bearing in the leader frame, computed from the poses.
    """
    lp = np.asarray(leader_pose, dtype=float)
    fp = np.asarray(follower_pose, dtype=float)
    uf = _cmd3("follower_cmd", follower_cmd)
    ul = _cmd3("leader_cmd", leader_cmd)
    ev = follower_errors_from(lp, fp, offset)
    phi_lf = np.arctan2(fp[..., 1] - lp[..., 1], fp[..., 0] - lp[..., 0]) - lp[..., 2]
    rel = lp[..., 2] - fp[..., 2]
    d = offset.d_lv
    return np.stack(
        [
            ul[..., 0] * np.cos(rel) - uf[..., 0] + ul[..., 2] * d * np.sin(phi_lf + rel),
            ul[..., 0] * np.sin(rel)
            - uf[..., 2] * ev[..., 0]
            + ul[..., 2] * d * np.cos(phi_lf + rel),
            ul[..., 2] - uf[..., 2],
        ],
        axis=-1,
    )


def follower_errors_from(leader_pose, follower_pose, offset: FormationOffset) -> np.ndarray:
    """Follower-frame errors ``[e_x, e_y, e_theta]`` of the virtual robot of ``leader_pose``."""
    from chainscout.formation.virtual import follower_errors

    return follower_errors(virtual_pose_of(leader_pose, offset), follower_pose)


# -- symbolic derivation ---------------------------------------------------------------------------


def derive_error_rates(model: str = UNICYCLE):
    """Derive the error dynamics symbolically with CasADi (chain rule on Eqs. 2-5).

    The errors are built as an expression of the leader and follower poses ``q``; their time
    derivative is ``jacobian(e, q) @ q'`` with ``q'`` from the kinematic models (the leader may move
    sideways too). Nothing of the closed form above is used, so comparing the two checks it.

    Returns
    -------
    casadi.Function
        ``edot(q_leader[3], q_follower[3], u_leader[3], u_follower[3], d_lv, phi_lv) -> [3]``; the
        controls are ``[v, vy, omega]`` (``vy`` of a unicycle follower is ignored).
    """
    import casadi as ca

    _model(model)
    ql, qf = ca.SX.sym("q_L", 3), ca.SX.sym("q_F", 3)
    ul, uf = ca.SX.sym("u_L", 3), ca.SX.sym("u_F", 3)
    d, phi = ca.SX.sym("d_lv"), ca.SX.sym("phi_lv")
    xv = ql[0] + d * ca.cos(phi + ql[2])
    yv = ql[1] + d * ca.sin(phi + ql[2])
    c, s = ca.cos(qf[2]), ca.sin(qf[2])
    e = ca.vertcat(c * (xv - qf[0]) + s * (yv - qf[1]), -s * (xv - qf[0]) + c * (yv - qf[1]))
    e = ca.vertcat(e, ql[2] - qf[2])

    def qdot(q, u, holonomic):
        vy = u[1] if holonomic else 0
        cq, sq = ca.cos(q[2]), ca.sin(q[2])
        return ca.vertcat(u[0] * cq - vy * sq, u[0] * sq + vy * cq, u[2])

    q = ca.vertcat(ql, qf)
    q_dot = ca.vertcat(qdot(ql, ul, True), qdot(qf, uf, model == MECANUM))
    edot = ca.mtimes(ca.jacobian(e, q), q_dot)
    return ca.Function(
        "edot",
        [ql, qf, ul, uf, d, phi],
        [ca.simplify(edot)],
        ["q_L", "q_F", "u_L", "u_F", "d_lv", "phi_lv"],
        ["edot"],
    )


def casadi_error_rates(e, follower_u, leader_u, d_lv, phi_lv, model: str = UNICYCLE):
    """CasADi twin of :func:`error_rates`: ``e`` 3-vector, controls ``[v, vy, omega]``."""
    import casadi as ca

    uv = leader_u[0] - leader_u[2] * d_lv * ca.sin(phi_lv)
    wv = leader_u[1] + leader_u[2] * d_lv * ca.cos(phi_lv)
    vy_f = follower_u[1] if _model(model) == MECANUM else 0
    c, s = ca.cos(e[2]), ca.sin(e[2])
    return ca.vertcat(
        uv * c - wv * s - follower_u[0] + follower_u[2] * e[1],
        uv * s + wv * c - vy_f - follower_u[2] * e[0],
        leader_u[2] - follower_u[2],
    )


# -- tracking reference ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FollowerReference:
    """The pose and velocity a follower controller tracks.

    Attributes
    ----------
    pose : numpy.ndarray
        ``(3,)`` reference pose: the virtual robot's position; heading ``theta_L`` (mecanum) or the
        course heading (unicycle), m and rad.
    v : float
        Reference speed along its heading, m/s (signed: negative while reversing).
    vy : float
        Reference lateral speed in its own frame, m/s (0 for a unicycle reference).
    omega : float
        Reference yaw rate, rad/s.
    direction : int
        +1 travelling forward, -1 reversing.
    """

    pose: np.ndarray
    v: float
    vy: float
    omega: float
    direction: int = 1


def tracking_reference(
    leader_pose,
    leader_cmd,
    offset: FormationOffset,
    model: str = UNICYCLE,
    leader_acc=None,
    direction: int | None = None,
    min_speed: float = 1e-6,
) -> FollowerReference:
    """The reference a follower of kinematic ``model`` can track exactly.

    Parameters
    ----------
    leader_pose : array_like
        ``(3,)`` leader pose, m and rad.
    leader_cmd : array_like or Command
        Leader body velocity ``[v_L, vy_L, omega_L]``.
    offset : FormationOffset
        Virtual robot offset.
    model : str
        Follower model: ``"mecanum"`` tracks the virtual robot as it is; ``"unicycle"`` uses the
        course heading (module docstring).
    leader_acc : array_like, optional
        Leader body acceleration ``[v_L', vy_L', omega_L']`` (m/s^2, rad/s^2), for ``beta'``.
    direction : int, optional
        Travel direction (+1/-1); by default the sign of ``u_V``.
    min_speed : float
        Below this virtual speed (m/s) the course angle is undefined and ``beta'`` is set to 0.
    """
    vel = virtual_velocity(leader_cmd, offset)
    pose = virtual_pose_of(leader_pose, offset)
    uv, wv, wl = (float(x) for x in vel)
    if _model(model) == MECANUM:
        return FollowerReference(pose, uv, wv, wl, 1 if uv >= 0 else -1)
    s = direction if direction in (1, -1) else (1 if uv >= 0 else -1)
    speed2 = uv * uv + wv * wv
    beta = np.arctan2(s * wv, s * uv) if speed2 > min_speed**2 else 0.0
    beta_dot = 0.0
    if leader_acc is not None and speed2 > min_speed**2:
        acc = _cmd3("leader_acc", leader_acc)
        du = acc[0] - acc[2] * offset.d_lv * np.sin(offset.phi_lv)
        dw = acc[1] + acc[2] * offset.d_lv * np.cos(offset.phi_lv)
        beta_dot = (uv * dw - wv * du) / speed2
    ref_pose = np.array([pose[0], pose[1], wrap_angle(pose[2] + beta)])
    return FollowerReference(ref_pose, s * np.sqrt(speed2), 0.0, wl + beta_dot, s)


def tracking_error_rates(errors, follower_cmd, ref: FollowerReference, model: str = UNICYCLE):
    """Error rates relative to a :class:`FollowerReference` (the classic tracking form).

    ``e_x' = v_r cos e_th - vy_r sin e_th - v_F + omega_F e_y``,
    ``e_y' = v_r sin e_th + vy_r cos e_th - vy_F - omega_F e_x``, ``e_th' = omega_r - omega_F``.
    """
    e = np.asarray(errors, dtype=float)
    uf = _cmd3("follower_cmd", follower_cmd)
    vy_f = uf[..., 1] if _model(model) == MECANUM else 0.0
    c, s = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack(
        [
            ref.v * c - ref.vy * s - uf[..., 0] + uf[..., 2] * e[..., 1],
            ref.v * s + ref.vy * c - vy_f - uf[..., 2] * e[..., 0],
            ref.omega - uf[..., 2],
        ],
        axis=-1,
    )


def linearise(v_r: float, omega_r: float, model: str = UNICYCLE):
    """Error dynamics linearised at ``e = 0`` about a reference moving with ``(v_r, omega_r)``.

    The input is the deviation from the feed-forward: unicycle ``u = [v_F - v_r cos e_th,
    omega_F - omega_r]``, mecanum ``u = [v_F - ff_x, vy_F - ff_y, omega_F - omega_r]`` with
    ``ff = R(e_th) [v_r, vy_r]``. Returns ``(A (3,3), B (3,m))`` of ``e' = A e + B u``.
    """
    if _model(model) == UNICYCLE:
        a = np.array([[0.0, omega_r, 0.0], [-omega_r, 0.0, v_r], [0.0, 0.0, 0.0]])
        b = np.array([[-1.0, 0.0], [0.0, 0.0], [0.0, -1.0]])
    else:
        a = np.array([[0.0, omega_r, 0.0], [-omega_r, 0.0, 0.0], [0.0, 0.0, 0.0]])
        b = -np.eye(3)
    return a, b


def casadi_tracking_error_rates(e, follower_u, v_r, vy_r, omega_r, model: str = UNICYCLE):
    """CasADi twin of :func:`tracking_error_rates`; ``follower_u`` is ``[v, omega]`` for a
    unicycle and ``[v_x, v_y, omega]`` for mecanum (the kinematic models' control order)."""
    import casadi as ca

    if _model(model) == UNICYCLE:
        v, vy, w = follower_u[0], 0, follower_u[1]
    else:
        v, vy, w = follower_u[0], follower_u[1], follower_u[2]
    c, s = ca.cos(e[2]), ca.sin(e[2])
    return ca.vertcat(
        v_r * c - vy_r * s - v + w * e[1], v_r * s + vy_r * c - vy - w * e[0], omega_r - w
    )
