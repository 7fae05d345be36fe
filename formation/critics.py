"""Formation cost term for sampling (DWA) and optimising (NMPC) local controllers.

:class:`FormationCritic` scores a batch of predicted follower trajectories by their mean distance
to the *moving* virtual robot: pose ``t`` of a trajectory (time ``(t + 1) dt``) is compared with
the virtual robot predicted at the same time (leader rolled out at its current command). Added to
the improved DWA's critics, it lets a follower trade formation error against clearance instead of
copying the leader's track. :class:`DWAFollower` wraps that combination in the follower protocol of
:mod:`formation.control`.
"""

from __future__ import annotations

import time

import numpy as np

from chainscout.core.kinematics import MECANUM, rollout
from chainscout.core.types import Command, State
from chainscout.formation.control.base import FollowerBase, FollowerResult, as_obstacles
from chainscout.formation.virtual import FormationOffset, virtual_pose
from chainscout.planning.local.base import STATUS_GOAL_REACHED, STATUS_OK
from chainscout.planning.local.critics import Critic

_EPS2 = 1e-12  # under the square root: smooth at 0, as the other critics


def predict_virtual(leader_pose, leader_cmd, offset: FormationOffset, dt: float, n_steps: int):
    """Virtual-robot poses ``(n_steps, 3)`` at times ``dt, 2 dt, ...`` with the leader held at its
    command ``[v, vy, omega]`` (m, rad)."""
    u = leader_cmd.as_array() if isinstance(leader_cmd, Command) else np.asarray(leader_cmd)
    ctrl = np.broadcast_to(np.asarray(u, dtype=float), (1, int(n_steps), 3))
    poses = rollout(np.asarray(leader_pose, dtype=float), ctrl, dt, MECANUM)[0]
    return virtual_pose(poses, offset.d_lv, offset.phi_lv)


class FormationCritic(Critic):
    """Mean distance of the predicted poses to the predicted virtual robot, m.

    Cost of a trajectory: ``(1/T) sum_t sqrt(|p_t - v_t|^2 + eps)`` with ``v_t`` the virtual robot
    at the time of pose ``t``. Call :meth:`set_target` (or :meth:`set_from_leader`) before each
    control step.

    Parameters
    ----------
    weight : float
        Multiplier, 1/m.
    target : array_like, optional
        ``(T, 2)`` (or ``(T, 3)``) virtual-robot positions, m.
    """

    name = "formation"

    def __init__(self, weight: float = 1.0, target=None):
        super().__init__(weight)
        self.target = None
        self.target_symbol = None
        if target is not None:
            self.set_target(target)

    def set_target(self, target) -> None:
        """Set the ``(T, 2|3)`` virtual-robot positions (m) the next trajectories are scored
        against."""
        t = np.asarray(target, dtype=float)
        if t.ndim != 2 or t.shape[1] not in (2, 3) or not np.all(np.isfinite(t)):
            raise ValueError(f"FormationCritic target must be finite (T, 2), got {t.shape}")
        self.target = np.ascontiguousarray(t[:, :2])

    def set_from_leader(self, leader_pose, leader_cmd, offset, dt: float, n_steps: int) -> None:
        """Predict the virtual robot over ``n_steps`` steps of ``dt`` s and use it as target."""
        self.set_target(predict_virtual(leader_pose, leader_cmd, offset, dt, n_steps))

    def _target_for(self, horizon: int) -> np.ndarray:
        if self.target is None:
            raise ValueError("FormationCritic: no target set (call set_target first)")
        if self.target.shape[0] != horizon:
            raise ValueError(
                f"FormationCritic target has {self.target.shape[0]} steps, trajectories {horizon}"
            )
        return self.target

    def evaluate(self, ctx):
        tgt = self._target_for(ctx.poses.shape[1])
        d = ctx.poses[:, :, :2] - tgt[None]
        return np.mean(np.sqrt(np.sum(d * d, axis=2) + _EPS2), axis=1)

    def evaluate_casadi(self, sym):
        """Same formula; the target enters as constants, or as ``target_symbol`` (a ``(T, 2)``
        CasADi parameter) when an optimiser builds its problem once."""
        import casadi as ca

        T = sym.horizon
        tgt = self.target_symbol if self.target_symbol is not None else ca.DM(self._target_for(T))
        total = 0
        for t in range(T):
            dx = sym.poses[t, 0] - tgt[t, 0]
            dy = sym.poses[t, 1] - tgt[t, 1]
            total = total + ca.sqrt(dx**2 + dy**2 + _EPS2)
        return total / T


class DWAFollower(FollowerBase):
    """A follower driven by the improved DWA with a :class:`FormationCritic` added.

    The DWA's goal is the virtual robot predicted at the end of its horizon; the formation critic
    pulls the whole predicted trajectory onto the moving virtual robot, the clearance critic and the
    admissibility test keep it off obstacles. Same protocol as :mod:`formation.control`.

    Parameters
    ----------
    dwa_params : planning.local.dwa.ImprovedDWAParams
        DWA settings (its ``limits`` are the follower's).
    formation_weight : float
        Weight of the formation critic, 1/m.
    """

    name = "dwa"

    def __init__(self, dwa_params=None, formation_weight: float = 2.0):
        from chainscout.planning.local.dwa import ImprovedDWA, ImprovedDWAParams

        p = ImprovedDWAParams(stuck=None) if dwa_params is None else dwa_params
        self.critic = FormationCritic(formation_weight)
        self.dwa = ImprovedDWA(p, critics=p.critics() + [self.critic])
        self.params = p
        super().__init__(p.limits, accel_limits=False)  # the dynamic window already limits

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "dwa"):
            self.dwa.reset()

    def command(
        self,
        follower: State,
        leader: State,
        leader_cmd: Command,
        offset: FormationOffset,
        dt: float,
        obstacles=None,
    ) -> FollowerResult:
        from chainscout.planning.local.base import Reference

        t0 = time.perf_counter()
        dt = self.check_inputs(follower, leader, leader_cmd, offset, dt)
        obstacles = as_obstacles(obstacles)
        p = self.params
        target = predict_virtual(leader.pose.as_array(), leader_cmd, offset, p.dt, p.n_steps)
        self.critic.set_target(target)
        res = self.dwa.command(follower, Reference(goal=target[-1, :2]), obstacles)
        acc = self.leader_acc(leader_cmd, dt)
        ref = self.reference(leader, leader_cmd, offset, acc, 1)
        e = self.errors_to(ref, follower)
        info = self.base_info(ref, leader, follower, offset)
        info.update(
            V=float(0.5 * (e[0] ** 2 + e[1] ** 2)),
            law=self.name,
            dwa_status=res.status,
            cost_terms=res.cost_terms,
            solve_time_s=time.perf_counter() - t0,
        )
        status = STATUS_OK if res.status in (STATUS_OK, STATUS_GOAL_REACHED) else res.status
        return FollowerResult(res.command, status, e, info)
