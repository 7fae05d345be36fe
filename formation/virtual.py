"""Virtual robot (paper Eq. 2) and follower state errors (Eqs. 3-6).

The virtual robot ``R_V`` is a rigid offset of the leader ``R_L``: it sits at distance ``d_LV`` and
bearing ``phi_LV`` in the leader's body frame and shares the leader's heading. A follower's goal is
``R_V``, not ``R_L``. All poses are ``[x, y, theta]`` arrays in metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chainscout.core.angles import wrap_angle


@dataclass(frozen=True)
class FormationOffset:
    """Where a follower's virtual robot sits relative to its reference robot.

    Attributes
    ----------
    d_lv : float
        Distance from the reference robot's centre to the virtual robot, m (>= 0).
    phi_lv : float
        Bearing of the virtual robot in the reference robot's body frame, rad
        (``pi`` = straight behind, ``pi/2`` = to the left).
    """

    d_lv: float = 1.0
    phi_lv: float = np.pi

    def __post_init__(self):
        _check_distance("FormationOffset.d_lv", self.d_lv)
        _check_finite("FormationOffset.phi_lv", self.phi_lv)
        object.__setattr__(self, "d_lv", float(self.d_lv))
        object.__setattr__(self, "phi_lv", float(self.phi_lv))

    @property
    def body_xy(self) -> np.ndarray:
        """Offset ``(2,)`` in the reference robot's body frame, m."""
        return self.d_lv * np.array([np.cos(self.phi_lv), np.sin(self.phi_lv)])


def _check_finite(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a


def _check_distance(name: str, value) -> float:
    a = _check_finite(name, value)
    if a.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {a.shape}")
    if a < 0:
        raise ValueError(f"{name} must be >= 0, got {float(a)!r}")
    return float(a)


def _check_pose(name: str, pose) -> np.ndarray:
    p = _check_finite(name, pose)
    if p.shape[-1:] != (3,):
        raise ValueError(f"{name} must have a last axis of 3 ([x, y, theta]), got {p.shape}")
    return p


def virtual_pose(leader_pose, d_lv: float, phi_lv: float) -> np.ndarray:
    """Pose of the virtual robot (Eq. 2).

    Parameters
    ----------
    leader_pose : array_like
        ``(..., 3)`` leader pose(s) ``[x_L, y_L, theta_L]``, m and rad.
    d_lv : float
        Leader-to-virtual distance, m (>= 0).
    phi_lv : float
        Bearing of the virtual robot in the leader frame, rad.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` ``[x_V, y_V, theta_V]`` with ``theta_V = theta_L`` (wrapped).

    Raises
    ------
    ValueError
        A non-finite pose or angle, or a negative distance (the message names the argument).
    """
    p = _check_pose("leader_pose", leader_pose)
    d = _check_distance("d_lv", d_lv)
    phi = float(_check_finite("phi_lv", phi_lv))
    a = phi + p[..., 2]
    return np.stack(
        [p[..., 0] + d * np.cos(a), p[..., 1] + d * np.sin(a), wrap_angle(p[..., 2])], axis=-1
    )


def virtual_pose_of(leader_pose, offset: FormationOffset) -> np.ndarray:
    """:func:`virtual_pose` with a :class:`FormationOffset`."""
    return virtual_pose(leader_pose, offset.d_lv, offset.phi_lv)


def world_errors(virtual, follower) -> np.ndarray:
    """State errors in the world frame (Eq. 3): ``[x_V - x_F, y_V - y_F, wrap(theta_V - theta_F)]``.

    Both arguments are ``(..., 3)`` poses; the result has the broadcast shape.
    """
    v = _check_pose("virtual", virtual)
    f = _check_pose("follower", follower)
    return np.stack(
        [v[..., 0] - f[..., 0], v[..., 1] - f[..., 1], wrap_angle(v[..., 2] - f[..., 2])], axis=-1
    )


def follower_errors(virtual, follower) -> np.ndarray:
    """State errors in the follower's body frame (Eqs. 4-5): ``R(-theta_F)`` applied to Eq. 3.

    Returns ``(..., 3)`` ``[e_x, e_y, e_theta]``: ``e_x`` ahead of the follower, ``e_y`` to its left,
    ``e_theta`` wrapped to [-pi, pi).
    """
    ew = world_errors(virtual, follower)
    f = np.asarray(follower, dtype=float)
    c, s = np.cos(f[..., 2]), np.sin(f[..., 2])
    return np.stack(
        [c * ew[..., 0] + s * ew[..., 1], -s * ew[..., 0] + c * ew[..., 1], ew[..., 2]], axis=-1
    )


def follower_errors_polar(leader_pose, follower, d_lv: float, phi_lv: float) -> np.ndarray:
    """Follower-frame errors written with the leader-relative polar coordinates (Eq. 6).

    ``d_LF`` and ``phi_LF`` (distance and bearing of the follower in the leader frame) are computed
    from the poses; the result equals :func:`follower_errors` of the virtual pose.
    """
    lp = _check_pose("leader_pose", leader_pose)
    fp = _check_pose("follower", follower)
    d = _check_distance("d_lv", d_lv)
    phi = float(_check_finite("phi_lv", phi_lv))
    dx, dy = fp[..., 0] - lp[..., 0], fp[..., 1] - lp[..., 1]
    d_lf = np.hypot(dx, dy)
    phi_lf = np.arctan2(dy, dx) - lp[..., 2]
    rel = lp[..., 2] - fp[..., 2]
    ex = d * np.cos(phi + rel) - d_lf * np.cos(phi_lf + rel)
    ey = d * np.sin(phi + rel) - d_lf * np.sin(phi_lf + rel)
    return np.stack([ex, ey, wrap_angle(rel)], axis=-1)


def staggered_offsets(n_followers: int, spacing: float, angle: float) -> list[FormationOffset]:
    """Offsets of a staggered column: each follower behind its predecessor, alternately left and
    right of its axis.

    Follower ``k`` (0 = the one right behind the leader) keeps its virtual robot ``spacing`` m
    from its predecessor at bearing ``pi - angle`` (behind-left) for even ``k`` and ``pi + angle``
    (behind-right) for odd ``k``: with the headings aligned, a zig-zag whose width stays
    ``spacing * sin(angle)`` however long the team is, each follower off its predecessor's wake
    and in its view. ``angle = 0`` is the straight column.

    Parameters
    ----------
    n_followers : int
        Number of followers (>= 0).
    spacing : float
        Distance ``d_LV`` of each virtual robot from its predecessor, m (>= 0).
    angle : float
        Angle of each offset off the predecessor's backward axis, rad, in ``[0, pi/2]``.

    Returns
    -------
    list of FormationOffset
        One per follower, ``k = 0`` first.
    """
    a = float(_check_finite("angle", angle))
    if not 0.0 <= a <= np.pi / 2:
        raise ValueError(f"angle must be in [0, pi/2] rad, got {a!r}")
    if int(n_followers) != n_followers or n_followers < 0:
        raise ValueError(f"n_followers must be an integer >= 0, got {n_followers!r}")
    d = _check_distance("spacing", spacing)
    return [FormationOffset(d, np.pi - a if k % 2 == 0 else np.pi + a) for k in range(n_followers)]
