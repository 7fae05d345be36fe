"""Seeded closed-loop missions on small worlds: status, safety, chain invariant, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.simulation.mission import Mission
from chainscout.simulation.scenario import scenario_from_dict

# Coverage measured on these worlds (seed 0): 0.988 (open room, goal reached) and 0.991
# (short sight, chain limit); the bounds leave a margin for platform round-off in ray casting.
OPEN_COVERAGE_MIN = 0.9
CHAIN_COVERAGE_MIN = 0.9


def open_room(**over):
    base = {
        "name": "open-room",
        "map": {"kind": "random", "rows": 40, "cols": 40, "coverage": 0.0, "seed": 1},
        "team": {"n_robots": 3, "radius": 0.12, "spacing": 0.5},
        "lidar": {"max_range": 3.0, "beams": 90},
        "dynamic": {"count": 1, "radius": 0.12, "speed": 0.2},
        "chain": {"entered_distance": 0.5, "theta_view": 3.0, "d_robot": 8.0},
        "sim": {"max_time": 40.0, "seed": 0, "settle_time": 2.0},
        "output": {"frame_every_steps": 10},
    }
    for k, v in over.items():
        base[k] = {**base.get(k, {}), **v}
    return scenario_from_dict(base)


def run(sc, **kw):
    m = Mission(sc, **kw)
    m.reset()
    return m, m.run()


def assert_safe_and_chained(m, s):
    assert s["collisions"] == 0, s["collisions_by_kind"]
    assert all(r["min_clearance_m"] > 0 for r in s["robots"])
    # every monitor keeps line of sight (true map) and view of its predecessor at every step
    for k, row in enumerate(m.link_log):
        for i, ok in enumerate(row, start=1):
            if ok is not None and m.roles[k][i] == "monitor":
                assert ok, f"link {i - 1}->{i} broken at t = {m.times[k]:.1f} s"
    assert s["los_link_fraction"] == 1.0


@pytest.fixture(scope="module")
def open_run():
    return run(open_room())


def test_open_room_reaches_goal_and_deploys(open_run):
    m, s = open_run
    assert s["status"] == "reached"
    assert s["monitors"] == [0, 1, 2]
    assert s["chain_events"][0]["reason"] == "tail-trigger"
    assert s["sim_time_s"] < 40.0
    assert_safe_and_chained(m, s)
    assert s["coverage_fraction"] >= OPEN_COVERAGE_MIN
    assert s["explored_fraction"] > 0.5
    assert s["ekf_error_rms_m"] < 0.1
    assert s["formation_error_rms_m"] < 0.5
    assert len(s["robots"]) == 3 and s["robots"][2]["path_length_m"] > 3.0


def test_same_seed_same_summary(open_run):
    _, s1 = open_run
    _, s2 = run(open_room())
    drop = ("wall_time_s", "realtime_factor", "planning_time_s", "control_time_s")
    a = {k: v for k, v in s1.items() if k not in drop}
    b = {k: v for k, v in s2.items() if k not in drop}
    assert a == b


@pytest.mark.parametrize("explore_in_reach", [False, True])
def test_short_sight_limits_the_chain(explore_in_reach):
    sc = open_room(
        chain={
            "d_robot": 1.3,
            "distance_margin": 0.1,
            "reach_margin": 0.1,
            "placement": "link",
            "explore_in_reach": explore_in_reach,
        },
        dynamic={"count": 0},
        sim={"max_time": 40.0},
    )
    m, s = run(sc, localisation="truth")
    if explore_in_reach:
        # the leader, held at the end of its link, explores what the link reaches, then stands
        assert s["status"] == "explored-in-reach"
        assert s["chain_events"][-1]["reason"] == "exploration-ended"
        assert s["deployment"]["leader_holds"] >= 1
    else:
        assert s["status"] == "chain-limit"
        assert s["chain_events"][-1]["reason"] == "chain-limit"
    assert_safe_and_chained(m, s)
    P = np.array([r["final_pose"] for r in s["robots"]])
    gaps = np.hypot(*np.diff(P[:, :2], axis=0).T)
    assert np.all(gaps < 1.3)
    assert s["coverage_fraction"] >= CHAIN_COVERAGE_MIN
    assert s["ekf_error_rms_m"] is None  # ablation: no filter ran


def test_gym_like_stepping():
    m = Mission(open_room(sim={"max_time": 1.0}))
    obs, info = m.reset(seed=3)
    assert obs["poses"].shape == (3, 3) and info["step"] == 0 and isinstance(info, dict)
    terminated = truncated = False
    k = 0
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = m.step()
        k += 1
    assert k == 10 and truncated and not terminated
    assert isinstance(info, dict) and info["status"] == "timeout"
    assert m.summary()["seed"] == 3
    # after the end, a step changes nothing
    _, reward, terminated, truncated, info2 = m.step()
    assert reward == 0.0 and truncated and info2["step"] == info["step"]


def test_gym_short_timeout_demo_is_truncated_not_terminated():
    from chainscout.simulation.scenario import resolve_scenario

    m = Mission(resolve_scenario("demo").with_overrides(sim={"max_time": 0.5}), record_frames=False)
    m.reset()
    flags = []
    while not (flags and any(flags[-1])):
        _, _, terminated, truncated, info = m.step()
        flags.append((terminated, truncated))
    assert flags[-1] == (False, True) and len(flags) == 5
    assert all(f == (False, False) for f in flags[:-1])
    assert info["status"] == "timeout" and m.run()["status"] == "timeout"


def test_gym_reward_sums_to_the_explored_fraction_gained():
    m = Mission(open_room(sim={"max_time": 2.0}), record_frames=False)
    _, info0 = m.reset()
    rewards = []
    done = False
    while not done:
        _, r, terminated, truncated, info = m.step()
        rewards.append(r)
        done = terminated or truncated
    assert sum(rewards) == pytest.approx(info["explored_fraction"] - info0["explored_fraction"])
    assert sum(rewards) > 0


def test_gym_terminated_when_the_chain_ends_the_mission():
    sc = open_room(
        dynamic={"count": 0},
        chain={"entered_distance": 30.0},
        sim={"stall_time": 1.5, "stall_distance": 50.0},
    )
    m = Mission(sc, localisation="truth", record_frames=False)
    m.reset()
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = m.step()
    assert terminated and not truncated and info["status"] == "chain-limit"


def test_gym_action_overrides_the_policy_and_bad_actions_are_typed_errors():
    from chainscout.core.types import Command
    from chainscout.simulation.mission import ActionError

    m = Mission(open_room(dynamic={"count": 0}), record_frames=False)
    obs0, _ = m.reset()
    stand = [Command.stop()] * m.n
    for _ in range(3):
        obs, *_ = m.step(stand)
    assert np.array_equal(obs["poses"], obs0["poses"])
    with pytest.raises(ActionError, match="one core.types.Command per robot"):
        m.step([Command.stop()])
    with pytest.raises(ActionError):
        m.step("forward")


def test_reset_options_override_sections():
    from chainscout.core.errors import ConfigError

    m = Mission(open_room(sim={"max_time": 1.0}), record_frames=False)
    m.reset(options={"control": {"localisation": "truth"}})
    assert m.scenario.control.localisation == "truth" and m.ekf == [None] * m.n
    with pytest.raises(ConfigError, match="nonsense: unknown section"):
        m.reset(options={"nonsense": {"x": 1}})


def test_mecanum_team_reaches_goal_without_collisions():
    m, s = run(open_room(team={"model": "mecanum"}, dynamic={"count": 0}))
    assert s["status"] == "reached"
    assert s["collisions"] == 0
    assert s["coverage_fraction"] >= OPEN_COVERAGE_MIN
    # the final chain holds: every monitor sees its successor once all stand
    assert all(m.link_log[-1])


def test_a_stalled_convoy_deploys_instead_of_timing_out():
    # progress measured against an unreachable 50 m: every 1.5 s counts as a stall, and each
    # stall turns the rearmost mover into a monitor, tail first, until the chain stands
    sc = open_room(
        dynamic={"count": 0},
        chain={"entered_distance": 30.0},
        sim={"stall_time": 1.5, "stall_distance": 50.0},
    )
    m, s = run(sc, localisation="truth", record_frames=False)
    assert s["status"] == "chain-limit"
    assert [e["reason"] for e in s["chain_events"]] == ["blocked"] * 3
    assert [e["robot"] for e in s["chain_events"]] == [0, 1, 2]
    assert s["stalls"] == 3
    assert s["sim_time_s"] == pytest.approx(4.5, abs=0.15)
    assert s["collisions"] == 0


def _demo(**sections) -> Mission:
    from chainscout.simulation.scenario import resolve_scenario

    m = Mission(resolve_scenario("demo").with_overrides(**sections), record_frames=False)
    m.reset()
    return m


def test_indifferent_discs_never_turn_back_and_yielding_ones_do():
    # seed 2: the robots, seeing the discs through their trackers, still come within a
    # yielding disc's gap (2 turns measured); an indifferent disc never turns for them
    yielding = _demo(sim={"max_time": 20.0, "seed": 2}, dynamic={"count": 3, "speed": 0.5})
    yielding.run()
    indifferent = _demo(
        sim={"max_time": 20.0, "seed": 2},
        dynamic={"count": 3, "speed": 0.5, "behaviour": "indifferent"},
    )
    indifferent.run()
    assert yielding.disc_yields > 0
    assert indifferent.disc_yields == 0


def test_truth_obstacles_hand_the_discs_to_the_controllers_and_keep_them_off_the_map():
    from chainscout.simulation.mission import policy

    m = _demo(control={"obstacles": "truth", "point_memory": True})
    for _ in range(5):
        m.step()
    obs = policy.obstacles(m, m.n - 1)
    discs = np.array([st.xy for st in m.world.disc_states])
    assert obs.n_discs == (m.n - 1) + len(discs)
    np.testing.assert_allclose(obs.centers[m.n - 1 :], discs)
    v = np.array([st.velocity for st in m.world.disc_states])
    np.testing.assert_allclose(obs.velocities[m.n - 1 :], v)
    # disc and teammate returns are removed from what is mapped
    from chainscout.simulation.lidar import STATIC_LABEL

    for s in m.scans_static:
        assert np.all(s.labels[s.hits] == STATIC_LABEL)


def test_a_lone_robot_on_the_static_route_reaches_the_goal():
    m = _demo(
        team={"n_robots": 1},
        chain={"deploy": False},
        exploration={"planner": "static"},
        control={"local": "pure-pursuit", "every_steps": 1},
        dynamic={"count": 0},
        sim={"max_time": 60.0},
    )
    s = m.run()
    assert s["status"] == "reached" and s["monitors"] == [0]
    assert s["collisions"] == 0
    goal_gap = float(np.hypot(*(m.world.pose(0).xy - m.goal_xy)))
    assert goal_gap <= m.scenario.exploration.goal_tolerance + 0.05
    # it drove the planned route, not a detour
    assert s["robots"][0]["path_length_m"] < 1.2 * m.route.length_m


def test_a_recovery_hold_ends_with_the_map_around_the_leader_forgotten_and_a_new_plan():
    """After the hold of a clear-and-replan recovery the occupied cells near the leader are
    unknown again, the planner starts afresh, and the next scans map the real walls back."""
    from chainscout.simulation.mission import Mission, policy
    from chainscout.simulation.scenario import resolve_scenario

    sc = resolve_scenario("demo").with_overrides(sim={"max_time": 5.0, "seed": 0})
    m = Mission(sc, record_frames=False)
    m.reset()
    for _ in range(20):
        m.step()
    lead = m.n - 1
    xy = m.world.pose(lead).xy
    rad = sc.exploration.recovery_radius

    def occupied_near(grid):
        rc = np.argwhere(grid.occupied_mask)
        return int(np.sum(np.hypot(*(grid.cell_to_world(rc) - xy).T) < rad - grid.resolution))

    before = occupied_near(m.known)
    assert before > 0
    m.planner_recoveries.append({"time_s": m.t, "status": "unreachable"})
    m._recover_at = m.t + 1.0
    policy.decide_leader(m)
    assert m._recover_at is not None  # still holding
    m._recover_at = m.t
    policy.decide_leader(m)
    assert m._recover_at is None and m.planner_recoveries[-1]["cells_forgotten"] >= before
    assert m.decision is not None  # planned afresh on the cleared map
    for _ in range(6):
        m.step()
    assert occupied_near(m.known) > 0  # the walls it sees are mapped again


def test_coverage_curve_sampled_every_second_ends_at_the_final_coverage(open_run):
    _, s = open_run
    c = np.array(s["coverage_curve"])
    assert c.shape[1] == 3 and len(c) >= 3
    t = c[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t[:-1]) == pytest.approx(1.0))
    assert t[-1] == pytest.approx(s["sim_time_s"])
    assert c[0, 1] == 0.0  # nobody stands at the start
    assert c[-1, 1] == pytest.approx(s["coverage_fraction"])
    assert np.all((c[:, 1:] >= 0) & (c[:, 1:] <= 1))
    assert c[-1, 2] > 0  # the monitors see part of the free known map
    t90 = s["coverage_t90_s"]
    assert t90 is not None and c[t == t90, 1][0] >= 0.9 * s["coverage_fraction"] - 1e-12
    assert np.all(c[t < t90, 1] < 0.9 * s["coverage_fraction"])
