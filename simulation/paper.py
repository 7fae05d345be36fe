"""The paper's experiments as sweeps: E1 (exploratory A*), E2 (improved DWA + exploratory A* with
moving obstacles), E3 (chain deployment from several entry points against a greedy reference).

Each experiment is a set of jobs for :mod:`simulation.sweep` (so it is resumable and can run on a
Dask cluster) and a report written with :mod:`simulation.report`. ``quick`` settings are tiny
versions used by the tests.

E2 runs one robot through planning and local control directly (no team, no chain): the paper's
claims in its section 3.1.2 are about the leader's planner and controller. All methods see the same
seeded map, the same start/goal and the same moving discs, which are placed on the static shortest
path so every run meets them. The local controllers receive the discs' true centres and
velocities (perfect tracking); the static obstacles are the LiDAR returns of the current scan.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import ConfigError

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


@dataclass(frozen=True)
class E2Settings:
    """World and robot of one E2 run.

    Attributes
    ----------
    rows, cols : int
        Map size, cells.
    coverage : float
        Static obstacle fraction, in [0, 0.7].
    resolution : float
        Cell size, m/cell.
    robot_radius : float
        Robot disc radius, m.
    margin : float
        Extra inflation of the static plan and of the map's connectivity check, m.
    v_max : float
        Top forward speed, m/s.
    omega_max : float
        Top yaw rate, rad/s.
    a_max : float
        Linear acceleration limit, m/s^2.
    alpha_max : float
        Yaw acceleration limit, rad/s^2.
    n_discs : int
        Moving discs placed on the static shortest path.
    disc_radius : float
        Disc radius, m.
    disc_speed : float
        Disc speed, m/s.
    lidar_range : float
        LiDAR range and exploration scan radius, m.
    lidar_beams : int
        Beams per scan.
    dt : float
        Control period and simulation step, s.
    max_time : float
        Time limit of a run, s.
    goal_tolerance : float
        The goal counts as reached within this distance, m.
    lookahead : float
        Look-ahead of the pure pursuit on the static plan, m.
    map_every_steps : int
        Map update and exploration planner period, steps.
    """

    rows: int = 150
    cols: int = 150
    coverage: float = 0.45
    resolution: float = 0.1
    robot_radius: float = 0.2
    margin: float = 0.1
    v_max: float = 0.8
    omega_max: float = 1.5
    a_max: float = 1.0
    alpha_max: float = 3.0
    n_discs: int = 3
    disc_radius: float = 0.2
    disc_speed: float = 0.3
    lidar_range: float = 4.0
    lidar_beams: int = 180
    dt: float = 0.1
    max_time: float = 120.0
    goal_tolerance: float = 0.3
    lookahead: float = 0.6
    map_every_steps: int = 2

    def __post_init__(self):
        for name in ("rows", "cols"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 10:
                raise ConfigError(f"E2Settings.{name} must be an integer >= 10, got {v!r}")
        if not 0.0 <= self.coverage <= 0.7:
            raise ConfigError(f"E2Settings.coverage must be in [0, 0.7], got {self.coverage}")
        for name in (
            "resolution",
            "robot_radius",
            "v_max",
            "omega_max",
            "a_max",
            "alpha_max",
            "disc_radius",
            "lidar_range",
            "dt",
            "max_time",
            "goal_tolerance",
            "lookahead",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"E2Settings.{name} must be > 0, got {v!r}")
        for name in ("margin", "disc_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"E2Settings.{name} must be >= 0, got {v!r}")
        for name in ("n_discs", "lidar_beams", "map_every_steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < (0 if name == "n_discs" else 1):
                raise ConfigError(f"E2Settings.{name} must be a non-negative integer, got {v!r}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> E2Settings:
        """Settings from a job's parameters (unknown keys are left to the caller)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in params.items() if k in names})


