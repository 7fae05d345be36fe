"""Conformance suite: every local controller, both kinematic models, the same closed-loop
scenarios, zero collisions measured against the true geometry (segments and moving discs)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.metrics import trajectory_metrics
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import (
    ControlResult,
    LocalController,
    Obstacles,
    Reference,
    make_controller,
)

ROBOT_RADIUS = 0.3
SENSOR_RANGE = 4.0
LIMITS = {
    "unicycle": KinematicLimits(
        model="unicycle", v_max=1.0, v_min=-0.3, omega_max=1.5, a_max=1.0, alpha_max=3.0
    ),
    "mecanum": KinematicLimits(
        model="mecanum", v_max=1.0, v_min=-0.3, vy_max=0.6, omega_max=1.5, a_max=1.0, alpha_max=3.0
    ),
}
CONTROLLERS = ("dwa-classic", "dwa", "mpc")
# the obstacle-blind A*-only baseline meets the protocol, not the obstacle scenarios
BLIND = ("pure-pursuit",)


def _controller(name: str, model: str):
    lim = LIMITS[model]
    if name == "dwa-classic":
        return make_controller(
            name,
            lim,
            robot_radius=ROBOT_RADIUS,
            predict_time=1.5,
            v_resolution=0.1,
            omega_resolution=0.15,
            path_gain=0.5,
            # PythonRobotics' obstacle gain 1.0 is tuned for a 1 m robot among sparse points;
            # at 0.3 m it keeps the robot out of a 1.3 m corridor
            obstacle_gain=0.1,
        )
    if name == "dwa":
        return make_controller(name, lim, robot_radius=ROBOT_RADIUS, n_omega=15, n_v=7, n_vy=5)
    if name == "pure-pursuit":
        return make_controller(name, lim, lookahead=0.5)
    return make_controller(name, lim, robot_radius=ROBOT_RADIUS, horizon=15)


# ------------------------------------------------------------------------------------------------
# a tiny world: wall segments, moving discs, an ideal range-limited point sensor
# ------------------------------------------------------------------------------------------------


@dataclass
class World:
    segments: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))  # x0 y0 x1 y1
    discs: np.ndarray = field(default_factory=lambda: np.empty((0, 5)))  # cx cy vx vy r

    def __post_init__(self):
        self.segments = np.asarray(self.segments, dtype=float).reshape(-1, 4)
        self.discs = np.asarray(self.discs, dtype=float).reshape(-1, 5)
        pts = []
        for x0, y0, x1, y1 in self.segments:
            n = max(2, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / 0.05)) + 1)
            s = np.linspace(0.0, 1.0, n)[:, None]
            pts.append(np.hstack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
        self.wall_points = np.vstack(pts) if pts else np.empty((0, 2))

    def disc_centres(self, t: float) -> np.ndarray:
        return self.discs[:, :2] + t * self.discs[:, 2:4]

    def true_gap(self, xy, t: float) -> float:
        """Exact gap of the robot disc to the nearest segment or disc, m."""
        best = np.inf
        if self.segments.shape[0]:
            a, b = self.segments[:, :2], self.segments[:, 2:]
            ab = b - a
            s = np.clip(np.sum((xy - a) * ab, 1) / np.maximum(np.sum(ab * ab, 1), 1e-18), 0, 1)
            best = float(np.min(np.hypot(*(a + s[:, None] * ab - xy).T)))
        if self.discs.shape[0]:
            c = self.disc_centres(t)
            best = min(best, float(np.min(np.hypot(*(c - xy).T) - self.discs[:, 4])))
        return best - ROBOT_RADIUS

    def sense(self, xy, t: float) -> Obstacles:
        p = self.wall_points
        if p.shape[0]:
            p = p[np.hypot(*(p - xy).T) <= SENSOR_RANGE]
        return Obstacles(
            points=p,
            centers=self.disc_centres(t),
            velocities=self.discs[:, 2:4],
            radii=self.discs[:, 4],
        )


def run(ctrl, world: World, start, reference: Reference, model: str, steps: int):
    pose = np.asarray(start, dtype=float)
    u = np.zeros(3)  # v, vy, omega
    dt = ctrl.dt
    times, poses, cmds, gaps, statuses = [], [], [], [], []
    ctrl.reset()
    for k in range(steps):
        t = k * dt
        state = State(Pose2D.from_array(pose), v=u[0], omega=u[2], vy=u[1])
        res = ctrl.command(state, reference, world.sense(pose[:2], t))
        assert isinstance(res, ControlResult)
        u = res.command.as_array()
        times.append(t)
        poses.append(pose.copy())
        cmds.append(u.copy())
        gaps.append(world.true_gap(pose[:2], t))
        statuses.append(res.status)
        pose = step(pose, u, dt, model)
        if res.status == "goal-reached" and np.hypot(u[0], u[1]) < 1e-6:
            break
    times.append(len(times) * dt)
    poses.append(pose.copy())
    cmds.append(u.copy())
    gaps.append(world.true_gap(pose[:2], times[-1]))
    m = trajectory_metrics(
        times, poses, cmds, clearances=gaps, goal=reference.goal, goal_tolerance=0.3
    )
    m["statuses"] = statuses
    m["final_pose"] = pose
    return m


def assert_mostly_solved(name: str, statuses) -> None:
    """The NMPC must answer itself (not through its DWA fallback) on at least 90% of steps."""
    if name == "mpc":
        assert statuses.count("fallback-dwa") <= 0.1 * len(statuses), statuses


def _segments_ring(r: float, n: int = 24) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n + 1)
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
    return np.hstack([pts[:-1], pts[1:]])


@pytest.fixture(scope="module")
def controllers():
    cache = {}

    def get(name, model):
        if (name, model) not in cache:
            cache[(name, model)] = _controller(name, model)
        return cache[(name, model)]

    return get


params = pytest.mark.parametrize("model", ["unicycle", "mecanum"])
names = pytest.mark.parametrize("name", CONTROLLERS)
all_names = pytest.mark.parametrize("name", CONTROLLERS + BLIND)


@all_names
@params
def test_protocol(controllers, name, model):
    c = controllers(name, model)
    assert isinstance(c, LocalController)
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=[2.0, 0.0]), Obstacles.empty())
    assert res.status == "ok"
    assert res.command.v > 0  # accelerates towards a goal straight ahead
    assert abs(res.command.v) <= c.limits.a_max * c.dt + 1e-9  # within the dynamic window
    assert res.trajectory.ndim == 2 and res.trajectory.shape[1] == 3
    assert res.solve_time_s > 0
    assert all(np.isfinite(v) for v in res.cost_terms.values())
    if model == "unicycle":
        assert res.command.vy == 0.0


@all_names
@params
def test_open_space(controllers, name, model):
    m = run(controllers(name, model), World(), [0, 0, 0], Reference(goal=[4.0, 2.0]), model, 120)
    assert m["reached"], m["final_goal_distance"]
    assert m["collisions"] == 0
    assert m["time_to_goal"] < 9.0


# a 1.3 m wide, 4 m long corridor through a wall (the only way to the goal)
CORRIDOR = [
    [1, 0.65, 5, 0.65],
    [1, -0.65, 5, -0.65],
    [1, 0.65, 1, 4],
    [1, -0.65, 1, -4],
    [5, 0.65, 5, 4],
    [5, -0.65, 5, -4],
]


@names
@params
def test_corridor(controllers, name, model):
    w = World(segments=CORRIDOR)
    m = run(controllers(name, model), w, [0, 0.1, 0], Reference(goal=[6.0, 0.0]), model, 150)
    assert m["collisions"] == 0 and m["min_clearance"] > 0
    assert m["reached"], m["final_goal_distance"]
    assert_mostly_solved(name, m["statuses"])


U_WALLS = [[3, -1.5, 3, 1.5], [1.5, 1.5, 3, 1.5], [1.5, -1.5, 3, -1.5]]
U_PATH = np.array([[0, 0], [0.8, -2.3], [3.6, -2.3], [4.5, -1.0], [5.0, 0.0]])


@names
@params
def test_u_trap_with_waypoints(controllers, name, model):
    w = World(segments=U_WALLS)
    ref = Reference(goal=[5.0, 0.0], path=U_PATH)
    m = run(controllers(name, model), w, [0, 0, 0], ref, model, 250)
    assert m["collisions"] == 0
    assert m["reached"], m["final_goal_distance"]
    assert "replan-requested" not in m["statuses"]
    assert_mostly_solved(name, m["statuses"])


def astar_path(world: World, start, goal, inflate: float = 0.55) -> np.ndarray:
    """Waypoints from chainscout.planning.astar on a 0.1 m grid of the world's walls, inflated."""
    from chainscout.core.grid import OccupancyGrid
    from chainscout.planning.astar import astar_world

    res, origin = 0.1, (-2.0, -4.0, 0.0)
    rows, cols = 80, 100
    ys = origin[1] + (np.arange(rows) + 0.5) * res
    xs = origin[0] + (np.arange(cols) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)
    occ = np.zeros((rows, cols), dtype=bool)
    for p in world.wall_points:
        occ |= (np.abs(X - p[0]) <= res / 2) & (np.abs(Y - p[1]) <= res / 2)
    grid = OccupancyGrid.from_occupied(occ, res, origin).inflate(inflate)
    path = astar_world(grid, start, goal)
    return path.points


