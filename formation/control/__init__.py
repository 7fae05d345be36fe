"""Follower controllers: one protocol, three laws (Lyapunov, LQR, NMPC).

Every controller maps the follower's and its reference robot's states, the reference robot's
command and the formation offset to a follower :class:`~core.types.Command`, and reports the
tracking errors, a status string and diagnostics in a :class:`FollowerResult`. Controllers keep
a little memory between calls (leader acceleration estimate, warm start); ``reset()`` clears it.

Status values (:data:`planning.local.base.FOLLOWER_STATUSES`, the local controllers'
vocabulary): ``"ok"``; ``"leader-slow"`` (virtual speed below ``v_eps``: lateral convergence of a
unicycle is not guaranteed while it lasts); ``"reversing"`` (reversed-frame law while the virtual
robot moves backwards); ``"reverse-infeasible"`` (it moves backwards but the follower cannot
reverse: the follower holds position and keeps its heading aligned); ``"fallback-lyapunov"`` (the
NMPC did not return a usable solution and there are no obstacles; the Lyapunov law answered);
``"fallback-dwa"`` (the same with obstacles; the improved DWA with the formation critic answered);
``"safe-stop"`` (that DWA found no admissible motion either and brakes).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from chainscout.core.kinematics import KinematicLimits
from chainscout.core.types import Command, State
from chainscout.formation.control.base import FollowerResult
from chainscout.formation.virtual import FormationOffset

CONTROLLERS = ("lyapunov", "lqr", "mpc")


@runtime_checkable
class FollowerController(Protocol):
    """What the mission loop calls for each follower at each tick."""

    limits: KinematicLimits

    def command(
        self,
        follower: State,
        leader: State,
        leader_cmd: Command,
        offset: FormationOffset,
        dt: float,
        obstacles=None,
    ) -> FollowerResult:
        """Command for one tick of ``dt`` seconds.

        ``obstacles``: a :class:`planning.local.Obstacles` (LiDAR points and moving discs such as
        other robots) or ``(M, 2)`` world points, m. The NMPC (and the DWA follower of
        :mod:`formation.critics`) keep clearance to them; the Lyapunov and LQR laws are pure
        tracking laws and ignore them.
        """

    def reset(self) -> None:
        """Forget the memory of previous calls."""


def make_follower(name: str, limits: KinematicLimits, **overrides) -> FollowerController:
    """Build a follower controller by name.

    Parameters
    ----------
    name : str
        ``"lyapunov"``, ``"lqr"`` or ``"mpc"``.
    limits : KinematicLimits
        The follower's base (its ``model`` picks the unicycle or mecanum law).
    **overrides
        Fields of the controller's parameter dataclass (``LyapunovParams``, ``LQRParams``,
        ``FollowerNMPCParams``); an unknown field raises :class:`core.errors.ConfigError`.
    """
    from chainscout.formation.control.base import build_params

    if not isinstance(limits, KinematicLimits):
        raise TypeError(f"limits must be a KinematicLimits, got {type(limits).__name__}")
    if name == "lyapunov":
        from chainscout.formation.control.lyapunov import LyapunovFollower, LyapunovParams

        return LyapunovFollower(limits, build_params(LyapunovParams, overrides))
    if name == "lqr":
        from chainscout.formation.control.lqr import LQRFollower, LQRParams

        return LQRFollower(limits, build_params(LQRParams, overrides))
    if name == "mpc":
        from chainscout.formation.control.nmpc import FollowerNMPCParams, NMPCFollower

        return NMPCFollower(limits, build_params(FollowerNMPCParams, overrides))
    from chainscout.core.errors import ConfigError

    raise ConfigError(f"follower controller must be one of {CONTROLLERS}, got {name!r}")


__all__ = ["CONTROLLERS", "FollowerController", "FollowerResult", "make_follower"]
