"""A disc that bounces across the short corridor to the goal blocks it for good: the lone robot
waits behind it, then takes the long way round by the other corridor (the paper's change of
channel) and reaches the goal; without detours it is still waiting when the time is up."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.mapio import save_ros_map
from chainscout.simulation.mission import Mission
from chainscout.simulation.scenario import scenario_from_dict

RES = 0.05


@pytest.fixture(scope="module")
def loop_map(tmp_path_factory):
    occ = np.ones((70, 170), dtype=bool)  # 3.5 m x 8.5 m
    occ[40:56, 2:168] = False  # upper corridor y 2.0-2.8 m (0.8 m wide): the short way
    occ[6:26, 2:168] = False  # lower corridor y 0.3-1.3 m
    occ[6:56, 2:22] = False  # west link x 0.1-1.1 m
    occ[6:56, 148:168] = False  # east link x 7.4-8.4 m
    path = tmp_path_factory.mktemp("loop") / "loop.yaml"
    save_ros_map(OccupancyGrid.from_occupied(occ, RES, (0.0, 0.0, 0.0)), path)
    return path


@pytest.fixture(scope="module")
def dead_end_map(tmp_path_factory):
    """The loop with the lower corridor walled off at x 5.0-5.2 m: the way round is a dead end,
    which the robot cannot know before it sees the wall."""
    occ = np.ones((70, 170), dtype=bool)
    occ[40:56, 2:168] = False
    occ[6:26, 2:168] = False
    occ[6:56, 2:22] = False
    occ[6:56, 148:168] = False
    occ[6:26, 100:104] = True
    path = tmp_path_factory.mktemp("dead_end") / "dead_end.yaml"
    save_ros_map(OccupancyGrid.from_occupied(occ, RES, (0.0, 0.0, 0.0)), path)
    return path


def _mission(map_path, detour: bool, max_time: float = 90.0) -> Mission:
    sc = scenario_from_dict(
        {
            "map": {"kind": "file", "file": str(map_path), "start": [1.8, 2.4], "goal": [6.8, 2.4]},
            "chain": {"deploy": False},
            "lidar": {"max_range": 5.0, "beams": 180},
            "exploration": {"planner": "exploratory"},
            "team": {"n_robots": 1, "v_max": 0.5, "model": "mecanum", "v_min": -0.3},
            "control": {"local": "dwa", "every_steps": 1, "obstacles": "tracked"},
            "dynamic": {"count": 1, "speed": 0.3, "behaviour": "indifferent", "placement": "route"},
            "detour": {"enabled": detour, "block_time": 10.0},
            "sim": {"max_time": max_time, "seed": 3},
        }
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    # the disc bounces across the upper corridor half-way along it, for ever
    st = m.world.disc_states[0]
    st.xy = np.array([4.25, 2.4])
    st.velocity = np.array([0.0, 0.3])
    return m


def test_the_robot_takes_the_other_corridor_and_reaches_the_goal(loop_map):
    m = _mission(loop_map, detour=True)
    s = m.run()
    assert s["status"] == "reached"
    assert len(s["detours"]) >= 1
    d = s["detours"][0]
    assert d["centre"][0] == pytest.approx(4.25, abs=0.3)
    assert d["detour_m"] > d["blocked_m"] + 3.0  # the long way round
    # it went by the lower corridor and touched nothing
    ys = np.array([p[0][1] for p in m.states])
    assert ys.min() < 1.0
    assert m.collisions["dynamic"] == 0 and m.collisions["static"] == 0


def test_without_detours_the_robot_waits_behind_the_disc(loop_map):
    m = _mission(loop_map, detour=False)
    s = m.run()
    assert s["status"] == "timeout"
    assert s["detours"] == []
    x = np.array([p[0][0] for p in m.states])
    assert x.max() < 4.25  # never got past the disc


def test_a_detour_into_a_dead_end_is_given_up(dead_end_map):
    m = _mission(dead_end_map, detour=True, max_time=120.0)
    s = m.run()
    assert len(s["detours"]) >= 1
    first = s["detours"][0]
    # the zone closed the last way once the wall was seen: lifted, and the leader did not give
    # the goal up, it went back behind the disc
    assert first["lifted"] == "no way around"
    assert s["status"] != "unreachable"
    xy = np.array([p[0][:2] for p in m.states])
    assert xy[:, 1].min() < 1.0  # it did go round into the lower corridor
    assert xy[-1, 1] > 1.8  # and is back in the upper one
    assert m.collisions["dynamic"] == 0 and m.collisions["static"] == 0
