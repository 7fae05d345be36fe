"""One seeded scenario per fault kind on the small ``demo`` map: each fault does what it says and
the team handles it (numbers from the mission, not from the fault module's own bookkeeping)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.se2 import relative
from chainscout.simulation.mission import Mission
from chainscout.simulation.mission import faults as mf
from chainscout.simulation.scenario import resolve_scenario


def _mission(events, max_time: float, seed: int = 0, **sections) -> Mission:
    sc = resolve_scenario("demo").with_overrides(
        faults={"events": events}, sim={"max_time": max_time, "seed": seed}, **sections
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    return m


def test_robot_loss_of_the_tail_is_noticed_and_the_chain_repaired():
    m = _mission(
        [{"kind": "robot-loss", "robots": 0, "start": 0.0, "end": ".inf", "once_monitor": True}],
        30.0,
    )
    lost_at, pose = None, None
    while not m.done:
        m.step()
        if lost_at is None and 0 in m.lost:
            lost_at, pose = m.t, m.world.pose(0).as_array()
    s = m.summary()
    ev = s["faults"][0]
    assert lost_at is not None and ev["begun_s"] == pytest.approx(lost_at)
    # it stood dead from then on, and its scans stopped reaching the map
    np.testing.assert_allclose(m.world.pose(0).as_array(), pose, atol=1e-12)
    # noticed after the documented window of silence, not before
    window = m.scenario.faults.lost_window
    # (heard last at the step before the loss)
    assert window - m.dt - 1e-9 <= ev["noticed_s"] - ev["begun_s"] <= window + 0.25
    assert s["chain_repairs"]["count"] >= 1
    rep = ev["repair"]
    assert rep["robots"][0] == 1 and rep["time_to_repair_s"] > 0
    # robot 1 took the tail's place: the chain no longer holds robot 0 and every link holds
    assert 0 not in m.chain.order and m.chain.order[0] == 1
    assert math.hypot(*(m.world.pose(1).xy - pose[:2])) < m.scenario.chain.d_robot
    assert m.link_log[-1] and all(ok is None or ok for ok in m.link_log[-1])
    assert s["contacts_active"] == 0


def test_link_loss_makes_the_estimate_stale_and_it_recovers_after():
    # the column (control.formation: trail): the cut and the re-acquisition are staged on
    # the demo's convoy in single file, robot 1 seeing robots 0 and 2 at the recorded times
    m = _mission(
        [{"kind": "link-loss", "robots": [1, 2], "start": 4.0, "end": 9.0}],
        14.0,
        control={"formation": "trail"},
    )
    trace, stale, nees = [], [], []
    while not m.done:
        m.step()
        f = m.ekf[1].filters[2]
        trace.append((m.t, float(f.P[0, 0] + f.P[1, 1])))
        stale.append((m.t, m.stale_now[1]))
        P = m.true_poses()
        e = relative(P[1], P[2]) - np.asarray(f.x)
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        nees.append((m.t, float(e @ np.linalg.solve(f.P, e))))
    during = [tr for t, tr in trace if 4.5 <= t < 9.0]
    before = [tr for t, tr in trace if t < 4.0]
    # no update: the covariance grows through the cut, far beyond what detections keep
    assert min(during[-5:]) > 100 * max(before) and np.all(np.diff(during) > 0)
    assert all(s for t, s in stale if 6.5 <= t < 9.0)
    assert not any(s for t, s in stale if t < 4.0)
    ev = m.summary()["faults"][0]
    assert ev["stale_during"] and ev["nees_back_s"] is not None and ev["nees_back_s"] <= 5.0
    # the NEES (recomputed here from the truth) is in bound for a whole second from then on
    t_back = 9.0 + ev["nees_back_s"]
    second = [v for t, v in nees if t_back - 1e-9 <= t <= t_back + 1.0]
    assert len(second) >= 10 and max(second) <= mf.NEES_BOUND
    # while cut, the grown covariance kept the estimate consistent too
    assert max(v for t, v in nees if 4.0 <= t < 9.0) <= mf.NEES_BOUND
    assert not any(s for t, s in stale if t_back <= t <= t_back + 1.0)


def _trace_around_return(backlog: float):
    sc = resolve_scenario("demo").with_overrides(
        faults={
            "events": [{"kind": "link-loss", "robots": [1, 2], "start": 4.0, "end": 9.0}],
            "backlog": backlog,
        },
        sim={"max_time": 10.0, "seed": 0},
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    out = {}
    while not m.done:
        m.step()
        f = m.ekf[1].filters[2]
        P = m.true_poses()
        e = relative(P[1], P[2]) - np.asarray(f.x)
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        out[round(m.t, 3)] = (float(f.P[0, 0] + f.P[1, 1]), float(e @ np.linalg.solve(f.P, e)))
    return out, m.summary()["faults"][0]


def test_link_loss_backlog_predicts_the_cut_again_when_the_link_returns():
    kept, ev = _trace_around_return(30.0)
    none, ev0 = _trace_around_return(0.0)
    cut_end = kept[8.9][0]
    assert none[8.9][0] == pytest.approx(cut_end)  # the same cut either way
    # with the odometry of the cut, the step after the return has an ordinary prior: a small
    # fraction of the cut's grown covariance, and consistent with the truth
    assert kept[9.0][0] < 0.05 * cut_end and kept[9.0][1] <= mf.NEES_BOUND
    # (a mutual pair seen at the return may still update the replayed prior: "reacquired"
    # then counts an update, not a restart, which the small prior above shows)
    assert ev["backlog_replayed"] == 1
    # without it the filter, as wide as the cut left it, restarts from a mutual detection
    assert "backlog_replayed" not in ev0 and ev0["reacquired"] == 1


def test_after_a_replayed_cut_a_wide_prior_waits_for_a_mutual_detection():
    # tuning seed 260, link 2-3 cut from 3 to 13 s: the replayed prior is some decimetres wide
    # when the link returns, and the first scan after it shows robot 1 beside robot 3. Taken by
    # the ordinary association, that detection put the estimate 0.8 m off (NEES above 2000)
    # for more than 5 s; kept in re-acquisition, the filter waits for a mutual detection
    from chainscout.simulation.experiments.faults import fault_scenario

    sc = fault_scenario("paper-150-dynamic", 260, {"method": "link-loss", "faults.robot": 2})
    m = Mission(sc, record_frames=False)
    m.reset()
    wide = None
    while not m.done and m.t < 18.5:
        m.step()
        f = m.ekf[2].filters[3]
        if wide is None and m.t >= 13.0 - 1e-9:
            wide = float(f.P[0, 0] + f.P[1, 1])
            assert wide > m.scenario.faults.stale_trace and 2 in m._recovering
    e = m.fault_log[0]
    assert e["counts"]["backlog_replayed"] == 1 and e["counts"]["reacquired"] == 1
    after = [v for t, v, _ in m.nees_log[2] if e["ended_s"] <= t <= e["ended_s"] + 5.0]
    assert len(after) >= 45 and max(after) <= mf.NEES_BOUND
    out = mf._link_loss_outcome(m, e["event"], e)
    assert out["nees_back_s"] == 0.0 and out["fresh_back_s"] <= 5.0


def test_a_mission_does_not_end_while_a_cut_link_is_down_or_just_back():
    # without faults the demo's team all stands at 18.4 s; a cut from 12 to 24 s holds the
    # end until LINK_SETTLE_S after the return, so the recovery is measured
    m = _mission([{"kind": "link-loss", "robots": [2, 3], "start": 12.0, "end": 24.0}], 120.0)
    s = m.run()
    ev = s["faults"][0]
    assert s["status"] == "chain-limit" and ev["ended_s"] == pytest.approx(24.0)
    assert s["sim_time_s"] == pytest.approx(24.0 + mf.LINK_SETTLE_S, abs=m.dt + 1e-9)
    assert ev["stale_during"] and ev["nees_back_s"] is not None and ev["nees_back_s"] <= 5.0
    # a cut without end does not hold the mission: it ends by the chain's own rules (at 39.8 s
    # here: the robot behind the lost link deploys differently), not at the time limit
    m = _mission([{"kind": "link-loss", "robots": [2, 3], "start": 12.0, "end": ".inf"}], 120.0)
    s = m.run()
    assert s["status"] == "chain-limit" and s["sim_time_s"] < 60.0
    assert s["faults"][0]["ended_s"] is None


def test_lidar_dropout_never_puts_nan_in_the_map_or_the_controllers():
    m = _mission(
        [{"kind": "lidar-dropout", "robots": 3, "start": 0.5, "end": 10.0, "nan_inf": 0.05}], 8.0
    )
    from chainscout.simulation.mission import policy

    n_points = 0
    while not m.done:
        m.step()
        s = m.scans[3]
        assert np.all(np.isfinite(s.ranges))
        if m.t >= 0.7:
            # the failing LiDAR is suspect: its no-returns are dropped, so nothing clears space
            # along a beam that did not return
            assert s.hits.all()
            assert len(s.ranges) < m.scenario.lidar.beams * 0.7 + 1
        pts = policy.obstacles(m, 3).points
        assert np.all(np.isfinite(pts))
        n_points += len(pts)
    ev = m.summary()["faults"][0]
    assert ev["ranges_nan_inf"] > 0 and ev["spurious_no_returns"] > 0 and ev["beams_missing"] > 0
    assert np.all(np.isfinite(m.mapper.log_odds))
    assert n_points > 0
    assert m.summary()["contacts_active"] == 0


def test_sanitise_drops_nan_inf_and_a_suspect_lidars_no_returns():
    from chainscout.core.types import LidarScan, Pose2D

    m = _mission([], 1.0)
    r = np.array([1.0, np.nan, 2.0, np.inf, 3.0, 3.0])
    hits = np.array([True, True, True, True, False, True])
    s = LidarScan(r, np.linspace(-1, 1, 6), hits, Pose2D(0, 0, 0), 3.0, 0.0)
    out = mf.sanitise(m, 0, s)
    # NaN and inf gone; the no-return (index 4) is dropped too, as the LiDAR is now suspect
    np.testing.assert_array_equal(out.ranges, [1.0, 2.0, 3.0])
    clean = LidarScan(np.array([1.0, 3.0]), np.zeros(2), np.array([True, False]), s.pose, 3.0)
    assert len(mf.sanitise(m, 0, clean).ranges) == 1  # still suspect
    m.t += m.scenario.faults.suspect_window + 0.1
    assert mf.sanitise(m, 0, clean) is clean  # healthy again: unchanged


def test_odometry_slip_biases_the_filter_that_uses_that_odometry():
    ev = {"kind": "odometry-slip", "robots": 2, "start": 1.0, "end": 6.0, "scale": 0.5}
    slipped = _mission([{**ev, "bias_omega": 0.3}], 6.0, control={"detect_every": 1000})
    clean = _mission([], 6.0, control={"detect_every": 1000})
    for m in (slipped, clean):
        while not m.done:
            m.step()
    # without detections only odometry moves the estimates: a slipping robot 2 corrupts the
    # estimates that use its odometry (robot 1's of robot 2, robot 2's of robot 3)
    err = [
        np.hypot(*(m.ekf[1].estimates()[2].pose[:2] - relative(*m.true_poses()[[1, 2]])[:2]))
        for m in (slipped, clean)
    ]
    assert err[0] > 3 * err[1] and err[0] > 0.05


def test_solver_failure_counts_one_fallback_per_control_tick():
    m = _mission([{"kind": "solver-failure", "robots": 3, "start": 1.0, "end": 3.0}], 4.0)
    ticks = 0
    every = m.scenario.control.every_steps
    while not m.done:
        k = m.k + 1
        m.step()
        t_tick = k * m.dt
        ran = (k - 1) % every == 0 and not m.chain.is_monitor(3) and not m._waiting[3]
        if ran and 1.0 - 1e-9 <= t_tick < 3.0 - 1e-9:
            ticks += 1
    s = m.summary()
    assert ticks > 5
    assert s["fallbacks"] == ticks == s["faults"][0]["fallbacks"]
    assert s["local_controller_status"].get(mf.FAILED, 0) == ticks


def test_solver_failure_makes_the_nmpc_fall_back():
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles, Reference, make_controller
    from chainscout.simulation.scenario import TeamConfig

    ctrl = make_controller("mpc", TeamConfig().limits())
    state, ref = State(Pose2D(0, 0, 0)), Reference(goal=np.array([2.0, 0.0]))
    obs = Obstacles(points=np.array([[1.0, 1.0]]))
    assert ctrl.command(state, ref, obs).status == "ok"
    ctrl.inject_failure = True
    res = ctrl.command(state, ref, obs)
    assert res.status == "fallback-dwa" and res.info["return_status"] == "injected failure"
    assert res.command.v > 0


def test_stall_holds_the_robot_and_the_run_goes_on():
    # seed 6: robot 0 is near enough behind the stalled robot to wait for it
    m = _mission([{"kind": "stall", "robots": 1, "start": 2.0, "end": 7.0}], 16.0, seed=6)
    at = {}
    while not m.done:
        m.step()
        if 2.05 <= m.t < 7.0 - 1e-9:
            at.setdefault("start", m.world.pose(1).as_array())
            np.testing.assert_allclose(m.world.pose(1).as_array(), at["start"], atol=1e-12)
            assert m.world.robots[1].v == 0.0
    s = m.summary()
    moved_after = s["robots"][1]["path_length_m"]
    assert s["faults"][0]["ended_s"] == pytest.approx(7.0)
    assert moved_after > 0 and s["contacts_active"] == 0
    # the convoy noticed: the robots behind and in front waited or deployed
    assert s["control_modes"]["wait"] > 0 or s["stalls"] > 0


def test_faults_experiment_runner_and_findings():
    from chainscout.simulation.experiments import experiment
    from chainscout.simulation.experiments.faults import faults_findings, run_faults

    assert experiment("faults").first_seed == 1000
    row = run_faults("demo", 3, {"method": "link-loss", "sim.max_time": 8.0})
    assert row["crash"] == 0 and row["outputs_complete"] and row["stale_during"] is True
    assert row["method"] == "link-loss" and row["status"] == "timeout"
    rows = [
        {"variant.method": "none", "seed": 1, "status": "reached", "crash": 0},
        {"variant.method": "none", "seed": 2, "status": "timeout", "crash": 0},
        {"variant.method": "lidar-dropout", "seed": 1, "status": "reached", "crash": 0},
        {"variant.method": "lidar-dropout", "seed": 2, "status": "reached", "crash": 0},
        {"variant.method": "robot-loss", "seed": 1, "status": "chain-limit", "crash": 0,
         "fault_begun": True, "noticed_after_s": 3.0, "links_restored": True,
         "time_to_restore_s": 12.0},
        {"variant.method": "robot-loss", "seed": 2, "status": "crash", "crash": 1},
    ]  # fmt: skip
    table = faults_findings(rows)
    assert (
        "| lidar-dropout | 2 | 0 | reached 2 | 0 | goal status as without the fault 1/2 |" in table
    )
    assert "| robot-loss | 2 | 1 |" in table and "links restored 1/1" in table
    assert "median 12.0 s, max 12.0 s" in table


def test_a_repairer_against_a_wall_turns_away_and_goes_on():
    """A repairer whose step towards its path is refused by the last one-step check (a wall
    point just ahead of it) turns on the spot until a step leads away from the wall, instead of
    standing with the refused command's nil turn rate until the give-up rule stops it."""
    from chainscout.core.kinematics import step as kin_step
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles
    from chainscout.simulation.mission import policy

    # seed 6: the repair path bends, so a heading exists that leaves the wall and follows it
    # (on seeds where the path doubles back behind the wall point no such heading exists)
    m = _mission(
        [{"kind": "robot-loss", "robots": 0, "start": 0.0, "end": ".inf", "once_monitor": True}],
        30.0,
        seed=6,
    )
    while not m.done and not mf.repairing(m, 1):
        m.step()
    assert mf.repairing(m, 1)
    pose = m.world.pose(1)
    path = m._repair["path"]
    # face the path's next vertices, and put a wall point just ahead of the robot
    ahead = path[min(3, len(path) - 1)] - pose.xy
    th = math.atan2(ahead[1], ahead[0])
    m.world.set_state(1, State(Pose2D(pose.x, pose.y, th)))
    r = m.scenario.team.radius
    wall = pose.xy + (r + 0.02) * np.array([math.cos(th), math.sin(th)])
    obs = Obstacles(
        points=wall[None], centers=np.empty((0, 2)), velocities=np.empty((0, 2)), radii=np.empty(0)
    )
    cmd = mf.repair_command(m, 1, obs)
    assert cmd.v > 0 and policy.brake(m, 1, cmd, obs).v == 0.0  # the step is refused
    p = m.world.pose(1).as_array()
    for k in range(40):  # at most 4 s of turning on the spot
        m.world.set_state(1, State(Pose2D(*p), 0.0, m.cmds[1].omega if k else 0.0))
        out = policy.brake(m, 1, mf.repair_command(m, 1, obs), obs)
        if out.v > 0:
            break
        turn = mf.escape_turn(m, 1, obs)
        assert turn.v == 0.0 and abs(turn.omega) > 0
        m.cmds[1] = turn
        p = kin_step(p, turn.as_array(), m.dt_control, m.limits.model)
    else:
        pytest.fail("the repairer never turned to a step the check lets through")
    # the step it takes now leads away from the wall point
    nxt = kin_step(p, out.as_array(), m.dt, m.limits.model)
    assert math.hypot(*(nxt[:2] - wall)) > math.hypot(*(p[:2] - wall))


