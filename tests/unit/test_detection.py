"""Robot detection from scans (analytic ray casts), circle fit, map separation, association."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Pose2D
from chainscout.estimation.detection import (
    Detection,
    DetectorParams,
    analytic_scan,
    associate,
    detect_robots,
    fit_circle_known_radius,
    segment_scan,
)

ROOM = [(-4, -4, 4, -4), (4, -4, 4, 4), (4, 4, -4, 4), (-4, 4, -4, -4)]
R = 0.2


def room_grid(pillar=None):
    """10 cm grid of the room's walls (and an optional round pillar of radius R)."""
    res = 0.1
    n = 90
    grid = OccupancyGrid.from_occupied(np.zeros((n, n), bool), res, (-4.5, -4.5, 0.0))
    centres = grid.cell_to_world(np.stack(np.indices((n, n)), axis=-1))
    x, y = centres[..., 0], centres[..., 1]
    occ = (np.abs(np.abs(x) - 4.0) < 0.06) | (np.abs(np.abs(y) - 4.0) < 0.06)
    if pillar is not None:
        occ |= np.hypot(x - pillar[0], y - pillar[1]) <= R + 0.05
    return OccupancyGrid.from_occupied(occ, res, (-4.5, -4.5, 0.0))


def test_analytic_scan_range_to_a_circle_is_exact():
    scan = analytic_scan(Pose2D(0, 0, 0), circles=[(2.0, 0.0, R)], angles=np.array([0.0, 1.0]))
    assert scan.hits.tolist() == [True, False]
    assert scan.ranges[0] == pytest.approx(2.0 - R)
    assert scan.labels.tolist() == [0, -1]
    walls = analytic_scan(Pose2D(0, 0, 0.5), segments=ROOM, angles=np.array([-0.5]))
    assert walls.ranges[0] == pytest.approx(4.0)


def test_fit_circle_recovers_a_noise_free_centre():
    a = np.linspace(2.5, 3.8, 12)
    c = np.array([3.0, 1.0])
    pts = c + R * np.column_stack([np.cos(a), np.sin(a)])
    centre, rms, info = fit_circle_known_radius(pts, R)
    assert centre == pytest.approx(c, abs=1e-9)
    assert rms < 1e-9 and np.all(np.linalg.eigvalsh(info) > 0)


def test_detector_finds_both_robots_and_ignores_the_walls():
    rng = np.random.default_rng(0)
    robots = [(1.5, 0.5), (-1.0, 2.0)]
    pose = Pose2D(0.2, -0.1, 0.3)
    # tiny floors, to judge the covariance of the fit itself
    prm = DetectorParams(
        robot_radius=R, scan_range_sigma=0.01, range_sigma_floor=1e-5, bearing_sigma_floor=1e-5
    )
    errs = []
    for _ in range(50):
        scan = analytic_scan(
            pose, [(x, y, R) for x, y in robots], ROOM, max_range=8.0, range_sigma=0.01, rng=rng
        )
        dets = detect_robots(scan, prm)
        assert len(dets) == 2
        for det, (x, y) in zip(dets, robots, strict=True):  # sorted by range
            dx, dy = x - pose.x, y - pose.y
            true = np.array(
                [math.hypot(dx, dy), math.remainder(math.atan2(dy, dx) - pose.theta, 2 * math.pi)]
            )
            e = det.z - true
            errs.append(float(e @ np.linalg.solve(det.cov, e)))
    # the fit covariance is honest, if conservative: normalised errors average ~1.1 (2 if exact)
    assert 0.7 < np.mean(errs) < 3.0


def test_the_map_separates_a_robot_sized_pillar_from_robots():
    pillar = (-2.0, -1.0)
    scan = analytic_scan(Pose2D(0, 0, 0), [(1.5, 0.5, R), (*pillar, R)], ROOM)
    prm = DetectorParams(robot_radius=R)
    assert len(detect_robots(scan, prm)) == 2  # without a map the pillar looks like a robot
    grid = room_grid(pillar)
    dets = detect_robots(scan, prm, grid=grid, distance_field=grid.distance_to_obstacles())
    assert len(dets) == 1
    assert dets[0].range == pytest.approx(math.hypot(1.5, 0.5), abs=0.01)


def test_small_and_large_clusters_are_not_robots():
    prm = DetectorParams(robot_radius=R, min_points=3)
    # a robot 7.5 m away with 90 beams shows at most two returns
    far = analytic_scan(
        Pose2D(0, 0, 0), [(7.5, 0.0, R)], angles=np.linspace(-math.pi, math.pi, 90, endpoint=False)
    )
    assert far.hits.sum() <= 2 and detect_robots(far, prm) == []
    # a big round drum (radius 0.6 m) is too large for a robot
    drum = analytic_scan(Pose2D(0, 0, 0), [(2.0, 0.0, 0.6)])
    assert drum.hits.sum() > 5 and detect_robots(drum, prm) == []


def test_empty_scan_gives_no_detection():
    scan = analytic_scan(Pose2D(0, 0, 0), [], [], max_range=5.0)
    assert not scan.hits.any() and detect_robots(scan) == []