@names
@params
def test_u_trap_with_astar_waypoints(controllers, name, model):
    w = World(segments=U_WALLS)
    pts = astar_path(w, (0.0, 0.0), (5.0, 0.0))
    assert np.min([w.true_gap(p, 0.0) for p in pts]) > 0.2  # the planner keeps off the walls
    ref = Reference(goal=[5.0, 0.0], path=pts)
    m = run(controllers(name, model), w, [0, 0, 0], ref, model, 250)
    assert m["collisions"] == 0
    assert m["reached"], m["final_goal_distance"]
    assert "replan-requested" not in m["statuses"]
    assert_mostly_solved(name, m["statuses"])


@names
@params
def test_crossing_disc(controllers, name, model):
    # a disc of radius 0.3 m crossing the straight line at 0.5 m/s, meeting the robot mid-way
    w = World(discs=[[3.0, -1.8, 0.0, 0.5, 0.3]])
    m = run(controllers(name, model), w, [0, 0, 0], Reference(goal=[6.0, 0.0]), model, 200)
    assert m["collisions"] == 0 and m["min_clearance"] > 0
    assert m["reached"], m["final_goal_distance"]


@names
@params
def test_boxed_in_stops_safely(controllers, name, model):
    w = World(segments=_segments_ring(0.7))
    m = run(controllers(name, model), w, [0, 0, 0], Reference(goal=[3.0, 0.0]), model, 60)
    assert m["collisions"] == 0 and m["min_clearance"] > 0
    assert np.hypot(*m["final_pose"][:2]) < 0.4
    assert not m["reached"]