def pure_pursuit(pose: np.ndarray, carrot: np.ndarray, u_prev: np.ndarray, limits, dt: float):
    """Pure-pursuit command towards a look-ahead point, within the acceleration limits.

    Parameters
    ----------
    pose : numpy.ndarray
        ``[x, y, theta]``, m and rad.
    carrot : numpy.ndarray
        Look-ahead point ``(x, y)`` on the path, m.
    u_prev : numpy.ndarray
        Previous command ``[v, omega]``, m/s and rad/s.
    limits : KinematicLimits
        Speed and acceleration limits.
    dt : float
        Control period, s.

    Returns
    -------
    numpy.ndarray
        ``[v, omega]``: curvature ``2 sin(alpha) / L`` at the top speed, slowed in sharp turns.
    """
    from core.angles import angle_diff

    d = carrot - pose[:2]
    dist = float(np.hypot(*d))
    if dist < 1e-9:
        target = np.zeros(2)
    else:
        alpha = float(angle_diff(math.atan2(d[1], d[0]), pose[2]))
        v = limits.v_max * max(0.0, math.cos(alpha))
        w = 2.0 * max(v, 0.2 * limits.v_max) * math.sin(alpha) / max(dist, 1e-6)
        target = np.array([v, np.clip(w, -limits.omega_max, limits.omega_max)])
    dv, dw = limits.a_max * dt, limits.alpha_max * dt
    return np.array(
        [
            u_prev[0] + np.clip(target[0] - u_prev[0], -dv, dv),
            u_prev[1] + np.clip(target[1] - u_prev[1], -dw, dw),
        ]
    )


@dataclass
class _E2World:
    grid: Any
    start: np.ndarray
    goal: np.ndarray
    plan: Any
    discs: list
    edt: np.ndarray


def _e2_world(s: E2Settings, seed: int) -> _E2World:
    from core.generators import random_block_map
    from core.grid import OCCUPIED
    from planning.astar import astar
    from simulation.world import DiscParams, World

    gm = random_block_map(
        s.rows, s.cols, s.coverage, seed, s.resolution, robot_radius=s.robot_radius + s.margin
    )
    # The generator puts start and goal in the corner cells, where a robot disc would overlap
    # the map border: a free rim of ``k`` cells lets it fit without changing which cells are
    # connected (every original cell centre is then >= (k + 0.5) cells from the border), and an
    # outer wall of one cell makes the border visible to the LiDAR.
    k = int(math.ceil((s.robot_radius + s.margin) / s.resolution)) + 1
    data = np.pad(gm.grid.data, k - 1, constant_values=0)
    grid = gm.grid.with_data(np.pad(data, 1, constant_values=OCCUPIED))
    start_cell = (gm.start_cell[0] + k, gm.start_cell[1] + k)
    goal_cell = (gm.goal_cell[0] + k, gm.goal_cell[1] + k)
    inflated = _inflate_with_border(grid, s.robot_radius + s.margin)
    plan = astar(inflated, start_cell, goal_cell)
    rng = np.random.default_rng([seed, 7])
    probe = World(grid, [], 0.0)
    discs = []
    pts = plan.points
    if s.n_discs and len(pts) > 4:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        for f in np.linspace(0.25, 0.75, s.n_discs):
            i = int(np.searchsorted(cum, f * cum[-1]))
            xy = pts[min(i, len(pts) - 1)]
            heading = float(rng.uniform(-math.pi, math.pi))
            if probe.disc_hits_static(xy, s.disc_radius):
                continue
            discs.append(
                DiscParams(
                    s.disc_radius, s.disc_speed, (float(xy[0]), float(xy[1])), "bounce", heading
                )
            )
    return _E2World(
        grid,
        grid.cell_to_world(start_cell),
        grid.cell_to_world(goal_cell),
        plan,
        discs,
        grid.distance_to_obstacles(),
    )


def _inflate_with_border(grid, radius: float):
    """``grid`` inflated by ``radius`` with the map border counted as an obstacle."""
    from core.grid import OCCUPIED, OccupancyGrid

    padded = np.pad(grid.data, 1, constant_values=OCCUPIED)
    big = OccupancyGrid(padded, grid.resolution, grid.origin).inflate(radius)
    return grid.with_data(big.data[1:-1, 1:-1])


def _limits(s: E2Settings):
    from core.kinematics import KinematicLimits

    return KinematicLimits(
        model="unicycle",
        v_max=s.v_max,
        v_min=0.0,
        omega_max=s.omega_max,
        a_max=s.a_max,
        alpha_max=s.alpha_max,
    )


def _make_local(name: str, s: E2Settings):
    from planning.local.dwa import make_controller

    # the exploratory planner counts a local goal as reached once the robot is in its cell, so
    # the controller must not stop short of it (the final goal is checked with goal_tolerance)
    tol = 0.4 * s.resolution
    return make_controller(
        name, _limits(s), dt=s.dt, robot_radius=s.robot_radius, goal_tolerance=tol
    )


