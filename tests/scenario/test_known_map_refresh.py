"""A known-map refresh that changes no cell's class keeps the map object and what was derived
from it; the mission is the same as with a new map on every refresh."""

from __future__ import annotations

import numpy as np

from chainscout.simulation.mission import Mission, sensing


def _always_new(m) -> None:
    # the refresh as first written: a new grid, its derived data dropped, every time
    m.known = m.mapper.grid()
    m._known_dist = None
    m._los = sensing.known_los(m)
    m._replan_check = True


def _run(monkeypatch, refresh, steps: int):
    with monkeypatch.context() as mp:
        if refresh is not None:
            mp.setattr(sensing, "refresh_known", refresh)
        m = Mission("paper-150-dynamic", seed=2, record_frames=False)
        m.reset()
        kept = 0
        for _ in range(steps):
            before = m.known
            m.step()
            kept += m.known is before and m.k % m.scenario.mapping.every_steps == 0
        return m, kept


def test_unchanged_refresh_keeps_the_map_and_the_mission(monkeypatch):
    new, kept = _run(monkeypatch, None, 150)
    ref, kept_ref = _run(monkeypatch, _always_new, 150)
    # the shortcut was taken (5 of the 50 refreshes measured), and only here
    assert kept >= 3 and kept_ref == 0
    assert np.array_equal(new.known.data, ref.known.data)
    assert np.array_equal(np.array(new.states), np.array(ref.states))
    assert np.array_equal(new.chain_pose_estimates(), ref.chain_pose_estimates())
    assert new.detections_used == ref.detections_used and new.replans == ref.replans
    assert new.chain.roles == ref.chain.roles and new.collisions == ref.collisions
