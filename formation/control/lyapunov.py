r"""Lyapunov follower: Kanayama's law for unicycles, exact linearisation for mecanum bases.

Unicycle (reference = virtual robot with its course heading, see :mod:`formation.dynamics`).
With errors ``e = (e_x, e_y, e_th)`` in the follower frame, reference speed ``v_r`` and yaw rate
``omega_r`` the error dynamics are

    e_x' = v_r cos e_th - v + omega e_y,   e_y' = v_r sin e_th - omega e_x,   e_th' = omega_r - omega.

Law (Kanayama et al., 1990):

    v     = v_r cos e_th + k_x e_x
    omega = omega_r + v_r (k_y e_y + k_th sin e_th),        k_x, k_y, k_th > 0.

Lyapunov function ``V = (e_x^2 + e_y^2) / 2 + (1 - cos e_th) / k_y``. The ``omega`` terms cancel in
``e_x e_x' + e_y e_y'``, leaving

    V' = e_x (v_r cos e_th - v) + e_y v_r sin e_th + sin e_th (omega_r - omega) / k_y
       = -k_x e_x^2 - (v_r k_th / k_y) sin^2 e_th  <=  0       whenever v_r >= 0.

Convergence. Assume ``r_lo <= v_r(t) <= r_hi`` with ``r_lo > 0`` and ``v_r, omega_r`` with
bounded derivatives. (i) ``V`` is non-increasing and bounded below, so it has a limit and ``e`` stays
bounded; if ``k_y V(0) < 2`` then ``1 - cos e_th < 2`` forever and ``e_th`` never reaches ``+-pi``.
(ii) ``V''`` is bounded (bounded errors, references and their derivatives), so ``V'`` is uniformly
continuous and Barbalat's lemma gives ``V' -> 0``: ``e_x -> 0`` and ``sin e_th -> 0``, i.e.
``e_th -> 0`` on the branch of (i). (iii) ``e_th''`` is bounded, so Barbalat again gives
``e_th' = -v_r (k_y e_y + k_th sin e_th) -> 0``; with ``v_r >= r_lo > 0`` and ``sin e_th -> 0``
this forces ``e_y -> 0``. Hence ``e -> 0``. Near 0, for constant ``(v_r, omega_r)``, the linearised
closed loop has the characteristic polynomial ``(s + k_x)(s^2 + v_r k_th s + v_r^2 k_y) +
omega_r^2 (s + v_r k_th)``, Hurwitz for every ``v_r > 0`` (Routh), so convergence is locally
exponential.

Saturation. Clipping ``v`` into ``[v_lo, v_hi]`` keeps ``V' <= 0`` as long as the feed-forward
``v_r cos e_th`` lies in that box (the clipped value is then between the feed-forward and the law, so
``e_x (v_r cos e_th - v)`` stays <= 0). Clipping ``omega`` can break monotonicity; the proof above
is for an unsaturated yaw rate.

Reversing leader (``v_r < 0``). ``V' `` gains ``+|v_r| k_th sin^2 e_th / k_y``: the forward law is
unstable. A unicycle is invariant under ``(theta, v) -> (theta + pi, -v)``, so while the virtual
robot moves backwards the law runs in the flipped frame (errors ``(-e_x, -e_y, e_th)``, speed
``|v_r|``) and its ``v`` is negated: status ``"reversing"``; the proof carries over unchanged. If
the follower cannot reverse (``v_min >= 0``) it holds position and keeps aligning its heading,
status ``"reverse-infeasible"``.

Mecanum (fully actuated). Errors with ``e_th = theta_L - theta_F``; cancel the drift and add linear
feedback:

    omega = omega_L + k_th e_th,
    v_x   = u_V cos e_th - w_V sin e_th + omega e_y + k_x e_x,
    v_y   = u_V sin e_th + w_V cos e_th - omega e_x + k_y e_y,

which gives ``e' = -diag(k_x, k_y, k_th) e`` exactly: ``V = |e|^2 / 2`` obeys
``V' <= -2 min(k) V`` (global exponential convergence with rate ``min(k)``, while unsaturated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chainscout.core.kinematics import MECANUM, KinematicLimits
from chainscout.core.types import Command, State
from chainscout.formation.control.base import FollowerBase, FollowerResult, check_nonneg, positive
from chainscout.formation.virtual import FormationOffset
from chainscout.planning.local.base import (
    STATUS_LEADER_SLOW,
    STATUS_OK,
    STATUS_REVERSE_INFEASIBLE,
    STATUS_REVERSING,
)


@dataclass(frozen=True)
class LyapunovParams:
    """Gains of the Lyapunov follower.

    Attributes
    ----------
    k_x : float
        Unicycle along-track gain, 1/s.
    k_y : float
        Unicycle cross-track gain, rad/m^2.
    k_theta : float
        Unicycle heading gain, rad/m.
    km_x, km_y, km_theta : float
        Mecanum error-decay rates, 1/s.
    v_eps : float
        Reference speed below which the status is ``"leader-slow"``, m/s.
    reverse_hysteresis : float
        Virtual-robot speed band for switching the travel direction, m/s.
    k_hold : float
        Heading gain while holding position (``"reverse-infeasible"``), 1/s.
    accel_limits : bool
        Clip command changes to the acceleration limits.
    leader_filter_tau : float
        Low-pass time constant on the received leader command, s (0 = none).
    """

    k_x: float = 1.0
    k_y: float = 4.0
    k_theta: float = 3.0
    km_x: float = 1.0
    km_y: float = 1.0
    km_theta: float = 1.5
    v_eps: float = 0.05
    reverse_hysteresis: float = 0.02
    k_hold: float = 1.5
    accel_limits: bool = True
    leader_filter_tau: float = 0.0

    def __post_init__(self):
        check_nonneg(self, "leader_filter_tau")
        positive(self, "k_x", "k_y", "k_theta", "km_x", "km_y", "km_theta", "v_eps", "k_hold")
        if not (np.isfinite(self.reverse_hysteresis) and self.reverse_hysteresis >= 0):
            raise ValueError(
                f"LyapunovParams.reverse_hysteresis must be >= 0, got {self.reverse_hysteresis!r}"
            )


def kanayama(errors, v_r: float, omega_r: float, params: LyapunovParams):
    """Kanayama's law ``(v, omega)`` for forward motion (``v_r >= 0``)."""
    ex, ey, eth = errors
    v = v_r * np.cos(eth) + params.k_x * ex
    omega = omega_r + v_r * (params.k_y * ey + params.k_theta * np.sin(eth))
    return float(v), float(omega)


