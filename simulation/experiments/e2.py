"""E2: one robot among moving discs, four ways to drive (section 3.1.2 of the paper).

E2 is a configuration of the mission loop (:func:`e2_settings`): one robot that does not deploy
(the paper's claims there are about the leader's planner and controller). All methods see the
same seeded map, the same start/goal and the same moving discs, which start on the static
shortest path so every run meets them and keep their course. The robot is the paper's mecanum
base (``team.model: mecanum``; ``--set team.model=unicycle`` for a differential drive), allowed
to back away at up to 0.3 m/s (``team.v_min: -0.3``, either model). Its local controllers see the
discs as the robot's own tracker estimates them from its scans (``control.obstacles: tracked``;
``--set control.obstacles=truth`` is the ablation of perfect tracking) and a local map of the
static returns seen around the robot. The pure pursuit drives a mecanum base like a unicycle.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from chainscout.core.errors import ConfigError
from chainscout.simulation.experiments.seeds import MAP_SEED_STRIDE, MAP_SEED_TRIES

# method -> (guidance, controller)
E2_METHODS: dict[str, tuple[str, str]] = {
    "fused": ("exploratory", "dwa"),
    "astar-only": ("static", "pure-pursuit"),
    "classic-dwa": ("exploratory", "dwa-classic"),
    "classic-dwa-tuned": ("exploratory", "dwa-classic"),
    "nmpc": ("exploratory", "mpc"),
}
# method -> its own mission tuning (dotted keys), applied over e2_settings. ``classic-dwa`` is
# the classic DWA as published (heading, speed, inverse distance); ``classic-dwa-tuned`` gives it
# the path term and the lower obstacle gain with which it finishes a course (the tuning of the
# conformance suite): without them it compares a controller that cannot reach the goal.
E2_METHOD_SETTINGS: dict[str, dict[str, Any]] = {
    # the static plan followed blind to the discs, as the paper's baseline: no evasion either
    "astar-only": {"evasion.enabled": False, "detour.enabled": False},
    "classic-dwa-tuned": {
        "control.dwa_classic.path_gain": 0.5,
        # PythonRobotics' gain 1.0 suits a 1 m robot among sparse points; at 0.15 m it keeps
        # the robot out of the corridors
        "control.dwa_classic.obstacle_gain": 0.1,
        "control.dwa_classic.predict_time": 1.5,
        "control.dwa_classic.v_resolution": 0.1,
        "control.dwa_classic.omega_resolution": 0.15,
    },
}
GUIDANCE = ("exploratory", "static")
CONTROLLERS = ("pure-pursuit", "dwa-classic", "dwa", "mpc")


def e2_settings(guidance: str, controller: str) -> dict[str, Any]:
    """The mission settings (dotted keys) that make a scenario an E2 run: one robot that does not
    deploy, guided by exploratory A* or by the static plan on the true map, driven by
    ``controller`` every step; a mecanum base that may reverse at 0.3 m/s (half its top speed
    in the paper's scenarios: enough to back out of a disc's way, slow enough that the
    controllers prefer going forward), seeing the discs through its own tracker; the discs
    start on the static plan and keep their course whatever is in the way."""
    return {
        "team.n_robots": 1,
        "team.model": "mecanum",
        "team.v_min": -0.3,
        "chain.deploy": False,
        "exploration.planner": guidance,
        "control.local": controller,
        "control.every_steps": 1,
        "control.obstacles": "tracked",
        "control.point_memory": True,
        # the controllers are what E2 measures: no mission-level braking net under them
        "control.last_step_check": False,
        "dynamic.behaviour": "indifferent",
        "dynamic.placement": "route",
    }


def e2_scenario(scenario: str, seed: int, params: Mapping[str, Any]):
    """The scenario of one E2 run: ``scenario`` with :func:`e2_settings` for the method in
    ``params``, then the dotted keys of ``params`` (``sim.max_time``, ``team.model``), with
    ``map.seed = seed`` or, when that map has no passage for the robot, the first of ``seed +
    k * MAP_SEED_STRIDE`` that has one. Returns ``(scenario, method label, guidance,
    controller)``."""
    from chainscout.simulation.mission import build_true_map
    from chainscout.simulation.scenario import resolve_scenario, scenario_from_dict
    from chainscout.simulation.sweep import apply_overrides

    method = params.get("method")
    if method is not None and method not in E2_METHODS:
        raise ConfigError(f"E2 method must be one of {', '.join(E2_METHODS)}, got {method!r}")
    guidance, ctrl_name = E2_METHODS.get(method, ("static", "dwa"))
    guidance = params.get("guidance", guidance)
    ctrl_name = params.get("controller", ctrl_name)
    if guidance not in GUIDANCE:
        raise ConfigError(f"E2 guidance must be one of {GUIDANCE}, got {guidance!r}")
    if ctrl_name not in CONTROLLERS:
        raise ConfigError(f"E2 controller must be one of {CONTROLLERS}, got {ctrl_name!r}")
    base = resolve_scenario(scenario)
    dotted = {k: v for k, v in params.items() if "." in k}
    settings = {**e2_settings(guidance, ctrl_name), **E2_METHOD_SETTINGS.get(method, {})}
    data = apply_overrides(base.to_dict(), {**settings, **dotted})
    data["sim"]["seed"] = int(seed)
    last = None
    for k in range(MAP_SEED_TRIES):
        data["map"]["seed"] = int(seed) + k * MAP_SEED_STRIDE
        sc = scenario_from_dict(data, source=base.source)
        try:
            _, _, goal = build_true_map(sc)
            break
        except ConfigError as e:
            last = e
    else:
        raise ConfigError(f"no usable map for seed {seed} in {MAP_SEED_TRIES} tries: {last}")
    if goal is None:
        raise ConfigError(f"{base.name}: E2 needs a goal (exploration.mode goal-known)")
    return sc, method or f"{guidance}+{ctrl_name}", guidance, ctrl_name


def run_e2(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E2 run (a sweep runner): the mission loop configured by :func:`e2_scenario`.

    Parameters
    ----------
    scenario : str
        Built-in name or YAML file (``paper-150-dynamic`` for the paper's setting).
    seed : int
        Map and run seed.
    params : mapping
        ``method`` (see :data:`E2_METHODS`) or explicit ``guidance`` (``exploratory`` |
        ``static``) and ``controller`` (``pure-pursuit`` | ``dwa-classic`` | ``dwa`` | ``mpc``);
        dotted keys override the scenario (``sim.max_time``).

    Returns
    -------
    dict
        ``status`` (the mission's: ``reached``, ``timeout``, ``unreachable``, ...), ``success``
        (goal reached without any contact), time, path length, contacts with moving discs and
        walls (contact events), the disc contacts split into ``contacts_active`` (the robot drove
        into the disc) and ``contacts_passive`` (the disc ran into a robot standing or moving
        away), the minimum time to collision with a disc under constant velocities
        (``min_time_to_collision_s``, None when never closing), smoothness cost (``core.metrics``), clearance, solver time
        percentiles and the per-step smoothness curve.
    """
    from chainscout.core.metrics import trajectory_metrics
    from chainscout.simulation.mission import Mission

    t_wall = time.perf_counter()
    sc, label, guidance, ctrl_name = e2_scenario(scenario, seed, params)
    m = Mission(sc, record_frames=False)
    s = m.run()
    robot = s["robots"][0]
    # the body velocities each step moved with, from rest at the start: the per-step terms of
    # the smoothness cost are their squared changes
    S = np.array(m.states)[:, 0]
    tm = trajectory_metrics(
        np.array(m.times),
        S[:, :3],
        S[:, 3:6],
        clearances=np.array(m.clear_log)[:, 0],
        limits=m.limits,
    )
    curve = np.sum(np.diff(S[:, 3:6], axis=0) ** 2, axis=1)
    kinds = s["collisions_by_kind"]
    reached = s["status"] == "reached"
    # one robot: the contacts with what moves are the disc contacts
    n_dyn, n_static = int(s["collisions_dynamic"]), int(kinds["static"])
    st = np.array(m.solve_times) * 1e3
    plan_len = float(m.route.length_m)
    path_len = float(robot["path_length_m"])
    return {
        "status": s["status"],
        "success": bool(reached and n_dyn == 0 and n_static == 0),
        "reached": reached,
        "method": label,
        "guidance": guidance,
        "controller": ctrl_name,
        "model": sc.team.model,
        "map_seed": int(sc.map.seed),
        "time_s": float(s["sim_time_s"]),
        "path_length_m": path_len,
        "plan_length_m": plan_len,
        "path_ratio": path_len / plan_len if reached and plan_len > 0 else math.nan,
        "collisions_dynamic": n_dyn,
        "contacts_active": int(s["contacts_active"]),
        "contacts_passive": int(s["contacts_passive"]),
        "min_time_to_collision_s": s["min_time_to_collision_s"],
        "collisions_static": n_static,
        "collisions": n_dyn + n_static,
        "smoothness_cost": float(tm["smoothness"]),
        "smoothness_per_step": float(np.mean(curve)) if curve.size else 0.0,
        "smoothness_normalised": float(tm["smoothness_normalised"]),
        "min_clearance_m": float(robot["min_clearance_m"]),
        "mean_clearance_m": float(np.mean(np.array(m.clear_log)[:, 0])),
        "solve_time_p50_ms": float(np.percentile(st, 50)) if st.size else math.nan,
        "solve_time_p99_ms": float(np.percentile(st, 99)) if st.size else math.nan,
        "planning_time_s": float(s["planning_time_s"]),
        "planner_errors": len(m.planner_errors),
        "evasions": len(s["evasions"]),
        "detours": len(s["detours"]),
        "controller_statuses": json.dumps(s["local_controller_status"], sort_keys=True),
        "n_discs": len(m.world.discs),
        "smoothness_curve": [round(float(c), 6) for c in curve],
        "wall_time_s": time.perf_counter() - t_wall,
    }
