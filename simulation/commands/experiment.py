"""``chainscout experiment NAME``: reproducible experiments from the paper, one per sub-command.

Experiments are registered in :data:`EXPERIMENTS` as ``name -> (help, add_arguments, run)``;
``run(args) -> dict`` returns the JSON-ready report. ``--json OUT.json`` writes it, a short table
goes to stdout.

``astar`` (paper section 3.1.1): on seeded block maps (default 300x300 cells, 25 % obstacles,
0.1 m/cell) compare full-map A* (omniscient), exploratory A* with the goal known (mode a),
exploratory A* with the goal unknown until the LiDAR sees it (mode b) and the frontier baseline
(goal unknown until seen). The explorers run closed loop with the simulated LiDAR and log-odds
mapping, moving ``--cells-per-step`` cells per scan.
"""

from __future__ import annotations

import json
import time
from pathlib import Path as FsPath

import numpy as np

METHODS = ("full_astar", "explore_known", "explore_unknown", "frontier")


# ------------------------------------------------------------------------------------------------
# experiment: astar
# ------------------------------------------------------------------------------------------------


def _astar_args(p) -> None:
    p.add_argument("--maps", type=int, default=20, help="number of seeded maps (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first map; map i uses seed+i")
    p.add_argument("--rows", type=int, default=300)
    p.add_argument("--cols", type=int, default=300)
    p.add_argument("--coverage", type=float, default=0.25, help="obstacle fraction (default 0.25)")
    p.add_argument("--resolution", type=float, default=0.1, help="m/cell (default 0.1)")
    p.add_argument("--robot-radius", type=float, default=0.0, help="m; 0 = point robot on cells")
    p.add_argument("--range", type=float, default=8.0, help="LiDAR range and scan radius R, m")
    p.add_argument("--beams", type=int, default=360)
    p.add_argument("--cells-per-step", type=int, default=1, help="cells moved per scan")
    p.add_argument("--max-steps", type=int, default=20_000, help="per run")
    p.add_argument(
        "--methods", default=",".join(METHODS), help=f"comma-separated subset of {METHODS}"
    )


