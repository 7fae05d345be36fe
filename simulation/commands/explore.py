"""``chainscout explore``: goal-unknown exploration of a map file, with coverage figures.

The loop itself lives in :mod:`simulation.exploration_run` (re-exported here).
"""

from __future__ import annotations

import json
import time
from pathlib import Path as FsPath

import numpy as np

from chainscout.simulation.exploration_run import (  # noqa: F401  (re-exported)
    GOAL_MODES,
    RunParams,
    RunResult,
    explore_map,
    reachable_area,
    run_exploration,
)

# ------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------


def register(sub) -> None:
    p = sub.add_parser(
        "explore",
        help="explore a map without a goal; coverage curve, final map PNG and PGM+YAML",
    )
    p.add_argument("--map", required=True, help="ROS map_server .yaml or MovingAI .map")
    p.add_argument("--start", nargs=2, type=float, required=True, metavar=("X", "Y"), help="m")
    p.add_argument("--out", default=None, help="output folder for figures and the map")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--robot-radius", type=float, default=0.2, help="m (default 0.2)")
    p.add_argument("--range", type=float, default=8.0, help="LiDAR range, m (default 8)")
    p.add_argument("--beams", type=int, default=360, help="LiDAR beams (default 360)")
    p.add_argument("--cells-per-step", type=int, default=2, help="cells moved per scan")
    p.add_argument("--max-steps", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_main)


def _main(args) -> int:
    from chainscout.core.mapio import load_map

    grid = load_map(args.map)
    t0 = time.perf_counter()
    run, reach = explore_map(
        grid,
        args.start,
        robot_radius=args.robot_radius,
        lidar_range=args.range,
        beams=args.beams,
        cells_per_step=args.cells_per_step,
        max_steps=args.max_steps,
        seed=args.seed,
    )
    wall = time.perf_counter() - t0
    summary = {
        "map": str(args.map),
        "start": [float(v) for v in args.start],
        "status": run.status,
        "coverage": run.coverage[-1][1],
        "distance_to_95pct_m": next((d for d, c in run.coverage if c >= 0.95), None),
        "reachable_cells": int(reach.sum()),
        "distance_m": run.distance,
        "steps": run.steps,
        "replans": run.replans,
        "planning_time_s": run.planning_time,
        "planning_time_per_replan_median_ms": 1e3 * float(np.median(run.replan_times))
        if run.replan_times
        else None,
        "sensing_mapping_time_s": run.sensing_time,
        "wall_time_s": wall,
        "true_occupied_entries": run.true_occupied_entries,
    }
    if args.out:
        summary["files"] = write_outputs(FsPath(args.out), run, grid)
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k}: {v}")
    return 0


def write_outputs(out: FsPath, run: RunResult, true_grid) -> dict:
    """Coverage curve PNG, final known map PNG (with the trajectory) and PGM+YAML."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from chainscout.core.atomic import atomic_savefig
    from chainscout.core.mapio import save_ros_map

    out.mkdir(parents=True, exist_ok=True)
    cov = np.array(run.coverage)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(cov[:, 0], 100 * cov[:, 1])
    ax.axhline(95, ls="--", lw=0.8, color="grey")
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("reachable free area known (%)")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    cov_png = out / "coverage.png"
    atomic_savefig(fig, cov_png, dpi=120)
    plt.close(fig)
    known = run.known
    img = np.full(known.shape + (3,), 0.55)
    img[known.free_mask] = 1.0
    img[known.occupied_mask] = 0.0
    fig, ax = plt.subplots(figsize=(6, 6 * known.rows / known.cols))
    ext = [
        known.origin[0],
        known.origin[0] + known.width_m,
        known.origin[1],
        known.origin[1] + known.height_m,
    ]
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    ax.plot(run.trajectory[:, 0], run.trajectory[:, 1], lw=0.8, color="tab:red")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    map_png = out / "known_map.png"
    atomic_savefig(fig, map_png, dpi=120)
    plt.close(fig)
    yaml_path, pgm_path = save_ros_map(known, out / "known_map.yaml")
    return {
        "coverage_png": str(cov_png),
        "map_png": str(map_png),
        "map_yaml": yaml_path,
        "map_pgm": pgm_path,
    }
