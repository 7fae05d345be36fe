"""World set-up: the true map with its wall ring, the convoy's start poses, the moving discs and
the leader's planner. This is the experimenter's side: nothing here is known to the robots."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chainscout.core.errors import ConfigError, PlanningError
from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Pose2D, State
from chainscout.formation.chain import ChainSupervisor
from chainscout.simulation.mission.controllers import make_team_controllers
from chainscout.simulation.scenario import Scenario, TeamConfig, map_file_path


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
    passage = r + sc.team.safety_margin + sc.team.passage_margin
    if m.kind == "file":
        from chainscout.core.mapio import load_map

        grid = load_map(map_file_path(sc))
        start = np.asarray(m.start, dtype=float)
        goal = None if m.goal is None else np.asarray(m.goal, dtype=float)
    else:
        from chainscout.core.generators import paper_map_150, paper_map_300, random_block_map

        kw = {"resolution": m.resolution, "robot_radius": passage}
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

        lab, _ = ndimage.label(clear > passage)
        a, b = grid.world_to_cell(start), grid.world_to_cell(goal)
        if lab[a[0], a[1]] == 0 or lab[a[0], a[1]] != lab[b[0], b[1]]:
            raise ConfigError(
                f"{where}map: no passage {passage:.2f} m wide joins the start "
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


def place_convoy(
    grid: OccupancyGrid,
    start_xy,
    goal_xy,
    n: int,
    spacing: float,
    radius: float,
    safety_margin: float = TeamConfig.safety_margin,
    passage_margin: float = TeamConfig.passage_margin,
):
    """Single-file start poses along the route into the area.

    The tail stands at ``start``; the others stand ``spacing`` apart along the shortest path from
    the start towards the goal (or, without a goal, towards the farthest reachable free cell) on
    the TRUE map inflated by ``radius + safety_margin + passage_margin`` (m, as
    ``team.*``), the leader in front, each facing along the route. This is the experimenter's
    set-up, not something the robots know.

    Returns ``(n, 3)`` poses with index 0 the tail and ``n - 1`` the leader.
    """
    from chainscout.planning.astar import cost_to_go
    from chainscout.planning.static_route import shortest_route

    clear = clearance_with_border(grid)
    room = radius + safety_margin + passage_margin
    if goal_xy is None:
        safe = grid.with_data(np.where(clear > room, 0, 100).astype(np.int8))
        s = tuple(int(v) for v in grid.world_to_cell(start_xy))
        safe.data[s] = 0
        d = cost_to_go(safe, s)
        d[~np.isfinite(d)] = -1
        goal_xy = grid.cell_to_world(np.array(np.unravel_index(int(np.argmax(d)), d.shape)))
    try:
        route = shortest_route(grid, clear, start_xy, goal_xy, room).points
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


def true_route(sc: Scenario, grid: OccupancyGrid, start, goal):
    """The shortest path from ``start`` to ``goal`` on the TRUE map through passages with room
    for ``team.radius + team.safety_margin + team.passage_margin`` (the omniscient plan of the
    ``static`` planner, where ``route`` discs start); None without a goal."""
    from chainscout.planning.static_route import shortest_route

    if goal is None:
        return None
    t = sc.team
    room = t.radius + t.safety_margin + t.passage_margin
    return shortest_route(grid, clearance_with_border(grid), start, goal, room)


def place_discs_on_route(sc: Scenario, grid: OccupancyGrid, route, rng) -> list:
    """``dynamic.count`` bouncing discs started on ``route`` at evenly spread fractions of its
    length from 25 % to 75 %, each with a random heading (every run meets them); a place where
    a disc would overlap a wall is left out."""
    from chainscout.simulation.world import DiscParams, World

    d = sc.dynamic
    pts = route.points
    if d.count == 0 or len(pts) <= 4:
        return []
    probe = World(grid, [], 0.0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    out = []
    for f in np.linspace(0.25, 0.75, d.count):
        xy = pts[min(int(np.searchsorted(cum, f * cum[-1])), len(pts) - 1)]
        heading = float(rng.uniform(-math.pi, math.pi))
        if not probe.disc_hits_static(xy, d.radius):
            out.append(
                DiscParams(d.radius, d.speed, (float(xy[0]), float(xy[1])), "bounce", heading)
            )
    return out


def place_discs(sc: Scenario, grid: OccupancyGrid, poses: np.ndarray, rng, route=None) -> list:
    """``dynamic.count`` discs: on ``route`` (``dynamic.placement: route``, see
    :func:`place_discs_on_route`) or at random free places (room for them,
    ``dynamic.start_distance`` from every robot), each with a random heading; a ``waypoints`` disc patrols to a second random free
    place."""
    from chainscout.simulation.world import DiscParams

    d = sc.dynamic
    if d.count == 0:
        return []
    if d.placement == "route":
        return place_discs_on_route(sc, grid, route, rng)
    clear = OccupancyGrid.from_occupied(
        grid.occupied_mask | grid.unknown_mask, grid.resolution, grid.origin
    ).distance_to_obstacles()
    free = np.argwhere(clear > d.radius + grid.resolution)
    xy = grid.cell_to_world(free)
    far = np.min(np.stack([np.hypot(*(xy - p[:2]).T) for p in poses]), axis=0)
    xy = xy[far > d.start_distance]
    if xy.shape[0] < d.count:
        raise ConfigError(f"dynamic.count: no room for {d.count} moving discs on this map")
    out = []
    for _ in range(d.count):
        j = int(rng.integers(xy.shape[0]))
        heading = float(rng.uniform(-math.pi, math.pi))
        c = xy[j]
        if d.mode == "waypoints":
            # patrol between the start point and a second random free point
            j2 = int(rng.integers(xy.shape[0]))
            wps = ((float(c[0]), float(c[1])), (float(xy[j2, 0]), float(xy[j2, 1])))
            out.append(DiscParams(d.radius, d.speed, tuple(c), "waypoints", heading, wps))
        else:
            out.append(DiscParams(d.radius, d.speed, (float(c[0]), float(c[1])), "bounce", heading))
    return out


def make_planner(sc: Scenario, grid: OccupancyGrid, route=None):
    """The leader's planner (``exploration.planner``): exploratory A*, the frontier baseline or
    the ``static`` ``route`` planned on the true map."""
    from chainscout.planning.exploration import (
        ExplorationParams,
        ExploratoryAStar,
        inflation_radius,
    )
    from chainscout.planning.frontier import FrontierExplorer
    from chainscout.planning.static_route import StaticRoutePlanner

    if sc.exploration.planner == "static":
        return StaticRoutePlanner(route, sc.exploration.goal_tolerance)

    params = ExplorationParams(
        scan_range=sc.lidar.max_range,
        robot_radius=inflation_radius(
            sc.team.radius + sc.exploration.inflation_margin, grid.resolution
        ),
        goal_tolerance=sc.exploration.goal_tolerance,
        local_tolerance=sc.exploration.local_tolerance,
        unknown=sc.exploration.unknown,
        unknown_cost=sc.exploration.unknown_cost,
    )
    if sc.exploration.planner == "frontier":
        return FrontierExplorer(params)
    return ExploratoryAStar(params)


def build(m) -> None:
    """Build the world and every component of a mission from ``m.scenario``: the run's random
    generators, true map, convoy, discs, LiDAR, mapper, planner, controllers, chain supervisor,
    target trackers (the monitors' and, with ``control.obstacles: tracked``, each robot's own)
    and relative EKFs."""
    from chainscout.estimation.mapping import MappingParams, OccupancyMapper
    from chainscout.formation.control import make_follower
    from chainscout.formation.virtual import FormationOffset
    from chainscout.simulation.lidar import Lidar, LidarParams
    from chainscout.simulation.world import World

    sc = m.scenario
    m.dt = sc.sim.dt
    m.dt_control = sc.sim.dt * sc.control.every_steps
    m.n = sc.team.n_robots
    m.limits = sc.team.limits()
    m.rng = np.random.default_rng(sc.sim.seed)
    m._rng_discs, m._rng_lidar, m._rng_odom, m._rng_detect = m.rng.spawn(4)

    grid, start, goal = build_true_map(sc)
    m.true_grid = grid
    m.start_xy, m.goal_xy = start, goal
    t = sc.team
    poses = place_convoy(
        grid, start, goal, m.n, t.spacing, t.radius, t.safety_margin, t.passage_margin
    )
    m.route = true_route(sc, grid, start, goal)
    discs = place_discs(sc, grid, poses, m._rng_discs, m.route)
    m.world = World(grid, [State(Pose2D(*p)) for p in poses], sc.team.radius, discs)
    m._true_los = None  # telemetry.true_los's memory of this world
    m.lidar = Lidar(
        LidarParams(
            range_max=sc.lidar.max_range,
            fov=sc.lidar.fov,
            n_beams=sc.lidar.beams,
            noise_std=sc.lidar.noise_std,
            dropout_prob=sc.lidar.dropout,
        )
    )
    # noisy wall returns are carried into their wall cell (walls stay their true thickness)
    m.mapper = OccupancyMapper(
        grid, MappingParams.for_range_noise(sc.lidar.noise_std, grid.resolution)
    )
    m.known = m.mapper.grid()
    from chainscout.simulation.mission import sensing

    m._los = sensing.known_los(m)
    m.planner = make_planner(sc, grid, m.route)
    c = sc.control
    tol = min(c.goal_tolerance, c.goal_tolerance_cells * grid.resolution)
    m.local = make_team_controllers(sc, m.n, m.dt_control, tol)
    m.followers = [make_follower(sc.control.follower, m.limits) for _ in range(m.n)]
    m.offset = FormationOffset(sc.team.spacing, math.pi)
    m.chain = ChainSupervisor(m.n, sc.chain)
    m.tracker = None
    if sc.dynamic.count:
        from chainscout.estimation.tracking import MultiTargetTracker, TrackerParams

        m.tracker = MultiTargetTracker(
            TrackerParams(target_radius=sc.dynamic.radius), dt=m.dt * sc.lidar.every_steps
        )
    m.own_trackers = None
    if sc.control.obstacles == "tracked":
        from chainscout.estimation.tracking import MultiTargetTracker, TrackerParams

        # each robot's own: what it sees of the discs, nothing it is told
        # a robot on the move sees walls before the map holds them: only disc-sized clusters
        # (the disc's diameter plus a cluster radius of slack) are detections
        # and judged by shape: a disc fitted within 1.5 range-noise standard deviations (5 mm at
        # least), two when one does not fit but two do, none when neither fits (a wall)
        own = TrackerParams(
            target_radius=sc.dynamic.radius,
            max_extent=2 * sc.dynamic.radius + TrackerParams.cluster_radius,
            disc_fit_rms=max(1.5 * sc.lidar.noise_std, 0.005),
        )
        m.own_trackers = [
            MultiTargetTracker(own, dt=m.dt * sc.lidar.every_steps) for _ in range(m.n)
        ]
