"""The sense-map-plan-move loop of one exploring robot.

:func:`run_exploration` drives one robot with the simulated LiDAR, a log-odds map and any
:class:`planning.exploration.GridExplorer`, moving it cell to cell along the planned path (a
kinematic stand-in for a local controller); :func:`explore_map` sets that up for goal-unknown
exploration of a map, :func:`reachable_area` gives the free area a robot can reach on the TRUE map.
Used by ``chainscout explore``, ``chainscout experiment astar`` and the scenario tests.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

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
    from chainscout.core.raycast import line_of_sight
    from chainscout.core.types import Pose2D
    from chainscout.planning.exploration import follow_path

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

    from chainscout.core.errors import StartOccupied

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
    from chainscout.core.types import Pose2D, State
    from chainscout.estimation.mapping import MappingParams, OccupancyMapper
    from chainscout.planning.exploration import ExplorationParams, ExploratoryAStar
    from chainscout.simulation.lidar import Lidar, LidarParams
    from chainscout.simulation.world import World

    start = np.asarray(start_xy, dtype=float).reshape(2)
    world = World(grid, [State(Pose2D(start[0], start[1], 0.0))], robot_radius)
    reach = reachable_area(world.grid, start, robot_radius)
    lidar = Lidar(LidarParams(range_max=lidar_range, n_beams=beams))
    mapper = OccupancyMapper(
        world.grid, MappingParams.for_range_noise(lidar.params.noise_std, world.grid.resolution)
    )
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
