"""Classic DWA speed: PythonRobotics' demo per control step, and an MPPI-sized batch.

Cases
-----
``pythonrobotics-demo``
    :meth:`DWAParams.pythonrobotics` on PythonRobotics' own demo (start ``(0, 0, pi/8)``, goal
    ``(10, 10)``, its 15 obstacle points), closed loop to the goal; ``step_ms_median`` is the
    median wall time of one ``command`` call. The peer is a faithful re-implementation of
    PythonRobotics' per-sample Python loop, timed in the same process on the first states of
    the same run.
``mppi-size``
    One scoring pass of 2000 samples x 56 steps (Nav2 MPPI's batch) with the classic critics:
    rollout + clearance + critics.
``smoothness-course``
    Quality, not speed: classic and improved DWA (same limits, 0.3 m robot) follow the same
    A* waypoints through a course of seven round pillars; ``smoothness`` is :func:`core.metrics.trajectory_metrics`'
    sum of squared command changes (the paper's Fig. 10 claims the improved DWA halves it), the
    classic DWA is the peer, so ``ratio`` = improved / classic.
``disc-course``
    The improved DWA on the pillar course while three discs (0.2 m, 0.4 m/s) cross it, bouncing
    between the course's side walls: ``step_ms_median`` with the discs predicted in time and the
    braking check of passive safety (the default), against the same controller handed the discs
    at their current position with no braking check (the peer, the controller before passive
    safety) on the same closed loop; ``ratio`` = predicted / static (target <= 1.3). Contacts of
    each are reported beside.
"""

from __future__ import annotations

import math
import time

import numpy as np

DEMO_OBSTACLES = np.array(
    [
        [-1, -1],
        [0, 2],
        [4, 2],
        [5, 4],
        [5, 5],
        [5, 6],
        [5, 9],
        [8, 9],
        [7, 9],
        [8, 10],
        [9, 11],
        [12, 13],
        [12, 12],
        [15, 15],
        [13, 13],
    ],
    dtype=float,
)
DEMO_START = (0.0, 0.0, math.pi / 8.0)
DEMO_GOAL = (10.0, 10.0)


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="tiny run (a few steps)")
    parser.add_argument("--repeats", type=int, default=30, help="mppi-size timing repeats")


# -- PythonRobotics' dynamic_window_approach.py, per-sample loop (the peer) --------------------------


class _PRConfig:
    max_speed = 1.0
    min_speed = -0.5
    max_yaw_rate = 40.0 * math.pi / 180.0
    max_accel = 0.2
    max_delta_yaw_rate = 40.0 * math.pi / 180.0
    v_resolution = 0.01
    yaw_rate_resolution = 0.1 * math.pi / 180.0
    dt = 0.1
    predict_time = 3.0
    to_goal_cost_gain = 0.15
    speed_cost_gain = 1.0
    obstacle_cost_gain = 1.0
    robot_stuck_flag_cons = 0.001
    robot_radius = 1.0


def _pr_motion(x, u, dt):
    x[2] += u[1] * dt
    x[0] += u[0] * math.cos(x[2]) * dt
    x[1] += u[0] * math.sin(x[2]) * dt
    x[3] = u[0]
    x[4] = u[1]
    return x


def _pr_window(x, c):
    vs = [c.min_speed, c.max_speed, -c.max_yaw_rate, c.max_yaw_rate]
    vd = [
        x[3] - c.max_accel * c.dt,
        x[3] + c.max_accel * c.dt,
        x[4] - c.max_delta_yaw_rate * c.dt,
        x[4] + c.max_delta_yaw_rate * c.dt,
    ]
    return [max(vs[0], vd[0]), min(vs[1], vd[1]), max(vs[2], vd[2]), min(vs[3], vd[3])]


def _pr_predict(x_init, v, y, c):
    x = np.array(x_init)
    traj = np.array(x)
    t = 0.0
    while t <= c.predict_time:
        x = _pr_motion(x, [v, y], c.dt)
        traj = np.vstack((traj, x))
        t += c.dt
    return traj


def _pr_goal_cost(traj, goal):
    dx = goal[0] - traj[-1, 0]
    dy = goal[1] - traj[-1, 1]
    a = math.atan2(dy, dx) - traj[-1, 2]
    return abs(math.atan2(math.sin(a), math.cos(a)))


