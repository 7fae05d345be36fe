"""The steering primitives of the mission policy: the windowed forms against the first ones."""

from __future__ import annotations

import numpy as np

from chainscout.simulation.mission.controllers import (
    crop_points,
    trail_virtual,
    trail_virtual_of,
    trail_virtual_whole,
)


def _trails(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(1, 450))
        # breadcrumbs about 0.1 m apart with turns, standing spells (repeated points) and jumps
        steps = rng.normal(0.0, 0.07, (n, 2))
        steps[rng.random(n) < 0.15] = 0.0
        steps[rng.random(n) < 0.02] *= 30.0
        yield np.cumsum(steps, axis=0) + rng.uniform(-20, 20, 2)


def test_windowed_trail_virtual_is_bit_identical_to_the_whole_trail():
    windowed = 0
    for t in _trails(5, 600):
        for spacing in (0.05, 0.7, 1.4, 6.0):
            ref_pose, ref_k = trail_virtual_whole(t, spacing)
            pose, k = trail_virtual(t, spacing)
            assert np.array_equal(pose, ref_pose) and k == ref_k
            pts = [p.copy() for p in t[:-1]]
            if pts:
                assert np.array_equal(trail_virtual_of(pts, t[-1], spacing), ref_pose)
            windowed += len(t) > 17 and ref_k >= len(t) - 17
    assert windowed > 500  # most answers come from the first window, as in a mission


def _crop_reference(points, xy, radius, voxel):
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return p.reshape(0, 2)
    near = p[np.hypot(*(p - np.asarray(xy)[:2]).T) <= radius]
    if len(near) == 0:
        return near
    key = np.floor(near / voxel).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return near[np.sort(first)]


def test_crop_points_keeps_the_first_point_of_each_voxel_as_before():
    rng = np.random.default_rng(2)
    kept = 0
    for _ in range(300):
        n = int(rng.integers(0, 900))
        pts = rng.uniform(-6.0, 6.0, (n, 2)) + rng.uniform(-50, 50, 2)
        if n:
            # repeated points and points on voxel edges
            dup = rng.random(n) < 0.2
            pts[dup] = pts[rng.integers(0, n, int(dup.sum()))]
            edge = rng.random(n) < 0.1
            pts[edge] = np.round(pts[edge], 1)
        xy = pts[0] if n else np.zeros(2)
        for voxel in (0.05, 0.1, 0.3):
            out = crop_points(pts, xy, 4.0, voxel)
            assert np.array_equal(out, _crop_reference(pts, xy, 4.0, voxel))
            kept += len(out)
    assert kept > 10000


def test_a_team_of_nmpcs_shares_one_problem_and_drives_as_with_one_each():
    from chainscout.simulation.mission import Mission, make_local_controller

    def run(own: bool):
        m = Mission("demo", controller="mpc", seed=3, record_frames=False)
        m.reset()
        if own:
            tol = m.local[0].params.goal_tolerance
            m.local = [make_local_controller(m.scenario, m.dt_control, tol) for _ in range(m.n)]
        else:
            first = m.local[0]
            assert all(c._solvers is first._solvers for c in m.local)
            assert set(first._solvers) == {False, True}  # both variants before the first step
        poses = []
        for _ in range(40):
            m.step()
            poses.append(m.true_poses().copy())
        return np.array(poses)

    shared, own = run(False), run(True)
    assert np.ptp(shared[:, :, :2], axis=0).max() > 0.3  # the team moved
    np.testing.assert_array_equal(shared, own)
