"""Local control: one protocol (:class:`LocalController`), three controllers (classic DWA,
improved DWA, CasADi NMPC) sharing composable cost terms (:mod:`planning.local.critics`), built
by name (:mod:`planning.local.factory`).

Usage::

    ctrl = make_controller("dwa")  # or "dwa-classic", "mpc"; critics=[...] for an explicit cost
    res = ctrl.command(state, Reference(goal=[4, 2]), Obstacles(points=scan_xy))
    res.command, res.status, res.cost_terms
"""

from chainscout.planning.local.base import (
    STATUSES,
    ControlResult,
    LocalController,
    Obstacles,
    Reference,
)
from chainscout.planning.local.critics import (
    CostWeights,
    Critic,
    CriticContext,
    DynamicClearanceCritic,
    GaussianClearanceCritic,
    GoalDistanceCritic,
    HeadingCritic,
    ObstacleInverseCritic,
    PathDistanceCritic,
    SmoothnessCritic,
    SpeedCritic,
    SymContext,
    build_critics,
    critic_names,
    register_critic,
)
from chainscout.planning.local.dwa import (
    ClassicDWA,
    DWAParams,
    ImprovedDWA,
    ImprovedDWAParams,
    dynamic_window,
)
from chainscout.planning.local.factory import (
    controller_names,
    default_critics,
    make_controller,
    register_controller,
)
from chainscout.planning.local.nmpc import NMPCController, NMPCParams
from chainscout.planning.local.stuck import StuckMonitor, StuckParams

__all__ = [
    "STATUSES",
    "ClassicDWA",
    "ControlResult",
    "CostWeights",
    "Critic",
    "CriticContext",
    "DWAParams",
    "DynamicClearanceCritic",
    "GaussianClearanceCritic",
    "GoalDistanceCritic",
    "HeadingCritic",
    "ImprovedDWA",
    "ImprovedDWAParams",
    "LocalController",
    "NMPCController",
    "NMPCParams",
    "ObstacleInverseCritic",
    "Obstacles",
    "PathDistanceCritic",
    "Reference",
    "SmoothnessCritic",
    "SpeedCritic",
    "StuckMonitor",
    "StuckParams",
    "SymContext",
    "build_critics",
    "controller_names",
    "critic_names",
    "default_critics",
    "dynamic_window",
    "make_controller",
    "register_controller",
    "register_critic",
]
