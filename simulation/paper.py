"""The paper's experiments as sweeps: E1 (exploratory A*), E2 (improved DWA + exploratory A* with
moving obstacles), E3 (chain deployment from several entry points against a greedy reference).

Each experiment is a set of jobs for :mod:`simulation.sweep` (so it is resumable and can run on a
Dask cluster) and a report written with :mod:`simulation.report`. ``quick`` settings are tiny
versions used by the tests.

E2 is a configuration of the mission loop (:func:`e2_settings`): one robot that does not deploy
(the paper's claims in its section 3.1.2 are about the leader's planner and controller). All
methods see the same seeded map, the same start/goal and the same moving discs, which start on
the static shortest path so every run meets them and keep their course. The local controllers
receive the discs' true centres and velocities (perfect tracking) and a local map of the static
returns seen around the robot.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from chainscout.core.errors import ConfigError

# ------------------------------------------------------------------------------------------------
# E2: one robot, moving discs, four ways to drive
# ------------------------------------------------------------------------------------------------

# method -> (guidance, controller)
E2_METHODS: dict[str, tuple[str, str]] = {
    "fused": ("exploratory", "dwa"),
    "astar-only": ("static", "pure-pursuit"),
    "classic-dwa": ("exploratory", "dwa-classic"),
    "nmpc": ("exploratory", "mpc"),
}
GUIDANCE = ("exploratory", "static")
CONTROLLERS = ("pure-pursuit", "dwa-classic", "dwa", "mpc")
MAP_SEED_STRIDE = 10_000  # a map seed that cannot host the run is replaced by seed + k * stride
MAP_SEED_TRIES = 20


def e2_settings(guidance: str, controller: str) -> dict[str, Any]:
    """The mission settings (dotted keys) that make a scenario an E2 run: one robot that does not
    deploy, guided by exploratory A* or by the static plan on the true map, driven by
    ``controller`` every step and told the discs' true centres and velocities; the discs start
    on the static plan and keep their course whatever is in the way."""
    return {
        "team.n_robots": 1,
        "chain.deploy": False,
        "exploration.planner": guidance,
        "control.local": controller,
        "control.every_steps": 1,
        "control.obstacles": "truth",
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
    data = apply_overrides(base.to_dict(), {**e2_settings(guidance, ctrl_name), **dotted})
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
        walls (contact events), smoothness cost (``core.metrics``), clearance, solver time
        percentiles and the per-step smoothness curve.
    """
    from chainscout.simulation.mission import Mission

    t_wall = time.perf_counter()
    sc, label, guidance, ctrl_name = e2_scenario(scenario, seed, params)
    m = Mission(sc, record_frames=False)
    s = m.run()
    robot = s["robots"][0]
    # the per-step smoothness terms: squared change of the body velocities between steps
    U = np.array(m.states)[:, 0, 3:6]
    curve = np.sum(np.diff(U, axis=0) ** 2, axis=1)
    kinds = s["collisions_by_kind"]
    reached = s["status"] == "reached"
    n_dyn, n_static = int(kinds["dynamic"]), int(kinds["static"])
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
        "collisions_static": n_static,
        "collisions": n_dyn + n_static,
        "smoothness_cost": float(robot["smoothness_cost"]),
        "smoothness_per_step": float(np.mean(curve)) if curve.size else 0.0,
        "smoothness_normalised": float(robot["smoothness_normalised"]),
        "min_clearance_m": float(robot["min_clearance_m"]),
        "mean_clearance_m": float(np.mean(np.array(m.clear_log)[:, 0])),
        "solve_time_p50_ms": float(np.percentile(st, 50)) if st.size else math.nan,
        "solve_time_p99_ms": float(np.percentile(st, 99)) if st.size else math.nan,
        "planning_time_s": float(s["planning_time_s"]),
        "planner_errors": len(m.planner_errors),
        "controller_statuses": json.dumps(s["local_controller_status"], sort_keys=True),
        "n_discs": len(m.world.discs),
        "smoothness_curve": [round(float(c), 6) for c in curve],
        "wall_time_s": time.perf_counter() - t_wall,
    }


# ------------------------------------------------------------------------------------------------
# E1: exploratory A* (the exploration engineer's `chainscout experiment astar`, one map per job)
# ------------------------------------------------------------------------------------------------

E1_METHODS = ("full_astar", "explore_known", "explore_unknown", "frontier")


