"""Log-odds mapping: free along beams, occupied at hits, clamping, shared maps, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import LidarScan, Pose2D, State
from chainscout.estimation.mapping import MappingParams, OccupancyMapper
from chainscout.simulation.lidar import Lidar, LidarParams
from chainscout.simulation.world import World


def _corridor():
    occ = np.zeros((20, 50), bool)
    occ[:, 30] = True  # wall x in [3.0, 3.1]
    return OccupancyGrid.from_occupied(occ, 0.1)


def _scan(pose, ranges, angles, max_range=8.0, hits=None):
    r = np.asarray(ranges, float)
    h = r < max_range if hits is None else np.asarray(hits)
    return LidarScan(r, np.asarray(angles, float), h, pose, max_range)


def test_single_beam_free_then_occupied_then_unknown():
    m = OccupancyMapper(_corridor())
    u = m.update(_scan(Pose2D(1.05, 1.05, 0.0), [1.95], [0.0]))
    g = m.grid()
    assert g.free_mask[10, 10:30].all()  # cells from the sensor to the wall face
    assert g.occupied_mask[10, 30]
    assert g.unknown_mask[10, 31:].all() and g.unknown_mask[11, :].all()
    assert [10, 30] in u.newly_occupied.tolist() and len(u.newly_free) == 20
    assert m.log_odds[10, 30] == pytest.approx(0.85) and m.log_odds[10, 12] == pytest.approx(-0.4)


def test_clamping_and_shared_map_from_two_robots():
    grid = _corridor()
    w = World(grid, [State(Pose2D(1.0, 1.0)), State(Pose2D(4.0, 1.0))], 0.0)
    m = OccupancyMapper(grid)
    lid = Lidar(LidarParams(range_max=2.5))
    for _ in range(30):
        m.update(lid.scan(w, 0, np.random.default_rng(0)))
    p = m.params
    assert m.log_odds.max() == pytest.approx(p.l_max) and m.log_odds.min() == pytest.approx(p.l_min)
    only_left = m.grid().free_mask.sum()
    m.update(lid.scan(w, 1, np.random.default_rng(0)))
    g = m.grid()
    assert g.free_mask.sum() > only_left
    assert g.free_mask[10, 35:45].all()  # seen by the second robot only
    assert g.occupied_mask[5:15, 30].all()  # the wall seen from both sides


def test_estimated_pose_shifts_the_map():
    m = OccupancyMapper(_corridor())
    m.update(_scan(Pose2D(0.55, 1.05, 0.0), [1.95], [0.0]))  # pose error -0.5 m in x
    assert m.grid().occupied_mask[10, 25]


def test_nan_ranges_masked_or_rejected():
    m = OccupancyMapper(_corridor())
    s = _scan(Pose2D(1.05, 1.05, 0.0), [np.nan, 1.95], [0.5, 0.0], hits=[True, True])
    u = m.update(s)
    assert u.beams_used == 1 and m.grid().occupied_mask[10, 30]
    strict = OccupancyMapper(_corridor(), MappingParams(nan_policy="raise"))
    with pytest.raises(ValueError, match="non-finite"):
        strict.update(s)
    with pytest.raises(ValueError, match="negative"):
        m.update(_scan(Pose2D(1.05, 1.05, 0.0), [-1.0], [0.0]))


def test_no_return_beams_clear_only_when_asked():
    s = _scan(Pose2D(1.05, 1.05, 0.0), [1.0], [np.pi], max_range=1.0, hits=[False])
    m = OccupancyMapper(_corridor())
    m.update(s)
    assert m.grid().free_mask[10, 1:11].all()
    quiet = OccupancyMapper(_corridor(), MappingParams(clear_no_return=False))
    quiet.update(s)
    assert quiet.grid().unknown_mask.all()


@pytest.mark.parametrize(
    "kw",
    [{"l_occ": 0.0}, {"l_free": 0.1}, {"l_min": 1.0}, {"occ_threshold": 9.0}, {"nan_policy": "x"}],
)
def test_bad_params(kw):
    with pytest.raises(ValueError):
        MappingParams(**kw)


def test_hit_offset_keeps_noisy_walls_their_true_thickness():
    # a noisy LiDAR (1 cm) facing a one-cell wall from 1 m: without the offset about half the
    # returns fall short into the free cell in front, which then reads occupied
    grid = _corridor()
    w = World(grid, [State(Pose2D(2.0, 1.0))], 0.0)
    lidar = Lidar(LidarParams(range_max=4.0, fov=0.6, n_beams=31, noise_std=0.01))
    plain = OccupancyMapper(grid)
    pushed = OccupancyMapper(grid, MappingParams.for_range_noise(0.01, grid.resolution))
    rng = np.random.default_rng(3)
    for _ in range(10):
        s = lidar.scan(w, 0, rng)
        plain.update(s)
        pushed.update(s)
    seen = slice(7, 14)  # rows the beams reach at the wall
    assert plain.grid().occupied_mask[seen, 29].sum() >= 4  # wall thickened to two cells
    assert pushed.grid().occupied_mask[seen, 29].sum() == 0
    assert pushed.grid().occupied_mask[seen, 30].all()
    assert MappingParams.for_range_noise(0.01, 0.1).hit_offset == pytest.approx(0.031)
    assert MappingParams.for_range_noise(0.5, 0.1).hit_offset == pytest.approx(0.05)  # half a cell
    assert MappingParams.for_range_noise(0.0, 0.1).hit_offset == 0.0
    with pytest.raises(ValueError, match="hit_offset"):
        MappingParams(hit_offset=-0.1)
    with pytest.raises(ValueError, match="range_std"):
        MappingParams.for_range_noise(float("nan"), 0.1)


def test_forget_occupied_returns_cells_near_a_point_to_unknown():
    m = OccupancyMapper(_corridor())
    for _ in range(3):
        m.update(_scan(Pose2D(1.05, 1.05, 0.0), [1.95, 1.95], [0.0, 0.1]))
    g = m.grid()
    occ = np.argwhere(g.occupied_mask)
    assert len(occ) >= 1 and g.free_mask[10, 15]
    # too far from the wall: nothing forgotten
    assert m.forget_occupied((1.0, 1.0), 1.0) == 0
    n = m.forget_occupied((3.0, 1.05), 0.5)
    assert n == len(occ)
    g2 = m.grid()
    assert not g2.occupied_mask.any()
    assert g2.unknown_mask[tuple(occ[0])]
    assert g2.free_mask[10, 15]  # free cells stay known
    # the next scan maps the wall again
    m.update(_scan(Pose2D(1.05, 1.05, 0.0), [1.95], [0.0]))
    assert m.grid().occupied_mask[10, 30]
