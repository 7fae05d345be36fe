"""E1: exploratory A* against full-map A* and the frontier baseline (section 3.1.1), one map per
job, run by :func:`chainscout.simulation.astar_experiment.run_astar_experiment`."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

from chainscout.core.errors import ConfigError

E1_METHODS = ("full_astar", "explore_known", "explore_unknown", "frontier")


def run_e1(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E1 run (a sweep runner): map ``seed``, ``params["method"]`` in :data:`E1_METHODS`,
    other keys override the fields of :class:`simulation.astar_experiment.AstarExperimentParams`,
    the options of ``chainscout experiment astar`` (``rows``, ``coverage``, ``range``, ...).

    Returns
    -------
    dict
        ``status``, ``success``, path length and its ratio to the optimal (full-map A*) length,
        planning time, planning time per 100 m driven (``planning_time_per_100m_s``, divided by
        the method's own length) and per 100 m of the optimal length
        (``planning_time_per_100m_optimal_s``, the same length for every method), replans.
    """
    from dataclasses import fields

    from chainscout.simulation.astar_experiment import AstarExperimentParams, run_astar_experiment

    method = params.get("method")
    if method not in E1_METHODS:
        raise ConfigError(f"E1 method must be one of {', '.join(E1_METHODS)}, got {method!r}")
    known = {f.name for f in fields(AstarExperimentParams)}
    settings = {}
    for k, v in params.items():
        if k == "method":
            continue
        if k not in known:
            raise ConfigError(f"E1 setting {k!r} is not an option of `experiment astar`")
        settings[k] = v
    settings.update(maps=1, seed=int(seed), methods=method)
    t0 = time.perf_counter()
    (row,) = run_astar_experiment(AstarExperimentParams(**settings))["runs"]
    length = float(row["length_m"])
    optimal = float(row["optimal_m"])
    return {
        "status": row["status"],
        "success": bool(row["success"]),
        "length_m": length,
        "optimal_m": optimal,
        "length_ratio": float(row["ratio"]) if row["success"] else math.nan,
        "planning_time_s": float(row["planning_time_s"]),
        "planning_time_per_100m_s": 100.0 * row["planning_time_s"] / length
        if length > 0
        else math.nan,
        "planning_time_per_100m_optimal_s": 100.0 * row["planning_time_s"] / optimal
        if optimal > 0
        else math.nan,
        "replans": int(row["replans"]),
        "coverage": float(row["coverage"]),
        "goal_seen_at_m": row.get("goal_seen_at_m"),
        "true_occupied_entries": int(row.get("true_occupied_entries", 0)),
        "wall_time_s": time.perf_counter() - t0,
    }
