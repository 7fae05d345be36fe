"""Detection of unexplained points, clustering, cross-monitor fusion, Kalman tracks."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.grid import OccupancyGrid
from chainscout.estimation.tracking import (
    MultiTargetTracker,
    TrackerParams,
    cluster_points,
    detect,
    fit_disc,
    fuse_detections,
    unexplained_points,
)


def _box():
    occ = np.zeros((60, 60), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return OccupancyGrid.from_occupied(occ, 0.1)


def test_points_on_walls_are_explained_others_not():
    g = _box()
    pts = np.array([[0.05, 3.0], [0.2, 3.0], [3.0, 3.0], [10.0, 10.0]])
    assert unexplained_points(pts, g, 0.25).tolist() == [False, False, True, False]


def test_clusters_and_detection_centroid_correction():
    g = _box()
    ang = np.linspace(-np.pi / 2, np.pi / 2, 15) + np.pi  # the half of the disc facing x < 3
    disc = np.array([3.0, 3.0]) + 0.25 * np.column_stack([np.cos(ang), np.sin(ang)])
    wall = np.column_stack([np.full(20, 0.05), np.linspace(1, 5, 20)])
    noise = np.array([[4.5, 1.0]])
    pts = np.vstack([disc, wall, noise])
    assert len(cluster_points(disc, 0.3, 2)) == 1
    d0 = detect(pts, (1.0, 3.0), g, TrackerParams())
    assert d0.shape == (1, 2)  # wall explained, lone point too small a cluster
    assert np.linalg.norm(d0[0] - [3.0, 3.0]) > 0.1  # centroid of the visible arc is biased
    d1 = detect(pts, (1.0, 3.0), g, TrackerParams(target_radius=0.25))
    assert np.linalg.norm(d1[0] - [3.0, 3.0]) < 0.03


def test_fusion_of_detections_across_monitors():
    a = np.array([[1.0, 1.0], [4.0, 4.0]])
    b = np.array([[1.2, 1.0]])
    f = fuse_detections([a, b, np.zeros((0, 2))], 0.5)
    assert len(f) == 2
    assert any(np.allclose(x, [1.1, 1.0]) for x in f)


def test_constant_velocity_track_birth_and_death():
    p = TrackerParams(confirm_m=3, confirm_n=5, max_misses=3)
    tr = MultiTargetTracker(p, dt=0.1)
    rng = np.random.default_rng(0)
    out = []
    for k in range(1, 31):
        z = np.array([[0.5 * k * 0.1, 1.0]]) + rng.normal(0, 0.03, (1, 2))
        out.append(tr.step(z))
    assert out[0] == [] and out[1] == []  # tentative until 3 hits
    assert len(out[2]) == 1
    assert len({t.id for o in out[2:] for t in o}) == 1
    final = out[-1][0]
    assert final.velocity == pytest.approx([0.5, 0.0], abs=0.1)
    for _ in range(3):
        assert len(tr.step(np.zeros((0, 2)))) == 1  # coasting through misses
    assert tr.step(np.zeros((0, 2))) == []


def test_out_of_view_tracks_are_unobserved_not_missed():
    tr = MultiTargetTracker(TrackerParams(max_misses=2, max_unobserved_s=1.0), dt=0.1)
    for k in range(5):
        tr.step([[1.0 + 0.05 * k, 1.0]])

    def nowhere(xy):
        return np.zeros(len(xy), dtype=bool)

    for _ in range(5):
        tracks = tr.step(np.zeros((0, 2)), in_view=nowhere)
    assert len(tracks) == 1 and not tracks[0].observed and tracks[0].misses == 0
    for _ in range(6):
        tracks = tr.step(np.zeros((0, 2)), in_view=nowhere)
    assert tracks == []  # dropped after max_unobserved_s


def test_two_crossing_targets_keep_their_ids():
    tr = MultiTargetTracker(TrackerParams(), dt=0.1)
    rng = np.random.default_rng(1)
    ids = []
    for k in range(1, 60):
        t = 0.1 * k
        z = np.array([[t, 0.8 * t], [t, 4.0 - 0.8 * t]]) + rng.normal(0, 0.03, (2, 2))
        tracks = tr.step(z)
        if len(tracks) == 2:
            ids.append([min(tracks, key=lambda x: abs(x.position[1] - 0.8 * t)).id])
    assert len(ids) > 40
    assert len({i[0] for i in ids}) == 1


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"confirm_m": 6, "confirm_n": 5}, "confirm_m"),
        ({"gate_chi2": 0}, "gate_chi2"),
        ({"target_radius": -1}, "target_radius"),
        ({"max_misses": 0}, "max_misses"),
    ],
)
def test_params_validated(kw, field):
    with pytest.raises(ConfigError, match=field):
        TrackerParams(**kw)


def test_bad_detections_and_dt():
    with pytest.raises(ConfigError, match="dt"):
        MultiTargetTracker(dt=0.0)
    tr = MultiTargetTracker()
    assert tr.step(np.array([[np.nan, 1.0]])) == []
    assert tr.tracks == []


# -- discs close together: split clusters ------------------------------------------------------
_SENSOR = np.array([2.0, 3.0])
_DIRS = np.column_stack(
    [np.cos(np.linspace(-np.pi, np.pi, 180, endpoint=False)),
     np.sin(np.linspace(-np.pi, np.pi, 180, endpoint=False))]
)  # fmt: skip


def _disc_scan(centres, seed, noise=0.01):
    """Returns of a 180-beam LiDAR at ``_SENSOR`` off discs of radius 0.2 m (range noise, m)."""
    from chainscout.core.raycast import ray_circle_ranges

    r, _ = ray_circle_ranges(_SENSOR, _DIRS, np.array(centres), np.full(len(centres), 0.2), 5.0)
    ok = np.isfinite(r)
    rr = r[ok] + np.random.default_rng(seed).normal(0.0, noise, ok.sum())
    return _SENSOR + rr[:, None] * _DIRS[ok]


_OWN = dict(target_radius=0.2, max_extent=0.7)


@pytest.mark.parametrize(
    "centres",
    [
        [[4.0, 2.8], [4.0, 3.2]],  # touching, side by side
        [[3.5, 2.75], [3.5, 3.25]],  # 0.1 m apart: one cluster wider than a disc
        [[4.0, 2.85], [4.3, 3.15]],  # one behind the other
    ],
)
def test_two_discs_close_together_are_two_detections(centres):
    hits = 0
    for seed in range(20):
        pts = _disc_scan(centres, seed)
        d = detect(pts, _SENSOR, _box(), TrackerParams(**_OWN, disc_fit_rms=0.015))
        err = [float(np.min(np.hypot(*(d - c).T))) for c in np.array(centres)] if len(d) else []
        hits += len(d) == 2 and max(err) < 0.04
        # without the split they are one detection between the discs, or none
        old = detect(pts, _SENSOR, _box(), TrackerParams(**_OWN))
        assert len(old) <= 1
    assert hits >= 19


def test_one_disc_is_one_detection_at_its_fitted_centre():
    g = _box()
    shaped = TrackerParams(**_OWN, disc_fit_rms=0.015)
    err, err_push = [], []
    for seed in range(20):
        pts = _disc_scan([[4.0, 3.1]], seed)
        d = detect(pts, _SENSOR, g, shaped)
        assert len(d) == 1
        err.append(np.hypot(*(d[0] - [4.0, 3.1])))
        err_push.append(np.hypot(*(detect(pts, _SENSOR, g, TrackerParams(**_OWN))[0] - [4.0, 3.1])))
    # the half-circle offset assumes the whole facing half is seen; the fit does not
    assert np.median(err) < 0.015 < 0.03 < np.median(err_push)


@pytest.mark.parametrize("length", [0.5, 1.0])
def test_walls_and_corners_the_map_lacks_are_no_detection(length):
    g = _box()
    shaped = TrackerParams(**_OWN, disc_fit_rms=0.015)
    rng = np.random.default_rng(int(10 * length))
    # a stretch of wall across the view at x = 4 m, one return every 2 degrees
    ang = np.arange(-np.arctan2(length / 2, 2.0), np.arctan2(length / 2, 2.0), np.radians(2))
    wall = np.column_stack([np.full(len(ang), 4.0), _SENSOR[1] + 2.0 * np.tan(ang)])
    wall[:, 0] += rng.normal(0, 0.01, len(ang))
    assert len(detect(wall, _SENSOR, g, shaped)) == 0
    # the same wall turning a corner towards the sensor
    leg = np.column_stack([np.linspace(3.95, 3.7, 5), np.full(5, wall[-1, 1])])
    assert len(detect(np.vstack([wall, leg]), _SENSOR, g, shaped)) == 0
    # without the shape test a short stretch is taken for a target
    if length < 0.7:
        assert len(detect(wall, _SENSOR, g, TrackerParams(**_OWN))) == 1


def test_fit_disc_recovers_the_centre_and_judges_shape():
    c = np.array([4.0, 3.1])
    ang = np.pi + np.linspace(-1.2, 1.2, 9)  # the arc facing the sensor
    arc = c + 0.2 * np.column_stack([np.cos(ang), np.sin(ang)])
    fc, rms = fit_disc(arc, _SENSOR, 0.2)
    assert np.allclose(fc, c, atol=1e-6) and rms < 1e-6
    line = np.column_stack([np.full(9, 4.0), np.linspace(2.8, 3.2, 9)])
    assert fit_disc(line, _SENSOR, 0.2)[1] > 0.02
    # returns curved away from the sensor (a concave wall) are no disc seen from outside
    inner = c + 0.2 * np.column_stack([np.cos(ang - np.pi), np.sin(ang - np.pi)]) - [0.4, 0.0]
    assert fit_disc(inner, _SENSOR, 0.2)[1] > 0.02


def test_disc_fit_rms_validated():
    with pytest.raises(ConfigError, match="disc_fit_rms"):
        TrackerParams(disc_fit_rms=-0.01)
