"""Simulated LiDAR: walls, discs, other robots, labels, noise and bad parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Pose2D, State
from chainscout.simulation.lidar import (
    NO_RETURN_LABEL,
    STATIC_LABEL,
    Lidar,
    LidarParams,
    ray_circle_ranges,
)
from chainscout.simulation.world import DiscParams, World


def _box_world(robots, discs=()):
    occ = np.zeros((40, 60), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return World(OccupancyGrid.from_occupied(occ, 0.1), robots, 0.2, list(discs))


def _beam(scan, angle):
    return int(np.argmin(np.abs(np.angle(np.exp(1j * (scan.angles - angle))))))


def test_walls_discs_and_robots_with_labels():
    robots = [State(Pose2D(1.0, 2.0, 0.0)), State(Pose2D(1.0, 3.0, 0.0))]
    disc = DiscParams(0.3, 0.0, (3.0, 2.0))
    w = _box_world(robots, [disc])
    s = Lidar().scan(w, 0, np.random.default_rng(0))
    b0 = _beam(s, 0.0)
    assert s.ranges[b0] == pytest.approx(1.7, abs=1e-9)  # disc surface at x = 2.7
    assert s.labels[b0] == 2  # discs come after the R = 2 robots
    b90 = _beam(s, math.pi / 2)
    assert s.ranges[b90] == pytest.approx(0.8, abs=1e-9)  # robot 1 of radius 0.2 at 1 m
    assert s.labels[b90] == 1
    b180 = _beam(s, math.pi)
    assert s.ranges[b180] == pytest.approx(0.9, abs=1e-9)  # west wall face at x = 0.1
    assert s.labels[b180] == STATIC_LABEL
    assert s.hits.all()


def test_no_return_beams_and_heading():
    occ = np.zeros((100, 100), bool)
    w = World(OccupancyGrid.from_occupied(occ, 0.1), [State(Pose2D(5.0, 5.0, 1.0))], 0.2)
    s = Lidar(LidarParams(range_max=3.0, n_beams=90)).scan(w, 0, np.random.default_rng(0))
    assert not s.hits.any()
    assert np.all(s.ranges == 3.0) and np.all(s.labels == NO_RETURN_LABEL)
    # a wall 2 m north of the robot is seen by the beam at sensor angle pi/2 - 1
    occ[70, :] = True
    w = World(OccupancyGrid.from_occupied(occ, 0.1), [State(Pose2D(5.0, 5.05, 1.0))], 0.2)
    s = Lidar(LidarParams(range_max=3.0, n_beams=360)).scan(w, 0, np.random.default_rng(0))
    b = _beam(s, math.pi / 2 - 1.0)
    assert s.ranges[b] == pytest.approx(1.95 / math.cos(s.angles[b] + 1.0 - math.pi / 2), abs=1e-9)


def test_noise_and_dropout_are_seeded():
    w = _box_world([State(Pose2D(1.0, 2.0, 0.0))])
    lid = Lidar(LidarParams(noise_std=0.02, dropout_prob=0.3, n_beams=2000))
    a = lid.scan(w, 0, np.random.default_rng(7))
    b = lid.scan(w, 0, np.random.default_rng(7))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert 0.25 < 1 - a.hits.mean() < 0.35
    clean = Lidar(LidarParams(n_beams=2000)).scan(w, 0, np.random.default_rng(0))
    err = (a.ranges - clean.ranges)[a.hits]
    assert 0.015 < err.std() < 0.025
    assert np.all(a.ranges[~a.hits] == a.max_range)


def test_ray_circle_inside_and_miss():
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    r, k = ray_circle_ranges([0, 0], dirs, np.array([[0.1, 0.0]]), np.array([0.5]), 5.0)
    assert np.all(r == 0.0) and np.all(k == 0)  # the start is inside the circle
    r, k = ray_circle_ranges([0, 0], dirs, np.array([[3.0, 1.0]]), np.array([0.5]), 5.0)
    assert np.isinf(r).all() and np.all(k == -1)


@pytest.mark.parametrize(
    "kw",
    [
        {"range_max": 0.0},
        {"range_max": -1.0},
        {"range_max": float("nan")},
        {"n_beams": 0},
        {"fov": 0.0},
        {"noise_std": -0.1},
        {"dropout_prob": 1.0},
    ],
)
def test_bad_params_raise(kw):
    with pytest.raises(ValueError):
        LidarParams(**kw)