def run_e2(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E2 run (a sweep runner): ``params["method"]`` (see :data:`E2_METHODS`) or explicit
    ``guidance`` and ``controller``, plus any :class:`E2Settings` field.

    Returns
    -------
    dict
        ``status`` (``goal_reached``, ``timeout``, ``collision``, ``unreachable``), ``success``
        (goal reached without any collision), time, path length, collisions with moving discs
        (contact events) and with walls, smoothness cost (``core.metrics``), clearance, solver
        time percentiles and the per-step smoothness curve.
    """
    from core.kinematics import step as kin_step
    from core.metrics import trajectory_metrics
    from core.types import Pose2D, State
    from planning.local import Obstacles, Reference
    from simulation.lidar import STATIC_LABEL, Lidar, LidarParams
    from simulation.world import STATIC_ID, World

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
    s = E2Settings.from_params(params)
    t_wall = time.perf_counter()
    w = _e2_world(s, seed)
    limits = _limits(s)
    first = w.plan.points[min(5, len(w.plan.points) - 1)]
    th0 = math.atan2(first[1] - w.start[1], first[0] - w.start[0])
    world = World(w.grid, [State(Pose2D(w.start[0], w.start[1], th0))], s.robot_radius, w.discs)
    lidar = Lidar(LidarParams(range_max=s.lidar_range, n_beams=s.lidar_beams))
    rng = np.random.default_rng([seed, 11])
    controller = None if ctrl_name == "pure-pursuit" else _make_local(ctrl_name, s)
    static_ref = Reference(goal=w.goal, path=w.plan.points)
    mapper = explorer = None
    if guidance == "exploratory":
        from estimation.mapping import OccupancyMapper
        from planning.exploration import ExplorationParams, ExploratoryAStar

        mapper = OccupancyMapper(w.grid)
        explorer = ExploratoryAStar(
            ExplorationParams(
                scan_range=s.lidar_range,
                robot_radius=s.robot_radius + 0.05,
                goal_tolerance=s.goal_tolerance,
                local_tolerance=0.3,
            )
        )
    reference = static_ref if guidance == "static" else None
    u = np.zeros(2)
    poses, controls, solve_times = [world.pose(0).as_array()], [u.copy()], []
    clear = [_clearance(world, w.edt, s)]
    n_dyn = n_static = 0
    touching: set[int] = set()
    status = "timeout"
    plan_time = 0.0
    n_steps = int(round(s.max_time / s.dt))
    statuses: dict[str, int] = {}
    for k in range(n_steps):
        pose = world.pose(0)
        if float(np.hypot(*(pose.xy - w.goal))) <= s.goal_tolerance:
            status = "goal_reached"
            break
        scan = lidar.scan(world, 0, rng, k * s.dt)
        static_hit = scan.hits & (scan.labels == STATIC_LABEL)
        if explorer is not None and k % s.map_every_steps == 0:
            # the discs are tracked, not mapped: their returns only clear the cells in front
            mapper.update(_static_only(scan, static_hit))
            dec = explorer.step(mapper.grid(), pose, w.goal)
            plan_time += dec.planning_time
            if dec.status == "reached":
                status = "goal_reached"
                break
            if dec.done:
                status = dec.status
                break
            if dec.path is not None and dec.local_goal_xy is not None:
                ahead = dec.path.points[dec.index :]
                reference = Reference(goal=dec.local_goal_xy, path=ahead if len(ahead) else None)
        if reference is None:
            reference = Reference(goal=w.goal)
        if controller is None:
            carrot = static_ref.carrot(pose.xy, s.lookahead)
            u = pure_pursuit(pose.as_array(), carrot, u, limits, s.dt)
        else:
            pts = _near_points(scan, static_hit, s)
            reference = _local_reference(reference, pose.xy, s)
            centres = np.array([d.xy for d in world.disc_states]).reshape(-1, 2)
            vels = np.array([d.velocity for d in world.disc_states]).reshape(-1, 2)
            radii = np.array([d.radius for d in world.discs])
            obs = Obstacles(points=pts, centers=centres, velocities=vels, radii=radii)
            state = State(pose, float(u[0]), float(u[1]))
            res = controller.command(state, reference, obs)
            solve_times.append(res.solve_time_s)
            statuses[res.status] = statuses.get(res.status, 0) + 1
            u = np.array([res.command.v, res.command.omega])
        new = kin_step(pose.as_array(), [u[0], 0.0, u[1]], s.dt, "unicycle")
        world.set_state(0, State(Pose2D.from_array(new), float(u[0]), float(u[1])))
        world.step(s.dt)
        poses.append(new)
        controls.append(u.copy())
        hits = set(world.collisions(0))
        dyn = {h for h in hits if h >= world.n_robots}
        n_dyn += len(dyn - touching)
        touching = dyn
        clear.append(_clearance(world, w.edt, s))
        if STATIC_ID in hits:
            n_static += 1
            status = "collision"
            break
    P, U = np.array(poses), np.array(controls)
    U3 = np.column_stack([U[:, 0], np.zeros(len(U)), U[:, 1]])
    m = trajectory_metrics(
        np.arange(len(P)) * s.dt, P, U3, clearances=np.array(clear), limits=limits
    )
    curve = np.sum(np.diff(U3, axis=0) ** 2, axis=1)  # the per-step terms of m["smoothness"]
    reached = status == "goal_reached"
    st = np.array(solve_times) * 1e3
    path_len = float(np.sum(np.hypot(*np.diff(P[:, :2], axis=0).T)))
    return {
        "status": status,
        "success": bool(reached and n_dyn == 0 and n_static == 0),
        "reached": reached,
        "method": method or f"{guidance}+{ctrl_name}",
        "guidance": guidance,
        "controller": ctrl_name,
        "time_s": float((len(P) - 1) * s.dt),
        "path_length_m": path_len,
        "plan_length_m": float(w.plan.length_m),
        "path_ratio": path_len / w.plan.length_m if reached and w.plan.length_m > 0 else math.nan,
        "collisions_dynamic": int(n_dyn),
        "collisions_static": int(n_static),
        "collisions": int(n_dyn + n_static),
        "smoothness_cost": float(m["smoothness"]),
        "smoothness_per_step": float(np.mean(curve)) if curve.size else 0.0,
        "smoothness_normalised": float(m["smoothness_normalised"]),
        "min_clearance_m": float(np.min(clear)) if clear else math.nan,
        "mean_clearance_m": float(np.mean(clear)) if clear else math.nan,
        "solve_time_p50_ms": float(np.percentile(st, 50)) if st.size else math.nan,
        "solve_time_p99_ms": float(np.percentile(st, 99)) if st.size else math.nan,
        "planning_time_s": float(plan_time),
        "controller_statuses": json.dumps(statuses, sort_keys=True),
        "n_discs": len(w.discs),
        "smoothness_curve": [round(float(c), 5) for c in curve],
        "wall_time_s": time.perf_counter() - t_wall,
    }


def _static_only(scan, hits: np.ndarray):
    """A copy of ``scan`` whose returns are only ``hits`` (others become free-space beams)."""
    from core.types import LidarScan

    return LidarScan(
        ranges=scan.ranges,
        angles=scan.angles,
        hits=hits,
        pose=scan.pose,
        max_range=scan.max_range,
        time=scan.time,
        labels=scan.labels,
    )


def _near_points(scan, static_hit: np.ndarray, s: E2Settings) -> np.ndarray:
    """Static LiDAR returns within reach of the controller's horizon (the rest cannot matter)."""
    reach = 2.0 * s.v_max + s.robot_radius + 1.0
    keep = static_hit & (scan.ranges <= reach)
    if not keep.any():
        return np.empty((0, 2))
    ang = scan.angles[keep] + scan.pose.theta
    r = scan.ranges[keep]
    return scan.pose.xy + r[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])