def _pr_obstacle_cost(traj, ob, c):
    dx = traj[:, 0] - ob[:, 0][:, None]
    dy = traj[:, 1] - ob[:, 1][:, None]
    r = np.hypot(dx, dy)
    if np.array(r <= c.robot_radius).any():
        return float("inf")
    return 1.0 / np.min(r)


def pythonrobotics_dwa_control(x, goal, ob, c=_PRConfig):
    """One control step of PythonRobotics' DWA; ``x = [x, y, yaw, v, omega]``."""
    dw = _pr_window(x, c)
    x_init = x[:]
    min_cost = float("inf")
    best_u = [0.0, 0.0]
    for v in np.arange(dw[0], dw[1], c.v_resolution):
        for y in np.arange(dw[2], dw[3], c.yaw_rate_resolution):
            traj = _pr_predict(x_init, v, y, c)
            cost = (
                c.to_goal_cost_gain * _pr_goal_cost(traj, goal)
                + c.speed_cost_gain * (c.max_speed - traj[-1, 3])
                + c.obstacle_cost_gain * _pr_obstacle_cost(traj, ob, c)
            )
            if min_cost >= cost:
                min_cost = cost
                best_u = [v, y]
                if abs(best_u[0]) < c.robot_stuck_flag_cons and abs(x[3]) < c.robot_stuck_flag_cons:
                    best_u[1] = -c.max_delta_yaw_rate
    return best_u


# -- run ---------------------------------------------------------------------------------------------

PILLARS = np.array([[2.0, 0.3], [3.5, -0.6], [4.0, 1.2], [5.2, 0.2], [6.5, -0.9], [7.0, 0.9],
                    [8.5, 0.0]])  # fmt: skip
PILLAR_R = 0.35


def _course_path(points: np.ndarray) -> np.ndarray:
    """A* waypoints through the pillar course on a 0.1 m grid inflated by 0.6 m."""
    from chainscout.core.grid import OccupancyGrid
    from chainscout.planning.astar import astar_world

    res, origin, rows, cols = 0.1, (-1.0, -3.0, 0.0), 60, 120
    occ = np.zeros((rows, cols), dtype=bool)
    rc = np.floor((points - np.array(origin[:2])) / res).astype(int)
    occ[rc[:, 1], rc[:, 0]] = True
    grid = OccupancyGrid.from_occupied(occ, res, origin).inflate(0.6)
    return astar_world(grid, (0.0, 0.0), (10.0, 0.0)).points


def _smoothness_course(quick: bool) -> list[dict]:
    from chainscout.core.kinematics import KinematicLimits, step
    from chainscout.core.metrics import trajectory_metrics
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles, Reference, make_controller
    from chainscout.simulation.benchmarking import result

    lim = KinematicLimits(v_max=1.0, v_min=-0.3, omega_max=1.5, a_max=1.0, alpha_max=3.0)
    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)]) * PILLAR_R
    pts = np.vstack([c + ring for c in PILLARS])
    obs = Obstacles(points=pts)
    ref = Reference(goal=(10.0, 0.0), path=_course_path(pts))
    ctrls = {
        "classic": make_controller(
            "dwa-classic", lim, robot_radius=0.3, predict_time=1.5, v_resolution=0.1,
            omega_resolution=0.15, obstacle_gain=0.1,
        ),
        "improved": make_controller("dwa", lim, robot_radius=0.3),
    }  # fmt: skip
    out = {}
    for name, c in ctrls.items():
        pose, u = np.zeros(3), np.zeros(3)
        T, P, U, G = [], [], [], []
        for k in range(60 if quick else 300):
            res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]), ref, obs)
            u = res.command.as_array()
            T.append(k * c.dt)
            P.append(pose.copy())
            U.append(u.copy())
            G.append(float(np.min(np.hypot(*(PILLARS - pose[:2]).T)) - PILLAR_R - 0.3))
            if res.status == "goal-reached":
                break
            pose = step(pose, u, c.dt)
        out[name] = trajectory_metrics(T, P, U, clearances=G, goal=ref.goal, goal_tolerance=0.3)
    ci, cc = out["improved"], out["classic"]
    case = "smoothness-course"
    return [
        result(case, "smoothness", ci["smoothness"], "(m/s)^2+(rad/s)^2", peer="classic-dwa",
               peer_value=cc["smoothness"]),
        result(case, "mean_abs_omega", ci["mean_abs_omega"], "rad/s", peer="classic-dwa",
               peer_value=cc["mean_abs_omega"]),
        result(case, "time_to_goal", ci["time_to_goal"], "s", peer="classic-dwa",
               peer_value=cc["time_to_goal"]),
        result(case, "min_clearance", ci["min_clearance"], "m", peer="classic-dwa",
               peer_value=cc["min_clearance"]),
        result(case, "collisions", ci["collisions"] + cc["collisions"], "steps"),
    ]  # fmt: skip


