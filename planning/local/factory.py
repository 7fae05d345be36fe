"""Local controllers by name: a registry of builders.

Built in: ``"dwa-classic"`` (:class:`planning.local.dwa.ClassicDWA`), ``"dwa"``
(:class:`planning.local.dwa.ImprovedDWA`), ``"mpc"``
(:class:`planning.local.nmpc.NMPCController`, with the improved DWA of the same weights as its
fallback) and ``"pure-pursuit"`` (:class:`planning.local.pursuit.PurePursuit`, the
obstacle-blind A*-only baseline). Usage::

    ctrl = make_controller("dwa", limits, gamma=0.3)  # fields of ImprovedDWAParams
    ctrl = make_controller("mpc", limits, critics=[{"name": "goal", "weight": 1.0}, ...])
    default_critics("mpc")  # the entries "mpc" builds when no critics are given

A builder is called as ``builder(limits, **overrides)`` (plus ``critics=`` when the caller gives
a critic list, already checked by :func:`planning.local.critics.build_critics`) and returns a
:class:`planning.local.base.LocalController`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import KinematicLimits
from chainscout.planning.local.base import build_params
from chainscout.planning.local.critics import CostWeights, build_critics
from chainscout.planning.local.dwa import ClassicDWA, DWAParams, ImprovedDWA, ImprovedDWAParams
from chainscout.planning.local.nmpc import NMPCController, NMPCParams
from chainscout.planning.local.pursuit import PurePursuit, PurePursuitParams

_BUILDERS: dict[str, Callable] = {}
_DEFAULT_CRITICS: dict[str, Callable] = {}


def register_controller(name: str, builder: Callable, default_critics: Callable | None = None):
    """Make ``builder`` available as ``make_controller(name, ...)``.

    Parameters
    ----------
    name : str
        Controller name (a later registration under the same name replaces the earlier one).
    builder : callable
        ``builder(limits, **overrides) -> LocalController``; ``limits`` may be None (the
        parameter set's default). Given ``critics=`` (a list of Critic) only when the caller
        passes a critic list.
    default_critics : callable, optional
        ``default_critics(limits, **overrides) -> list of Critic``, the cost the builder uses
        without a critic list; without it :func:`default_critics` builds the controller and reads
        its ``critics``.
    """
    if not (isinstance(name, str) and name):
        raise ValueError(f"controller name must be a non-empty string, got {name!r}")
    if not callable(builder):
        raise ValueError(f"builder of {name!r} must be callable, got {builder!r}")
    _BUILDERS[name] = builder
    if default_critics is None:
        _DEFAULT_CRITICS.pop(name, None)
    else:
        _DEFAULT_CRITICS[name] = default_critics


def controller_names() -> tuple[str, ...]:
    """Names :func:`make_controller` accepts, in registration order."""
    return tuple(_BUILDERS)


def _builder(name: str) -> Callable:
    if name not in _BUILDERS:
        raise ConfigError(
            f"unknown controller {name!r}; choose one of {', '.join(controller_names())}"
        )
    return _BUILDERS[name]


def make_controller(name: str, limits: KinematicLimits | None = None, *, critics=None, **overrides):
    """Build a local controller by name.

    Parameters
    ----------
    name : str
        One of :func:`controller_names` (built in: ``"dwa-classic"``, ``"dwa"``, ``"mpc"``).
    limits : KinematicLimits, optional
        Base limits (default: the parameter set's).
    critics : list, optional
        Explicit cost: entries ``{"name": ..., "weight": ..., **parameters}`` (or Critic
        instances), see :func:`planning.local.critics.build_critics`. For ``"mpc"`` the NMPC
        optimises their CasADi forms; its fallback keeps the default cost. Default: the
        controller's own cost (:func:`default_critics`).
    **overrides
        Fields of the controller's parameter dataclass; an unknown field raises
        :class:`core.errors.ConfigError` naming it.

    Raises
    ------
    core.errors.ConfigError
        Unknown controller, unknown field, or a bad critic entry.
    """
    builder = _builder(name)
    if critics is None:
        return builder(limits, **overrides)
    return builder(limits, critics=build_critics(critics), **overrides)


def default_critics(name: str, limits: KinematicLimits | None = None, **overrides) -> list[dict]:
    """The critic entries controller ``name`` uses when no critic list is given.

    ``overrides`` are parameter fields as for :func:`make_controller` (the weights come from
    them). Passing the result back as ``critics=`` builds the same cost.
    """
    builder = _builder(name)
    if name in _DEFAULT_CRITICS:
        crit = _DEFAULT_CRITICS[name](limits, **overrides)
    else:
        crit = builder(limits, **overrides).critics
    return [c.spec() for c in crit]


def _params(cls, limits, overrides: dict):
    kw = dict(overrides)
    if limits is not None:
        kw["limits"] = limits
    return build_params(cls, kw)


def nmpc_fallback(params: NMPCParams) -> ImprovedDWA:
    """The improved DWA an NMPC falls back on: the same weights and limits, the horizon unless
    ``params.fallback_predict_time`` says otherwise, the sampling of ``params.fallback_n_*``
    where given, no stuck monitor of its own (its exact critics are what the NMPC optimises in
    smooth form)."""
    weights = {f.name: getattr(params, f.name) for f in dataclasses.fields(CostWeights)}
    sampling = {
        k: getattr(params, f"fallback_{k}")
        for k in ("n_v", "n_vy", "n_omega")
        if getattr(params, f"fallback_{k}") is not None
    }
    t = params.fallback_predict_time
    return ImprovedDWA(
        ImprovedDWAParams(
            limits=params.limits,
            dt=params.dt,
            predict_time=params.horizon * params.dt if t is None else t,
            **sampling,
            **weights,
            robot_radius=params.robot_radius,
            goal_tolerance=params.goal_tolerance,
            lookahead=params.lookahead,
            passive_safety=params.passive_safety,
            stuck=None,
        )
    )


def _classic(limits=None, critics=None, **overrides) -> ClassicDWA:
    return ClassicDWA(_params(DWAParams, limits, overrides), critics=critics)


def _improved(limits=None, critics=None, **overrides) -> ImprovedDWA:
    return ImprovedDWA(_params(ImprovedDWAParams, limits, overrides), critics=critics)


def _nmpc(limits=None, critics=None, problem_of=None, **overrides) -> NMPCController:
    params = _params(NMPCParams, limits, overrides)
    return NMPCController(
        params, critics=critics, fallback=nmpc_fallback(params), problem_of=problem_of
    )


def _pursuit(limits=None, critics=None, robot_radius=None, **overrides) -> PurePursuit:
    # obstacle-blind by design: it has no critics to list and no body radius to protect
    if critics is not None:
        raise ConfigError("pure-pursuit: takes no critics (it scores nothing)")
    return PurePursuit(limits, build_params(PurePursuitParams, overrides))


register_controller(
    "dwa-classic", _classic, lambda lim, **kw: _params(DWAParams, lim, kw).critics()
)
register_controller(
    "dwa", _improved, lambda lim, **kw: _params(ImprovedDWAParams, lim, kw).critics()
)
register_controller(
    "mpc", _nmpc, lambda lim, **kw: _params(NMPCParams, lim, kw).critics(smooth=True)
)
register_controller("pure-pursuit", _pursuit, lambda lim, **kw: [])

__all__ = [
    "controller_names",
    "default_critics",
    "make_controller",
    "nmpc_fallback",
    "register_controller",
]