def test_reacquisition_ignores_the_detections_other_links_explain():
    """After a cut, a pair of detections agreeing in range restarts the link's filter. The
    robots at the far ends (here robot 0 behind robot 1) are detected too and can make such a
    pair: those detections are explained by the healthy neighbouring link's estimate and are
    left out, and the detection of the robot across the cut link is kept."""
    from chainscout.core.se2 import relative
    from chainscout.estimation.detection import DetectorParams, detect_robots

    # the column (control.formation: trail): the cut and the re-acquisition are staged on
    # the demo's convoy in single file, robot 1 seeing robots 0 and 2 at the recorded times
    m = _mission(
        [{"kind": "link-loss", "robots": [1, 2], "start": 4.0, "end": 9.0}],
        14.0,
        control={"formation": "trail"},
    )
    while m.t < 9.05:
        m.step()
    sc = m.scenario
    det = DetectorParams(robot_radius=sc.team.radius, scan_range_sigma=sc.lidar.noise_std)
    dets = detect_robots(
        m.scans[1], det, grid=m.known, distance_field=m.known.distance_to_obstacles()
    )
    P = m.true_poses()
    behind, across = relative(P[1], P[0])[:2], relative(P[1], P[2])[:2]

    def near(d, xy):
        return math.hypot(*(np.asarray(d.centre) - xy)) < 0.2

    assert any(near(d, behind) for d in dets) and any(near(d, across) for d in dets)
    kept = mf._unexplained(m, 1, 2, dets)
    assert not any(near(d, behind) for d in kept)
    assert any(near(d, across) for d in kept)
    # robot 2's own far neighbour (robot 3) likewise, from link 2's filter
    dets2 = detect_robots(
        m.scans[2], det, grid=m.known, distance_field=m.known.distance_to_obstacles()
    )
    ahead = relative(P[2], P[3])[:2]
    kept2 = mf._unexplained(m, 2, 1, dets2)
    assert len(kept2) < len(dets2) and not any(near(d, ahead) for d in kept2)
    # a candidate pose is judged by the teammates beyond the link it puts on detections. Say
    # robot 1 also saw robot 3 (here robot 2 hides it): the true pose of robot 2 puts robot 3
    # on that detection; a pose turned by 90 degrees about robot 1 puts nobody anywhere and
    # leaves it unexplained, so reacquire refuses that pair
    from dataclasses import replace

    a = next(d for d in kept if near(d, across))
    b = next(d for d in kept2 if near(d, relative(P[2], P[1])[:2]))
    seen3 = replace(a, centre=relative(P[1], P[3])[:2])
    true = relative(P[1], P[2])
    n, left = mf._support(m, 1, true, (a, b), [a, seen3], [b])
    c, s_ = math.cos(math.pi / 2), math.sin(math.pi / 2)
    wrong = np.array(
        [c * true[0] - s_ * true[1], s_ * true[0] + c * true[1], true[2] + math.pi / 2]
    )
    n_w, left_w = mf._support(m, 1, wrong, (a, b), [a, seen3], [b])
    assert (n, left) == (1, 0) and (n_w, left_w) == (0, 1)


