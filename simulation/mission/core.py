"""The :class:`Mission`: one seeded closed loop of the team, stepped tick by tick."""

from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from chainscout.simulation.mission import (
    estimate,
    outputs,
    physics,
    policy,
    sensing,
    setup,
    supervise,
    telemetry,
)
from chainscout.simulation.mission.constants import STATUS_RUNNING
from chainscout.simulation.scenario import Scenario, resolve_scenario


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

    def reset(self, seed: int | None = None) -> tuple[dict, dict]:
        """Build the world and every component. Returns ``(observation, info)``."""
        if seed is not None:
            self.scenario = self.scenario.with_overrides(sim={"seed": seed})
        setup.build(self)
        self.t = 0.0
        self.k = 0
        self.status = STATUS_RUNNING
        policy.reset(self)
        physics.reset(self)
        sensing.reset(self)
        estimate.reset(self)
        supervise.reset(self)
        telemetry.reset(self)
        physics.count_contacts(self)
        sensing.sense(self, force=True)
        telemetry.record(self)
        self._built = True
        return self.observation(), self.info()

    def step(self) -> tuple[dict, bool]:
        """Advance one step of ``sim.dt``. Returns ``(info, done)``."""
        if not self._built:
            self.reset()
        if self.done:
            return self.info(), True
        w0 = _time.perf_counter()
        self.k += 1
        policy.decide_leader(self)
        if (self.k - 1) % self.scenario.control.every_steps == 0:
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
        return self.info(), self.done

    @property
    def done(self) -> bool:
        """True once the status is no longer ``running``."""
        return self.status != STATUS_RUNNING

    def run(self, progress: bool = False) -> dict:
        """Step until done (status other than ``running``). Returns :meth:`summary`."""
        if not self._built:
            self.reset()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(self.scenario.sim.max_time / self.dt), unit="step", leave=False)
        while not self.done:
            self.step()
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return self.summary()

    # -- views ---------------------------------------------------------------------------------
    def true_poses(self) -> np.ndarray:
        """``(n, 3)`` true poses ``[x, y, theta]`` (m, rad)."""
        return np.array([self.world.pose(i).as_array() for i in range(self.n)])

    def true_states(self) -> np.ndarray:
        """``(n, 6)`` true states ``[x, y, theta, v, vy, omega]``."""
        return np.array([self.world.robots[i].as_array() for i in range(self.n)])

    def observation(self) -> dict:
        """What a user's own loop can read: poses, roles, known map, latest scans."""
        return {
            "time": self.t,
            "poses": self.true_poses(),
            "roles": list(self.chain.roles),
            "known_map": self.known,
            "scans": list(self.scans),
        }

    def info(self) -> dict:
        """Time (s), step, status, monitors, contact counts by kind, explored fraction."""
        return {
            "time": self.t,
            "step": self.k,
            "status": self.status,
            "monitors": self.chain.monitors,
            "collisions": dict(self.collisions),
            "explored_fraction": self.explored_fraction(),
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