def _local_reference(ref, xy: np.ndarray, s: E2Settings):
    """The reference path from the robot on, thinned (every 3rd point over the next few metres,
    every 20th beyond), so path-distance critics do not scan a long global path every step while
    the remaining length (the stuck monitor's progress measure) still shrinks as it advances."""
    from planning.local import Reference

    if ref.path is None or len(ref.path) < 12:
        return ref
    pts = ref.path
    i = int(np.argmin(np.sum((pts - xy) ** 2, axis=1)))
    seg = np.hypot(*np.diff(pts[i:], axis=0).T)
    j = i + 1 + int(np.searchsorted(np.cumsum(seg), 2.0 * s.v_max + 2.0))
    # grid paths have 0.1-0.14 m steps: every 3rd point keeps the shape within a few cm
    thin = np.vstack([pts[i : min(j + 1, len(pts)) : 3], pts[j + 1 :: 20], pts[-1:]])
    return Reference(goal=ref.goal, path=thin, heading=ref.heading)


def _clearance(world, edt: np.ndarray, s: E2Settings) -> float:
    """Gap between the robot's disc and the nearest wall or disc surface, m."""
    p = world.pose(0).xy
    rc = world.grid.world_to_cell(p)
    r = int(np.clip(rc[0], 0, edt.shape[0] - 1))
    c = int(np.clip(rc[1], 0, edt.shape[1] - 1))
    # EDT is centre to centre; the wall surface is up to half a cell closer
    gap = float(edt[r, c]) - 0.5 * world.grid.resolution - s.robot_radius
    for d, prm in zip(world.disc_states, world.discs, strict=True):
        gap = min(gap, float(np.hypot(*(d.xy - p))) - prm.radius - s.robot_radius)
    return gap


