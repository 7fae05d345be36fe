"""Coverage of the true map by the monitors' visibility."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import OutsideMap
from chainscout.core.grid import OccupancyGrid
from chainscout.estimation.coverage import (
    coverage,
    reachable_free,
    visibility_map,
    write_coverage_png,
)


def _two_rooms(door: bool = True):
    """10 m x 5 m at 0.1 m: left room x<5, right room x>5, wall at x=5 with an optional door,
    and a sealed 1 m x 1 m closet in the left room."""
    occ = np.zeros((50, 100), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, 50] = True
    if door:
        occ[20:30, 50] = False
    occ[35:46, 5:16] = True
    occ[36:45, 6:15] = False  # the sealed closet's inside is free but unreachable
    return OccupancyGrid.from_occupied(occ, 0.1)


def test_reachable_area_excludes_sealed_pockets():
    g = _two_rooms()
    reach = reachable_free(g, (2.0, 1.0))
    closet = 9 * 9
    assert reach.sum() == g.free_mask.sum() - closet
    sealed = reachable_free(_two_rooms(door=False), (2.0, 1.0))
    assert sealed.sum() < 0.55 * reach.sum()


def test_one_monitor_sees_its_room_and_a_second_completes_it():
    g = _two_rooms()
    left = coverage(g, [[2.5, 2.5]], max_range=20.0)
    # its own room (about half the area) plus the cone it sees through the door
    assert 0.5 < left.fraction < 0.75
    both = coverage(g, [[2.5, 2.5], [7.5, 2.5]], max_range=20.0)
    assert both.fraction > 0.97
    assert both.n_seen <= both.n_reachable
    assert both.per_monitor.tolist()[0] == left.n_seen
    assert both.area_seen_m2 == pytest.approx(both.n_seen * 0.01)


def test_range_and_field_of_view_limit_what_is_seen():
    g = _two_rooms(door=False)
    full = coverage(g, [[2.5, 2.5]], 20.0).n_seen
    short = coverage(g, [[2.5, 2.5]], 1.0).n_seen
    # a 1 m disc is about pi m^2 = 314 cells
    assert 250 < short < 360
    half = coverage(g, [[2.5, 2.5, 0.0]], 20.0, fov=np.pi).n_seen
    assert 0.4 * full < half < 0.6 * full


def test_walls_block_sight():
    g = _two_rooms(door=False)
    seen, masks = visibility_map(g, [[2.5, 2.5]], 20.0)
    right = np.zeros(g.shape, dtype=bool)
    right[:, 52:] = True
    assert not (seen & right).any()
    assert len(masks) == 1


def test_bad_inputs():
    g = _two_rooms()
    with pytest.raises(OutsideMap, match=r"\(50\.000, 2\.000\) m is outside"):
        coverage(g, [[50.0, 2.0]], 5.0)
    with pytest.raises(ValueError, match="finite"):
        coverage(g, [[2.0, 2.0]], 5.0, start_xy=(float("nan"), 2.0))
    with pytest.raises(OutsideMap, match="not on a free cell"):
        coverage(g, [[5.05, 1.0]], 5.0)
    with pytest.raises(ValueError, match="start_xy"):
        coverage(g, np.zeros((0, 2)), 5.0)
    none = coverage(g, np.zeros((0, 2)), 5.0, start_xy=(2.0, 2.0))
    assert none.fraction == 0.0
    with pytest.raises(ValueError, match=r"\(K, 2\)"):
        visibility_map(g, np.zeros((2, 4)), 5.0)


def test_png(tmp_path):
    g = _two_rooms()
    r = coverage(g, [[2.5, 2.5]], 20.0)
    p = write_coverage_png(tmp_path / "cov.png", g, r, [[2.5, 2.5]])
    assert p.stat().st_size > 1000