def test_a_repairer_without_progress_plans_afresh_before_it_gives_up():
    """5 s without coming 5 cm closer: the repairer first gets a fresh shortest way from where
    it stands (``REPAIR_REPLANS`` times), and only then stands where it is."""
    m = _mission(
        [{"kind": "robot-loss", "robots": 0, "start": 0.0, "end": ".inf", "once_monitor": True}],
        30.0,
    )
    while not m.done and not mf.repairing(m, 1):
        m.step()
    rep = m._repair
    goal = np.asarray(rep["goals"][rep["move"]])
    for k in range(mf.REPAIR_REPLANS):
        d = math.hypot(*(m.world.pose(1).xy - goal))
        rep["best"] = (d, m.t - 5.01)  # as if it had stood for 5 s
        mf.step_repair(m)
        assert mf.repairing(m, 1) and rep["replans"][1] == k + 1
        assert "gave_up" not in rep
        # the fresh way runs from where the robot stands to its goal
        np.testing.assert_allclose(rep["path"][-1], goal)
        assert math.hypot(*(rep["path"][0] - m.world.pose(1).xy)) < 0.2
    rep["best"] = (math.hypot(*(m.world.pose(1).xy - goal)), m.t - 5.01)
    mf.step_repair(m)
    assert rep.get("gave_up") == [1] and not mf.repairing(m, 1)