def run_astar_experiment(args) -> dict:
    """Run the section 3.1.1 comparison; returns the report (per-run rows and per-method summary)."""
    from chainscout.core.errors import ConfigError
    from chainscout.core.generators import random_block_map
    from chainscout.planning.astar import astar
    from chainscout.planning.exploration import warm_up

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ConfigError(f"--methods: unknown {bad}, choose from {METHODS}")
    if args.maps < 1:
        raise ConfigError(f"--maps must be >= 1, got {args.maps}")
    rows: list[dict] = []
    warm_up()  # load the compiled kernels once, outside every timed step
    t_all = time.perf_counter()
    for i in range(args.maps):
        seed = args.seed + i
        gm = random_block_map(
            args.rows,
            args.cols,
            args.coverage,
            seed,
            args.resolution,
            robot_radius=args.robot_radius,
        )
        true = gm.grid.inflate(args.robot_radius) if args.robot_radius > 0 else gm.grid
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
            run = _closed_loop(gm, method, args)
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
                    "replans": run.replans,
                    "replan_times_s": run.replan_times,
                    "sensing_time_s": run.sensing_time,
                    "true_occupied_entries": run.true_occupied_entries,
                    "goal_seen_at_m": run.goal_seen_at,
                }
            )
    wall = time.perf_counter() - t_all
    summary = {m: _summarise([r for r in rows if r["method"] == m]) for m in methods}
    base_per100 = summary.get("full_astar", {}).get("planning_time_per_100m_s")
    for m in methods:
        s = summary[m]
        if base_per100 is not None and s.get("planning_time_per_100m_s") is not None:
            s["overhead_per_100m_s"] = s["planning_time_per_100m_s"] - base_per100
    targets = _targets(summary)
    for r in rows:
        r["replan_times_s"] = [float(v) for v in r["replan_times_s"]]
    return {
        "experiment": "astar",
        "config": {
            k: getattr(args, k)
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


def _closed_loop(gm, method: str, args):
    from chainscout.core.types import Pose2D, State
    from chainscout.estimation.mapping import OccupancyMapper
    from chainscout.planning.exploration import ExplorationParams, ExploratoryAStar
    from chainscout.planning.frontier import FrontierExplorer
    from chainscout.simulation.exploration_run import RunParams, run_exploration
    from chainscout.simulation.lidar import Lidar, LidarParams
    from chainscout.simulation.world import World

    s = gm.start_xy
    world = World(gm.grid, [State(Pose2D(s[0], s[1], 0.0))], args.robot_radius)
    params = ExplorationParams(scan_range=args.range, robot_radius=args.robot_radius)
    planner = FrontierExplorer(params) if method == "frontier" else ExploratoryAStar(params)
    mode = "known" if method == "explore_known" else "seen"
    return run_exploration(
        world,
        Lidar(LidarParams(range_max=args.range, n_beams=args.beams)),
        OccupancyMapper(world.grid),
        planner,
        np.random.default_rng(gm.seed),
        gm.goal_xy,
        RunParams(cells_per_step=args.cells_per_step, max_steps=args.max_steps, goal_mode=mode),
    )


def _summarise(rows: list[dict]) -> dict:
    if not rows:
        return {}
    ok = [r for r in rows if r["success"]]
    ratios = np.array([r["ratio"] for r in ok])
    dist = sum(r["length_m"] for r in rows)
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
        "planning_time_per_100m_s": 100.0 * t_plan / dist if dist > 0 else None,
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
        v = a.get("length_ratio_median")
        out["mode_a_length_ratio_median<=1.3"] = {"value": v, "pass": v is not None and v <= 1.3}
    return out


def _print_astar(rep: dict) -> None:
    cols = (
        ("success_rate", "succ", "{:.2f}"),
        ("length_ratio_median", "ratio_med", "{:.3f}"),
        ("length_ratio_p95", "ratio_p95", "{:.3f}"),
        ("planning_time_total_s", "plan_s", "{:.3f}"),
        ("planning_time_per_100m_s", "plan/100m_s", "{:.4f}"),
        ("overhead_per_100m_s", "ovh/100m_s", "{:.4f}"),
        ("replans_per_100m", "replans/100m", "{:.1f}"),
        ("replan_time_median_ms", "replan_ms_med", "{:.2f}"),
    )
    print(f"{'method':<16}" + "".join(f"{h:>15}" for _, h, _ in cols))
    for m, s in rep["summary"].items():
        cells = []
        for key, _, fmt in cols:
            v = s.get(key)
            cells.append(f"{'-' if v is None else fmt.format(v):>15}")
        print(f"{m:<16}" + "".join(cells))
    for k, t in rep["targets"].items():
        v = t["value"]
        print(f"target {k}: {'-' if v is None else f'{v:.4g}'} {'PASS' if t['pass'] else 'FAIL'}")
    print(f"wall time {rep['wall_time_s']:.1f} s")


# ------------------------------------------------------------------------------------------------
# registry and CLI
# ------------------------------------------------------------------------------------------------

EXPERIMENTS = {
    "astar": (
        "paper 3.1.1: full-map A* vs exploratory A* (goal known / unknown) vs frontier baseline",
        _astar_args,
        run_astar_experiment,
        _print_astar,
    ),
}


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run a paper experiment (JSON report with --json)")
    esub = p.add_subparsers(dest="experiment_name", metavar="NAME")
    for name, (help_, add_args, run, show) in EXPERIMENTS.items():
        ep = esub.add_parser(name, help=help_)
        ep.add_argument("--json", metavar="OUT.json", default=None, help="write the report here")
        add_args(ep)
        ep.set_defaults(func=_runner(run, show))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _runner(run, show):
    def main(args) -> int:
        rep = run(args)
        if args.json:
            out = FsPath(args.json)
            if out.parent and not out.parent.exists():
                out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(rep, indent=1))
        show(rep)
        return 0

    return main
