"""The paper's section 3.1.1 comparison of planners on seeded block maps.

:func:`run_astar_experiment` compares full-map A* (omniscient), exploratory A* with the goal known
(mode a), exploratory A* with the goal unknown until the LiDAR sees it (mode b) and the frontier
baseline (goal unknown until seen). The explorers run closed loop with the simulated LiDAR and
log-odds mapping (:func:`simulation.exploration_run.run_exploration`). Used by
``chainscout experiment astar`` and the paper's E1 sweep.

Planning time is normalised two ways. *Per 100 m driven* divides each method's time by the
distance it drove (full-map A* drives the optimal length, an explorer its longer detour), so the
methods are divided by different lengths. *Per 100 m of optimal length* divides every method's
time by the same length, the full-map A* optimum of the map: the overhead of an explorer over
full-map A* on that figure is the extra planning the same trip costs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

METHODS = ("full_astar", "explore_known", "explore_unknown", "frontier")


@dataclass(frozen=True)
class AstarExperimentParams:
    """Settings of :func:`run_astar_experiment` (the options of ``chainscout experiment astar``).

    Attributes
    ----------
    maps : int
        Number of seeded maps.
    seed : int
        Seed of the first map; map ``i`` uses ``seed + i``.
    rows, cols : int
        Map size, cells.
    coverage : float
        Obstacle fraction.
    resolution : float  # m/cell
        Cell size.
    robot_radius : float  # m
        Robot radius; 0 is a point robot on cells.
    range : float  # m
        LiDAR range and scan radius R.
    beams : int
        LiDAR beams per scan.
    cells_per_step : int
        Cells moved per scan.
    max_steps : int
        Steps per run.
    methods : str
        Comma-separated subset of :data:`METHODS`.
    """

    maps: int = 20
    seed: int = 0
    rows: int = 300
    cols: int = 300
    coverage: float = 0.25
    resolution: float = 0.1
    robot_radius: float = 0.0
    range: float = 8.0
    beams: int = 360
    cells_per_step: int = 1
    max_steps: int = 20_000
    methods: str = ",".join(METHODS)


def run_astar_experiment(settings: AstarExperimentParams) -> dict:
    """Run the section 3.1.1 comparison; returns the report (per-run rows and per-method summary)."""
    from chainscout.core.errors import ConfigError
    from chainscout.core.generators import random_block_map
    from chainscout.planning.astar import astar
    from chainscout.planning.exploration import warm_up

    methods = [m.strip() for m in settings.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ConfigError(f"--methods: unknown {bad}, choose from {METHODS}")
    if settings.maps < 1:
        raise ConfigError(f"--maps must be >= 1, got {settings.maps}")
    rows: list[dict] = []
    warm_up()  # load the compiled kernels once, outside every timed step
    t_all = time.perf_counter()
    for i in range(settings.maps):
        seed = settings.seed + i
        gm = random_block_map(
            settings.rows,
            settings.cols,
            settings.coverage,
            seed,
            settings.resolution,
            robot_radius=settings.robot_radius,
        )
        true = gm.grid.inflate(settings.robot_radius) if settings.robot_radius > 0 else gm.grid
        astar(true, gm.start_cell, gm.goal_cell)  # warm the compiled search and its workspace
        t0 = time.perf_counter()
        opt = astar(true, gm.start_cell, gm.goal_cell)
        t_opt = time.perf_counter() - t0
        base = {"map": i, "seed": seed, "optimal_m": opt.length_m, "coverage": gm.coverage}
        if "full_astar" in methods:
            rows.append(
                {
                    **base,
                    "method": "full_astar",
                    "status": "reached",
                    "success": True,
                    "length_m": opt.length_m,
                    "ratio": 1.0,
                    "planning_time_s": t_opt,
                    "planning_time_per_100m_optimal_s": _per100(t_opt, opt.length_m),
                    "replans": 1,
                    "replan_times_s": [t_opt],
                    "sensing_time_s": 0.0,
                    "true_occupied_entries": 0,
                    "goal_seen_at_m": 0.0,
                }
            )
        for method in methods:
            if method == "full_astar":
                continue
            run = _closed_loop(gm, method, settings)
            ok = run.status == "reached"
            rows.append(
                {
                    **base,
                    "method": method,
                    "status": run.status,
                    "success": ok,
                    "length_m": run.distance,
                    "ratio": run.distance / opt.length_m if opt.length_m > 0 else 1.0,
                    "planning_time_s": run.planning_time,
                    "planning_time_per_100m_optimal_s": _per100(run.planning_time, opt.length_m),
                    "replans": run.replans,
                    "replan_times_s": run.replan_times,
                    "sensing_time_s": run.sensing_time,
                    "true_occupied_entries": run.true_occupied_entries,
                    "goal_seen_at_m": run.goal_seen_at,
                }
            )
    wall = time.perf_counter() - t_all
    summary = {m: _summarise([r for r in rows if r["method"] == m]) for m in methods}
    for key, over in (
        ("planning_time_per_100m_s", "overhead_per_100m_s"),
        ("planning_time_per_100m_optimal_s", "overhead_per_100m_optimal_s"),
    ):
        base_per100 = summary.get("full_astar", {}).get(key)
        for m in methods:
            s = summary[m]
            if base_per100 is not None and s.get(key) is not None:
                s[over] = s[key] - base_per100
    targets = _targets(summary)
    for r in rows:
        r["replan_times_s"] = [float(v) for v in r["replan_times_s"]]
    return {
        "experiment": "astar",
        "config": {
            k: getattr(settings, k)
            for k in (
                "maps",
                "seed",
                "rows",
                "cols",
                "coverage",
                "resolution",
                "robot_radius",
                "range",
                "beams",
                "cells_per_step",
                "max_steps",
            )
        },
        "summary": summary,
        "targets": targets,
        "runs": rows,
        "wall_time_s": wall,
    }


def _closed_loop(gm, method: str, settings):
    from chainscout.core.types import Pose2D, State
    from chainscout.estimation.mapping import OccupancyMapper
    from chainscout.planning.exploration import ExplorationParams, ExploratoryAStar
    from chainscout.planning.frontier import FrontierExplorer
    from chainscout.simulation.exploration_run import RunParams, run_exploration
    from chainscout.simulation.lidar import Lidar, LidarParams
    from chainscout.simulation.world import World

    s = gm.start_xy
    world = World(gm.grid, [State(Pose2D(s[0], s[1], 0.0))], settings.robot_radius)
    params = ExplorationParams(scan_range=settings.range, robot_radius=settings.robot_radius)
    planner = FrontierExplorer(params) if method == "frontier" else ExploratoryAStar(params)
    mode = "known" if method == "explore_known" else "seen"
    return run_exploration(
        world,
        Lidar(LidarParams(range_max=settings.range, n_beams=settings.beams)),
        OccupancyMapper(world.grid),
        planner,
        np.random.default_rng(gm.seed),
        gm.goal_xy,
        RunParams(
            cells_per_step=settings.cells_per_step, max_steps=settings.max_steps, goal_mode=mode
        ),
    )


def _per100(t: float, length_m: float) -> float | None:
    """Planning time ``t`` (s) per 100 m of ``length_m`` (None for a zero length)."""
    return 100.0 * t / length_m if length_m > 0 else None


def _summarise(rows: list[dict]) -> dict:
    if not rows:
        return {}
    ok = [r for r in rows if r["success"]]
    ratios = np.array([r["ratio"] for r in ok])
    dist = sum(r["length_m"] for r in rows)
    opt = sum(r["optimal_m"] for r in rows)
    t_plan = sum(r["planning_time_s"] for r in rows)
    n_rep = sum(r["replans"] for r in rows)
    rep_t = np.concatenate([np.asarray(r["replan_times_s"], dtype=float) for r in rows])
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {
        "runs": len(rows),
        "success_rate": len(ok) / len(rows),
        "statuses": statuses,
        "length_ratio_median": float(np.median(ratios)) if ratios.size else None,
        "length_ratio_p95": float(np.percentile(ratios, 95)) if ratios.size else None,
        "distance_m": dist,
        "planning_time_total_s": t_plan,
        "planning_time_per_100m_s": _per100(t_plan, dist),
        "optimal_m": opt,
        "planning_time_per_100m_optimal_s": _per100(t_plan, opt),
        "replans_per_100m": 100.0 * n_rep / dist if dist > 0 else None,
        "replan_time_median_ms": 1e3 * float(np.median(rep_t)) if rep_t.size else None,
        "replan_time_p95_ms": 1e3 * float(np.percentile(rep_t, 95)) if rep_t.size else None,
        "sensing_mapping_time_s": sum(r["sensing_time_s"] for r in rows),
        "true_occupied_entries": sum(r["true_occupied_entries"] for r in rows),
    }


def _targets(summary: dict) -> dict:
    out = {}
    a = summary.get("explore_known")
    if a:
        v = a.get("replan_time_median_ms")
        out["replan_time_median_ms<=10"] = {"value": v, "pass": v is not None and v <= 10}
        v = a.get("overhead_per_100m_s")
        out["overhead_per_100m_s<=0.02"] = {"value": v, "pass": v is not None and v <= 0.02}
        # the same target with every method divided by the same (optimal) length
        v = a.get("overhead_per_100m_optimal_s")
        out["overhead_per_100m_optimal_s<=0.02"] = {
            "value": v,
            "pass": v is not None and v <= 0.02,
        }
        v = a.get("length_ratio_median")
        out["mode_a_length_ratio_median<=1.3"] = {"value": v, "pass": v is not None and v <= 1.3}
    return out