def lyapunov_value(errors, params: LyapunovParams, model: str) -> float:
    """``V(e)``: Kanayama's function for a unicycle, ``|e|^2 / 2`` for mecanum."""
    ex, ey, eth = errors
    if model == MECANUM:
        return float(0.5 * (ex * ex + ey * ey + eth * eth))
    return float(0.5 * (ex * ex + ey * ey) + (1.0 - np.cos(eth)) / params.k_y)


class LyapunovFollower(FollowerBase):
    """Follower with a Lyapunov-stable tracking law (module docstring)."""

    name = "lyapunov"

    def __init__(self, limits: KinematicLimits, params: LyapunovParams | None = None):
        self.params = params or LyapunovParams()
        super().__init__(limits, self.params.accel_limits, self.params.leader_filter_tau)

    def command(
        self,
        follower: State,
        leader: State,
        leader_cmd: Command,
        offset: FormationOffset,
        dt: float,
        obstacles=None,
    ) -> FollowerResult:
        dt = self.check_inputs(follower, leader, leader_cmd, offset, dt)
        leader_cmd = self.filter_leader(leader_cmd, dt)
        acc = self.leader_acc(leader_cmd, dt)
        p = self.params
        if self.model == MECANUM:
            ref = self.reference(leader, leader_cmd, offset, acc, 1)
            e = self.errors_to(ref, follower)
            cmd, sat = self._mecanum(e, ref, follower, dt)
            status = STATUS_OK
        else:
            direction = self.direction(leader_cmd, offset, p.reverse_hysteresis)
            ref = self.reference(leader, leader_cmd, offset, acc, direction)
            e = self.errors_to(ref, follower)
            cmd, sat, status = self._unicycle(e, ref, follower, dt)
        info = self.base_info(ref, leader, follower, offset)
        info.update(V=lyapunov_value(e, p, self.model), saturated=sat, law=self.name)
        return FollowerResult(cmd, status, e, info)

    def _unicycle(self, e, ref, follower, dt):
        p = self.params
        speed = abs(ref.v)
        if ref.direction > 0:
            v, w = kanayama(e, speed, ref.omega, p)
            status = STATUS_OK
        elif self.limits.v_min < 0:
            v, w = kanayama((-e[0], -e[1], e[2]), speed, ref.omega, p)
            v = -v
            status = STATUS_REVERSING
        else:
            v, w = 0.0, ref.omega + p.k_hold * e[2]
            status = STATUS_REVERSE_INFEASIBLE
        if status != STATUS_REVERSE_INFEASIBLE and speed < p.v_eps:
            status = STATUS_LEADER_SLOW
        cmd, sat = self.limit(v, 0.0, w, follower, dt)
        return cmd, sat, status

    def _mecanum(self, e, ref, follower, dt):
        p = self.params
        ex, ey, eth = e
        c, s = np.cos(eth), np.sin(eth)
        w_cmd, _ = self.limit(0.0, 0.0, ref.omega + p.km_theta * eth, follower, dt)
        w = w_cmd.omega
        vx = ref.v * c - ref.vy * s + w * ey + p.km_x * ex
        vy = ref.v * s + ref.vy * c - w * ex + p.km_y * ey
        return self.limit(vx, vy, w, follower, dt)