def test_segment_scan_splits_on_jumps_and_joins_across_the_wrap():
    pts = np.array([[1.0, 0.0], [1.0, 0.05], [3.0, 0.0], [3.0, 0.05], [1.0, -0.05]])
    assert [c.tolist() for c in segment_scan(pts, 0.15)] == [[0, 1], [2, 3], [4]]
    assert [c.tolist() for c in segment_scan(pts, 0.15, wrap=True)] == [[4, 0, 1], [2, 3]]
    assert segment_scan(np.zeros((0, 2)), 0.1) == []


def _det(r, b, sig=(0.05, 0.02)):
    return Detection(
        r, b, np.diag(np.square(sig)), np.array([r * math.cos(b), r * math.sin(b)]), 8, 0.0
    )


def test_association_is_global_nearest_neighbour_with_a_gate():
    Pz = np.diag([0.01, 0.001])
    preds = {"a": (np.array([2.0, 0.5]), Pz), "b": (np.array([2.1, 0.45]), Pz)}
    dets = [_det(2.1, 0.44), _det(2.0, 0.51), _det(6.0, -2.0)]
    pairs = dict((nid, k) for k, nid in associate(dets, preds))
    assert pairs == {"a": 1, "b": 0}
    # one neighbour, two candidates: the closer one wins, the clutter stays unassigned
    assert associate(dets, {"a": preds["a"]}) == [(1, "a")]
    assert associate([_det(6.0, -2.0)], preds) == []
    assert associate([], preds) == [] and associate(dets, {}) == []


@pytest.mark.parametrize(
    "field, value",
    [("robot_radius", 0.0), ("min_points", 2), ("static_fraction", 0.0), ("map_clearance", -1)],
)
def test_detector_params_validation(field, value):
    with pytest.raises(ConfigError, match=field):
        DetectorParams(**{field: value})


def test_analytic_scan_noise_needs_a_generator():
    with pytest.raises(ValueError, match="Generator"):
        analytic_scan(Pose2D(0, 0, 0), [(2, 0, R)], range_sigma=0.01)


def _fit_circle_reference(points, radius, iterations=15):
    """The circle fit as first written (np.linalg.norm, np.where, a new ridge per iteration):
    the compiled-away dispatch must leave every bit of the fit as it was."""
    p = np.asarray(points, dtype=float)
    mean = p.mean(axis=0)
    n = np.linalg.norm(mean)
    c = mean + (mean / n if n > 0 else np.array([1.0, 0.0])) * radius * 0.7
    for _ in range(iterations):
        d = p - c
        dist = np.linalg.norm(d, axis=1)
        dist = np.where(dist < 1e-12, 1e-12, dist)
        res = dist - radius
        J = -d / dist[:, None]
        try:
            step = np.linalg.solve(J.T @ J + 1e-12 * np.eye(2), -J.T @ res)
        except np.linalg.LinAlgError:
            break
        c = c + step
        if np.linalg.norm(step) < 1e-10:
            break
    d = p - c
    res = np.linalg.norm(d, axis=1) - radius
    dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    J = -d / dist[:, None]
    return c, float(np.sqrt(np.mean(res * res))), J.T @ J


def _scans(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        circles = [(*rng.uniform(-3.5, 3.5, 2), R) for _ in range(rng.integers(1, 6))]
        pose = Pose2D(*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi))
        yield analytic_scan(pose, circles, ROOM, max_range=6.0, range_sigma=0.01, rng=rng)


def test_circle_fit_is_bit_identical_to_the_first_formulation():
    from chainscout.estimation.detection import segment_scan

    fits = 0
    for scan in _scans(40, 21):
        r, a = scan.ranges[scan.hits], scan.angles[scan.hits]
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
        for idx in segment_scan(pts, 0.15, wrap=True):
            if len(idx) < 2:
                continue
            new, ref = fit_circle_known_radius(pts[idx], R), _fit_circle_reference(pts[idx], R)
            assert np.array_equal(new[0], ref[0]) and new[1] == ref[1]
            assert np.array_equal(new[2], ref[2])
            fits += 1
    assert fits > 150


def test_cheap_cluster_tests_at_once_match_the_loop():
    from chainscout.estimation.detection import candidate_clusters, candidate_clusters_loop

    grid = room_grid((-2.0, -1.0))
    dist = grid.distance_to_obstacles()
    kept = 0
    for scan in _scans(60, 4):
        r, a = scan.ranges[scan.hits], scan.angles[scan.hits]
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
        clusters = segment_scan(pts, 0.15, wrap=True)
        # static by the map at the scan's pose, as the detector marks it
        c, s = math.cos(scan.pose.theta), math.sin(scan.pose.theta)
        world = np.column_stack(
            [
                scan.pose.x + c * pts[:, 0] - s * pts[:, 1],
                scan.pose.y + s * pts[:, 0] + c * pts[:, 1],
            ]
        )
        rc = grid.world_to_cell(world)
        static = dist[rc[:, 0], rc[:, 1]] <= 0.15
        for frac in (0.5, 0.2, 1.0):
            args = (pts, static, clusters, 3, frac, 0.45)
            assert candidate_clusters(*args) == candidate_clusters_loop(*args)
        kept += len(candidate_clusters(pts, static, clusters, 3, 0.5, 0.45))
    assert candidate_clusters(np.empty((0, 2)), np.zeros(0, bool), [], 3, 0.5, 0.45) == []
    assert kept > 60
