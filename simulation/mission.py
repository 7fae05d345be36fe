"""The team mission: convoy exploration, chain deployment and monitoring, as one seeded closed loop.

``Mission(scenario)`` is driven like a Gymnasium environment: ``reset(seed)`` builds the world and
returns ``(observation, info)``, ``step()`` advances one fixed step and returns ``(info, done)``,
``run()`` steps to the end and returns the summary dict. One ``numpy.random.Generator`` is owned
by the run and spawned into one child per component (moving discs, LiDAR noise, odometry noise,
detections), so the same seed gives the same run bit for bit.

Set-up: the true map gets a one-cell wall ring (the LiDAR sees the area's edge); the team lines up
in single file along the route from the start (tail at the start, leader in front).

One tick (``sim.dt``)
---------------------
1. The leader's exploratory A* (or the frontier baseline) decides on the known map after each map
   update; it re-plans only when it asks to.
2. Every ``control.every_steps``, each robot gets a command (held in between):

   * a moving robot whose follower is more than ``control.max_gap`` behind, or out of its
     known-map line of sight, waits (the convoy stays compact and in mutual view);
   * leader: the local controller (classic DWA, improved DWA or NMPC) follows the planned path;
   * follower ``i`` follows robot ``i + 1``. Its virtual robot (Eq. 2, ``d_LV = team.spacing``
     straight behind) is placed on the trail of positions it has recorded of ``i + 1`` (from the
     relative EKF, or the truth in the ablation), so corners are turned, not cut. The follower law
     (Lyapunov, LQR or NMPC) tracks it; its command is used as it is when a short rollout keeps
     ``control.clearance`` from every perceived obstacle and teammate, otherwise the local
     controller drives to the virtual robot along that trail;
   * a monitor stays where it stopped and turns on the spot to face the robot it watches;
   * a last check turns a command whose next step would touch a perceived obstacle or teammate
     into a turn on the spot.

3. Kinematics move the robots; the discs move (a disc about to touch a robot turns back); collisions
   are counted from the true geometry (static, dynamic, robot-robot; each contact onset once).
4. Every ``lidar.every_steps`` each robot scans the TRUE world; every ``mapping.every_steps`` the
   scans enter the shared log-odds map (teammates' returns removed, returns pushed three noise
   deviations into the wall cell they hit). Monitors' detections are tracked.
5. Each follower's relative EKF predicts from both robots' noisy wheel odometry and, every
   ``control.detect_every`` scans, updates from LiDAR detections of its predecessor.
6. The chain supervisor (:mod:`formation.chain`) turns robots into monitors.

Done when every robot is a monitor (status: the leader's exploration status, or ``chain-limit``)
or at ``sim.max_time`` (``timeout``). Then the monitors' coverage of the true free space is
measured and their views are fused into one point cloud at the chain's estimated poses.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ConfigError, PlanningError
from chainscout.core.grid import OccupancyGrid
from chainscout.core.kinematics import rollout
from chainscout.core.kinematics import step as kin_step
from chainscout.core.se2 import compose, relative
from chainscout.core.types import Command, LidarScan, Pose2D, State
from chainscout.formation.chain import MONITOR, ChainSupervisor, grid_line_of_sight
from chainscout.simulation.render import Frame
from chainscout.simulation.scenario import Scenario, map_file_path, resolve_scenario

STATUS_REACHED = "reached"
STATUS_EXPLORED = "explored"
STATUS_UNREACHABLE = "unreachable"
STATUS_CHAIN_LIMIT = "chain-limit"
STATUS_TIMEOUT = "timeout"
STATUS_RUNNING = "running"

ODOMETRY_NOISE = (0.02, 0.01)  # relative std of wheel-odometry speed, abs std of yaw rate (rad/s)
FOLLOWER_ROLLOUT_STEPS = 8  # steps of the follower-law safety rollout
TRAIL_SPACING = 0.1  # m between breadcrumbs of a robot's trail
FOLLOW_TOLERANCE = 0.15  # m from the virtual robot at which a follower counts as in place
PATH_WINDOW = 2.5  # m of the planned path handed to a local controller
TRAIL_KEEP = 400  # breadcrumbs kept per follower (40 m)
OBSTACLE_VOXEL = 0.05  # m, one obstacle point per square of this size for the controllers
TRACK_MATCH = 1.0  # m, a confirmed track this close to a true disc counts as tracking it
TRAIL_LOOKAHEAD = 0.3  # m, carrot distance when a follower pursues its predecessor's trail
SAFETY_MARGIN = 0.03  # m added to the robot radius by the local controllers
SURVEY_SIGMA = (0.01, 0.005)  # m, rad: std of the surveyed tail pose (the chain's world anchor)


@dataclass(frozen=True, eq=False)
class MissionSetup:
    """The world a scenario describes, before any step: true map, start, goal, robot poses."""

    grid: OccupancyGrid
    start_xy: np.ndarray
    goal_xy: np.ndarray | None
    poses: np.ndarray


def build_true_map(sc: Scenario) -> tuple[OccupancyGrid, np.ndarray, np.ndarray | None]:
    """True grid, start ``(x, y)`` and goal ``(x, y)`` (or None) of a scenario."""
    m = sc.map
    r = sc.team.radius
    if m.kind == "file":
        from chainscout.core.mapio import load_map

        grid = load_map(map_file_path(sc))
        start = np.asarray(m.start, dtype=float)
        goal = None if m.goal is None else np.asarray(m.goal, dtype=float)
    else:
        from chainscout.core.generators import paper_map_150, paper_map_300, random_block_map

        kw = {"resolution": m.resolution, "robot_radius": r + SAFETY_MARGIN + 0.02}
        if m.kind == "paper-300":
            gm = paper_map_300(m.seed, **kw)
        elif m.kind == "paper-150":
            gm = paper_map_150(m.seed, **kw)
        else:
            gm = random_block_map(m.rows, m.cols, m.coverage, m.seed, **kw)
        grid = gm.grid
        start = np.asarray(m.start if m.start is not None else gm.start_xy, dtype=float)
        goal = np.asarray(m.goal if m.goal is not None else gm.goal_xy, dtype=float)
    grid = walled(grid)
    where = f"{sc.source}: " if sc.source else ""
    clear = clearance_with_border(grid)
    rc = grid.world_to_cell(start)
    if not grid.in_bounds(rc) or clear[rc[0], rc[1]] <= 0:
        raise ConfigError(f"{where}map.start: {tuple(start)} m is not in free space")
    # Generated starts and goals sit in corner cells; move them to the nearest cell with room
    # for a robot (the map border counts as a wall).
    start = _room_for(grid, clear, start, 1.6 * r, rc)
    if goal is not None:
        if not grid.in_bounds(grid.world_to_cell(goal)):
            raise ConfigError(f"{where}map.goal: {tuple(goal)} m is outside the map")
        goal = _room_for(grid, clear, goal, 1.6 * r, rc)
        from scipy import ndimage

        lab, _ = ndimage.label(clear > r + SAFETY_MARGIN + 0.02)
        a, b = grid.world_to_cell(start), grid.world_to_cell(goal)
        if lab[a[0], a[1]] == 0 or lab[a[0], a[1]] != lab[b[0], b[1]]:
            raise ConfigError(
                f"{where}map: no passage {r + SAFETY_MARGIN + 0.02:.2f} m wide joins the start "
                f"{tuple(np.round(start, 2))} and the goal {tuple(np.round(goal, 2))} for robots of "
                "radius team.radius; try another map.seed or smaller robots"
            )
    return grid, start, goal


def walled(grid: OccupancyGrid) -> OccupancyGrid:
    """The grid inside a one-cell occupied ring (origin moved out by a cell, interior unchanged):
    the edge of the area is a wall the LiDAR sees, as the simulator treats leaving the map as
    hitting one."""
    data = np.pad(grid.data, 1, constant_values=100)
    ox, oy, yaw = grid.origin
    c, s = math.cos(yaw), math.sin(yaw)
    r = grid.resolution
    return OccupancyGrid(data, r, (ox - r * c + r * s, oy - r * s - r * c, yaw))


def clearance_with_border(grid: OccupancyGrid) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest occupied/unknown cell or the map edge."""
    from scipy import ndimage

    solid = np.pad(grid.occupied_mask | grid.unknown_mask, 1, constant_values=True)
    return (
        ndimage.distance_transform_edt(~solid)[1:-1, 1:-1] * grid.resolution - grid.resolution / 2
    )


