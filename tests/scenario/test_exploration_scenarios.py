"""Closed-loop exploration on seeded maps: statuses, true-map safety, path quality, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chainscout.core.errors import OutsideMap, StartOccupied
from chainscout.core.generators import paper_map_300, random_block_map
from chainscout.core.grid import OccupancyGrid
from chainscout.core.mapio import load_map, save_ros_map
from chainscout.core.types import Pose2D, State
from chainscout.estimation.mapping import OccupancyMapper
from chainscout.planning.astar import astar
from chainscout.planning.exploration import ExplorationParams, ExploratoryAStar
from chainscout.planning.frontier import FrontierExplorer
from chainscout.simulation.cli import main
from chainscout.simulation.exploration_run import (
    RunParams,
    explore_map,
    reachable_area,
    run_exploration,
)
from chainscout.simulation.lidar import Lidar, LidarParams
from chainscout.simulation.world import World
from tests.conftest import data_path

RANGE = 3.0


def _run(grid, start_xy, goal_xy, planner_cls=ExploratoryAStar, mode="known", radius=0.0):
    world = World(grid, [State(Pose2D(start_xy[0], start_xy[1]))], radius)
    planner = planner_cls(ExplorationParams(scan_range=RANGE, robot_radius=radius))
    return run_exploration(
        world,
        Lidar(LidarParams(range_max=RANGE, n_beams=180)),
        OccupancyMapper(world.grid),
        planner,
        np.random.default_rng(0),
        goal_xy,
        RunParams(goal_mode=mode, max_steps=6000),
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_mode_reaches_the_goal_on_seeded_maps(seed):
    gm = random_block_map(100, 100, 0.25, seed, robot_radius=0.1)
    opt = astar(gm.grid.inflate(0.1), gm.start_cell, gm.goal_cell)
    for cls, mode in (
        (ExploratoryAStar, "known"),
        (ExploratoryAStar, "seen"),
        (FrontierExplorer, "seen"),
    ):
        run = _run(gm.grid, gm.start_xy, gm.goal_xy, cls, mode, radius=0.1)
        assert run.status == "reached", (cls.__name__, mode, run.status)
        assert run.true_occupied_entries == 0
        assert float(np.hypot(*(run.trajectory[-1] - gm.goal_xy))) <= 0.15
        if mode == "known":
            # optimistic planning with a 3 m sensor can walk into long dead ends; stays bounded
            assert run.distance <= 3.5 * opt.length_m
        if mode == "seen":
            assert run.goal_seen_at is not None and run.goal_seen_at <= run.distance


def _walled(rows=80, cols=80):
    occ = np.zeros((rows, cols), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def test_unreachable_goal_gives_unreachable_or_explored():
    occ = _walled()
    occ[50:71, 50] = occ[50:71, 70] = occ[50, 50:71] = occ[70, 50:71] = True  # closed box
    grid = OccupancyGrid.from_occupied(occ, 0.1)
    start, goal = (1.05, 1.05), (6.05, 6.05)
    run = _run(grid, start, goal, mode="known")
    assert run.status == "unreachable" and run.true_occupied_entries == 0
    run = _run(grid, start, goal, mode="seen")
    assert run.status == "explored" and run.goal_seen_at is None
    run = _run(grid, start, goal, FrontierExplorer, mode="known")
    assert run.status == "unreachable"


def test_dead_end_trap_is_escaped_without_loops():
    occ = _walled(80, 100)
    # a U opening towards the start (west), the goal straight behind it (east)
    occ[20:61, 60] = True
    occ[20, 30:61] = occ[60, 30:61] = True
    grid = OccupancyGrid.from_occupied(occ, 0.1)
    start, goal = (1.05, 4.05), (9.05, 4.05)
    opt = astar(grid, (40, 10), (40, 90))
    run = _run(grid, start, goal, mode="known")
    assert run.status == "reached" and run.true_occupied_entries == 0
    assert run.distance < 2.5 * opt.length_m
    # it went into the trap first (the straight line is optimistic), then around it
    assert (run.trajectory[:, 0] > 4.0).any() and (np.abs(run.trajectory[:, 1] - 4.05) > 2.0).any()
    run = _run(grid, start, goal, FrontierExplorer, mode="seen")
    assert run.status == "reached"


def test_exploration_without_goal_covers_a_closed_map():
    gm = random_block_map(80, 80, 0.2, 4)
    reach = reachable_area(gm.grid, gm.start_xy, 0.0)
    world = World(gm.grid, [State(Pose2D(*gm.start_xy))], 0.0)
    run = run_exploration(
        world,
        Lidar(LidarParams(range_max=RANGE, n_beams=180)),
        OccupancyMapper(world.grid),
        ExploratoryAStar(ExplorationParams(scan_range=RANGE, robot_radius=0.0)),
        np.random.default_rng(1),
        None,
        RunParams(goal_mode="none", max_steps=6000),
        reachable=reach,
    )
    assert run.status == "explored" and run.true_occupied_entries == 0
    assert run.coverage[-1][1] >= 0.95
    covs = [c for _, c in run.coverage]
    # knowledge is kept: a few grazing-angle cells may flip, never more than 1 %
    assert all(b >= a - 0.01 for a, b in zip(covs, covs[1:], strict=False))


def test_bad_inputs_are_typed_errors():
    grid = OccupancyGrid.from_occupied(_walled(), 0.1)
    with pytest.raises(StartOccupied):
        _run(grid, (0.05, 0.05), (4.0, 4.0))  # the robot starts inside the border wall
    with pytest.raises(OutsideMap):
        _run(grid, (1.05, 1.05), (40.0, 4.0))
    with pytest.raises(ValueError, match="range_max"):
        LidarParams(range_max=0.0)
    with pytest.raises(StartOccupied):
        reachable_area(grid, (0.05, 0.05), 0.2)


def _willow_half():
    """Willow Garage at 0.2 m/cell (2x2 blocks, solid if any pixel is not free)."""
    g = load_map(data_path("ros-maps", "willow-garage", "willow-2010-02-18-0.10.yaml"))
    solid = ~g.free_mask
    h, w = (solid.shape[0] // 2) * 2, (solid.shape[1] // 2) * 2
    s = solid[:h, :w].reshape(h // 2, 2, w // 2, 2).any(axis=(1, 3))
    return OccupancyGrid.from_occupied(s, 0.2, g.origin)


def test_willow_garage_goal_unknown_covers_95_percent():
    # downsampled to 0.2 m/cell to keep the run short; the CLI run on the 0.1 m map is in the docs
    grid = _willow_half()
    run, reach = explore_map(grid, (25.5, 51.4), robot_radius=0.2, cells_per_step=2)
    assert run.status == "explored"
    assert run.true_occupied_entries == 0
    assert run.coverage[-1][1] >= 0.95
    # it stops soon after 99 %: slivers the robot cannot pass are not worth a trip
    d99 = next(d for d, c in run.coverage if c >= 0.99)
    assert run.distance <= 1.3 * d99


def test_turtlebot3_world_goal_unknown_covers_95_percent():
    # the TurtleBot3 arena at 0.05 m/cell with its 3.5 m LDS range
    grid = load_map(data_path("ros-maps", "turtlebot3_world", "map.yaml"))
    run, reach = explore_map(grid, (-2.0, -0.5), robot_radius=0.2, lidar_range=3.5)
    assert run.status == "explored"
    assert run.true_occupied_entries == 0
    assert run.coverage[-1][1] >= 0.95
    assert run.distance < 30.0


def test_cli_explore_writes_figures_and_map(tmp_path, capsys):
    gm = random_block_map(60, 60, 0.2, 3)
    yaml_path, _ = save_ros_map(gm.grid, tmp_path / "m.yaml")
    x, y = gm.start_xy
    out = tmp_path / "out"
    rc = main(
        [
            "explore",
            "--map",
            yaml_path,
            "--start",
            str(x),
            str(y),
            "--out",
            str(out),
            "--json",
            "--robot-radius",
            "0.0",
            "--range",
            "3",
        ]
    )
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["status"] == "explored" and rep["coverage"] >= 0.95
    for k in ("coverage_png", "map_png", "map_yaml", "map_pgm"):
        assert (tmp_path / "out" / rep["files"][k].split("/")[-1]).stat().st_size > 0
    known = load_map(rep["files"]["map_yaml"])
    assert known.shape == gm.grid.shape and known.free_mask.sum() > 0
    rc = main(["explore", "--map", yaml_path, "--start", "-5.0", "-5.0"])
    assert rc == 2


def test_cli_experiment_astar_small(tmp_path, capsys):
    out = tmp_path / "exp.json"
    rc = main(
        [
            "experiment",
            "astar",
            "--maps",
            "2",
            "--rows",
            "60",
            "--cols",
            "60",
            "--range",
            "3",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    rep = json.loads(out.read_text())
    s = rep["summary"]
    assert set(s) == {"full_astar", "explore_known", "explore_unknown", "frontier"}
    assert s["full_astar"]["success_rate"] == 1.0 and s["full_astar"]["length_ratio_median"] == 1.0
    assert s["explore_known"]["success_rate"] == 1.0
    assert s["explore_known"]["length_ratio_median"] >= 1.0
    assert all(r["true_occupied_entries"] == 0 for r in rep["runs"])
    assert len(rep["runs"]) == 8
    assert "explore_known" in capsys.readouterr().out
    assert main(["experiment", "astar", "--maps", "1", "--methods", "nope"]) == 2


def test_incremental_inflation_matches_full_diff():
    gm = random_block_map(80, 80, 0.25, 6, robot_radius=0.2)
    world = World(gm.grid, [State(Pose2D(*gm.start_xy))], 0.2)
    lidar = Lidar(LidarParams(range_max=RANGE, n_beams=180))
    mapper = OccupancyMapper(world.grid)
    params = ExplorationParams(scan_range=RANGE, robot_radius=0.2)
    inc, full = ExploratoryAStar(params), ExploratoryAStar(params)
    rng = np.random.default_rng(2)
    for _ in range(300):
        ups = [mapper.update(lidar.scan(world, 0, rng)) for _ in range(2)]
        known = mapper.grid()
        a = inc.step(known, world.pose(0), gm.goal_xy, update=ups)
        b = full.step(known, world.pose(0), gm.goal_xy)
        np.testing.assert_array_equal(inc.inflated(known), full.inflated(known))
        # the planning grid kept current from the updates equals one built from scratch
        np.testing.assert_array_equal(inc.planning_grid(known).data, full.planning_grid(known).data)
        assert a.status == b.status and a.local_goal == b.local_goal
        if a.done:
            break
        k = min(a.index + 1, len(a.path) - 1)
        world.set_pose(0, Pose2D(*a.path.points[k]))
    assert a.status == "reached"


def test_kept_route_is_dropped_when_a_new_wall_blocks_a_diagonal_corner():
    # Seeded 300x300 map 26: a wall seen after planning blocked both orthogonal neighbours of a
    # diagonal step of the kept route; the robot then cut the corner into a true obstacle.
    gm = paper_map_300(26)
    world = World(gm.grid, [State(Pose2D(gm.start_xy[0], gm.start_xy[1], 0.0))], 0.0)
    run = run_exploration(
        world,
        Lidar(LidarParams(range_max=8.0, n_beams=360)),
        OccupancyMapper(world.grid),
        ExploratoryAStar(ExplorationParams(scan_range=8.0, robot_radius=0.0)),
        np.random.default_rng(26),
        gm.goal_xy,
        RunParams(goal_mode="known"),
    )
    assert run.status == "reached"
    assert run.true_occupied_entries == 0
    cells = world.grid.world_to_cell(run.trajectory)
    steps = np.diff(cells, axis=0)
    diag = (steps[:, 0] != 0) & (steps[:, 1] != 0)
    a, d = cells[:-1][diag], steps[diag]
    # no diagonal step of the driven trajectory passes a corner that is occupied in the truth
    assert not world.occupied[a[:, 0] + d[:, 0], a[:, 1]].any()
    assert not world.occupied[a[:, 0], a[:, 1] + d[:, 1]].any()