def test_teammates_closing_on_their_new_commands_both_turn_on_the_spot():
    """Each robot's own last check sees its teammates at their last velocities; the check on
    the new commands stops two robots that would both step into each other, and leaves a robot
    moving away alone."""
    from chainscout.core.types import Command, Pose2D, State
    from chainscout.simulation.mission import policy

    m = _mission([], 5.0)
    r = m.scenario.team.radius
    gap = 2 * r + 0.04  # clear now, within the brake margin after both step 0.3 m/s closer
    m.world.set_state(0, State(Pose2D(2.0, 2.0, 0.0)))
    m.world.set_state(1, State(Pose2D(2.0 + gap, 2.0, math.pi)))
    m.world.set_state(2, State(Pose2D(5.0, 2.0, 0.0)))
    m.cmds = [Command(0.3, 0.1, 0.0), Command(0.3, -0.2, 0.0), Command(0.4, 0.0, 0.0)]
    m.cmds += [Command.stop() for _ in range(m.n - 3)]
    policy.teammates_check(m)
    assert m.cmds[0].v == 0.0 and m.cmds[0].omega == 0.1  # turns on the spot
    assert m.cmds[1].v == 0.0 and m.cmds[1].omega == -0.2
    assert m.cmds[2].v == 0.4  # far from everyone
    # one backing away more slowly than the other comes: only the one closing is stopped
    m.cmds[0], m.cmds[1] = Command(0.3, 0.0, 0.0), Command(-0.1, 0.0, 0.0)
    policy.teammates_check(m)
    assert m.cmds[0].v == 0.0 and m.cmds[1].v == -0.1
    # one backing away as fast as the other comes keeps the gap: nothing to stop
    m.cmds[0], m.cmds[1] = Command(0.3, 0.0, 0.0), Command(-0.3, 0.0, 0.0)
    policy.teammates_check(m)
    assert m.cmds[0].v == 0.3 and m.cmds[1].v == -0.3