def _room_for(grid, clear, xy, need: float, start_rc) -> np.ndarray:
    from scipy import ndimage

    lab, _ = ndimage.label(clear > 0)
    comp = lab == lab[start_rc[0], start_rc[1]]
    ok = np.argwhere(comp & (clear > need))
    if ok.size == 0:
        raise ConfigError(f"map: no free cell with {need:.2f} m clearance near {tuple(xy)}")
    c = grid.cell_to_world(ok)
    j = int(np.argmin(np.hypot(*(c - np.asarray(xy)).T)))
    rc = grid.world_to_cell(xy)
    if grid.in_bounds(rc) and clear[rc[0], rc[1]] > need and comp[rc[0], rc[1]]:
        return np.asarray(xy, dtype=float)
    return c[j]


def place_convoy(grid: OccupancyGrid, start_xy, goal_xy, n: int, spacing: float, radius: float):
    """Single-file start poses along the route into the area.

    The tail stands at ``start``; the others stand ``spacing`` apart along the shortest path from
    the start towards the goal (or, without a goal, towards the farthest reachable free cell) on
    the TRUE map inflated by the robot radius, the leader in front, each facing along the route.
    This is the experimenter's set-up, not something the robots know.

    Returns ``(n, 3)`` poses with index 0 the tail and ``n - 1`` the leader.
    """
    from chainscout.planning.astar import astar, cost_to_go

    clear = clearance_with_border(grid)
    safe = grid.with_data(np.where(clear > radius + SAFETY_MARGIN + 0.02, 0, 100).astype(np.int8))
    s = tuple(int(v) for v in grid.world_to_cell(start_xy))
    if not safe.is_free(s):
        safe.data[s] = 0
    if goal_xy is not None:
        g = tuple(int(v) for v in grid.world_to_cell(goal_xy))
    else:
        d = cost_to_go(safe, s)
        d[~np.isfinite(d)] = -1
        g = tuple(int(v) for v in np.unravel_index(int(np.argmax(d)), d.shape))
    safe.data[g] = 0
    try:
        route = astar(safe, s, g).points
    except PlanningError as e:
        raise ConfigError(f"map.start: cannot line up {n} robots from the start ({e})") from None
    seg = np.hypot(*np.diff(route, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    need = (n - 1) * spacing
    if cum[-1] < need:
        raise ConfigError(
            f"map.start: the route from the start is {cum[-1]:.2f} m, too short for {n} robots "
            f"{spacing} m apart"
        )
    poses = np.zeros((n, 3))
    for i in range(n):
        at = i * spacing
        x = np.interp(at, cum, route[:, 0])
        y = np.interp(at, cum, route[:, 1])
        ahead = min(at + 0.3, cum[-1])
        xa, ya = np.interp(ahead, cum, route[:, 0]), np.interp(ahead, cum, route[:, 1])
        poses[i] = [x, y, math.atan2(ya - y, xa - x)]
    return poses


def crop_points(points: np.ndarray, xy, radius: float, voxel: float) -> np.ndarray:
    """Obstacle points within ``radius`` (m) of ``xy``, one per ``voxel``-sized square (m).

    A local controller can only run into what it can reach within its horizon, and beams that hit
    one wall a few centimetres apart say the same thing twice; both cuts shrink the controllers'
    clearance computations without changing their answers at that resolution.
    """
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return p.reshape(0, 2)
    near = p[np.hypot(*(p - np.asarray(xy)[:2]).T) <= radius]
    if len(near) == 0:
        return near
    key = np.floor(near / voxel).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return near[np.sort(first)]


def trail_virtual(trail: np.ndarray, spacing: float) -> tuple[np.ndarray, int]:
    """The point ``spacing`` metres back along a trail from its end, with the trail's heading there.

    Parameters
    ----------
    trail : numpy.ndarray
        ``(K, 2)`` positions, oldest first, the last one the robot's current position, m.
    spacing : float
        Arc length behind the end, m.

    Returns
    -------
    pose : numpy.ndarray
        ``[x, y, theta]`` of the virtual robot.
    index : int
        Index of the last trail vertex at or before the virtual robot's place (-1 if the trail
        had to be extended back beyond its first point).
    """
    t = np.asarray(trail, dtype=float)
    if len(t) == 1:
        return np.array([t[0, 0], t[0, 1], 0.0]), 0
    seg = np.hypot(*np.diff(t, axis=0).T)
    back = np.concatenate([[0.0], np.cumsum(seg[::-1])])[::-1]  # arc length from each to the end
    if back[0] <= spacing:
        # trail shorter than the spacing: extend it straight back from its first point
        d = t[1] - t[0]
        u = d / max(np.hypot(*d), 1e-12)
        p = t[0] - u * (spacing - back[0])
        return np.array([p[0], p[1], math.atan2(u[1], u[0])]), -1
    k = int(np.searchsorted(-back, -spacing, side="left")) - 1  # back[k] >= spacing > back[k+1]
    k = min(max(k, 0), len(t) - 2)
    f = (back[k] - spacing) / max(seg[k], 1e-12)
    p = t[k] + f * (t[k + 1] - t[k])
    d = t[k + 1] - t[k]
    return np.array([p[0], p[1], math.atan2(d[1], d[0])]), k


def pursue(pose, path: np.ndarray, limits, lookahead: float) -> Command:
    """Pure pursuit of the point ``lookahead`` metres along ``path`` (m), within ``limits``.

    The body turns toward the carrot at up to ``omega_max`` and moves forward in proportion to
    how well it is facing it (a mecanum base also slides toward it)."""
    p = np.asarray(pose, dtype=float)
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    d = np.hypot(*(pts - p[:2]).T)
    ahead = pts[d >= lookahead]
    c = ahead[0] if len(ahead) else pts[-1]
    dx, dy = c - p[:2]
    err = wrap_angle(math.atan2(dy, dx) - p[2])
    dist = math.hypot(dx, dy)
    w = float(np.clip(2.0 * err, -limits.omega_max, limits.omega_max))
    v = float(np.clip(min(limits.v_max, dist) * max(math.cos(err), 0.0) ** 2, 0.0, limits.v_max))
    vy = 0.0
    if limits.model == "mecanum":
        vy = float(np.clip(dist * math.sin(err), -limits.vy_max, limits.vy_max))
    return Command(v, w, vy)


def path_window(path: np.ndarray, xy, length: float = PATH_WINDOW) -> np.ndarray:
    """The part of a polyline from the vertex nearest to ``xy`` onwards, cut after ``length``
    metres: the local controllers only need what lies within their horizon, and scoring against
    a whole route costs time proportional to its length."""
    p = np.asarray(path, dtype=float)
    if len(p) <= 2:
        return p
    i0 = int(np.argmin(np.hypot(*(p - np.asarray(xy)[:2]).T)))
    seg = p[i0:]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(seg, axis=0).T))])
    seg = seg[: int(np.searchsorted(cum, length, side="right")) + 1]
    # vertices every ~0.5 m are plenty for the path-distance critic (its cost grows with them)
    step = max(
        1, int(round(0.5 / max(float(np.median(np.diff(cum))) if len(cum) > 1 else 0.5, 1e-6)))
    )
    return np.vstack([seg[:-1:step], seg[-1:]])


