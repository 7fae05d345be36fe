"""A disc that keeps its course comes head-on down a corridor too narrow to pass it: the lone
robot retreats into the side pocket, lets it go by and resumes its route (the disc bounces off
the corridor's far end and comes back later; the tests stop before that)."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.mapio import save_ros_map
from chainscout.simulation.mission import Mission
from chainscout.simulation.scenario import scenario_from_dict

RES = 0.05


@pytest.fixture(scope="module")
def corridor_map(tmp_path_factory):
    occ = np.ones((60, 170), dtype=bool)  # 3 m x 8.5 m
    occ[10:22, 2:168] = False  # corridor y 0.5-1.1 m (0.6 m wide), x 0.1-8.4 m
    occ[22:46, 34:46] = False  # side pocket x 1.7-2.3 m up to y 2.3 m
    path = tmp_path_factory.mktemp("corridor") / "corridor.yaml"
    save_ros_map(OccupancyGrid.from_occupied(occ, RES, (0.0, 0.0, 0.0)), path)
    return path


def _mission(map_path, evade: bool) -> Mission:
    sc = scenario_from_dict(
        {
            "map": {"kind": "file", "file": str(map_path), "start": [1.0, 0.8], "goal": [7.8, 0.8]},
            "team": {"n_robots": 1, "v_max": 0.5},
            "chain": {"deploy": False},
            "lidar": {"max_range": 5.0, "beams": 180},
            "exploration": {"planner": "static"},
            "control": {"local": "dwa", "every_steps": 1, "obstacles": "truth"},
            "dynamic": {"count": 1, "speed": 0.3, "behaviour": "indifferent", "placement": "route"},
            "evasion": {"enabled": evade},
            "sim": {"max_time": 45.0, "seed": 4},
        }
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    # the disc comes from the far end of the corridor, straight at the robot
    st = m.world.disc_states[0]
    st.xy = np.array([7.4, 0.8])
    st.velocity = np.array([-0.3, 0.0])
    return m


def _until_the_disc_has_passed(m: Mission) -> list[float]:
    """Step until the disc is back west of the robot's start; the robot's y when it passed the
    pocket's mouth."""
    seen = []
    while m.world.disc_states[0].xy[0] > 1.0 and not m.done:
        m.step()
        if abs(m.world.disc_states[0].xy[0] - 2.0) < 0.2:
            seen.append(float(m.world.pose(0).y))
    return seen


def test_the_robot_evades_into_the_pocket_and_resumes(corridor_map):
    m = _mission(corridor_map, evade=True)
    ys = _until_the_disc_has_passed(m)
    assert len(m.evasions) >= 1
    pocket = np.array(m.evasions[0]["pocket"])
    assert 1.7 < pocket[0] < 2.3 and pocket[1] > 1.1  # in the side pocket
    # it stood off the corridor while the disc went by, and nothing touched it
    assert ys and min(ys) > 1.15
    assert m.collisions["dynamic"] == 0 and m.collisions["static"] == 0
    # the threat is over once the disc has gone by: the route is resumed
    assert m.evading[0] is None


def test_without_evasion_the_disc_runs_into_the_robot(corridor_map):
    m = _mission(corridor_map, evade=False)
    _until_the_disc_has_passed(m)
    assert m.evasions == []
    assert m.collisions["dynamic"] >= 1