def test_a_lidar_missing_the_beams_towards_a_mapped_wall_still_keeps_clear_of_it():
    from chainscout.core.angles import wrap_angle
    from chainscout.core.types import Command, LidarScan, Pose2D, State
    from chainscout.planning.local import Obstacles
    from chainscout.simulation.mission import policy, sensing

    m = _mission([], 1.0)
    occ, grid = m.world.occupied, m.world.grid
    res = grid.resolution
    # a wall three cells high with free space at least six cells deep west of it
    r, c = next(
        (r, c)
        for r in range(5, occ.shape[0] - 5)
        for c in range(8, occ.shape[1] - 5)
        if occ[r, c] and occ[r - 1 : r + 2, c].all() and not occ[r - 3 : r + 4, c - 6 : c].any()
    )
    x, y = (float(v) for v in grid.cell_to_world(np.array([r, c - 2])))
    surface = float(grid.cell_to_world(np.array([r, c]))[0]) - res / 2 - x
    assert surface == pytest.approx(0.15)
    m.world.set_state(0, State(Pose2D(x, y, 0.0)))  # facing the wall, 3 cm clear of it
    sensing.sense(m, force=True)
    assert m.known.occupied_mask[r - 1 : r + 2, c].all()  # the full scan mapped it
    assert len(sensing.unseen_walls(m, 0, 1.0)) == 0  # a complete scan is trusted alone
    # the LiDAR now loses every beam within 1 rad of straight ahead
    s = m.scans[0]
    keep = np.abs(wrap_angle(s.angles)) > 1.0
    cut = LidarScan(s.ranges[keep], s.angles[keep], s.hits[keep], s.pose, s.max_range, s.time)
    m.scans[0], m.scans_static[0] = cut, sensing.mappable(m, cut, 0)
    m.scan_seq[0] += 1
    scan_only = m.scans_static[0].points_world()
    # the scan alone shows nothing of the wall straight ahead (its middle cell)
    face = (np.abs(scan_only[:, 1] - y) < res / 2) & (scan_only[:, 0] > x)
    assert not np.any(np.hypot(scan_only[face, 0] - x, scan_only[face, 1] - y) < 0.3)
    walls = sensing.unseen_walls(m, 0, 1.0)
    bearing = np.arctan2(walls[:, 1] - y, walls[:, 0] - x)
    half_beam = math.pi / m.scenario.lidar.beams
    assert len(walls) > 0 and np.all(np.abs(bearing) <= 1.0 + half_beam)
    # the wall's surface, not its cells' centres
    assert np.min(np.hypot(walls[:, 0] - x, walls[:, 1] - y)) == pytest.approx(surface, abs=1e-9)
    pts = policy.obstacle_points(m, 0)
    assert np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)) == pytest.approx(surface, abs=1e-9)
    # the step into the wall is refused; on the scan's returns alone it would be taken
    step = Command(0.4, 0.0, 0.0)
    assert policy.brake(m, 0, step, policy.obstacles(m, 0)).v == 0.0
    assert policy.brake(m, 0, step, Obstacles(points=scan_only)).v == 0.4