def make_local_controller(
    name: str, limits, robot_radius: float, dt: float, goal_tolerance: float = 0.15
):
    """A local controller tuned for the mission's narrow passages.

    The body radius the controllers protect is the robot radius plus ``SAFETY_MARGIN``; the
    improved DWA and the NMPC prefer a gap ``mu`` of 0.05 m (their default 0.4 m does not fit
    the 0.3-1 m corridors of the 45 % maps). ``goal_tolerance`` (m) must put the robot inside
    the cell of its local goal, which is how the exploration planner recognises arrival.
    """
    from chainscout.planning.local.factory import make_controller

    r = robot_radius + SAFETY_MARGIN
    common = {"dt": dt, "robot_radius": r, "lookahead": 0.8, "goal_tolerance": goal_tolerance}
    tuned = {"mu": 0.05, "lam": 0.08, "gamma": 0.3}
    # a robot found inside the margin may go at most half of it deeper while it moves on
    escape = {"max_intrusion": 0.5 * SAFETY_MARGIN}
    if name == "dwa-classic":
        return make_controller(name, limits, **common, **escape)
    if name == "dwa":
        return make_controller(
            name, limits, **common, **tuned, **escape, predict_time=1.5, n_v=7, n_omega=15
        )
    if name == "mpc":
        return make_controller(name, limits, **common, **tuned)
    raise ConfigError(f"control.local must be one of dwa, dwa-classic, mpc; got {name!r}")


