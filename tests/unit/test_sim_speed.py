"""The ir-sim export of a world, the batched LiDAR scans and the mission benchmark's helpers."""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest
import yaml
from PIL import Image

from chainscout.benchmarks import mission as bench
from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Pose2D, State
from chainscout.simulation.irsim_world import (
    image_occupancy,
    obstacle_image,
    solid_mask,
    write_world,
)
from chainscout.simulation.lidar import Lidar, LidarParams
from chainscout.simulation.mission.setup import build_true_map
from chainscout.simulation.scenario import resolve_scenario
from chainscout.simulation.world import DiscParams, World


@pytest.fixture(scope="module")
def paper_grid():
    grid, start, _ = build_true_map(resolve_scenario("paper-150-dynamic"))
    return grid, start


def test_obstacle_image_round_trip(paper_grid, tmp_path):
    grid, start = paper_grid
    # an unknown cell is solid for the simulator and must be solid in the image too
    data = grid.data.copy()
    free = np.argwhere(data == 0)
    data[tuple(free[len(free) // 2])] = -1
    g = grid.with_data(data)
    path = write_world(tmp_path, g, [[*start, 0.0]], 0.15, 0.6, 1.5, 5.0, 180, 0.1)
    world = yaml.safe_load(path.read_text())["world"]
    img = np.asarray(Image.open(world["obstacle_map"]))
    assert img.shape == g.shape and img.dtype == np.uint8
    assert np.array_equal(image_occupancy(img), solid_mask(g))
    assert solid_mask(g).sum() == grid.occupied_mask.sum() + 1
    # the image's top row is the grid's top row (largest y)
    assert np.array_equal(img[0] == 0, solid_mask(g)[-1])
    rows, cols = g.shape
    assert world["width"] == pytest.approx(cols * g.resolution)
    assert world["height"] == pytest.approx(rows * g.resolution)
    assert world["offset"] == [g.origin[0], g.origin[1]]


def test_irsim_reads_the_exported_occupancy(paper_grid, tmp_path):
    with contextlib.redirect_stdout(io.StringIO()):
        irsim = pytest.importorskip("irsim")
    grid, start = paper_grid
    path = write_world(tmp_path, grid, [[*start, 0.0]], 0.15, 0.6, 1.5, 5.0, 180, 0.1)
    env = irsim.make(str(path), headless=True, log_level="ERROR")
    # ir-sim's grid is indexed [x cell, y cell]
    assert np.array_equal(env._world.grid_map.T > 50, solid_mask(grid))
    lidar = env.robot_list[0].lidar
    assert lidar.number == 180 and lidar.range_max == 5.0
    # the same beam spacing as ours, 2 degrees
    assert np.allclose(np.diff(lidar.angle_list), 2 * math.pi / 180)


def test_rotated_grid_is_refused():
    g = OccupancyGrid(np.zeros((4, 4)), 0.1, (0.0, 0.0, 0.3))
    with pytest.raises(ValueError, match="rotated"):
        obstacle_image(g)


def _world():
    occ = np.zeros((60, 60), dtype=np.int8)
    occ[20:40, 30] = 100
    occ[10, 5:50] = 100
    grid = OccupancyGrid(occ, 0.1, (-1.0, 0.5, 0.0))
    robots = [State(Pose2D(1.0, 2.0, 0.3)), State(Pose2D(2.5, 3.1, -2.0)), State(Pose2D(1.0, 3.0))]
    discs = [DiscParams(0.2, 0.3, (3.0, 2.0)), DiscParams(0.15, 0.0, (1.5, 3.5))]
    return World(grid, robots, [0.2, 0.0, 0.15], discs)


@pytest.mark.parametrize("noise, dropout", [(0.0, 0.0), (0.02, 0.1)])
def test_scan_all_is_the_per_robot_scans(noise, dropout):
    w = _world()
    lidar = Lidar(LidarParams(range_max=4.0, n_beams=90, noise_std=noise, dropout_prob=dropout))
    ref = [lidar.scan(w, i, np.random.default_rng(7), 1.5) for i in range(3)]
    # one generator across the robots, as the mission draws them
    rng = np.random.default_rng(7)
    seq = [lidar.scan(w, i, rng, 1.5) for i in range(3)]
    rng = np.random.default_rng(7)
    batch = lidar.scan_all(w, rng, 1.5)
    assert len(batch) == 3
    for a, b in zip(seq, batch, strict=True):
        assert np.array_equal(a.ranges, b.ranges)
        assert np.array_equal(a.hits, b.hits) and np.array_equal(a.labels, b.labels)
        assert a.pose == b.pose and a.time == b.time
    # robots see each other and the discs; nobody sees robot 1 (radius 0), nobody itself
    assert 2 in batch[0].labels and 0 in batch[2].labels
    assert {3, 4} <= set(np.concatenate([s.labels for s in batch]))
    assert all(i not in s.labels for i, s in enumerate(batch))
    assert 1 not in np.concatenate([s.labels for s in batch])
    if noise == 0:
        assert all(np.array_equal(r.ranges, b.ranges) for r, b in zip(ref, batch, strict=True))


def test_loglog_slope():
    assert bench.loglog_slope([2, 4, 8], [3.0, 6.0, 12.0]) == pytest.approx(1.0)
    assert bench.loglog_slope([1, 10], [5.0, 500.0]) == pytest.approx(2.0)


def test_scaling_scenarios_keep_density_and_cell_size():
    out = bench.scaling_scenarios("paper-150-dynamic")
    assert [o[0] for o in out] == [
        "robots-2",
        "robots-5",
        "robots-8",
        "robots-12",
        "map-150",
        "map-300",
        "map-600",
    ]
    fractions = []
    for label, n, side, sc in out:
        assert sc.team.n_robots == n and sc.map.resolution == 0.2
        if label.startswith("map"):
            grid, _, _ = build_true_map(sc)
            assert grid.shape == (side + 2, side + 2)  # the wall ring
            fractions.append(grid.occupied_mask[1:-1, 1:-1].mean())
    # the 150 map is paper-150 itself; the others the same generator at 45 %
    assert out[4][3].map.kind == "random" and out[4][3].map.seed == 1
    assert max(fractions) - min(fractions) < 0.03 and abs(fractions[0] - 0.45) < 0.03


def test_peer_row_without_peer_says_why():
    from chainscout.simulation.benchmarking import result

    r = bench._peer_row(result, "dwa", np.array([0.002, 0.004]), None, "not installed")
    assert r["value"] == pytest.approx(3.0) and r["peer_value"] is None and r["ratio"] is None
    assert r["skipped"] == "not installed"
    r = bench._peer_row(result, "dwa", np.array([0.002, 0.004]), np.array([0.03, 0.03]), None)
    assert r["ratio"] == pytest.approx(0.1) and r["median_ms"] == pytest.approx(3.0)


def _mask_update(mapper, scan):
    """The mapper's update as it was written with whole-map masks (the reference the sorted
    index sets must reproduce bit for bit)."""
    from chainscout.core.raycast import ray_cells

    p = mapper.params
    r = np.asarray(scan.ranges, dtype=float)
    bad = ~np.isfinite(r)
    hits = np.asarray(scan.hits, dtype=bool) & ~bad & (r <= scan.max_range)
    use = ~bad & (r > 0)
    if not p.clear_no_return:
        use &= hits
    lens = np.where(use, np.minimum(r, scan.max_range), 0.0)
    ang = np.asarray(scan.angles, dtype=float) + scan.pose.theta
    h, w = mapper.shape
    free_idx = ray_cells(
        mapper._no_walls, mapper.resolution, mapper.origin, scan.pose.xy, ang, lens
    )
    g = mapper._hit_points(scan.pose.xy, r[hits], ang[hits])
    col, row = np.floor(g[:, 0]).astype(np.int64), np.floor(g[:, 1]).astype(np.int64)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    fx, fy = g[:, 0] - np.rint(g[:, 0]), g[:, 1] - np.rint(g[:, 1])
    inside &= ~((np.abs(fx) < 1e-6) & (np.abs(fy) < 1e-6))
    flat = mapper.log_odds.reshape(-1)
    free = np.zeros(flat.shape, dtype=bool)
    free[free_idx] = True
    occ = np.zeros(flat.shape, dtype=bool)
    occ[row[inside] * w + col[inside]] = True
    free &= ~occ
    touched = np.flatnonzero(free | occ)
    flat[free] += p.l_free
    flat[occ] += p.l_occ
    flat[touched] = np.clip(flat[touched], p.l_min, p.l_max)


def test_mapper_update_is_the_mask_update():
    from chainscout.estimation.mapping import OccupancyMapper

    w = _world()
    lidar = Lidar(LidarParams(range_max=3.0, n_beams=120, noise_std=0.03, dropout_prob=0.05))
    rng = np.random.default_rng(3)
    a, b = OccupancyMapper(w.grid), OccupancyMapper(w.grid)
    changed = 0
    for k in range(12):
        # robots move between scans, so the later scans meet cells the earlier ones marked
        for i in range(w.n_robots):
            p = w.pose(i)
            w.set_pose(i, Pose2D(p.x + 0.05 * math.cos(k), p.y + 0.04, p.theta + 0.2))
        for s in lidar.scan_all(w, rng, 0.1 * k):
            up = a.update(s)
            _mask_update(b, s)
            changed += len(up.newly_free) + len(up.newly_occupied)
            assert np.array_equal(a.log_odds, b.log_odds)
    assert changed > 100 and (a.log_odds > 0).any() and (a.log_odds < 0).any()


def test_all_collisions_is_per_robot_collisions():
    w = _world()
    # robot 0 touches disc 0, robot 2 sits in the wall and touches robot 0
    w.set_pose(0, Pose2D(2.75, 2.0, 0.0))
    w.set_pose(2, Pose2D(2.05, 2.6, 0.0))
    w.set_pose(1, Pose2D(2.75, 2.3, 0.0))  # radius 0: touches what it stands in
    got = w.all_collisions()
    assert got == [w.collisions(i) for i in range(w.n_robots)]
    assert 3 in got[0] and -1 in got[2] and any(got)


def test_pose_arrays_follow_every_state_change():
    w = _world()
    a = w.poses_array()
    a[0, 0] = 99.0  # a copy: the world is not changed through it
    assert w.pose(0).x == 1.0
    w.set_pose(1, Pose2D(0.5, 0.6, 0.7))
    w.set_state(2, State(Pose2D(0.1, 0.2, 0.3), 0.4, 0.5, 0.0))
    want = np.array([w.pose(i).as_array() for i in range(3)])
    assert np.array_equal(w.poses_array(), want)
    assert np.array_equal(w.states_array(), np.array([s.as_array() for s in w.robots]))
    w.robots[0] = State(Pose2D(3.0, 3.0, 0.0))  # even when the list itself is written
    assert w.poses_array()[0, 0] == 3.0


def test_memoised_los_asks_once_per_pair():
    from chainscout.simulation.mission.sensing import memoised_los

    calls = []

    def los(a, b):
        calls.append((tuple(a), tuple(b)))
        return bool(a[0] < b[0])

    f = memoised_los(los, limit=3)
    assert f(np.array([0.0, 0.0]), np.array([1.0, 0.0])) is True
    assert f(np.array([0.0, 0.0]), np.array([1.0, 0.0])) is True
    assert f(np.array([1.0, 0.0]), np.array([0.0, 0.0])) is False  # direction is part of the key
    assert len(calls) == 2
    for x in (2.0, 3.0, 4.0):
        f((x, 0.0), (0.0, 0.0))
    assert len(calls) == 5 and f((0.0, 0.0), (1.0, 0.0)) is True and len(calls) == 6


def test_scaling_rows_shape(monkeypatch):
    import argparse

    from chainscout.simulation.benchmarking import result

    monkeypatch.setattr(bench, "SCALING_ROBOTS", (2, 4))
    monkeypatch.setattr(bench, "SCALING_MAPS", (150, 300))
    monkeypatch.setattr(bench, "SCALING_QUICK_S", 0.3)
    monkeypatch.setattr(bench, "WARMUP_S", 0.2)
    args = argparse.Namespace(quick=True, scenario="paper-150-dynamic", seed=0)
    rows = bench.scaling_rows(args, result)
    by = {r["case"]: r for r in rows}
    assert list(by) == [
        "robots-2",
        "robots-4",
        "map-150",
        "map-300",
        "scaling-robots",
        "scaling-map",
    ]
    for case in ("robots-2", "robots-4", "map-150", "map-300"):
        r = by[case]
        assert r["metric"] == "wall_per_sim_s" and r["value"] > 0
        assert r["simulated_s"] == pytest.approx(0.3)
    assert by["map-300"]["cells"] == 90000 and by["robots-4"]["robots"] == 4
    s = by["scaling-map"]
    assert s["x"] == [22500.0, 90000.0] and s["size_ratio"] == 4.0
    want = math.log(s["cost"][1] / s["cost"][0]) / math.log(4.0)
    assert s["value"] == pytest.approx(want) and s["cost_ratio"] == pytest.approx(4.0 ** s["value"])
