"""LQR follower: discrete LQR on the error dynamics linearised about the leader's motion.

The error dynamics of :mod:`formation.dynamics`, linearised at ``e = 0`` about a reference moving
with speed ``v_r`` and yaw rate ``omega_r`` (:func:`formation.dynamics.linearise`), are discretised
with a zero-order hold at the control step (the same as ``control.c2d``) and ``control.dlqr`` gives
``u = -K e``, ``u`` being the deviation from the feed-forward (unicycle ``v = v_r cos e_th + u_0``,
``omega = omega_r + u_1``; mecanum ``[v_x, v_y] = R(e_th) [v_r, vy_r] + u_{0,1}``, ``omega =
omega_L + u_2``). ``A`` depends on ``(v_r, omega_r)``, so gains are tabulated on a grid of reference
speeds and yaw rates and interpolated bilinearly (gain scheduling). At ``v_r = 0`` a unicycle's
cross-track error is uncontrollable, so speeds in ``(-min_speed, min_speed)`` use the gain designed at
``+-min_speed``. The linear law also handles a reversing leader (``v_r < 0`` is in the table); a
follower that cannot reverse holds position, as the Lyapunov follower does.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass
from functools import lru_cache

import numpy as np

from chainscout.core.kinematics import MECANUM, UNICYCLE, KinematicLimits
from chainscout.core.types import Command, State
from chainscout.formation.control.base import FollowerBase, FollowerResult, check_nonneg, positive
from chainscout.formation.dynamics import linearise
from chainscout.formation.virtual import FormationOffset
from chainscout.planning.local.base import STATUS_OK, STATUS_REVERSE_INFEASIBLE, STATUS_REVERSING


@dataclass(frozen=True)
class LQRParams:
    """Weights and scheduling grid of the LQR follower.

    Attributes
    ----------
    q_x, q_y : float
        State weights on the position errors, 1/m^2.
    q_theta : float
        State weight on the heading error, 1/rad^2.
    r_v, r_vy : float
        Input weights on the forward / lateral speed deviations, s^2/m^2.
    r_omega : float
        Input weight on the yaw-rate deviation, s^2/rad^2.
    n_speeds : int
        Reference speeds in the gain table (split evenly between reversing and forward).
    n_yaw_rates : int
        Reference yaw rates in the gain table (odd includes 0).
    min_speed : float
        Smallest design speed magnitude, m/s.
    reverse_hysteresis : float
        Virtual-robot speed band for switching travel direction, m/s.
    k_hold : float
        Heading gain while holding position (``"reverse-infeasible"``), 1/s.
    accel_limits : bool
        Clip command changes to the acceleration limits.
    leader_filter_tau : float
        Low-pass time constant on the received leader command, s (0 = none).
    """

    q_x: float = 2.0
    q_y: float = 2.0
    q_theta: float = 1.0
    r_v: float = 1.0
    r_vy: float = 1.0
    r_omega: float = 0.5
    n_speeds: int = 8
    n_yaw_rates: int = 5
    min_speed: float = 0.1
    reverse_hysteresis: float = 0.02
    k_hold: float = 1.5
    accel_limits: bool = True
    leader_filter_tau: float = 0.0

    def __post_init__(self):
        check_nonneg(self, "leader_filter_tau")
        positive(self, "q_x", "q_y", "q_theta", "r_v", "r_vy", "r_omega", "min_speed", "k_hold")
        if self.n_speeds < 2 or self.n_speeds % 2:
            raise ValueError(f"LQRParams.n_speeds must be even and >= 2, got {self.n_speeds!r}")
        if self.n_yaw_rates < 1:
            raise ValueError(f"LQRParams.n_yaw_rates must be >= 1, got {self.n_yaw_rates!r}")


@dataclass(frozen=True, eq=False)
class GainTable:
    """Scheduled LQR gains.

    Attributes
    ----------
    speeds : numpy.ndarray
        ``(S,)`` design reference speeds, m/s (ascending).
    yaw_rates : numpy.ndarray
        ``(W,)`` design reference yaw rates, rad/s (ascending).
    gains : numpy.ndarray
        ``(S, W, m, 3)`` feedback gains ``K``.
    riccati : numpy.ndarray
        ``(S, W, 3, 3)`` Riccati solutions ``P`` (``e^T P e`` is the cost-to-go).
    poles : numpy.ndarray
        ``(S, W, 3)`` closed-loop discrete eigenvalues of ``A_d - B_d K``.
    dt : float
        Design step, s.
    """

    speeds: np.ndarray
    yaw_rates: np.ndarray
    gains: np.ndarray
    riccati: np.ndarray
    poles: np.ndarray
    dt: float

    def _weights(self, grid: np.ndarray, x: float):
        if grid.size == 1:
            return 0, 0, 0.0
        x = float(np.clip(x, grid[0], grid[-1]))
        i = int(np.clip(np.searchsorted(grid, x) - 1, 0, grid.size - 2))
        w = (x - grid[i]) / (grid[i + 1] - grid[i])
        return i, i + 1, w

    def interpolate(self, table: np.ndarray, v_r: float, omega_r: float) -> np.ndarray:
        i0, i1, a = self._weights(self.speeds, v_r)
        j0, j1, b = self._weights(self.yaw_rates, omega_r)
        return (
            (1 - a) * (1 - b) * table[i0, j0]
            + a * (1 - b) * table[i1, j0]
            + (1 - a) * b * table[i0, j1]
            + a * b * table[i1, j1]
        )

    def gain(self, v_r: float, omega_r: float) -> np.ndarray:
        """Interpolated gain ``K (m, 3)`` at a reference speed (m/s) and yaw rate (rad/s)."""
        return self.interpolate(self.gains, self._speed(v_r), omega_r)

    def cost_matrix(self, v_r: float, omega_r: float) -> np.ndarray:
        return self.interpolate(self.riccati, self._speed(v_r), omega_r)

    def _speed(self, v_r: float) -> float:
        # inside the uncontrollable band use the gain of the nearest design speed of the same sign
        m = float(np.min(np.abs(self.speeds)))
        if abs(v_r) < m:
            return m if v_r >= 0 else -m
        return v_r


def zoh(a: np.ndarray, b: np.ndarray, dt: float):
    """Zero-order-hold discretisation ``(A_d, B_d)`` of ``e' = A e + B u`` (as ``control.c2d``,
    via one matrix exponential, which is much cheaper for building gain tables)."""
    from scipy.linalg import expm

    n, m = b.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = a, b
    ex = expm(blk * dt)
    return ex[:n, :n], ex[:n, n:]


def design(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, dt: float):
    """Discrete LQR (``control.dlqr``) of ``e' = A e + B u`` held for ``dt``: ``(K, P, poles)``."""
    import control

    ad, bd = zoh(a, b, dt)
    k, p, poles = control.dlqr(ad, bd, q, r)
    return np.asarray(k), np.asarray(p), np.asarray(poles)


