"""The :class:`Mission`: one seeded closed loop of the team, stepped tick by tick."""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from chainscout.core.errors import ChainscoutError, ConfigError
from chainscout.core.types import Command
from chainscout.simulation.mission import (
    detour,
    estimate,
    evade,
    faults,
    outputs,
    physics,
    policy,
    sensing,
    setup,
    supervise,
    telemetry,
)
from chainscout.simulation.mission.constants import STATUS_RUNNING, STATUS_TIMEOUT
from chainscout.simulation.scenario import Scenario, resolve_scenario


class ActionError(ChainscoutError, ValueError):
    """An action given to :meth:`Mission.step` is not one Command per robot."""


class Mission:
    """A seeded closed-loop team mission.

    Parameters
    ----------
    scenario : Scenario or str or pathlib.Path
        A scenario, a built-in name (``"demo"``) or a YAML file.
    controller, follower, localisation : str, optional
        Override ``control.local`` / ``control.follower`` / ``control.localisation``.
    seed : int, optional
        Override ``sim.seed``.
    record_frames : bool
        Keep animation frames (``output.frame_every_steps``).
    """

    def __init__(
        self,
        scenario,
        *,
        controller: str | None = None,
        follower: str | None = None,
        localisation: str | None = None,
        seed: int | None = None,
        record_frames: bool = True,
    ):
        sc = scenario if isinstance(scenario, Scenario) else resolve_scenario(scenario)
        ctl = {
            k: v
            for k, v in (
                ("local", controller),
                ("follower", follower),
                ("localisation", localisation),
            )
            if v is not None
        }
        sc = sc.with_overrides(control=ctl, sim={"seed": seed} if seed is not None else None)
        self.scenario = sc
        self.record_frames = record_frames
        self._built = False

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Build the world and every component; Gymnasium's ``reset``.

        Parameters
        ----------
        seed : int, optional
            New ``sim.seed`` (kept for later resets).
        options : dict, optional
            Scenario section overrides, e.g. ``{"control": {"local": "mpc"}}`` (kept for later
            resets); an unknown section or field raises :class:`~chainscout.core.errors.ConfigError`.

        Returns
        -------
        observation : dict
            See :meth:`observation`.
        info : dict
            See :meth:`info`.
        """
        if options:
            if not isinstance(options, dict):
                raise ConfigError(f"reset options: must be a mapping of sections, got {options!r}")
            self.scenario = self.scenario.with_overrides(**options)
        if seed is not None:
            self.scenario = self.scenario.with_overrides(sim={"seed": seed})
        setup.build(self)
        self.t = 0.0
        self.k = 0
        self.status = STATUS_RUNNING
        policy.reset(self)
        evade.reset(self)
        detour.reset(self)
        physics.reset(self)
        sensing.reset(self)
        estimate.reset(self)
        supervise.reset(self)
        faults.reset(self)
        telemetry.reset(self)
        physics.count_contacts(self)
        sensing.sense(self, force=True)
        telemetry.record(self)
        self._explored = self.explored_fraction()
        self._built = True
        return self.observation(), self.info()

    def step(self, action=None) -> tuple[dict, float, bool, bool, dict]:
        """Advance one step of ``sim.dt``; Gymnasium's ``step``.

        Parameters
        ----------
        action : sequence of Command, optional
            None: the team runs its own policy. Otherwise one
            :class:`~chainscout.core.types.Command` per robot, applied as given on this step in
            place of the policy's (no waiting or braking check; the leader's planner still runs).

        Returns
        -------
        observation : dict
            See :meth:`observation`.
        reward : float
            Increase of the explored fraction (:meth:`explored_fraction`) over this step.
        terminated : bool
            The mission ended by its own status (``reached``, ``explored``, ``unreachable``,
            ``chain-limit``).
        truncated : bool
            ``sim.max_time`` was hit (status ``timeout``).
        info : dict
            See :meth:`info`.

        Raises
        ------
        ActionError
            ``action`` is not None and not one Command per robot.
        """
        if not self._built:
            self.reset()
        if action is not None:
            action = self._check_action(action)
        if not self.done:
            w0 = _time.perf_counter()
            self.k += 1
            faults.tick(self)
            policy.decide_leader(self)
            if action is not None:
                self.cmds = action
            elif (self.k - 1) % self.scenario.control.every_steps == 0:
                tc = _time.perf_counter()
                policy.control(self)
                self.control_time += _time.perf_counter() - tc
            physics.move(self)
            self.t = self.k * self.dt
            physics.count_contacts(self)
            sensing.sense(self)
            estimate.estimate(self)
            policy.update_trails(self)
            supervise.supervise(self)
            telemetry.record(self)
            supervise.check_done(self)
            self._wall += _time.perf_counter() - w0
        explored, before = self.explored_fraction(), self._explored
        self._explored = explored
        truncated = self.status == STATUS_TIMEOUT
        terminated = self.done and not truncated
        return self.observation(), explored - before, terminated, truncated, self.info(explored)

    def _check_action(self, action) -> list[Command]:
        try:
            cmds = list(action)
        except TypeError:
            cmds = None
        if cmds is None or len(cmds) != self.n or not all(isinstance(c, Command) for c in cmds):
            raise ActionError(
                f"action: must be None or one core.types.Command per robot ({self.n}), "
                f"got {action!r}"
            )
        return cmds

    @property
    def done(self) -> bool:
        """True once the status is no longer ``running``."""
        return self.status != STATUS_RUNNING

    def run(self, on_step: Callable[[dict], None] | None = None) -> dict:
        """Step the team's own policy until done. Returns :meth:`summary`.

        Parameters
        ----------
        on_step : callable, optional
            Called with the ``info`` dict after every step (e.g. to advance a progress bar).
        """
        if not self._built:
            self.reset()
        while not self.done:
            *_, info = self.step()
            if on_step is not None:
                on_step(info)
        return self.summary()

    # -- views ---------------------------------------------------------------------------------
    def true_poses(self) -> np.ndarray:
        """``(n, 3)`` true poses ``[x, y, theta]`` (m, rad)."""
        return self.world.poses_array()

    def true_states(self) -> np.ndarray:
        """``(n, 6)`` true states ``[x, y, theta, v, vy, omega]``."""
        return self.world.states_array()

    def observation(self) -> dict:
        """What a user's own loop can read: poses, roles, known map, latest scans."""
        return {
            "time": self.t,
            "poses": self.true_poses(),
            "roles": list(self.chain.roles),
            "known_map": self.known,
            "scans": list(self.scans),
        }

    def info(self, explored: float | None = None) -> dict:
        """Time (s), step, status, monitors, contact counts by kind, explored fraction
        (``explored`` when the caller has just computed it)."""
        return {
            "time": self.t,
            "step": self.k,
            "status": self.status,
            "monitors": self.chain.monitors,
            "collisions": dict(self.collisions),
            "explored_fraction": self.explored_fraction() if explored is None else explored,
        }

    # -- metrics and products ------------------------------------------------------------------
    def explored_fraction(self) -> float:
        """Known-free cells over the true free cells reachable from the start."""
        return telemetry.explored_fraction(self)

    def chain_pose_estimates(self, with_covariance: bool = False):
        """World poses of the robots as the chain knows them (see
        :func:`~chainscout.simulation.mission.estimate.chain_pose_estimates`)."""
        return estimate.chain_pose_estimates(self, with_covariance)

    def finish(self) -> dict:
        """End-of-mission products, computed once: the monitors' coverage, their fused cloud
        and its pose errors (see :func:`~chainscout.simulation.mission.telemetry.finish`)."""
        return telemetry.finish(self)

    def summary(self) -> dict:
        """Every metric of the run (see the CLI docs); JSON-ready."""
        return telemetry.summary(self)

    def write_outputs(self, out_dir, animation: bool = True) -> dict[str, Path]:
        """Write ``summary.json``, ``trajectories.csv``, ``map.png``, ``cloud.ply`` and (unless
        ``animation`` is False or no frames were recorded) ``animation.gif`` into ``out_dir``."""
        return outputs.write_outputs(self, out_dir, animation)