@all_names
@params
def test_bad_inputs_and_goal_at_the_robot(controllers, name, model):
    c = controllers(name, model)
    c.reset()
    ref = Reference(goal=[2.0, 0.0])
    with pytest.raises(ValueError, match="State"):
        c.command((0.0, 0.0, 0.0), ref, Obstacles.empty())  # not a State
    with pytest.raises(ValueError, match="Reference and an Obstacles"):
        c.command(State(Pose2D(0, 0, 0)), [2.0, 0.0], Obstacles.empty())
    with pytest.raises(ValueError, match="points must be finite"):
        Obstacles(points=[[1.0, np.nan]])
    with pytest.raises(ValueError, match="v_max"):
        KinematicLimits(model=model, v_max=-1.0)
    # empty obstacle arrays: plain free space
    res = c.command(State(Pose2D(0, 0, 0)), ref, Obstacles(points=np.empty((0, 2))))
    assert res.status == "ok" and res.command.v > 0
    # goal at the robot: brake at the acceleration limit, report it
    s = State(Pose2D(1.0, 1.0, 0.0), v=0.35, omega=0.5)
    res = c.command(s, Reference(goal=[1.0, 1.0]), Obstacles(points=[[2.0, 2.0]]))
    assert res.status == "goal-reached"
    assert res.command.v == pytest.approx(0.35 - c.limits.a_max * c.dt)
    assert res.command.omega == pytest.approx(0.5 - c.limits.alpha_max * c.dt)
    c.reset()