DISC_START = np.array([[3.0, -2.0], [5.5, 2.0], [7.5, -1.5]])
DISC_VEL = np.array([[0.0, 0.4], [0.0, -0.4], [0.0, 0.4]])
DISC_R = 0.2
DISC_WALL = 2.5  # |y| at which a disc bounces, m


def _disc_loop(ctrl, predicted: bool, steps: int):
    """Closed loop on the pillar course with crossing discs; per-step times and contacts."""
    from chainscout.core.kinematics import step
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles, Reference

    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)]) * PILLAR_R
    pts = np.vstack([c + ring for c in PILLARS])
    ref = Reference(goal=(10.0, 0.0), path=_course_path(pts))
    centers, vel = DISC_START.copy(), DISC_VEL.copy()
    pose, u = np.zeros(3), np.zeros(3)
    times, contacts, touching, reached = [], 0, False, False
    for _ in range(steps):
        obs = Obstacles(
            points=pts,
            centers=centers,
            velocities=vel if predicted else np.zeros_like(vel),
            radii=np.full(len(centers), DISC_R),
        )
        st = State(Pose2D.from_array(pose), v=u[0], vy=u[1], omega=u[2])
        t0 = time.perf_counter()
        res = ctrl.command(st, ref, obs)
        times.append(time.perf_counter() - t0)
        if res.status == "goal-reached":
            reached = True
            break
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt, "mecanum")
        centers = centers + vel * ctrl.dt
        flip = np.abs(centers[:, 1]) > DISC_WALL
        vel[flip, 1] *= -1.0
        gap = np.hypot(*(centers - pose[:2]).T) - DISC_R - 0.3
        now = bool(np.any(gap < 0.0))
        contacts += int(now and not touching)
        touching = now
    return np.array(times), contacts, reached


def _disc_course(quick: bool) -> list[dict]:
    from chainscout.core.kinematics import KinematicLimits
    from chainscout.planning.local import make_controller
    from chainscout.simulation.benchmarking import result

    lim = KinematicLimits(
        v_max=0.6, v_min=-0.3, vy_max=0.4, omega_max=1.5, a_max=1.0, alpha_max=3.0,
        model="mecanum",
    )  # fmt: skip
    steps = 40 if quick else 400
    fused = make_controller("dwa", lim, robot_radius=0.3)
    static = make_controller("dwa", lim, robot_radius=0.3, passive_safety=False)
    _disc_loop(fused, True, 3)  # warm the compiled braking check
    tp, cp, rp = _disc_loop(fused, True, steps)
    ts, cs, rs = _disc_loop(static, False, steps)
    case = "disc-course"
    return [
        result(case, "step_ms_median", float(np.median(tp)) * 1e3, "ms",
               peer="static-discs", peer_value=float(np.median(ts)) * 1e3, target=1.3),
        result(case, "step_ms_p99", float(np.percentile(tp, 99)) * 1e3, "ms",
               peer="static-discs", peer_value=float(np.percentile(ts, 99)) * 1e3),
        result(case, "disc_contacts", cp, "events", peer="static-discs", peer_value=cs),
        result(case, "reached_goal", bool(rp), "bool"),
        result(case, "control_steps", len(tp), "steps", peer="static-discs",
               peer_value=len(ts)),
    ]  # fmt: skip


