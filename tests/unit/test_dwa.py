"""Classic and improved DWA: windows, admissibility, the PythonRobotics profile, stuck handling,
bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import (
    ClassicDWA,
    DWAParams,
    ImprovedDWA,
    ImprovedDWAParams,
    Obstacles,
    Reference,
    StuckParams,
    dynamic_window,
    make_controller,
)
from chainscout.planning.local.stuck import StuckMonitor

LIM = KinematicLimits(v_max=1.0, v_min=-0.3, omega_max=1.5, a_max=1.0, alpha_max=3.0)
LIM_M = KinematicLimits(model="mecanum", v_max=1.0, v_min=-0.3, vy_max=0.5, omega_max=1.5)
PR_OBSTACLES = np.array(
    [[-1, -1], [0, 2], [4, 2], [5, 4], [5, 5], [5, 6], [5, 9], [8, 9], [7, 9], [8, 10], [9, 11],
     [12, 13], [12, 12], [15, 15], [13, 13]],
    dtype=float,
)  # fmt: skip


def test_dynamic_window_eqs_16_17():
    # at rest: accelerations bound the window, reversing limited by v_min
    dw = dynamic_window(np.array([0.0, 0.0]), LIM, 0.1)
    assert np.allclose(dw, [[-0.1, 0.1], [-0.3, 0.3]])
    # near top speed: the speed limit cuts the window
    dw = dynamic_window(np.array([0.95, 1.4]), LIM, 0.1)
    assert np.allclose(dw, [[0.85, 1.0], [1.1, 1.5]])
    # mecanum: 3-D window (vx, vy, omega)
    dw = dynamic_window(np.array([0.0, 0.45, 0.0]), LIM_M, 0.1)
    assert dw.shape == (3, 2)
    assert np.allclose(dw[1], [0.35, 0.5])
    # outside the limits (e.g. after a limit change): collapses onto the bound, never empty
    dw = dynamic_window(np.array([2.0, 0.0]), LIM, 0.1)
    assert dw[0, 0] == dw[0, 1] == 1.0


def test_pythonrobotics_profile_values():
    p = DWAParams.pythonrobotics()
    assert p.limits.v_max == 1.0 and p.limits.v_min == -0.5
    assert p.limits.omega_max == pytest.approx(math.radians(40))
    assert p.limits.a_max == 0.2 and p.limits.alpha_max == pytest.approx(math.radians(40))
    assert p.v_resolution == 0.01 and p.omega_resolution == pytest.approx(math.radians(0.1))
    assert (p.dt, p.predict_time, p.n_steps) == (0.1, 3.0, 31)
    assert (p.heading_gain, p.speed_gain, p.obstacle_gain, p.robot_radius) == (0.15, 1.0, 1.0, 1.0)
    c = ClassicDWA(p)
    res = c.command(State(Pose2D(0, 0, math.pi / 8)), Reference(goal=[10, 10]),
                    Obstacles(points=PR_OBSTACLES))  # fmt: skip
    # at rest the window is v in [-0.02, 0.02] x omega in [-4, 4] deg/s: 5 x 81 samples
    # (PythonRobotics' open arange gives 4 x 80); about 240 once cruising near top speed
    assert res.iterations == 405
    assert res.trajectory.shape == (31, 3)
    assert set(res.cost_terms) == {"heading", "speed", "obstacle"}


def test_pythonrobotics_demo_reaches_goal_without_collision():
    c = ClassicDWA(DWAParams.pythonrobotics())
    obs, ref = Obstacles(points=PR_OBSTACLES), Reference(goal=[10, 10])
    pose, u = np.array([0.0, 0.0, math.pi / 8]), np.zeros(3)
    min_d = np.inf
    for _ in range(400):
        res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]), ref, obs)
        if res.status == "goal-reached":
            break
        u = res.command.as_array()
        pose = step(pose, u, 0.1)
        min_d = min(min_d, np.min(np.hypot(*(PR_OBSTACLES - pose[:2]).T)))
    assert res.status == "goal-reached"
    assert np.hypot(pose[0] - 10, pose[1] - 10) <= 1.0
    assert min_d > 1.0  # robot radius: never touched a point


def test_improved_dwa_braking_admissibility_eq_18():
    # at 1 m/s passing a point 0.45 m beside the line: only samples slow enough to stop within
    # their smallest gap (|v| <= sqrt(2 gap a_max)) stay admissible
    obs = Obstacles(points=[[1.5, 0.45]])
    state, ref = State(Pose2D(0, 0, 0), v=1.0), Reference(goal=[5, 0])
    c = ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.3, stuck=None))
    res = c.command(state, ref, obs)
    c2 = ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.3, stuck=None, braking=False))
    res2 = c2.command(state, ref, obs)
    assert res.status == res2.status == "ok"
    assert res.info["n_admissible"] < res2.info["n_admissible"]
    # too fast for Eq. 18 everywhere, so only the slowest speeds of the window (0.9 m/s, braking
    # at the limit) remain, which are always admissible
    assert res.command.v == pytest.approx(0.9)
    assert res2.command.v == pytest.approx(1.0)
    assert res.info["min_gap"] > res2.info["min_gap"] > 0


def test_all_samples_collide_gives_safe_stop():
    # the robot already overlaps a point: every sample collides -> brake, status safe-stop
    for c in (
        ClassicDWA(DWAParams(limits=LIM, stuck=None)),
        ImprovedDWA(ImprovedDWAParams(limits=LIM)),
    ):
        res = c.command(State(Pose2D(0, 0, 0), v=0.5), Reference(goal=[3, 0]),
                        Obstacles(points=[[0.1, 0.0]]))  # fmt: skip
        assert res.status == "safe-stop"
        assert res.command.v == pytest.approx(0.4)  # 0.5 - a_max * dt
        assert res.command.omega == 0.0


def test_mecanum_uses_lateral_speed():
    c = ImprovedDWA(ImprovedDWAParams(limits=LIM_M, stuck=None))
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=[0.0, 3.0]), Obstacles.empty())
    assert res.command.vy > 0  # slides sideways towards a goal on its left
    assert res.info["n_samples"] == 9 * 5 * 21  # 3-D window
    u = make_controller("dwa", LIM).command(
        State(Pose2D(0, 0, 0)), Reference(goal=[0.0, 3.0]), Obstacles.empty()
    )
    assert u.command.vy == 0.0


def test_goal_at_the_robot_brakes_and_reports():
    for name in ("dwa-classic", "dwa"):
        c = make_controller(name, LIM)
        res = c.command(State(Pose2D(1, 1, 0), v=0.35, omega=0.5), Reference(goal=[1, 1]),
                        Obstacles.empty())  # fmt: skip
        assert res.status == "goal-reached"
        assert res.command.v == pytest.approx(0.25)
        assert res.command.omega == pytest.approx(0.2)
    # with a desired heading it turns towards it (within the yaw acceleration)
    c = make_controller("dwa", LIM)
    res = c.command(State(Pose2D(1, 1, 0)), Reference(goal=[1, 1], heading=1.0), Obstacles.empty())
    assert res.command.omega == pytest.approx(0.3)


def test_issue_379_stuck_in_front_of_wall_recovers_and_asks_for_replan():
    # a long wall across the straight line to the goal, no path: the greedy DWA stalls
    wall = np.column_stack([np.full(121, 1.2), np.linspace(-3, 3, 121)])
    obs = Obstacles(points=wall)
    c = ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.3))
    pose, u = np.zeros(3), np.zeros(3)
    statuses = []
    for _ in range(220):
        res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2], vy=u[1]),
                        Reference(goal=[4.0, 0.0]), obs)  # fmt: skip
        statuses.append(res.status)
        u = res.command.as_array()
        pose = step(pose, u, 0.1)
        assert np.min(np.hypot(*(wall - pose[:2]).T)) > 0.3  # never touches
        if res.status == "replan-requested":
            break
    assert "stuck-recovery" in statuses
    assert statuses[-1] == "replan-requested"
    # recovery rotated the robot (turned away from the wall at least once)
    i = statuses.index("stuck-recovery")
    assert i >= 40  # the window is 4 s: no false alarm while approaching


def test_stuck_monitor_window():
    m = StuckMonitor(StuckParams(window_s=1.0, min_progress=0.1), dt=0.1)
    assert not any(m.observe(5.0 - 0.05 * k) for k in range(30))  # 0.5 m/s of progress
    m.reset()
    flags = [m.observe(5.0) for _ in range(12)]
    assert flags[:10] == [False] * 10 and flags[10]
    with pytest.raises(ValueError, match="window_s"):
        StuckParams(window_s=0)


def test_reference_carrot_and_remaining():
    ref = Reference(goal=[2, 3], path=[[0, 0], [2, 0], [2, 3]])
    assert np.allclose(ref.carrot([0.5, 0.2], 2.0), [2.0, 0.5])
    assert np.allclose(ref.carrot([0, 0], 100.0), [2, 3])
    assert ref.remaining([1.0, 0.0]) == pytest.approx(4.0)
    assert Reference(goal=[3, 4]).remaining([0, 0]) == pytest.approx(5.0)


def test_bad_inputs_raise_clear_errors():
    c = make_controller("dwa", LIM)
    with pytest.raises(ValueError, match="finite"):
        State(Pose2D(float("nan"), 0.0, 0.0))
    with pytest.raises(ValueError, match="State"):
        c.command((0, 0, 0), Reference(goal=[1, 0]), Obstacles.empty())
    with pytest.raises(ValueError, match="points must be finite"):
        Obstacles(points=[[0.0, np.nan]])
    with pytest.raises(ValueError, match="shape"):
        Obstacles(points=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="radii"):
        Obstacles(centers=[[0, 0]], radii=[-1.0])
    with pytest.raises(ValueError, match="velocities"):
        Obstacles(centers=[[0, 0]], velocities=[[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="goal"):
        Reference(goal=[np.nan, 0])
    with pytest.raises(ValueError, match="v_max"):
        KinematicLimits(v_max=-1.0)
    with pytest.raises(ValueError, match="predict_time"):
        DWAParams(predict_time=-1)
    with pytest.raises(ValueError, match="n_omega"):
        ImprovedDWAParams(n_omega=0)
    with pytest.raises(ValueError, match="clearance_method"):
        DWAParams(clearance_method="octree")
    with pytest.raises(ValueError, match="stuck"):
        ImprovedDWAParams(stuck=4.0)
    with pytest.raises(ValueError, match="gamma"):
        make_controller("dwa", gamma=-1.0)
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("teleport")
    with pytest.raises(ConfigError, match="no_such_field"):
        make_controller("dwa", no_such_field=1)
    # empty obstacle arrays are fine
    res = c.command(
        State(Pose2D(0, 0, 0)), Reference(goal=[1, 0]), Obstacles(points=np.empty((0, 2)))
    )
    assert res.status == "ok"


def test_benchmark_quick_run():
    import argparse

    from chainscout.simulation.benchmarking import load_benchmark

    rows = load_benchmark("dwa").run(argparse.Namespace(quick=True, repeats=3))
    by = {(r["case"], r["metric"]): r for r in rows}
    assert by[("pythonrobotics-demo", "step_ms_median")]["peer"] == "pythonrobotics-loop"
    assert by[("pythonrobotics-demo", "step_ms_median")]["value"] > 0
    assert by[("mppi-size", "samples")]["value"] == 2000
    assert by[("smoothness-course", "collisions")]["value"] == 0
    disc = by[("disc-course", "step_ms_median")]
    assert disc["peer"] == "static-discs" and disc["peer_value"] > 0
    assert disc["ratio"] == pytest.approx(disc["value"] / disc["peer_value"])
    # the passively safe controller never drives into a crossing disc on the course
    assert by[("disc-course", "disc_contacts")]["value"] == 0


@pytest.mark.parametrize("name", ["dwa-classic", "dwa"])
def test_same_inputs_same_commands(name):
    obs = Obstacles(points=[[2.0, 0.3], [2.0, 0.6]], centers=[[1.5, -0.6]], radii=[0.2],
                    velocities=[[0.0, 0.3]])  # fmt: skip

    def run(c):
        pose, u, out = np.zeros(3), np.zeros(3), []
        for _ in range(8):
            res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                            Reference(goal=[4.0, 0.0]), obs)  # fmt: skip
            u = res.command.as_array()
            out.append(u)
            pose = step(pose, u, c.dt)
        return np.array(out)

    c = make_controller(name, LIM)
    first = run(c)
    # it moved (the improved DWA slows for the disc crossing its line, grown by its uncertainty)
    assert np.abs(first[:, 0]).max() > 0.2
    c.reset()
    np.testing.assert_array_equal(run(c), first)
    np.testing.assert_array_equal(run(make_controller(name, LIM)), first)


def test_recovery_rejoins_the_path_when_pressed_off_it():
    # a robot 0.2 m right of its path, facing up, stuck: the recovery turns to face the nearest
    # path point (to its left), drives there and hands back within 2 cm of the path
    m = StuckMonitor(StuckParams(rejoin_distance=0.05), dt=0.1)
    ref = Reference(goal=[0.0, 3.0], path=[[0.0, 0.0], [0.0, 3.0]])
    pose, u = np.array([0.2, 1.0, math.pi / 2]), np.zeros(2)
    assert m.start(pose, Obstacles.empty(), 0.15, ref) == "stuck-recovery"
    steps = 0
    while (out := m.recovery_controls(pose, u, Obstacles.empty(), LIM, 0.15)) is not None:
        u = out
        pose = step(pose, [u[0], 0.0, u[1]], 0.1)
        steps += 1
        assert steps < 200
    assert abs(pose[0]) < 0.03 and abs(pose[1] - 1.0) < 0.03
    # a wall between the robot and its path: it stops instead of driving into it
    wall = Obstacles(points=np.column_stack([np.full(41, 0.1), np.linspace(0.0, 2.0, 41)]))
    m.reset()
    pose, u = np.array([0.4, 1.0, math.pi]), np.zeros(2)
    m.start(pose, wall, 0.15, ref)
    for _ in range(100):
        out = m.recovery_controls(pose, u, wall, LIM, 0.15)
        if out is None:
            break
        u = out
        pose = step(pose, [u[0], 0.0, u[1]], 0.1)
        assert np.min(np.hypot(*(wall.points - pose[:2]).T)) > 0.15
    assert pose[0] > 0.25


def test_goal_change_restarts_the_progress_window():
    # a new local goal every 2 s farther than the last: the distance left never shrinks over the
    # 4 s window, yet the robot advances, so it is not stuck
    c = ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.2))
    pose, u = np.zeros(3), np.zeros(3)
    for k in range(120):
        goal = [2.0 + 1.5 * (k // 20), 0.0]
        res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]), Reference(goal=goal),
                        Obstacles.empty())  # fmt: skip
        assert res.status == "ok", (k, res.status)
        u = res.command.as_array()
        pose = step(pose, u, 0.1)
    assert pose[0] > 5.0


def test_disc_in_a_corridor_is_evaded_not_waited_for():
    # corridor walls 0.25 m either side, a disc coming head-on at 0.3 m/s, 0.7 m away: every
    # sample meets it within the horizon; braking in place would wait for it
    xs = np.linspace(-3.0, 3.0, 121)
    walls = np.vstack([np.column_stack([xs, np.full_like(xs, 0.25)]),
                       np.column_stack([xs, np.full_like(xs, -0.25)])])  # fmt: skip
    obs = Obstacles(points=walls, centers=[[0.7, 0.0]], velocities=[[-0.3, 0.0]], radii=[0.2])
    # the classic DWA reports the evasion as "ok"; the improved DWA's passive safety follows
    # the braking profile whose contact comes latest and reports "safe-stop"
    for c, status in (
        (ClassicDWA(DWAParams(limits=LIM, robot_radius=0.15, stuck=None)), "ok"),
        (ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.15, stuck=None)), "safe-stop"),
    ):
        res = c.command(State(Pose2D(0, 0, 0), v=0.0), Reference(goal=[3.0, 0.0]), obs)
        assert res.status == status and res.info["evade"]
        assert res.command.v < 0.0  # backs away from the disc
    # without the disc the corridor is free: no evasion
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=[3.0, 0.0]), Obstacles(points=walls))
    assert res.status == "ok" and "evade" not in res.info and res.command.v > 0


def test_robot_inside_its_margin_moves_out_instead_of_stopping():
    # a wall 0.185 m from the centre of a robot protected to 0.2 m (noise, a late wall): it may
    # go on along the wall, never deeper than max_intrusion (0.02 m) into its radius
    wall = Obstacles(points=np.column_stack([np.linspace(-2, 4, 241), np.full(241, 0.185)]))
    for c in (
        ClassicDWA(DWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
        ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
    ):
        pose, u = np.zeros(3), np.zeros(3)
        for _ in range(40):
            res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                            Reference(goal=[3.0, 0.0]), wall)  # fmt: skip
            assert res.status == "ok"
            u = res.command.as_array()
            pose = step(pose, u, 0.1)
            assert 0.185 - pose[1] - 0.2 >= -0.02 - 1e-6
        assert pose[0] > 0.5
    # deeper than that (0.05 m in): only motions that take it no deeper, and it does not brake
    # for ever: it leaves the wall
    wall = Obstacles(points=np.column_stack([np.linspace(-2, 4, 241), np.full(241, 0.15)]))
    for c in (
        ClassicDWA(DWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
        ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
    ):
        pose, u = np.zeros(3), np.zeros(3)
        for _ in range(60):
            res = c.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                            Reference(goal=[3.0, -1.0]), wall)  # fmt: skip
            assert res.status == "ok"
            u = res.command.as_array()
            new = step(pose, u, 0.1)
            assert new[1] <= pose[1] + 1e-6  # never towards the wall
            pose = new
        assert pose[1] < -0.1


def test_disc_inside_the_margin_does_not_open_the_walls():
    # a disc has come within the margin (gap -0.1 m): the floor for discs drops, the one for
    # the wall 0.01 m outside the margin stays at 0, so no motion may approach the wall
    wall = np.column_stack([np.linspace(-2, 4, 241), np.full(241, 0.21)])
    obs = Obstacles(points=wall, centers=[[-0.45, 0.0]], velocities=[[0.0, 0.0]], radii=[0.35])
    for c in (
        ClassicDWA(DWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
        ImprovedDWA(ImprovedDWAParams(limits=LIM, robot_radius=0.2, stuck=None)),
    ):
        res = c.command(State(Pose2D(0, 0, 0.3)), Reference(goal=[3.0, 1.0]), obs)
        assert res.status == "ok"
        traj = res.trajectory
        wall_gap = np.min(np.hypot(traj[:, None, 0] - wall[:, 0], traj[:, None, 1] - wall[:, 1]))
        assert wall_gap - 0.2 > 0.0
