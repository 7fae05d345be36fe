"""E3: chain deployment from several entry directions against a greedy placement on the true
map (Figs. 8 and 11 of the paper).

The discs' behaviour is the scenario's (``dynamic.behaviour``, ``yield`` in the built-ins: they
turn back from robots). ``chainscout paper E3 --set dynamic.behaviour=indifferent`` runs every
job with discs that keep their course, so standing monitors get run over; the rows carry the
behaviour and the contacts split into active and passive (a monitor hit while standing is
passive).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from chainscout.core.errors import ConfigError
from chainscout.simulation.experiments.greedy import greedy_chain_placement
from chainscout.simulation.experiments.seeds import MAP_SEED_STRIDE, MAP_SEED_TRIES

# entry -> (start corner, goal corner) as fractions of the map's width and height
E3_ENTRIES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "sw-ne": ((0.0, 0.0), (1.0, 1.0)),
    "ne-sw": ((1.0, 1.0), (0.0, 0.0)),
    "nw-se": ((0.0, 1.0), (1.0, 0.0)),
    "se-nw": ((1.0, 0.0), (0.0, 1.0)),
}


def _corner_cell(grid, clear: np.ndarray, frac, need: float, region: np.ndarray) -> np.ndarray:
    """Centre (m) of the cell of ``region`` with ``need`` m of room nearest to a map corner."""
    ok = np.argwhere(region & (clear > need))
    if ok.size == 0:
        raise ConfigError(f"no free cell with {need:.2f} m of room on the map")
    target = np.array([frac[1] * (grid.rows - 1), frac[0] * (grid.cols - 1)])
    j = int(np.argmin(np.sum((ok - target) ** 2, axis=1)))
    return grid.cell_to_world(ok[j])


def e3_scenario(scenario, seed: int, entry: str):
    """The scenario on map ``seed`` (or the next seeds of stride :data:`MAP_SEED_STRIDE` when no
    passage joins the two corners) with start and goal near the corners of ``entry``."""
    from scipy import ndimage

    from chainscout.simulation.mission import build_true_map, clearance_with_border

    if entry not in E3_ENTRIES:
        raise ConfigError(f"E3 entry must be one of {', '.join(E3_ENTRIES)}, got {entry!r}")
    a, b = E3_ENTRIES[entry]
    need = 1.6 * scenario.team.radius
    last = None
    for k in range(MAP_SEED_TRIES):
        sc = scenario.with_overrides(map={"seed": seed + k * MAP_SEED_STRIDE})
        try:
            grid, _, _ = build_true_map(sc)
            clear = clearance_with_border(grid)
            lab, n = ndimage.label(clear > need)
            if n == 0:
                raise ConfigError("no room for a robot anywhere")
            region = lab == 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
            start = _corner_cell(grid, clear, a, need, region)
            goal = _corner_cell(grid, clear, b, need, region)
            # build_true_map works on the unwalled map's frame: its start/goal are in metres too
            sc = sc.with_overrides(
                map={"start": list(map(float, start)), "goal": list(map(float, goal))}
            )
            build_true_map(sc)
            return sc
        except ConfigError as e:
            last = e
    raise ConfigError(f"no usable map for seed {seed}, entry {entry}: {last}")


def run_e3(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E3 run (a sweep runner): the team mission entering from ``params["entry"]`` (or
    ``params["method"]``; see :data:`E3_ENTRIES`) on map ``seed``, then the greedy reference with
    the same monitor count.

    The team size is the scenario's (``--set team.n_robots=8`` for another); the greedy
    reference places as many monitors as the mission ended with.

    Returns
    -------
    dict
        Mission ``status``, team size, monitors used, LOS-link fraction, explored fraction, final
        coverage of the monitors, the greedy placement's coverage and the ratio of the two, when
        90 % of the final coverage was reached, and the deployment's counts.
    """
    from chainscout.estimation.coverage import coverage
    from chainscout.simulation.mission import Mission
    from chainscout.simulation.scenario import resolve_scenario, scenario_from_dict
    from chainscout.simulation.sweep import apply_overrides

    # the experiment varies ``method`` (its generic variant key); ``entry`` names it directly
    entry = params.get("entry", params.get("method", "sw-ne"))
    sc = resolve_scenario(scenario)
    dotted = {k: v for k, v in params.items() if "." in k}
    if dotted:
        sc = scenario_from_dict(apply_overrides(sc.to_dict(), dotted), source=sc.source)
    sc = e3_scenario(sc, seed, entry)
    t0 = time.perf_counter()
    mission = Mission(sc, record_frames=False)
    mission.reset(seed)
    summary = mission.run()
    mons = list(summary.get("monitors") or [])
    grid, start = mission.true_grid, mission.start_xy
    poses = np.array([summary["robots"][i]["final_pose"] for i in mons]).reshape(-1, 3)
    mission_cov = summary.get("coverage_fraction")
    greedy = greedy_chain_placement(
        grid,
        start,
        len(mons),
        sc.lidar.max_range,
        sc.chain.d_robot,
        sc.chain.los_margin,
        sc.team.radius,
    )
    g_cov = (
        coverage(grid, greedy, sc.lidar.max_range, start_xy=start).fraction if len(greedy) else 0.0
    )
    m_cov = float(mission_cov) if mission_cov is not None else 0.0
    return {
        "status": summary["status"],
        "entry": entry,
        "map_seed": int(sc.map.seed),
        "n_robots": int(summary["n_robots"]),
        "monitors": len(mons),
        "los_link_fraction": summary.get("los_link_fraction"),
        "explored_fraction": summary.get("explored_fraction"),
        "coverage_fraction": m_cov,
        "greedy_monitors": int(len(greedy)),
        "greedy_coverage_fraction": float(g_cov),
        "coverage_vs_greedy": m_cov / g_cov if g_cov > 0 else math.nan,
        "collisions": int(summary.get("collisions", 0)),
        "behaviour": sc.dynamic.behaviour,
        "contacts_active": int(summary["contacts_active"]),
        "contacts_passive": int(summary["contacts_passive"]),
        "sim_time_s": float(summary["sim_time_s"]),
        # when the true coverage reached 90 % of its final value, s
        "coverage_t90_s": summary.get("coverage_t90_s"),
        "placement": sc.chain.placement,
        "coverage_stops": int(summary["deployment"]["coverage_stops"]),
        "leader_holds": int(summary["deployment"]["leader_holds"]),
        "relay_moves": int(summary["relay_moves"]),
        "relay_distance_m": float(summary["relay_distance_m"]),
        "monitor_poses": json.dumps(np.round(poses, 3).tolist()),
        "greedy_positions": json.dumps(np.round(greedy, 3).tolist()),
        "wall_time_s": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------------------------
# experiment registry