def _demo(quick: bool):
    from chainscout.core.kinematics import step
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import ClassicDWA, DWAParams, Obstacles, Reference

    ctrl = ClassicDWA(DWAParams.pythonrobotics())
    obs = Obstacles(points=DEMO_OBSTACLES)
    ref = Reference(goal=DEMO_GOAL)
    pose = np.array(DEMO_START)
    u = np.zeros(3)
    ctrl.command(State(Pose2D.from_array(pose)), ref, obs)  # compile / warm caches
    times, states, n_samples, min_dist = [], [], [], np.inf
    max_steps = 25 if quick else 1000
    reached = False
    for _ in range(max_steps):
        st = State(Pose2D.from_array(pose), v=u[0], omega=u[2])
        t0 = time.perf_counter()
        res = ctrl.command(st, ref, obs)
        times.append(time.perf_counter() - t0)
        if res.status == "goal-reached":
            reached = True
            break
        states.append([pose[0], pose[1], pose[2], u[0], u[2]])
        n_samples.append(res.iterations)
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt)
        min_dist = min(min_dist, float(np.min(np.hypot(*(DEMO_OBSTACLES - pose[:2]).T))))
    return np.array(times), states, n_samples, reached, min_dist, len(times)


def run(args) -> list[dict]:
    from chainscout.core.kinematics import KinematicLimits, rollout
    from chainscout.planning.local import DWAParams, Obstacles
    from chainscout.planning.local.critics import CriticContext, total_cost
    from chainscout.simulation.benchmarking import result

    quick = bool(getattr(args, "quick", False))
    times, states, n_samples, reached, min_dist, steps = _demo(quick)

    peer_states = states[: 3 if quick else 8]
    peer_times = []
    for s in peer_states:
        t0 = time.perf_counter()
        pythonrobotics_dwa_control(list(s), DEMO_GOAL, DEMO_OBSTACLES)
        peer_times.append(time.perf_counter() - t0)

    params = DWAParams.pythonrobotics()
    rows = [
        result(
            "pythonrobotics-demo",
            "step_ms_median",
            float(np.median(times)) * 1e3,
            "ms",
            peer="pythonrobotics-loop",
            peer_value=float(np.median(peer_times)) * 1e3,
            target=1.5,
        ),
        result("pythonrobotics-demo", "step_ms_p99", float(np.percentile(times, 99)) * 1e3, "ms"),
        result("pythonrobotics-demo", "samples_median", float(np.median(n_samples)), "samples"),
        result("pythonrobotics-demo", "rollout_steps", params.n_steps, "steps"),
        result("pythonrobotics-demo", "control_steps", steps, "steps"),
        result("pythonrobotics-demo", "reached_goal", bool(reached), "bool"),
        result("pythonrobotics-demo", "min_obstacle_distance", min_dist, "m"),
    ]

    # MPPI-sized batch: 2000 samples x 56 steps, classic critics
    rng = np.random.default_rng(0)
    lim = KinematicLimits(v_max=1.0, v_min=-0.5, omega_max=0.7, a_max=0.2, alpha_max=0.7)
    n, t = 2000, 56
    controls = np.stack([rng.uniform(-0.5, 1.0, (n, t)), rng.uniform(-0.7, 0.7, (n, t))], axis=-1)
    obs = Obstacles(points=DEMO_OBSTACLES)
    critics = params.critics()
    start = np.array([2.0, 1.0, 0.5])

    def batch():
        poses = rollout(start, controls, 0.1, "unicycle")
        ctx = CriticContext(
            poses=poses,
            controls=controls,
            u_current=np.zeros(2),
            start=start,
            goal=np.array(DEMO_GOAL),
            obstacles=obs,
            dt=0.1,
            limits=lim,
            robot_radius=1.0,
        )
        total, _ = total_cost(critics, ctx)
        ok = np.all(ctx.gaps > 0, axis=1)
        return int(np.argmin(np.where(ok, total, np.inf)))

    rows += _smoothness_course(quick)
    rows += _disc_course(quick)

    reps = 5 if quick else int(getattr(args, "repeats", 30))
    from chainscout.simulation.benchmarking import time_calls

    bt = time_calls(batch, reps, warmup=2)
    rows.append(
        result("mppi-size", "step_ms_median", float(np.median(bt)) * 1e3, "ms", target=20.0)
    )
    rows.append(result("mppi-size", "samples", n, "samples"))
    rows.append(result("mppi-size", "rollout_steps", t, "steps"))
    return rows
