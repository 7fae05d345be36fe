"""Incremental inflation costmap: queued updates and diffs end where a full rebuild does."""

import numpy as np

from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.estimation.mapping import MapUpdate
from chainscout.planning.costmap import InflationCostmap, footprint_offsets


def _update(before: np.ndarray, after: np.ndarray) -> MapUpdate:
    def changed(value):
        return np.argwhere((after == value) & (before != value))

    return MapUpdate(changed(OCCUPIED), changed(FREE), changed(UNKNOWN), 0)


def _random_maps(rng, n=6, shape=(30, 40)):
    data = rng.choice([FREE, OCCUPIED, UNKNOWN], size=shape, p=[0.7, 0.1, 0.2]).astype(np.int8)
    maps = [data]
    for _ in range(n):
        d = maps[-1].copy()
        idx = rng.integers(0, d.size, 40)
        d.flat[idx] = rng.choice([FREE, OCCUPIED, UNKNOWN], size=40)
        maps.append(d)
    return maps


def test_queued_updates_match_a_full_rebuild():
    rng = np.random.default_rng(3)
    maps = _random_maps(rng)
    cm = InflationCostmap(maps[0].shape, 2.5)
    cm.rebuild(OccupancyGrid(maps[0], 0.1))
    for before, after in zip(maps[:-1], maps[1:], strict=True):
        known = OccupancyGrid(after, 0.1)
        new = cm.queue(_update(before, after))
        np.testing.assert_array_equal(new, np.argwhere((after == OCCUPIED) & (before != OCCUPIED)))
        full = InflationCostmap(after.shape, 2.5)
        full.rebuild(known)
        np.testing.assert_array_equal(cm.inflated(known), full.inflated(known))
        np.testing.assert_array_equal(cm.planning_grid(known).data, full.planning_grid(known).data)


def test_refresh_matches_a_full_rebuild_and_reports_new_obstacles():
    rng = np.random.default_rng(4)
    maps = _random_maps(rng)
    seen = []
    cm = InflationCostmap(maps[0].shape, 1.5, on_new_obstacles=seen.append)
    cm.rebuild(OccupancyGrid(maps[0], 0.1))
    assert seen == [None]
    for after in maps[1:]:
        known = OccupancyGrid(after, 0.1)
        new = cm.refresh(known)
        assert not cm.incremental  # the planning grid is rebuilt on demand
        full = InflationCostmap(after.shape, 1.5)
        np.testing.assert_array_equal(cm.planning_grid(known).data, full.planning_grid(known).data)
        assert cm.incremental
        if len(new):
            np.testing.assert_array_equal(seen[-1], new)


def test_robot_footprint_lifts_inflation_on_known_free_cells():
    data = np.zeros((9, 9), dtype=np.int8)
    data[4, 6] = OCCUPIED
    known = OccupancyGrid(data, 0.1)
    cm = InflationCostmap(data.shape, 2.0)
    assert cm.reach == 2 and len(cm.footprint) == len(footprint_offsets(2.0))
    assert cm.inflated(known)[4, 4]
    cells = np.array([[4, 4], [4, 6]])
    np.testing.assert_array_equal(cm.blocked(known, cells, (4, 4)), [False, True])
    grid = cm.planning_grid(known, (4, 4))
    assert grid.data[4, 4] == FREE and grid.data[4, 6] == OCCUPIED
    cm.extra_obstacles[0, 0] = True
    cm.rebuild(known)
    assert cm.inflated(known)[0, 0] and cm.inflated(known)[2, 0]


def test_relaxations_count_changes_that_can_make_cells_cheaper():
    d = np.full((20, 20), FREE, np.int8)
    d[5, 5] = OCCUPIED
    cm = InflationCostmap(d.shape, 1.5)
    cm.rebuild(OccupancyGrid(d, 0.1))
    assert cm.relaxations == 1  # a rebuild may clear anything
    more = d.copy()
    more[10, 10] = OCCUPIED  # only a new obstacle: nothing got cheaper
    cm.queue(_update(d, more))
    cm.inflated(OccupancyGrid(more, 0.1))
    assert cm.relaxations == 1
    less = more.copy()
    less[5, 5] = FREE  # an obstacle cleared
    cm.queue(_update(more, less))
    known = OccupancyGrid(less, 0.1)
    assert not cm.inflated(known)[5, 5] and cm.relaxations == 2


def test_planning_view_is_the_planning_grid_without_a_copy_unless_lifted():
    d = np.full((20, 20), FREE, np.int8)
    d[5, 5] = OCCUPIED
    d[0, :3] = UNKNOWN
    known = OccupancyGrid(d, 0.1)
    cm = InflationCostmap(d.shape, 1.5)
    cm.rebuild(known)
    view = cm.planning_view(known, (15, 15))
    np.testing.assert_array_equal(view.data, cm.planning_grid(known, (15, 15)).data)
    assert np.shares_memory(view.data, cm.planning_view(known).data)
    # the robot in the inflated band next to the obstacle: the lifted copy, as planning_grid
    lifted = cm.planning_view(known, (5, 6))
    np.testing.assert_array_equal(lifted.data, cm.planning_grid(known, (5, 6)).data)
    assert lifted.data[5, 6] == FREE and not np.shares_memory(lifted.data, view.data)


def _fresh_passability(plan: np.ndarray) -> np.ndarray:
    pad = np.zeros((plan.shape[0] + 2, plan.shape[1] + 2), np.uint8)
    pad[1:-1, 1:-1] = plan < 50
    return pad.ravel()


def test_kept_passability_matches_one_built_from_the_planning_grid():
    # queued updates (with obstacles cleared, so boxes are re-inflated), a refresh and a rebuild
    rng = np.random.default_rng(5)
    maps = _random_maps(rng, n=12)
    cm = InflationCostmap(maps[0].shape, 2.5)
    cm.rebuild(OccupancyGrid(maps[0], 0.1))
    cleared = 0
    for i, (before, after) in enumerate(zip(maps[:-1], maps[1:], strict=True)):
        known = OccupancyGrid(after, 0.1)
        cleared += int(((before == OCCUPIED) & (after != OCCUPIED)).any())
        if i == 5:
            cm.refresh(known)
        elif i == 8:
            cm.rebuild(known)
        else:
            cm.queue(_update(before, after))
        pas = cm.passability(known)
        np.testing.assert_array_equal(pas, _fresh_passability(cm.planning_view(known).data))
    assert cleared >= 3
    # a robot inside the inflated band gets a lifted grid: no kept passability for it
    inside = tuple(int(v) for v in np.argwhere(cm.mask & (maps[-1] == FREE))[0])
    assert cm.passability(OccupancyGrid(maps[-1], 0.1), inside) is None