@lru_cache(maxsize=32)
def gain_table(model: str, v_max: float, omega_max: float, params_key: tuple, dt: float):
    """Build (and cache) the :class:`GainTable` for a follower model and its limits."""
    p = LQRParams(*params_key)
    if model == UNICYCLE:
        half = p.n_speeds // 2
        fwd = np.linspace(p.min_speed, max(v_max, 1.5 * p.min_speed), half)
        speeds = np.concatenate([-fwd[::-1], fwd])
        q = np.diag([p.q_x, p.q_y, p.q_theta])
        r = np.diag([p.r_v, p.r_omega])
    else:
        speeds = np.array([0.0])  # the linearisation does not depend on speed for mecanum
        q = np.diag([p.q_x, p.q_y, p.q_theta])
        r = np.diag([p.r_v, p.r_vy, p.r_omega])
    yaw = np.linspace(-omega_max, omega_max, p.n_yaw_rates) if p.n_yaw_rates > 1 else np.zeros(1)
    m = r.shape[0]
    gains = np.zeros((speeds.size, yaw.size, m, 3))
    ric = np.zeros((speeds.size, yaw.size, 3, 3))
    poles = np.zeros((speeds.size, yaw.size, 3), dtype=complex)
    for i, v in enumerate(speeds):
        for j, w in enumerate(yaw):
            a, b = linearise(v, w, model)
            gains[i, j], ric[i, j], poles[i, j] = design(a, b, q, r, dt)
    return GainTable(speeds, yaw, gains, ric, poles, dt)


class LQRFollower(FollowerBase):
    """Gain-scheduled discrete LQR follower (module docstring)."""

    name = "lqr"

    def __init__(self, limits: KinematicLimits, params: LQRParams | None = None):
        self.params = params or LQRParams()
        super().__init__(limits, self.params.accel_limits, self.params.leader_filter_tau)

    def table(self, dt: float = 0.1) -> GainTable:
        """The gain table designed for control step ``dt`` (s)."""
        lim = self.limits
        return gain_table(self.model, lim.v_max, lim.omega_max, astuple(self.params), float(dt))

    def closed_loop_poles(self, v_r: float, omega_r: float, dt: float = 0.1) -> np.ndarray:
        """Discrete closed-loop eigenvalues of the linearisation at ``(v_r, omega_r)`` with the
        interpolated gain (all inside the unit circle for a stabilising design)."""
        a, b = linearise(v_r, omega_r, self.model)
        ad, bd = zoh(a, b, dt)
        return np.linalg.eigvals(ad - bd @ self.table(dt).gain(v_r, omega_r))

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
        tab = self.table(dt)
        status = STATUS_OK
        if self.model == MECANUM:
            ref = self.reference(leader, leader_cmd, offset, acc, 1)
            e = self.errors_to(ref, follower)
            u = -tab.gain(ref.v, ref.omega) @ e
            c, s = np.cos(e[2]), np.sin(e[2])
            cmd, sat = self.limit(
                ref.v * c - ref.vy * s + u[0], ref.v * s + ref.vy * c + u[1],
                ref.omega + u[2], follower, dt,
            )  # fmt: skip
        else:
            direction = self.direction(leader_cmd, offset, p.reverse_hysteresis)
            ref = self.reference(leader, leader_cmd, offset, acc, direction)
            e = self.errors_to(ref, follower)
            if direction < 0 and self.limits.v_min >= 0:
                v, w = 0.0, ref.omega + p.k_hold * e[2]
                status = STATUS_REVERSE_INFEASIBLE
            else:
                u = -tab.gain(ref.v, ref.omega) @ e
                v, w = ref.v * np.cos(e[2]) + u[0], ref.omega + u[1]
                if direction < 0:
                    status = STATUS_REVERSING
            cmd, sat = self.limit(v, 0.0, w, follower, dt)
        info = self.base_info(ref, leader, follower, offset)
        vval = float(e @ tab.cost_matrix(ref.v, ref.omega) @ e)
        info.update(V=vval, saturated=sat, law=self.name)
        return FollowerResult(cmd, status, e, info)