# ------------------------------------------------------------------------------------------------
# E1: exploratory A* (the exploration engineer's `chainscout experiment astar`, one map per job)
# ------------------------------------------------------------------------------------------------

E1_METHODS = ("full_astar", "explore_known", "explore_unknown", "frontier")


def run_e1(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One E1 run (a sweep runner): map ``seed``, ``params["method"]`` in :data:`E1_METHODS`,
    other keys override the options of ``chainscout experiment astar`` (``rows``, ``coverage``,
    ``range``, ...).

    Returns
    -------
    dict
        ``status``, ``success``, path length and its ratio to the optimal (full-map A*) length,
        planning time, planning time per 100 m, replans.
    """
    import argparse

    from simulation.commands.experiment import _astar_args, run_astar_experiment

    method = params.get("method")
    if method not in E1_METHODS:
        raise ConfigError(f"E1 method must be one of {', '.join(E1_METHODS)}, got {method!r}")
    parser = argparse.ArgumentParser()
    _astar_args(parser)
    args = parser.parse_args([])
    known = vars(args)
    for k, v in params.items():
        if k == "method":
            continue
        if k not in known:
            raise ConfigError(f"E1 setting {k!r} is not an option of `experiment astar`")
        setattr(args, k, v)
    args.maps, args.seed, args.methods = 1, int(seed), method
    t0 = time.perf_counter()
    (row,) = run_astar_experiment(args)["runs"]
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


E2 = Experiment(
    name="E2",
    title="E2: exploratory A* + improved DWA vs A*-only, classic DWA and NMPC (150x150, 45%, moving discs)",
    runner="simulation.paper:run_e2",
    methods=tuple(E2_METHODS),
    seeds=100,
    fixed={},
    quick_seeds=2,
    quick_fixed={"rows": 30, "cols": 30, "coverage": 0.15, "max_time": 12.0, "n_discs": 1},
    metrics=(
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
    runner="simulation.paper:run_e1",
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

EXPERIMENTS: dict[str, Experiment] = {"E1": E1, "E2": E2}


def experiment(name: str) -> Experiment:
    """The experiment called ``name`` (case-insensitive)."""
    key = name.upper()
    if key not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}; choose {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[key]


def experiment_jobs(exp: Experiment, seeds: int | None = None, quick: bool = False, **overrides):
    """The sweep jobs of an experiment: ``method`` x seeds with its fixed settings."""
    from simulation.sweep import expand_jobs

    n = seeds if seeds is not None else (exp.quick_seeds if quick else exp.seeds)
    fixed = {**exp.fixed, **(exp.quick_fixed if quick else {}), **overrides}
    label = f"paper-{exp.name}" + ("-quick" if quick else "")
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
) -> Path:
    """Run (or resume) one experiment into ``out_dir`` and write its report; returns report.md."""
    from simulation.sweep import run_sweep

    exp = experiment(name)
    jobs = experiment_jobs(exp, seeds, quick)
    spec = {
        "command": command,
        "experiment": exp.name,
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
    from simulation.report import aggregate, plot_mean_curves, write_report

    out = Path(out_dir)
    notes = [f"**Claim.** {exp.claim}"] if exp.claim else []
    groups = {g.label: g for g in aggregate(rows, exp.metrics, "variant.method")}
    if exp.name == "E1":
        notes.append(_e1_findings(rows))
    if exp.name == "E2":
        notes.append(_e2_findings(groups))
        curves = {}
        for m, members in _method_rows(rows).items():
            cs = [json.loads(r["smoothness_curve"]) for r in members if r.get("smoothness_curve")]
            curves[m] = cs
        if any(curves.values()):
            plot_mean_curves(
                curves, out / "smoothness_curve.png", "time (s)", "smoothness cost per step", 0.1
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


def settings_dict(s: E2Settings) -> dict[str, Any]:
    """Plain dict of E2 settings (for notebooks and reports)."""
    return asdict(s)


__all__ = [
    "E1",
    "E1_METHODS",
    "E2",
    "E2_METHODS",
    "EXPERIMENTS",
    "E2Settings",
    "Experiment",
    "experiment",
    "experiment_jobs",
    "pure_pursuit",
    "run_e1",
    "run_e2",
    "run_experiment",
    "settings_dict",
    "write_experiment_report",
]