def run_e1(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E1 run (a sweep runner): map ``seed``, ``params["method"]`` in :data:`E1_METHODS`,
    other keys override the fields of :class:`simulation.astar_experiment.AstarExperimentParams`,
    the options of ``chainscout experiment astar`` (``rows``, ``coverage``, ``range``, ...).

    Returns
    -------
    dict
        ``status``, ``success``, path length and its ratio to the optimal (full-map A*) length,
        planning time, planning time per 100 m, replans.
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
    return {
        "status": row["status"],
        "success": bool(row["success"]),
        "length_m": length,
        "optimal_m": float(row["optimal_m"]),
        "length_ratio": float(row["ratio"]) if row["success"] else math.nan,
        "planning_time_s": float(row["planning_time_s"]),
        "planning_time_per_100m_s": 100.0 * row["planning_time_s"] / length
        if length > 0
        else math.nan,
        "replans": int(row["replans"]),
        "coverage": float(row["coverage"]),
        "goal_seen_at_m": row.get("goal_seen_at_m"),
        "true_occupied_entries": int(row.get("true_occupied_entries", 0)),
        "wall_time_s": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------------------------
# E3: chain deployment from several entry directions vs a greedy placement on the true map
# ------------------------------------------------------------------------------------------------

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


def greedy_chain_placement(
    grid,
    start_xy,
    n_monitors: int,
    max_range: float,
    link_range: float,
    los_margin: float = 0.0,
    robot_radius: float = 0.0,
    stride: int | None = None,
) -> np.ndarray:
    """Greedy monitor positions on a known (true) map under the chain's line-of-sight rule.

    The chain is anchored at the entrance ``start_xy``: each monitor is the candidate that adds
    the most newly seen reachable free cells among those within ``link_range`` of the previous
    monitor (of the entrance, for the first) and in line of sight of it (with ``los_margin``). It is an upper reference for a team that does not know the map: same
    number of monitors, same sensor and link constraints, full knowledge.

    Parameters
    ----------
    grid : OccupancyGrid
        The true map.
    start_xy : array_like
        Entrance ``(x, y)``, m.
    n_monitors : int
        Monitors to place (>= 0).
    max_range : float
        Sensor range, m.
    link_range : float
        Largest distance between consecutive monitors, m (``chain.d_robot``).
    los_margin : float
        Clearance of the line of sight from walls, m.
    robot_radius : float
        Candidates keep this clearance from walls, m.
    stride : int, optional
        Candidate spacing in cells (default: about 0.3 m).

    Returns
    -------
    numpy.ndarray
        ``(K, 2)`` positions, m, ``K <= n_monitors`` (fewer when the chain cannot be extended).
    """
    from chainscout.core.raycast import line_of_sight, visible_cells
    from chainscout.estimation.coverage import reachable_free

    if n_monitors < 0:
        raise ConfigError(f"n_monitors must be >= 0, got {n_monitors}")
    if n_monitors == 0:
        return np.zeros((0, 2))
    res = grid.resolution
    blocked = grid.occupied_mask | grid.unknown_mask
    reach = reachable_free(grid, start_xy)
    room = grid.distance_to_obstacles(unknown_is_obstacle=True) - 0.5 * res > robot_radius
    step = stride if stride is not None else max(1, int(round(0.3 / res)))
    cand = np.zeros_like(reach)
    cand[::step, ::step] = True
    cells = np.argwhere(cand & reach & room)
    if cells.size == 0:
        raise ConfigError("greedy placement: no reachable cell with room for a robot")
    xy = grid.cell_to_world(cells)
    flat_reach = reach.ravel()
    cache: dict[int, np.ndarray] = {}

    def seen_by(j: int) -> np.ndarray:
        if j not in cache:
            m = visible_cells(blocked, res, grid.origin, xy[j], max_range).ravel()
            cache[j] = np.flatnonzero(m & flat_reach)
        return cache[j]

    seen = np.zeros(reach.size, dtype=bool)
    chosen: list[int] = []
    last = np.asarray(start_xy, dtype=float).reshape(2)
    while len(chosen) < n_monitors:
        d = np.hypot(*(xy - last).T)
        best, best_gain = -1, -1
        for j in np.flatnonzero(d <= link_range):
            if j in chosen:
                continue
            gain = int(np.count_nonzero(~seen[seen_by(j)]))
            if gain > best_gain and line_of_sight(
                blocked, res, grid.origin, last, xy[j], los_margin
            ):
                best, best_gain = j, gain
        if best < 0:
            break
        chosen.append(best)
        seen[seen_by(best)] = True
        last = xy[best]
    return xy[chosen]


def run_e3(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E3 run (a sweep runner): the team mission entering from ``params["entry"]`` (or
    ``params["method"]``; see :data:`E3_ENTRIES`) on map ``seed``, then the greedy reference with
    the same monitor count.

    Returns
    -------
    dict
        Mission ``status``, monitors used, LOS-link fraction, explored fraction, final coverage of
        the monitors, the greedy placement's coverage and the ratio of the two.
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
        "sim_time_s": float(summary["sim_time_s"]),
        "monitor_poses": json.dumps(np.round(poses, 3).tolist()),
        "greedy_positions": json.dumps(np.round(greedy, 3).tolist()),
        "wall_time_s": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------------------------
# experiment registry
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Experiment:
    """One of the paper's claims as a sweep.

    Attributes
    ----------
    name : str
        ``E1``, ``E2`` or ``E3``.
    title : str
        Report heading.
    runner : str
        Sweep runner ``module:function``.
    methods : tuple of str
        Values of the ``method`` variant key.
    seeds : int
        Default number of seeds.
    fixed : dict
        Settings shared by every run.
    quick_seeds : int
        Seeds with ``--quick``.
    quick_fixed : dict
        Settings overriding ``fixed`` with ``--quick``.
    metrics : tuple of str
        Report columns.
    labels : dict
        Display names of the metrics.
    claim : str
        What the paper says (quoted in the report, in our words).
    scenario, quick_scenario : str
        Scenario (built-in name or file) of the runs, full and ``--quick``; empty for
        experiments that build their own maps (the job's scenario is then a label).
    """

    name: str
    title: str
    runner: str
    methods: tuple[str, ...]
    seeds: int
    fixed: dict = field(default_factory=dict)
    quick_seeds: int = 2
    quick_fixed: dict = field(default_factory=dict)
    metrics: tuple[str, ...] = ()
    labels: dict = field(default_factory=dict)
    claim: str = ""
    scenario: str = ""
    quick_scenario: str = ""


E2 = Experiment(
    name="E2",
    title="E2: exploratory A* + improved DWA vs A*-only, classic DWA and NMPC (paper-150-dynamic: 150x150, 45%, moving discs)",
    runner="chainscout.simulation.paper:run_e2",
    methods=tuple(E2_METHODS),
    seeds=100,
    fixed={"sim.max_time": 240.0},
    quick_seeds=2,
    quick_fixed={"sim.max_time": 12.0},
    scenario="paper-150-dynamic",
    quick_scenario="demo",
    metrics=(
        "reached",
        "collisions_dynamic",
        "collisions_static",
        "time_s",
        "path_length_m",
        "smoothness_cost",
        "smoothness_per_step",
        "min_clearance_m",
        "solve_time_p50_ms",
    ),
    labels={
        "reached": "goal reached",
        "collisions_dynamic": "disc collisions",
        "collisions_static": "wall collisions",
        "time_s": "time (s)",
        "path_length_m": "path (m)",
        "smoothness_cost": "smoothness",
        "smoothness_per_step": "smoothness/step",
        "min_clearance_m": "min clearance (m)",
        "solve_time_p50_ms": "solve p50 (ms)",
    },
    claim=(
        "Paper (section 3.1.2, Figs. 8-10): following a static A* plan drives through the moving "
        "obstacles, while exploratory A* fused with the improved DWA avoids them; the improved "
        "DWA lowers the smoothness cost by about 50% against the classic DWA."
    ),
)

E1 = Experiment(
    name="E1",
    title="E1: full-map A* vs exploratory A* (goal known / unknown) vs frontier (300x300, 25%)",
    runner="chainscout.simulation.paper:run_e1",
    methods=E1_METHODS,
    seeds=100,
    fixed={},
    quick_seeds=2,
    quick_fixed={"rows": 40, "cols": 40, "range": 4.0, "beams": 90},
    metrics=(
        "length_ratio",
        "length_m",
        "planning_time_s",
        "planning_time_per_100m_s",
        "replans",
    ),
    labels={
        "length_ratio": "length / optimal",
        "length_m": "length (m)",
        "planning_time_s": "planning (s)",
        "planning_time_per_100m_s": "planning per 100 m (s)",
        "replans": "replans",
    },
    claim=(
        "Paper (section 3.1.1, Table 1, conclusion): exploring with no map costs about 0.2 s "
        "more planning time per 100 m than full-map A*, and the response time grows by at most 30%."
    ),
)

E3 = Experiment(
    name="E3",
    title="E3: chain deployment from four entry directions vs a greedy placement on the true map",
    runner="chainscout.simulation.paper:run_e3",
    methods=tuple(E3_ENTRIES),
    seeds=100,
    fixed={"output.animation": False},
    quick_seeds=1,
    quick_fixed={"output.animation": False, "sim.max_time": 8.0},
    metrics=(
        "monitors",
        "los_link_fraction",
        "explored_fraction",
        "coverage_fraction",
        "greedy_coverage_fraction",
        "coverage_vs_greedy",
        "sim_time_s",
    ),
    labels={
        "monitors": "monitors",
        "los_link_fraction": "LOS links",
        "explored_fraction": "explored",
        "coverage_fraction": "coverage",
        "greedy_coverage_fraction": "greedy coverage",
        "coverage_vs_greedy": "coverage / greedy",
        "sim_time_s": "time (s)",
    },
    claim=(
        "Paper (Figs. 8 and 11): from many entry directions and start/end points the team spreads "
        "into a chain whose members keep line of sight to each other (grey dotted links)."
    ),
    scenario="paper-150-dynamic",
    quick_scenario="demo",
)

EXPERIMENTS: dict[str, Experiment] = {"E1": E1, "E2": E2, "E3": E3}


def experiment(name: str) -> Experiment:
    """The experiment called ``name`` (case-insensitive)."""
    key = name.upper()
    if key not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}; choose {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[key]


def experiment_jobs(
    exp: Experiment,
    seeds: int | None = None,
    quick: bool = False,
    scenario: str | None = None,
    **overrides,
):
    """The sweep jobs of an experiment: ``method`` x seeds with its fixed settings.

    Parameters
    ----------
    exp : Experiment
        The experiment.
    seeds : int, optional
        Number of seeds (default: the experiment's, or its quick count).
    quick : bool
        Tiny settings.
    scenario : str, optional
        Another scenario for experiments that run on one (E2, E3).
    **overrides
        Settings added to the fixed ones (dotted scenario keys for E2/E3, ``experiment astar``
        options for E1).
    """
    from chainscout.simulation.sweep import expand_jobs

    n = seeds if seeds is not None else (exp.quick_seeds if quick else exp.seeds)
    fixed = {**exp.fixed, **(exp.quick_fixed if quick else {}), **overrides}
    default = exp.quick_scenario if quick else exp.scenario
    if scenario is not None and not default:
        raise ConfigError(f"{exp.name} builds its own maps; it takes no scenario")
    label = scenario or default or (f"paper-{exp.name}" + ("-quick" if quick else ""))
    return expand_jobs(label, n, {"method": list(exp.methods)}, runner=exp.runner, fixed=fixed)


def run_experiment(
    name: str,
    out_dir: str | Path,
    seeds: int | None = None,
    quick: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    command: str | None = None,
    scenario: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Path:
    """Run (or resume) one experiment into ``out_dir`` and write its report; returns report.md.

    ``scenario`` and ``overrides`` are passed to :func:`experiment_jobs`.
    """
    from chainscout.simulation.sweep import run_sweep

    exp = experiment(name)
    jobs = experiment_jobs(exp, seeds, quick, scenario, **dict(overrides or {}))
    spec = {
        "command": command,
        "experiment": exp.name,
        "scenario": jobs[0].scenario,
        "quick": quick,
        "seeds": len({j.seed for j in jobs}),
        "fixed": dict(jobs[0].fixed),
        "methods": list(exp.methods),
    }
    out = run_sweep(
        jobs, out_dir, workers=workers, scheduler=scheduler, progress=progress, spec=spec
    )
    ids = {j.run_id for j in jobs}
    rows = [r for r in out.rows if r["run_id"] in ids]
    if scenario is not None:
        exp = replace(exp, title=f"{exp.title.split(' (')[0]} (scenario {scenario})")
    return write_experiment_report(exp, rows, out_dir, command)


def _method_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(str(r.get("variant.method")), []).append(r)
    return groups


def write_experiment_report(
    exp: Experiment, rows: Sequence[Mapping[str, Any]], out_dir: str | Path, command: str | None
) -> Path:
    """Table, plots and the comparison with the paper's claim."""
    from chainscout.simulation.report import aggregate, plot_mean_curves, write_report

    out = Path(out_dir)
    notes = [f"**Claim.** {exp.claim}"] if exp.claim else []
    groups = {g.label: g for g in aggregate(rows, exp.metrics, "variant.method")}
    if exp.name == "E1":
        notes.append(_e1_findings(rows))
    if exp.name == "E3":
        notes.append(_e3_findings(groups))
    if exp.name == "E2":
        notes.append(_e2_findings(groups))
        curves = {}
        for m, members in _method_rows(rows).items():
            cs = [json.loads(r["smoothness_curve"]) for r in members if r.get("smoothness_curve")]
            curves[m] = cs
        if any(curves.values()):
            plot_mean_curves(
                curves,
                out / "smoothness_curve.png",
                "time (s)",
                "smoothness cost per step",
                dt=0.1,
                window=10,
                logy=True,
            )
            notes.append("![per-step smoothness cost (mean, 25-75% band)](smoothness_curve.png)")
    return write_report(
        out,
        rows=rows,
        metrics=list(exp.metrics),
        group_by="variant.method",
        title=exp.title,
        command=command,
        labels=exp.labels,
        notes="\n\n".join(n for n in notes if n),
    )


def _ratio(groups, a: str, b: str, metric: str) -> float:
    if a not in groups or b not in groups:
        return math.nan
    x, y = groups[a].metrics[metric].value, groups[b].metrics[metric].value
    return x / y if y and math.isfinite(x) and math.isfinite(y) else math.nan


def _e1_findings(rows: Sequence[Mapping[str, Any]]) -> str:
    """Pooled planning time per 100 m (sum of times / sum of distances) per method, and the
    overhead of each explorer over full-map A*."""
    lines = ["**Measured** (pooled over all runs: total planning time / total distance):"]
    per100 = {}
    for m, members in _method_rows(rows).items():
        ok = [r for r in members if r.get("status") != "error"]
        dist = sum(float(r.get("length_m") or 0.0) for r in ok)
        t = sum(float(r.get("planning_time_s") or 0.0) for r in ok)
        if dist > 0:
            per100[m] = 100.0 * t / dist
    base = per100.get("full_astar")
    for m, v in per100.items():
        extra = ""
        if base is not None and m != "full_astar":
            extra = f", {v - base:+.3f} s per 100 m vs full-map A*"
            if base > 0:
                extra += f" ({100 * (v / base - 1):+.0f}%)"
        lines.append(f"- {m}: {v:.4f} s planning per 100 m{extra}.")
    return "\n".join(lines)


def _e3_findings(groups) -> str:
    lines = ["**Measured** (success = mission status reached or explored):"]
    for label, g in groups.items():
        c, gr = g.metrics["coverage_fraction"], g.metrics["greedy_coverage_fraction"]
        lines.append(
            f"- {label}: {g.metrics['monitors'].value:.1f} monitors, coverage {c.value:.1%} vs "
            f"greedy {gr.value:.1%} on the true map; LOS links held "
            f"{g.metrics['los_link_fraction'].format()} of the time."
        )
    return "\n".join(lines)


def _e2_findings(groups) -> str:
    lines = ["**Measured.**"]
    if "astar-only" in groups:
        g = groups["astar-only"]
        e = g.metrics["collisions_dynamic"]
        lines.append(
            f"- A*-only tracking of the static plan: {e.value:.2f} disc collisions per run "
            f"(95% CI {e.lo:.2f}-{e.hi:.2f})."
        )
    if "fused" in groups:
        e = groups["fused"].metrics["collisions_dynamic"]
        lines.append(
            f"- Exploratory A* + improved DWA: {e.value:.2f} disc collisions per run "
            f"(95% CI {e.lo:.2f}-{e.hi:.2f})."
        )
    r = _ratio(groups, "fused", "classic-dwa", "smoothness_per_step")
    if math.isfinite(r):
        lines.append(
            f"- Smoothness cost per step, improved / classic DWA: {r:.2f} "
            f"({100 * (1 - r):.0f}% lower; the paper reports about 50%)."
        )
    return "\n".join(lines)


__all__ = [
    "E1",
    "E1_METHODS",
    "E2",
    "E2_METHODS",
    "EXPERIMENTS",
    "Experiment",
    "experiment",
    "experiment_jobs",
    "E3",
    "E3_ENTRIES",
    "greedy_chain_placement",
    "run_e3",
    "run_e1",
    "run_e2",
    "e2_scenario",
    "e2_settings",
    "run_experiment",
    "write_experiment_report",
]