class Mission:
    """A seeded closed-loop team mission.

    Parameters
    ----------
    scenario : Scenario or str or pathlib.Path
        A scenario, a built-in name (``"demo"``) or a YAML file.
    controller, follower, localisation : str, optional
        Override ``control.local`` / ``control.follower`` / ``control.localisation``.
    seed : int, optional
        Override ``sim.seed``.
    record_frames : bool
        Keep animation frames (``output.frame_every_steps``).
    """

    def __init__(
        self,
        scenario,
        *,
        controller: str | None = None,
        follower: str | None = None,
        localisation: str | None = None,
        seed: int | None = None,
        record_frames: bool = True,
    ):
        sc = scenario if isinstance(scenario, Scenario) else resolve_scenario(scenario)
        ctl = {
            k: v
            for k, v in (
                ("local", controller),
                ("follower", follower),
                ("localisation", localisation),
            )
            if v is not None
        }
        sc = sc.with_overrides(control=ctl, sim={"seed": seed} if seed is not None else None)
        self.scenario = sc
        self.record_frames = record_frames
        self._built = False

    # ------------------------------------------------------------------------------------------
    # set-up
    # ------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> tuple[dict, dict]:
        """Build the world and every component. Returns ``(observation, info)``."""
        from chainscout.estimation.mapping import MappingParams, OccupancyMapper
        from chainscout.formation.control import make_follower
        from chainscout.formation.virtual import FormationOffset
        from chainscout.simulation.lidar import Lidar, LidarParams
        from chainscout.simulation.world import DiscParams, World

        if seed is not None:
            self.scenario = self.scenario.with_overrides(sim={"seed": seed})
        sc = self.scenario
        self.dt = sc.sim.dt
        self.dt_control = sc.sim.dt * sc.control.every_steps
        self.n = sc.team.n_robots
        self.limits = sc.team.limits()
        self.rng = np.random.default_rng(sc.sim.seed)
        (
            self._rng_discs,
            self._rng_lidar,
            self._rng_odom,
            self._rng_detect,
        ) = self.rng.spawn(4)

        grid, start, goal = build_true_map(sc)
        self.true_grid = grid
        self.start_xy, self.goal_xy = start, goal
        poses = place_convoy(grid, start, goal, self.n, sc.team.spacing, sc.team.radius)
        discs = self._place_discs(grid, poses, DiscParams)
        self.world = World(grid, [State(Pose2D(*p)) for p in poses], sc.team.radius, discs)
        self.lidar = Lidar(
            LidarParams(
                range_max=sc.lidar.max_range,
                fov=sc.lidar.fov,
                n_beams=sc.lidar.beams,
                noise_std=sc.lidar.noise_std,
                dropout_prob=sc.lidar.dropout,
            )
        )
        # noisy wall returns are carried into their wall cell (walls stay their true thickness)
        self.mapper = OccupancyMapper(
            grid, MappingParams.for_range_noise(sc.lidar.noise_std, grid.resolution)
        )
        self.known = self.mapper.grid()
        self._los = grid_line_of_sight(self.known, sc.chain.los_margin, sc.chain.unknown_blocks)
        self.planner = self._make_planner()
        self.local = [
            make_local_controller(
                sc.control.local,
                self.limits,
                sc.team.radius,
                self.dt_control,
                goal_tolerance=min(0.15, 0.35 * grid.resolution),
            )
            for _ in range(self.n)
        ]
        self.followers = [make_follower(sc.control.follower, self.limits) for _ in range(self.n)]
        self.offset = FormationOffset(sc.team.spacing, math.pi)
        self.chain = ChainSupervisor(self.n, sc.chain)
        self.tracker = None
        self._crop_cache: dict = {}
        self.track_err: list[float] = []
        self.track_true_ids: set[int] = set()
        self.track_false_ids: set[int] = set()
        if sc.dynamic.count:
            from chainscout.estimation.tracking import MultiTargetTracker, TrackerParams

            self.tracker = MultiTargetTracker(
                TrackerParams(target_radius=sc.dynamic.radius), dt=self.dt * sc.lidar.every_steps
            )
        # farthest an obstacle can matter to a controller: its horizon at full speed plus margins
        self._reach_radius = sc.team.v_max * 1.5 + sc.team.radius + 0.3
        self._make_estimators()

        self.t = 0.0
        self.k = 0
        self.cmds = [Command.stop() for _ in range(self.n)]
        self.scans: list[LidarScan | None] = [None] * self.n
        self.scans_static: list[LidarScan | None] = [None] * self.n  # teammates' returns removed
        self._pending_scans: list[LidarScan] = []
        self.travelled = np.zeros(self.n)
        self.trails = [[poses[i, :2].copy()] for i in range(self.n)]
        # what each follower has recorded of its predecessor's (estimated) positions; at the start
        # the team lines up, so the straight segment between the two seeds it
        self.est_trails = [
            [poses[i, :2].copy(), poses[i + 1, :2].copy()] if i + 1 < self.n else []
            for i in range(self.n)
        ]
        self.follower_status: dict[str, int] = {}
        self.status = STATUS_RUNNING
        self.leader_done_status: str | None = None
        self.leader_done_time: float | None = None
        self._stopped_at: float | None = None
        self._stall_ref = poses[:, :2].copy()
        self._stall_t = 0.0
        self.decision = None
        self.leader_path = None
        self.replans = 0
        self.planner_errors: list[str] = []
        self.local_status: dict[str, int] = {}
        self._replan_check = True
        self._detector = None
        self._known_dist = None
        self.detections_used = 0
        self._contacts: set[tuple] = set()
        self.collisions = {"static": 0, "dynamic": 0, "robot": 0}
        self.mode_counts = {"follower-law": 0, "local": 0, "trail": 0, "brake": 0, "wait": 0}
        self._waiting = [False] * self.n
        self.times: list[float] = []
        self.states: list[np.ndarray] = []
        self.roles: list[list[str]] = []
        self.disc_tracks: list[np.ndarray] = []
        self.link_log: list[list] = []
        self.form_err_sq: list[float] = []
        self.ekf_err: list[float] = []
        self.clearance_min = np.full(self.n, np.inf)
        self.clear_log: list[np.ndarray] = []
        self.disc_yields = 0
        self.stalls = 0
        self.frames: list[Frame] = []
        self.monitor_scans: dict[int, list[LidarScan]] = {i: [] for i in range(self.n)}
        self.planning_time = 0.0
        self.control_time = 0.0
        self._wall0 = _time.perf_counter()
        self._wall = 0.0
        self._clearance_map = OccupancyGrid.from_occupied(
            self.world.occupied, grid.resolution, grid.origin
        ).distance_to_obstacles()
        self._count_collisions()
        self._sense(force=True)
        self._record()
        self._built = True
        return self.observation(), self.info()

    def _place_discs(self, grid, poses, DiscParams):
        d = self.scenario.dynamic
        if d.count == 0:
            return []
        clear = OccupancyGrid.from_occupied(
            grid.occupied_mask | grid.unknown_mask, grid.resolution, grid.origin
        ).distance_to_obstacles()
        free = np.argwhere(clear > d.radius + grid.resolution)
        xy = grid.cell_to_world(free)
        far = np.min(np.stack([np.hypot(*(xy - p[:2]).T) for p in poses]), axis=0)
        xy = xy[far > 2.5]
        if xy.shape[0] < d.count:
            raise ConfigError(f"dynamic.count: no room for {d.count} moving discs on this map")
        out = []
        for _ in range(d.count):
            j = int(self._rng_discs.integers(xy.shape[0]))
            heading = float(self._rng_discs.uniform(-math.pi, math.pi))
            c = xy[j]
            if d.mode == "waypoints":
                # patrol between the start point and a second random free point
                j2 = int(self._rng_discs.integers(xy.shape[0]))
                wps = ((float(c[0]), float(c[1])), (float(xy[j2, 0]), float(xy[j2, 1])))
                out.append(DiscParams(d.radius, d.speed, tuple(c), "waypoints", heading, wps))
            else:
                out.append(
                    DiscParams(d.radius, d.speed, (float(c[0]), float(c[1])), "bounce", heading)
                )
        return out

    def _make_planner(self):
        from chainscout.planning.exploration import (
            ExplorationParams,
            ExploratoryAStar,
            inflation_radius,
        )
        from chainscout.planning.frontier import FrontierExplorer

        sc = self.scenario
        params = ExplorationParams(
            scan_range=sc.lidar.max_range,
            robot_radius=inflation_radius(
                sc.team.radius + sc.exploration.inflation_margin, self.true_grid.resolution
            ),
            goal_tolerance=sc.exploration.goal_tolerance,
            local_tolerance=sc.exploration.local_tolerance,
        )
        if sc.exploration.planner == "frontier":
            return FrontierExplorer(params)
        return ExploratoryAStar(params)

    def _make_estimators(self):
        from chainscout.estimation.relative_ekf import RelativeLocalizer

        self.ekf = [None] * self.n
        if self.scenario.control.localisation != "ekf":
            return
        poses = self._true_poses()
        for i in range(self.n - 1):
            loc = RelativeLocalizer(lean=True)
            prior = relative(poses[i], poses[i + 1])
            loc.add_neighbour(i + 1, prior, np.diag([0.02**2, 0.02**2, 0.02**2]), 0.0)
            self.ekf[i] = loc

    # ------------------------------------------------------------------------------------------
    # views
    # ------------------------------------------------------------------------------------------
    def _true_poses(self) -> np.ndarray:
        return np.array([self.world.pose(i).as_array() for i in range(self.n)])

    def _true_states(self) -> np.ndarray:
        return np.array([self.world.robots[i].as_array() for i in range(self.n)])

    def observation(self) -> dict:
        """What a user's own loop can read: poses, roles, known map, latest scans."""
        return {
            "time": self.t,
            "poses": self._true_poses(),
            "roles": list(self.chain.roles),
            "known_map": self.known,
            "scans": list(self.scans),
        }

    def info(self) -> dict:
        return {
            "time": self.t,
            "step": self.k,
            "status": self.status,
            "monitors": self.chain.monitors,
            "collisions": dict(self.collisions),
            "explored_fraction": self.explored_fraction(),
        }

    # ------------------------------------------------------------------------------------------
    # the tick
    # ------------------------------------------------------------------------------------------
    def step(self) -> tuple[dict, bool]:
        """Advance one step of ``sim.dt``. Returns ``(info, done)``."""
        if not self._built:
            self.reset()
        if self.done:
            return self.info(), True
        sc = self.scenario
        w0 = _time.perf_counter()
        self.k += 1
        self._decide_leader()
        if (self.k - 1) % sc.control.every_steps == 0:
            tc = _time.perf_counter()
            self._control()
            self.control_time += _time.perf_counter() - tc
        self._move()
        self.t = self.k * self.dt
        self._count_collisions()
        self._sense()
        self._estimate()
        self._update_trails()
        self._supervise()
        self._record()
        self._check_done()
        self._wall += _time.perf_counter() - w0
        return self.info(), self.done

    @property
    def done(self) -> bool:
        return self.status != STATUS_RUNNING

    # -- sensing and mapping -------------------------------------------------------------------
    def _sense(self, force: bool = False) -> None:
        sc = self.scenario
        if force or self.k % sc.lidar.every_steps == 0:
            for i in range(self.n):
                s = self.lidar.scan(self.world, i, self._rng_lidar, self.t)
                self.scans[i] = s
                self.scans_static[i] = self._mappable(s, i)
                self._pending_scans.append(self.scans_static[i])
                if self.chain.is_monitor(i):
                    self.monitor_scans[i].append(s)
            self._track_targets()
        if self._pending_scans and (force or self.k % sc.mapping.every_steps == 0):
            for s in self._pending_scans:
                self.mapper.update(s)
            self._pending_scans.clear()
            self.known = self.mapper.grid()
            self._known_dist = None
            self._los = grid_line_of_sight(self.known, sc.chain.los_margin, sc.chain.unknown_blocks)
            self._replan_check = True

    def _track_targets(self) -> None:
        """Monitors detect what the known static map does not explain, fuse their detections and
        track them (constant-velocity Kalman filters); errors are scored against the true discs."""
        mons = self.chain.monitors
        if self.tracker is None or not mons:
            return
        from chainscout.estimation.tracking import detect, fuse_detections

        if self._known_dist is None:
            self._known_dist = self.known.distance_to_obstacles()
        per = [
            detect(
                self.scans_static[i].points_world(),
                self.world.pose(i).xy,
                self.known,
                self.tracker.params,
                self._known_dist,
            )
            for i in mons
            if self.scans_static[i] is not None
        ]
        self.tracker.step(fuse_detections(per, self.tracker.params.merge_distance))
        truth = np.array([st.xy for st in self.world.disc_states])
        for tr in self.tracker.tracks:
            if tr.confirmed and tr.observed and len(truth):
                d = float(np.min(np.hypot(*(truth - tr.position).T)))
                if d <= TRACK_MATCH:
                    self.track_err.append(d)
                    self.track_true_ids.add(tr.id)
                else:
                    self.track_false_ids.add(tr.id)

    def _mappable(self, s: LidarScan, i: int) -> LidarScan:
        """The scan without returns on teammates (their positions are known to the team)."""
        pts = s.points_world(hits_only=False)
        others = np.delete(self._true_poses()[:, :2], i, axis=0)
        d = np.min(
            np.hypot(pts[:, None, 0] - others[None, :, 0], pts[:, None, 1] - others[None, :, 1]),
            axis=1,
        )
        on_mate = s.hits & (d < self.scenario.team.radius + 0.1)
        if not on_mate.any():
            return s
        return LidarScan(
            s.ranges, s.angles, s.hits & ~on_mate, s.pose, s.max_range, s.time, s.labels
        )

    # -- leader --------------------------------------------------------------------------------
    def _decide_leader(self) -> None:
        """Step the leader's planner after each map update (it re-plans only when needed)."""
        from chainscout.core.errors import PlanningError

        lead = self.n - 1
        if self.chain.is_monitor(lead) or self.leader_done_status is not None:
            return
        if not (self._replan_check or self.decision is None):
            return
        self._replan_check = False
        sc = self.scenario
        goal = self.goal_xy if sc.exploration.mode == "goal-known" else None
        t0 = _time.perf_counter()
        try:
            dec = self.planner.step(self.known, self.world.pose(lead), goal)
        except PlanningError as e:  # e.g. noise marked the leader's own cell occupied
            self.planner_errors.append(f"t={self.t:.1f}s: {e}")
            dec = None
        self.planning_time += _time.perf_counter() - t0
        if dec is None:
            return
        self.decision = dec
        self.replans += int(dec.replanned)
        if dec.path is not None:
            self.leader_path = dec.path.points[dec.index :]
        status = dec.status
        if goal is None and self.goal_xy is not None and status == "moving":
            # mode (b): the target is found once the LiDAR has seen its cell
            gc = self.known.world_to_cell(self.goal_xy)
            if self.known.is_free(gc):
                status = STATUS_REACHED
        if status in (STATUS_REACHED, STATUS_EXPLORED, STATUS_UNREACHABLE):
            self.leader_done_status = status
            self.leader_done_time = self.t
        elif status == STATUS_TIMEOUT:
            self.leader_done_status = STATUS_TIMEOUT
            self.leader_done_time = self.t

    # -- control -------------------------------------------------------------------------------
    def _obstacles(self, i: int):
        from chainscout.planning.local import Obstacles

        P = self._true_states()
        others = [j for j in range(self.n) if j != i]
        centres = P[others, :2]
        # teammates enter as discs with their (communicated) velocity, not as scan points
        st = self.scans_static[i]
        if st is None:
            pts = np.empty((0, 2))
        else:
            # crop once per scan (a margin wider than the reach covers the motion until the next)
            key = (i, id(st))
            if self._crop_cache.get(i, (None,))[0] != key:
                full = crop_points(
                    st.points_world(), P[i, :2], self._reach_radius + 0.5, OBSTACLE_VOXEL
                )
                self._crop_cache[i] = (key, full)
            pts = self._crop_cache[i][1]
        vel = np.column_stack(
            [P[others, 3] * np.cos(P[others, 2]), P[others, 3] * np.sin(P[others, 2])]
        )
        radii = np.full(len(others), self.scenario.team.radius)
        return Obstacles(points=pts, centers=centres, velocities=vel, radii=radii)

    def _control(self) -> None:
        from chainscout.planning.local import Reference

        lead = self.n - 1
        waiting = self._waiting_robots()
        for i in range(self.n):
            if self.chain.is_monitor(i):
                self.cmds[i] = self._face_successor(i)
                continue
            if waiting[i]:
                # decided before any controller runs: a waiting robot costs nothing
                self.cmds[i] = self._stop_command(i)
                self.mode_counts["wait"] += 1
                continue
            state = self.world.robots[i]
            obs = self._obstacles(i)
            if i == lead:
                path = self.leader_path
                if self.leader_done_status is not None or path is None or len(path) == 0:
                    cmd = self._stop_command(i)
                else:
                    seg = path_window(path, state.pose.xy)
                    ref = Reference(goal=seg[-1], path=seg if len(seg) >= 2 else None)
                    res = self.local[i].command(state, ref, obs)
                    self.local_status[res.status] = self.local_status.get(res.status, 0) + 1
                    if res.status in ("ok", "goal-reached", "stuck-recovery"):
                        # a recovery turns in place or rejoins the path with its own clearance
                        # check, slowly; pursuing the path at speed instead cut wall corners
                        cmd = res.command
                        self.mode_counts["local"] += 1
                    else:
                        # No admissible sample (e.g. the body already inside the controller's
                        # protected radius next to a wall corner) or a replan request: pursue the
                        # planned path, which keeps the planner's clearance; the final one-step
                        # check below still refuses any step into a perceived obstacle, so the
                        # robot turns on the spot until a step leads away from it.
                        self.mode_counts["trail"] += 1
                        cmd = pursue(state.pose.as_array(), seg, self.limits, TRAIL_LOOKAHEAD)
            else:
                cmd = self._follow(i, state, obs, Reference)
            self.cmds[i] = self._brake(i, cmd, obs)
        self._waiting = waiting

    def _waiting_robots(self) -> list[bool]:
        """A moving robot whose moving follower fell more than ``control.max_gap`` behind, or out
        of line of sight on the known map, waits (brakes) so the convoy stays compact and in
        mutual view; otherwise the chain would break when the laggard becomes a monitor."""
        P = self._true_poses()
        gap = self.scenario.control.max_gap
        out = [False] * self.n
        for j in range(1, self.n):
            if self.chain.is_monitor(j) or self.chain.is_monitor(j - 1):
                continue
            # also wait while out of the known-map sight of the robot behind: it may stop and
            # become a monitor at any moment, and then it must see this robot
            out[j] = math.hypot(*(P[j, :2] - P[j - 1, :2])) > gap or not self._los(
                P[j - 1, :2], P[j, :2]
            )
        return out

    def _face_successor(self, i: int) -> Command:
        """A monitor stands where it stopped but turns on the spot (within its yaw-rate and
        yaw-acceleration limits) to keep the robot it watches, ``i + 1``, in the middle of its
        field of view: Eq. 23 then binds only while the successor moves faster than it can turn."""
        if i + 1 >= self.n:
            return Command.stop()
        P = self._true_poses()
        d = P[i + 1, :2] - P[i, :2]
        err = wrap_angle(math.atan2(d[1], d[0]) - P[i, 2])
        lim = self.limits
        w_now = self.world.robots[i].omega
        w = float(np.clip(2.0 * err, -lim.omega_max, lim.omega_max))
        dw = lim.alpha_max * self.dt_control
        return Command(0.0, float(np.clip(w, w_now - dw, w_now + dw)), 0.0)

    def _stop_command(self, i: int) -> Command:
        """Brake at the acceleration limit (and stop turning)."""
        from chainscout.planning.local.base import brake, command_of, controls_of

        u = controls_of(self.world.robots[i], self.limits.model)
        return command_of(brake(u, self.limits, self.dt), self.limits.model)

    def _predecessor_estimate(self, i: int) -> np.ndarray:
        """World pose of robot ``i + 1`` as robot ``i`` believes it (EKF or truth)."""
        P = self._true_poses()
        loc = self.ekf[i]
        if loc is None:
            return P[i + 1]
        est = loc.estimates().get(i + 1)
        if est is None:
            return P[i + 1]
        return compose(P[i], np.asarray(est.pose))

    def _follow(self, i: int, state: State, obs, reference_type) -> Command:
        """Convoy following: track the virtual robot on the predecessor's trail.

        The virtual robot (Eq. 2, ``d_LV = team.spacing`` straight behind) is taken along the
        trail that robot ``i`` has recorded of its predecessor's estimated positions, at arc length
        ``spacing`` behind it, heading along the trail: where the predecessor turned a corner, the
        follower turns the same corner instead of cutting it. The follower law receives a reference
        robot placed ``spacing`` ahead of that point along its heading, moving with the
        predecessor's odometry, so its own virtual robot is exactly the trail point.
        """
        sc = self.scenario
        j = i + 1
        # the breadcrumbs plus where the predecessor is now
        trail = np.vstack([self.est_trails[i], self._predecessor_estimate(i)[None, :2]])
        virt, k_virt = trail_virtual(trail, sc.team.spacing)
        ref_pose = compose(virt, np.array([sc.team.spacing, 0.0, 0.0]))
        lead_true = self.world.robots[j]
        lead_state = State(Pose2D(*ref_pose), lead_true.v, lead_true.omega, lead_true.vy)
        res = self.followers[i].command(
            state, lead_state, self.cmds[j], self.offset, self.dt_control, obs.points
        )
        self.follower_status[res.status] = self.follower_status.get(res.status, 0) + 1
        cmd = res.command
        far = math.hypot(*(virt[:2] - state.pose.xy)) > FOLLOW_TOLERANCE
        # A unicycle tracking law cannot close a lateral gap to a standing reference ("leader-slow"):
        # then the local controller drives to the virtual robot instead.
        law_ok = res.status != "leader-slow" or not far
        if law_ok and self._rollout_clear(i, cmd, obs):
            self.mode_counts["follower-law"] += 1
            return cmd
        if not far:
            return self._stop_command(i)
        me = state.pose.xy
        # the predecessor's trail from where the follower is up to its virtual robot
        upto = np.vstack([trail[: k_virt + 1], virt[None, :2]]) if k_virt >= 0 else virt[None, :2]
        k_me = int(np.argmin(np.hypot(*(upto - me).T)))
        seg = path_window(upto[k_me:], me)
        ref = reference_type(goal=virt[:2], path=seg if len(seg) >= 2 else None)
        res = self.local[i].command(state, ref, obs)
        self.local_status[res.status] = self.local_status.get(res.status, 0) + 1
        if res.status in ("ok", "goal-reached") and abs(res.command.v) >= 0.02:
            self.mode_counts["local"] += 1
            return res.command
        # The local controller is stuck (local minimum, recovery, no admissible sample) while
        # the predecessor went on: drive along its trail, which a robot of the same size has just
        # travelled; the final one-step check still stops any step into a perceived obstacle.
        self.mode_counts["trail"] += 1
        return pursue(state.pose.as_array(), seg, self.limits, TRAIL_LOOKAHEAD)

    def _rollout_clear(self, i: int, cmd: Command, obs) -> bool:
        sc = self.scenario
        T = FOLLOWER_ROLLOUT_STEPS
        p = self.world.pose(i).as_array()
        u = np.tile(
            [cmd.v, cmd.omega] if self.limits.model == "unicycle" else [cmd.v, cmd.vy, cmd.omega],
            (1, T, 1),
        )
        traj = rollout(p, u, self.dt, self.limits.model)[0, :, :2]
        need = sc.team.radius + sc.control.clearance
        if obs.n_points:
            d = np.hypot(
                traj[:, None, 0] - obs.points[None, :, 0], traj[:, None, 1] - obs.points[None, :, 1]
            )
            if d.min() < need:
                return False
        if obs.n_discs:
            c = obs.disc_centers_at(self.dt * np.arange(1, T + 1))
            d = (
                np.hypot(traj[:, None, 0] - c[..., 0], traj[:, None, 1] - c[..., 1])
                - obs.radii[None]
            )
            if d.min() < sc.team.radius + SAFETY_MARGIN:
                return False
        return True

    def _brake(self, i: int, cmd: Command, obs) -> Command:
        """Turn on the spot instead of stepping into a perceived obstacle or teammate."""
        r = self.scenario.team.radius
        p = self.world.pose(i).as_array()
        nxt = kin_step(p, cmd.as_array(), self.dt, self.limits.model)
        margin = 0.03
        worse = False
        if obs.n_points:
            d_now = np.hypot(*(obs.points - p[:2]).T)
            d_next = np.hypot(*(obs.points - nxt[:2]).T)
            worse |= bool(np.any((d_next < r + margin) & (d_next < d_now)))
        if obs.n_discs:
            c_next = obs.disc_centers_at([self.dt])[0]
            d_now = np.hypot(*(obs.centers - p[:2]).T) - obs.radii
            d_next = np.hypot(*(c_next - nxt[:2]).T) - obs.radii
            worse |= bool(np.any((d_next < r + margin) & (d_next < d_now)))
        if worse:
            self.mode_counts["brake"] += 1
            return Command(0.0, cmd.omega, 0.0)
        return cmd

    # -- motion and collisions -----------------------------------------------------------------
    def _move(self) -> None:
        model = self.limits.model
        for i in range(self.n):
            s = self.world.robots[i]
            c = self.cmds[i]
            p = kin_step(s.pose.as_array(), c.as_array(), self.dt, model)
            self.travelled[i] += math.hypot(p[0] - s.pose.x, p[1] - s.pose.y)
            self.world.set_state(i, State(Pose2D(*p), c.v, c.omega, c.vy))
            if math.hypot(*(p[:2] - self.trails[i][-1])) >= TRAIL_SPACING:
                self.trails[i].append(p[:2].copy())
        self._step_discs()

    def _step_discs(self) -> None:
        """Move the discs. A disc whose step would bring it into contact with a robot does not take
        it and turns back (it bounces off robots as off walls): the discs play pedestrians who do
        not walk into people, so a standing monitor is never run over."""
        before = [(st.xy.copy(), st.velocity.copy(), st.waypoint) for st in self.world.disc_states]
        self.world.step(self.dt)
        P = self._true_poses()[:, :2]
        r = self.scenario.team.radius
        for k, st in enumerate(self.world.disc_states):
            rad = self.world.discs[k].radius
            xy0, v0, wp0 = before[k]
            d_new = np.hypot(*(P - st.xy).T)
            d_old = np.hypot(*(P - xy0).T)
            if np.any((d_new < rad + r + 0.05) & (d_new < d_old)):
                st.xy, st.waypoint = xy0, wp0
                st.velocity = -v0 if self.world.discs[k].mode == "bounce" else v0
                self.disc_yields += 1

    def _update_trails(self) -> None:
        for i in range(self.n - 1):
            if self.chain.is_monitor(i):
                continue
            p = self._predecessor_estimate(i)[:2]
            tr = self.est_trails[i]
            if math.hypot(*(p - tr[-1])) >= TRAIL_SPACING:
                tr.append(p.copy())
                if len(tr) > TRAIL_KEEP:
                    del tr[0]

    def _count_collisions(self) -> None:
        from chainscout.simulation.world import STATIC_ID

        now = set()
        for i in range(self.n):
            for obj in self.world.collisions(i):
                key = (min(i, obj), max(i, obj)) if 0 <= obj < self.n else (i, obj)
                now.add(key)
        for key in now - self._contacts:
            a, b = key
            if b == STATIC_ID or a == STATIC_ID:
                self.collisions["static"] += 1
            elif b < self.n and a < self.n and a >= 0:
                self.collisions["robot"] += 1
            else:
                self.collisions["dynamic"] += 1
        self._contacts = now
        P = self._true_poses()
        rc = self.true_grid.world_to_cell(P[:, :2])
        ok = self.true_grid.in_bounds(rc)
        rr = np.clip(rc[:, 0], 0, self.true_grid.rows - 1)
        cc = np.clip(rc[:, 1], 0, self.true_grid.cols - 1)
        clear = np.where(ok, self._clearance_map[rr, cc], 0.0) - self.scenario.team.radius
        if self.world.disc_states:
            dxy = np.array([st.xy for st in self.world.disc_states])
            drad = np.array([d.radius for d in self.world.discs])
            dd = np.hypot(P[:, None, 0] - dxy[None, :, 0], P[:, None, 1] - dxy[None, :, 1]) - drad
            clear = np.minimum(clear, dd.min(axis=1) - self.scenario.team.radius)
        self.clearance_min = np.minimum(self.clearance_min, clear)
        self.clear_log.append(clear)

    # -- estimation ----------------------------------------------------------------------------
    def _estimate(self) -> None:
        if self.scenario.control.localisation != "ekf":
            return
        P = self._true_states()
        sv, sw = ODOMETRY_NOISE
        odo = [
            (
                P[i, 3] * (1 + sv * self._rng_odom.standard_normal()),
                P[i, 5] + sw * self._rng_odom.standard_normal(),
            )
            for i in range(self.n)
        ]
        scanned = (
            self.k % (self.scenario.lidar.every_steps * self.scenario.control.detect_every) == 0
        )
        for i in range(self.n - 1):
            loc = self.ekf[i]
            if loc is None or (self.chain.is_monitor(i) and self.chain.is_monitor(i + 1)):
                continue
            loc.predict(self.dt, odo[i], {i + 1: odo[i + 1]})
            if scanned:
                self._detect_update(i, loc)
            est = loc.estimates().get(i + 1)
            if est is not None:
                truth = relative(P[i, :3], P[i + 1, :3])
                pose = np.asarray(est.pose)
                self.ekf_err.append(float(np.hypot(*(pose[:2] - truth[:2]))))

    def _detect_update(self, i: int, loc) -> None:
        """Update robot ``i``'s filter from the robots its latest scan detects (associated and
        gated by the filter bank)."""
        from chainscout.estimation.detection import DetectorParams, detect_robots

        s = self.scans[i]
        if s is None:
            return
        if self._detector is None:
            sc = self.scenario
            self._detector = DetectorParams(
                robot_radius=sc.team.radius, scan_range_sigma=max(sc.lidar.noise_std, 1e-3)
            )
        if self._known_dist is None:
            self._known_dist = self.known.distance_to_obstacles()
        dets = detect_robots(s, self._detector, grid=self.known, distance_field=self._known_dist)
        if dets:
            res = loc.update_detections(dets, time=self.t)
            self.detections_used += len(res)
        # The predecessor's own detection of robot i (it reports it over the chain's link) makes
        # the relative heading observable; associated and gated the same way.
        s2 = self.scans[i + 1]
        f = loc.filters.get(i + 1)
        if s2 is None or f is None or not f.initialised:
            return
        back = detect_robots(s2, self._detector, grid=self.known, distance_field=self._known_dist)
        if not back:
            return
        from chainscout.estimation.detection import associate
        from chainscout.estimation.relative_ekf import TARGET

        zhat, S, _ = f.predicted_measurement(TARGET)
        for k, _nid in associate(back, {i + 1: (zhat, S)}, loc.params.gate_probability):
            r = loc.update(i + 1, back[k].z, TARGET, self.t, back[k].cov)
            self.detections_used += int(r.accepted)

    # -- chain ---------------------------------------------------------------------------------
    def _predictions(self) -> list[np.ndarray]:
        H = self.scenario.chain.horizon_steps
        out = []
        for i in range(self.n):
            c = self.cmds[i]
            u = [c.v, c.omega] if self.limits.model == "unicycle" else [c.v, c.vy, c.omega]
            traj = rollout(
                self.world.pose(i).as_array(), np.tile(u, (1, H, 1)), self.dt, self.limits.model
            )[0, :, :2]
            # every third predicted step and the last: the motion is smooth at this scale and
            # each kept step costs one line-of-sight query
            out.append(np.vstack([traj[2::3], traj[-1:]]))
        return out

    def _supervise(self) -> None:
        P = self._true_poses()
        leader_done = self.leader_done_status is not None
        events = self.chain.update(
            self.t, P, self._predictions(), self.travelled, self._los, leader_done
        )
        for ev in events:
            self.cmds[ev.robot] = Command.stop()
            # the robot stands now: its body velocity is zero from this instant
            s = self.world.robots[ev.robot]
            self.world.set_state(ev.robot, State(s.pose, 0.0, 0.0, 0.0))
            if self.scans[ev.robot] is not None:
                self.monitor_scans[ev.robot].append(self.scans[ev.robot])
        self._check_stall(P)
        if leader_done and not self.chain.all_stopped:
            if self.t - self.leader_done_time >= self.scenario.sim.settle_time:
                for ev in self.chain.stop_all(self.t, P):
                    self.world.set_state(ev.robot, State(self.world.pose(ev.robot)))
                    if self.scans[ev.robot] is not None:
                        self.monitor_scans[ev.robot].append(self.scans[ev.robot])

    def _check_stall(self, P: np.ndarray) -> None:
        """Deadlock detection. Followers wait for each other and brake rather than touch; in a
        tight spot the convoy can hold itself still for good (the leader waiting for a follower
        that cannot pass a corner). When no moving robot has got ``sim.stall_distance`` from where
        it stood ``sim.stall_time`` ago, the rearmost mover stops and becomes a monitor (its link
        holds: the supervisor checks it every tick), which frees the robots ahead of it from
        waiting for it; repeated, the mission ends in ``chain-limit`` instead of a timeout."""
        sim = self.scenario.sim
        moving = [i for i in range(self.n) if not self.chain.is_monitor(i)]
        if not moving:
            return
        d = np.hypot(*(P[moving, :2] - self._stall_ref[moving]).T)
        if np.any(d >= sim.stall_distance):
            self._stall_ref = P[:, :2].copy()
            self._stall_t = self.t
            return
        if self.t - self._stall_t < sim.stall_time:
            return
        ev = self.chain.stop_blocked(self.t, P)
        self.stalls += 1
        self._stall_ref = P[:, :2].copy()
        self._stall_t = self.t
        if ev is not None:
            self.cmds[ev.robot] = Command.stop()
            self.world.set_state(ev.robot, State(self.world.pose(ev.robot)))
            if self.scans[ev.robot] is not None:
                self.monitor_scans[ev.robot].append(self.scans[ev.robot])

    # -- records -------------------------------------------------------------------------------
    def _record(self) -> None:
        sc = self.scenario
        S = self._true_states()
        self.times.append(self.t)
        self.states.append(S)
        self.roles.append(list(self.chain.roles))
        if self.world.disc_states:
            self.disc_tracks.append(np.array([st.xy for st in self.world.disc_states]))
        true_los = self._true_los
        links = self.chain.links(S[:, :3], true_los)
        self.link_log.append([None if ls is None else ls.ok for ls in links])

        for i in range(self.n - 1):
            if not self.chain.is_monitor(i) and not self.chain.is_monitor(i + 1):
                tr = np.vstack([self.trails[i + 1], S[i + 1, :2][None]])
                v, _ = trail_virtual(tr, sc.team.spacing)
                self.form_err_sq.append(float(np.sum((S[i, :2] - v[:2]) ** 2)))
        if self.record_frames and self.k % sc.output.frame_every_steps == 0:
            discs = (
                np.array(
                    [
                        [*st.xy, d.radius]
                        for st, d in zip(self.world.disc_states, self.world.discs, strict=True)
                    ]
                )
                if self.world.disc_states
                else np.empty((0, 3))
            )
            self.frames.append(
                Frame(
                    self.t,
                    self.known.data.copy(),
                    S[:, :3].copy(),
                    np.array([r == MONITOR for r in self.chain.roles]),
                    discs,
                )
            )

    def _true_los(self, a, b) -> bool:
        from chainscout.core.raycast import line_of_sight

        return bool(
            line_of_sight(
                self.world.occupied, self.true_grid.resolution, self.true_grid.origin, a, b, 0.0
            )
        )

    def _check_done(self) -> None:
        if self.chain.all_stopped and self._turning_monitors():
            # everyone stands; monitors still turning towards their successors get up to
            # sim.settle_time more to do so (they only rotate on the spot)
            if self._stopped_at is None:
                self._stopped_at = self.t
            if self.t - self._stopped_at < self.scenario.sim.settle_time:
                return
        if self.chain.all_stopped:
            if self.leader_done_status is not None:
                self.status = self.leader_done_status
            else:
                self.status = STATUS_CHAIN_LIMIT
        elif self.t >= self.scenario.sim.max_time - 1e-9:
            self.status = STATUS_TIMEOUT

    def _turning_monitors(self) -> bool:
        """True while some monitor does not yet have its successor inside its field of view."""
        P = self._true_poses()
        tv = self.scenario.chain.theta_view
        for i in range(self.n - 1):
            d = P[i + 1, :2] - P[i, :2]
            if abs(wrap_angle(math.atan2(d[1], d[0]) - P[i, 2])) >= tv:
                return True
        return False

    # ------------------------------------------------------------------------------------------
    # metrics
    # ------------------------------------------------------------------------------------------
    def explored_fraction(self) -> float:
        """Known-free cells over the true free cells reachable from the start."""
        reach = self._reachable()
        known_free = self.known.free_mask & reach
        return float(known_free.sum() / max(reach.sum(), 1))

    def _reachable(self) -> np.ndarray:
        if getattr(self, "_reach", None) is None:
            from scipy import ndimage

            free = ~self.world.occupied
            lab, _ = ndimage.label(free)
            rc = self.true_grid.world_to_cell(self.start_xy)
            self._reach = lab == lab[rc[0], rc[1]]
        return self._reach

    def run(self, progress: bool = False) -> dict:
        """Step until done (status other than ``running``). Returns :meth:`summary`."""
        if not self._built:
            self.reset()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(self.scenario.sim.max_time / self.dt), unit="step", leave=False)
        while not self.done:
            self.step()
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return self.summary()

    def chain_pose_estimates(self, with_covariance: bool = False):
        """World poses of the robots as the chain knows them: the tail's true pose (the entrance
        is surveyed) composed link by link with the relative EKF estimates (truth in the
        ablation).

        With ``with_covariance``, also their ``(n, 3, 3)`` covariances, propagated link by link
        to first order (``J_a C_i J_a^T + J_b R_i J_b^T`` of the composition, ``R_i`` the EKF's
        covariance of the link; ``SURVEY_SIGMA`` for the tail and the truth links)."""
        P = self._true_poses()
        est = P.copy()
        sxy, sth = SURVEY_SIGMA
        survey = np.diag([sxy**2, sxy**2, sth**2])
        cov = np.repeat(survey[None], self.n, axis=0)
        for i in range(self.n - 1):
            loc = self.ekf[i]
            e = loc.estimates().get(i + 1) if loc is not None else None
            rel = np.asarray(e.pose) if e is not None else relative(P[i], P[i + 1])
            R = np.asarray(e.cov) if e is not None else survey
            est[i + 1] = compose(est[i], rel)
            c, s_ = math.cos(est[i, 2]), math.sin(est[i, 2])
            Ja = np.array(
                [
                    [1.0, 0.0, -s_ * rel[0] - c * rel[1]],
                    [0.0, 1.0, c * rel[0] - s_ * rel[1]],
                    [0.0, 0.0, 1.0],
                ]
            )
            Jb = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            cov[i + 1] = Ja @ cov[i] @ Ja.T + Jb @ R @ Jb.T
        return (est, cov) if with_covariance else est

    def finish(self) -> dict:
        """End-of-mission products, computed once: the monitors' coverage of the true free space,
        their views fused into one point cloud at the chain's estimated poses (with Open3D
        registration), and the pose error of those estimates before and after registration."""
        if getattr(self, "_final", None) is not None:
            return self._final
        from chainscout.estimation.coverage import coverage
        from chainscout.estimation.fusion import FusionInputError, FusionParams, View, fuse_views

        t0 = _time.perf_counter()
        sc = self.scenario
        out = {"coverage": None, "coverage_mask": None, "fusion": None, "fusion_summary": None}
        mons = self.chain.monitors
        P = self._true_poses()
        if mons:
            cov = coverage(
                self.true_grid,
                P[mons],
                sc.lidar.max_range,
                start_xy=self.start_xy,
                fov=sc.lidar.fov,
            )
            out["coverage"] = cov
            out["coverage_mask"] = cov.seen
        est, est_cov = self.chain_pose_estimates(with_covariance=True)
        views = []
        for i in mons:
            s = self._mappable(self.lidar.scan(self.world, i, self._rng_lidar, self.t), i)
            views.append(
                View(
                    s.points_sensor(),
                    est[i],
                    sensor_height=0.2,
                    name=f"robot {i}",
                    covariance=est_cov[i],
                )
            )
        if len(views) >= 1:
            try:
                # the chain's estimates are composed link by link, hence correlated: each
                # registered set of views keeps its best-known view where the chain put it
                res = fuse_views(views, FusionParams(gauge="best-view"))
            except FusionInputError as e:
                out["fusion_error"] = str(e)
            else:
                out["fusion"] = res
                before = np.hypot(*(res.poses_initial[:, :2] - P[mons, :2]).T)
                after = np.hypot(*(res.poses[:, :2] - P[mons, :2]).T)
                out["fusion_summary"] = {
                    "status": res.status,
                    "views": len(views),
                    "points": int(len(res.cloud)),
                    "pose_error_before_m": float(np.median(before)),
                    "pose_error_after_m": float(np.median(after)),
                    "corrections_rejected": len(res.rejected),
                }
        self._final = out
        self._wall += _time.perf_counter() - t0
        return out

    def summary(self) -> dict:
        """Every metric of the run (see the CLI docs); JSON-ready."""
        from chainscout.core.metrics import trajectory_metrics

        fin = self.finish()
        S = np.array(self.states)
        T = np.array(self.times)
        sim_time = float(T[-1])
        robots = []
        C = np.array(self.clear_log)
        # commands applied from each recorded time: the velocities the next state moved with
        U = np.vstack([S[1:, :, 3:6], np.zeros((1, self.n, 3))])
        for i in range(self.n):
            m = trajectory_metrics(T, S[:, i, :3], U[:, i], clearances=C[:, i], limits=self.limits)
            robots.append(
                {
                    "robot": i,
                    "role": self.chain.roles[i],
                    "path_length_m": m["path_length"],
                    "smoothness_cost": m["smoothness"],
                    "smoothness_normalised": m["smoothness_normalised"],
                    "mean_abs_omega": m["mean_abs_omega"],
                    "min_clearance_m": m["min_clearance"],
                    "steps_in_contact": m["collisions"],
                    "final_pose": [float(v) for v in S[-1, i, :3]],
                }
            )
        links = [x for row in self.link_log for x in row if x is not None]
        stop = {e.robot: e for e in self.chain.events}
        for r in robots:
            e = stop.get(r["robot"])
            r["stop_time_s"] = None if e is None else e.time
            r["stop_reason"] = None if e is None else e.reason
        wall = self._wall
        return {
            "scenario": self.scenario.name,
            "status": self.status,
            "seed": self.scenario.sim.seed,
            "controller": self.scenario.control.local,
            "follower": self.scenario.control.follower,
            "localisation": self.scenario.control.localisation,
            "n_robots": self.n,
            "sim_time_s": sim_time,
            "wall_time_s": wall,
            "realtime_factor": sim_time / wall if wall > 0 else None,
            "collisions": int(sum(self.collisions.values())),
            "collisions_by_kind": dict(self.collisions),
            "coverage_fraction": None if fin["coverage"] is None else fin["coverage"].fraction,
            "explored_fraction": self.explored_fraction(),
            "los_link_fraction": float(np.mean(links)) if links else None,
            "formation_error_rms_m": float(np.sqrt(np.mean(self.form_err_sq)))
            if self.form_err_sq
            else None,
            "smoothness_cost": float(sum(r["smoothness_cost"] for r in robots)),
            "ekf_error_rms_m": float(np.sqrt(np.mean(np.square(self.ekf_err))))
            if self.ekf_err
            else None,
            "tracking_error_rms_m": float(np.sqrt(np.mean(np.square(self.track_err))))
            if self.track_err
            else None,
            "tracks": None
            if self.tracker is None
            else {
                "targets": len(self.world.discs),
                "tracks_on_targets": len(self.track_true_ids),
                "false_tracks": len(self.track_false_ids - self.track_true_ids),
            },
            "monitors": self.chain.monitors,
            "chain_events": [
                {"time_s": e.time, "robot": e.robot, "reason": e.reason, "pose": list(e.pose)}
                for e in self.chain.events
            ],
            "fusion": fin["fusion_summary"],
            "control_modes": dict(self.mode_counts),
            "local_controller_status": dict(self.local_status),
            "follower_status": dict(self.follower_status),
            "replans": self.replans,
            "disc_yields": self.disc_yields,
            "stalls": self.stalls,
            "planning_time_s": self.planning_time,
            "control_time_s": self.control_time,
            "robots": robots,
        }

    # ------------------------------------------------------------------------------------------
    # outputs
    # ------------------------------------------------------------------------------------------
    def write_outputs(self, out_dir, animation: bool = True) -> dict[str, Path]:
        """Write ``summary.json``, ``trajectories.csv``, ``map.png``, ``cloud.ply`` and (unless
        ``animation`` is False or no frames were recorded) ``animation.gif`` into ``out_dir``."""
        from chainscout.simulation.outputs import write_summary, write_trajectories
        from chainscout.simulation.render import write_animation, write_map_png

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        t0 = _time.perf_counter()
        fin = self.finish()
        files: dict[str, Path] = {}
        S = np.array(self.states)
        files["trajectories"] = write_trajectories(
            out / "trajectories.csv", np.array(self.times), S, self.roles
        )
        tracks = np.array(self.disc_tracks) if self.disc_tracks else None
        mons = self.chain.monitors
        files["map"] = write_map_png(
            out / "map.png",
            self.known,
            S[:, :, :2],
            S[-1, :, :3],
            mons,
            coverage=fin.get("coverage_mask"),
            disc_tracks=tracks,
            start=self.start_xy,
            goal=self.goal_xy,
            title=f"{self.scenario.name}: {self.status}, t = {self.t:.1f} s, {len(mons)} monitors",
            robot_radius=self.scenario.team.radius,
            disc_radius=self.scenario.dynamic.radius,
        )
        fused = fin.get("fusion")
        if fused is not None:
            from chainscout.estimation.fusion import write_cloud

            files["cloud"] = write_cloud(fused.cloud, out / "cloud.ply")
        if animation and self.frames:
            o = self.scenario.output
            files["animation"] = write_animation(
                out / "animation.gif",
                self.frames,
                self.true_grid.resolution,
                self.true_grid.origin,
                self.scenario.team.radius,
                frame_size=o.frame_size,
                max_frames=o.max_frames,
                fps=o.fps,
            )
        self.output_time = _time.perf_counter() - t0
        self._wall += self.output_time
        files["summary"] = write_summary(out / "summary.json", self.summary())
        return files


__all__ = ["Mission", "build_true_map", "place_convoy"]
