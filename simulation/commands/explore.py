"""``chainscout explore``: goal-unknown exploration of a map file, with coverage figures.

Also home of :func:`run_exploration`, the sense-map-plan-move loop shared by this command, the
``experiment astar`` command and the scenario tests: one robot, the simulated LiDAR, a log-odds
map and any :class:`planning.exploration.GridExplorer`, with the robot moved cell to cell along the
planned path (a kinematic stand-in for a local controller).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

GOAL_MODES = ("known", "seen", "none")


@dataclass(frozen=True)
class RunParams:
    """Closed-loop settings.

    Attributes
    ----------
    cells_per_step : int
        Path cells the robot advances per step (>= 1); one scan and one planner step per move.
    speed : float
        Robot speed used to advance simulated time, m/s (> 0).
    max_steps : int
        Steps before the run stops with status ``timeout`` (>= 1).
    coverage_every : int
        Steps between coverage samples (>= 1), when a reachable mask is given.
    goal_mode : {"known", "seen", "none"}
        ``known``: the planner gets the goal from the start (mode a); ``seen``: only once the LiDAR
        sees it (mode b); ``none``: pure exploration, no goal.
    """

    cells_per_step: int = 1
    speed: float = 0.5
    max_steps: int = 100_000
    coverage_every: int = 10
    goal_mode: str = "known"

    def __post_init__(self):
        if int(self.cells_per_step) != self.cells_per_step or self.cells_per_step < 1:
            raise ValueError("RunParams.cells_per_step must be an integer >= 1")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"RunParams.speed must be > 0 m/s, got {self.speed!r}")
        if int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError("RunParams.max_steps must be an integer >= 1")
        if int(self.coverage_every) != self.coverage_every or self.coverage_every < 1:
            raise ValueError("RunParams.coverage_every must be an integer >= 1")
        if self.goal_mode not in GOAL_MODES:
            raise ValueError(f"RunParams.goal_mode must be one of {GOAL_MODES}")


@dataclass(eq=False)
class RunResult:
    """Outcome of :func:`run_exploration` (times in s, distances in m)."""

    status: str
    distance: float
    steps: int
    planning_time: float
    replan_times: list[float]
    sensing_time: float
    trajectory: np.ndarray
    true_occupied_entries: int
    goal_seen_at: float | None
    coverage: list[tuple[float, float]] = field(default_factory=list)
    known: object = None

    @property
    def replans(self) -> int:
        return len(self.replan_times)


def run_exploration(
    world,
    lidar,
    mapper,
    planner,
    rng: np.random.Generator,
    goal_xy=None,
    params: RunParams | None = None,
    reachable: np.ndarray | None = None,
    robot: int = 0,
) -> RunResult:
    """Run one robot until the planner reports a terminal status or ``max_steps`` pass.

    Each step: scan from the true pose, update ``mapper``, ask ``planner.step`` for a decision,
    advance ``cells_per_step`` cells along its path. Entering a cell that is occupied in the TRUE
    map is counted in ``true_occupied_entries`` (it must stay 0).
    """
    from core.raycast import line_of_sight
    from core.types import Pose2D
    from planning.exploration import follow_path

    p = params or RunParams()
    if p.goal_mode != "none" and goal_xy is None:
        raise ValueError(f"goal_mode {p.goal_mode!r} needs a goal")
    goal = None if goal_xy is None else np.asarray(goal_xy, dtype=float).reshape(2)
    res = world.grid.resolution
    revealed = p.goal_mode == "known"
    seen_at = 0.0 if revealed else None
    dist, t_sim, plan_t, sense_t = 0.0, 0.0, 0.0, 0.0
    replan_times: list[float] = []
    traj = [world.pose(robot).xy]
    coverage: list[tuple[float, float]] = []
    entries = 0
    status = "timeout"
    n_reach = int(reachable.sum()) if reachable is not None else 0
    steps = 0
    for steps in range(1, p.max_steps + 1):
        t0 = time.perf_counter()
        scan = lidar.scan(world, robot, rng, t_sim)
        upd = mapper.update(scan)
        known = mapper.grid()
        sense_t += time.perf_counter() - t0
        pose = world.pose(robot)
        if not revealed and p.goal_mode == "seen":
            near = float(np.hypot(*(goal - pose.xy))) <= lidar.params.range_max
            if near and line_of_sight(world.occupied, res, world.grid.origin, pose.xy, goal):
                revealed, seen_at = True, dist
        if reachable is not None and (steps - 1) % p.coverage_every == 0:
            coverage.append((dist, float((known.free_mask & reachable).sum()) / max(n_reach, 1)))
        dec = planner.step(known, pose, goal if revealed else None, update=upd)
        plan_t += dec.planning_time
        if dec.replanned:
            replan_times.append(dec.planning_time)
        if dec.done:
            status = dec.status
            break
        k, d = follow_path(dec.path, dec.index, p.cells_per_step)
        cells = dec.path.cells[dec.index + 1 : k + 1]
        entries += int(world.occupied[cells[:, 0], cells[:, 1]].sum())
        xy = dec.path.points[k]
        heading = math.atan2(xy[1] - pose.y, xy[0] - pose.x) if d > 0 else pose.theta
        world.set_pose(robot, Pose2D(xy[0], xy[1], heading))
        world.step(d / p.speed)
        t_sim += d / p.speed
        dist += d
        traj.append(xy)
    known = mapper.grid()
    if reachable is not None:
        coverage.append((dist, float((known.free_mask & reachable).sum()) / max(n_reach, 1)))
    return RunResult(
        status,
        dist,
        steps,
        plan_t,
        replan_times,
        sense_t,
        np.array(traj),
        entries,
        seen_at,
        coverage,
        known,
    )


def reachable_area(true_grid, start_xy, robot_radius: float) -> np.ndarray:
    """Cells a robot of ``robot_radius`` (m) can reach from ``start_xy`` on the TRUE map.

    Unknown cells count as solid. 4-connected flood fill of the inflated free space, which equals
    reachability under 8-connected moves without corner cutting.
    """
    from scipy import ndimage

    from core.errors import StartOccupied

    solid = true_grid.occupied_mask | true_grid.unknown_mask
    g = true_grid.with_data(np.where(solid, 100, 0))
    infl = g.inflate(robot_radius).occupied_mask if robot_radius > 0 else solid
    lab, _ = ndimage.label(~infl)
    rc = true_grid.world_to_cell(np.asarray(start_xy, dtype=float))
    if not true_grid.in_bounds(rc) or infl[rc[0], rc[1]]:
        raise StartOccupied(
            f"start {tuple(np.round(start_xy, 3))} m is inside an obstacle (inflated by "
            f"{robot_radius} m) or outside the map"
        )
    return lab == lab[rc[0], rc[1]]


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


def explore_map(
    grid,
    start_xy,
    *,
    robot_radius=0.2,
    lidar_range=8.0,
    beams=360,
    cells_per_step=2,
    max_steps=50_000,
    seed=0,
):
    """Goal-unknown exploration of ``grid`` from ``start_xy``; returns ``(RunResult, reachable)``."""
    from core.types import Pose2D, State
    from estimation.mapping import OccupancyMapper
    from planning.exploration import ExplorationParams, ExploratoryAStar
    from simulation.lidar import Lidar, LidarParams
    from simulation.world import World

    start = np.asarray(start_xy, dtype=float).reshape(2)
    world = World(grid, [State(Pose2D(start[0], start[1], 0.0))], robot_radius)
    reach = reachable_area(world.grid, start, robot_radius)
    lidar = Lidar(LidarParams(range_max=lidar_range, n_beams=beams))
    mapper = OccupancyMapper(world.grid)
    planner = ExploratoryAStar(ExplorationParams(scan_range=lidar_range, robot_radius=robot_radius))
    run = run_exploration(
        world,
        lidar,
        mapper,
        planner,
        np.random.default_rng(seed),
        None,
        RunParams(cells_per_step=cells_per_step, max_steps=max_steps, goal_mode="none"),
        reachable=reach,
    )
    return run, reach


def _main(args) -> int:
    from core.mapio import load_map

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

    from core.mapio import save_ros_map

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
    fig.savefig(cov_png, dpi=120)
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
    fig.savefig(map_png, dpi=120)
    plt.close(fig)
    yaml_path, pgm_path = save_ros_map(known, out / "known_map.yaml")
    return {
        "coverage_png": str(cov_png),
        "map_png": str(map_png),
        "map_yaml": yaml_path,
        "map_pgm": pgm_path,
    }
