"""chainscout.core.types: validated value types."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from chainscout.core.types import Command, LidarScan, Path, Pose2D, State


def test_pose_wraps_and_converts():
    p = Pose2D(1, 2, 3 * math.pi / 2)
    assert isinstance(p.x, float) and p.x == 1.0 and p.y == 2.0
    assert p.theta == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(p.as_array(), [1.0, 2.0, -math.pi / 2])
    np.testing.assert_allclose(p.xy, [1.0, 2.0])
    q = Pose2D.from_array(np.array([[4.0, 5.0, 0.25]]))
    assert q == Pose2D(4.0, 5.0, 0.25)
    assert Pose2D(0, 0).theta == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.x = 3.0  # type: ignore[misc]


@pytest.mark.parametrize("bad", [(math.nan, 0, 0), (0, math.inf, 0), (0, 0, -math.inf)])
def test_pose_rejects_non_finite(bad):
    with pytest.raises(ValueError, match="finite"):
        Pose2D(*bad)


def test_command_and_state():
    c = Command(0.5, -0.2)
    assert c.vy == 0.0
    np.testing.assert_allclose(c.as_array(), [0.5, 0.0, -0.2])
    assert Command.stop().as_array().tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        Command(math.nan, 0.0)
    s = State(Pose2D(1, 2, 0.5), v=0.3, omega=0.1, vy=-0.05)
    assert s.command == Command(0.3, 0.1, -0.05)
    np.testing.assert_allclose(s.as_array(), [1, 2, 0.5, 0.3, -0.05, 0.1])
    with pytest.raises(ValueError):
        State(Pose2D(0, 0), v=math.inf)


def test_path_length():
    cells = np.array([[0, 0], [1, 1], [1, 2]])
    p = Path(cells, cells * 0.1, 1 + math.sqrt(2), 0.1 * (1 + math.sqrt(2)), expanded=3)
    assert len(p) == 3 and p.expanded == 3 and p.time_s == 0.0


def test_lidar_scan_points():
    angles = np.array([0.0, math.pi / 2, math.pi])
    ranges = np.array([1.0, 2.0, 5.0])
    hits = np.array([True, True, False])
    scan = LidarScan(ranges, angles, hits, Pose2D(1.0, 1.0, math.pi / 2), max_range=5.0)
    np.testing.assert_allclose(scan.points_sensor(), [[1.0, 0.0], [0.0, 2.0]], atol=1e-12)
    # sensor +x points along world +y; sensor +y along world -x
    np.testing.assert_allclose(scan.points_world(), [[1.0, 2.0], [-1.0, 1.0]], atol=1e-12)
    assert scan.points_world(hits_only=False).shape == (3, 2)
    np.testing.assert_allclose(scan.points_world(hits_only=False)[2], [1.0, -4.0], atol=1e-12)


def test_lidar_scan_validation():
    a = np.zeros(3)
    with pytest.raises(ValueError, match="same shape"):
        LidarScan(np.zeros(2), a, np.zeros(3, bool), Pose2D(0, 0), 5.0)
    with pytest.raises(ValueError, match="max_range"):
        LidarScan(a, a, np.zeros(3, bool), Pose2D(0, 0), 0.0)
