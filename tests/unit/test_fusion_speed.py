"""Fusion bookkeeping computed once per view or from matches already found gives what the
recomputing path gave: Open3D's information matrix, the eigen-decomposition's normals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from chainscout.core.errors import ConfigError
from chainscout.core.se2 import relative
from chainscout.estimation.fusion import (
    FusionParams,
    demo_room,
    se2_to_matrix,
    simulated_points,
)
from chainscout.estimation.fusion.registration import _cloud, _match_stats, _planar_normals


@pytest.fixture(scope="module")
def scans():
    occ, res, origin = demo_room()
    s = np.linspace(0.0, 1.0, 5)
    truth = np.column_stack([1.5 + 9.0 * s, 4.0 + 1.5 * np.sin(3.0 * s), 1.5 * s])
    pts = simulated_points(occ, res, origin, truth, 720, 10.0, 0.01, np.random.default_rng(3))
    return truth, [_cloud(p, 0.0, 0.05) for p in pts]


def test_information_from_the_fitness_matches_equals_open3d(scans):
    import open3d as o3d

    truth, down = scans
    xy = [np.asarray(pc.points)[:, :2] for pc in down]
    for s, t, off in [(1, 0, 0.0), (2, 0, 0.02), (4, 2, -0.03)]:
        T = se2_to_matrix(relative(truth[t], truth[s]) + np.array([off, -off, off]))
        ref = o3d.pipelines.registration.get_information_matrix_from_point_clouds(
            down[s], down[t], 0.06, T
        )
        nrm = np.zeros((len(xy[t]), 2))
        *_, info = _match_stats(xy[s], cKDTree(xy[t]), T, nrm, 0.15, 0.06, xy[t])
        assert ref[3, 3] > 100  # a real overlap, not two empty sums
        np.testing.assert_allclose(info, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_closed_form_normals_equal_the_eigen_decomposition(scans):
    _, down = scans
    xy = np.asarray(down[2].points)[:, :2]
    xy = np.vstack([xy, [[50.0, 50.0]]])  # an isolated point: no line to fit
    got = _planar_normals(xy, 0.3)
    # reference: the smallest eigenvector of each neighbourhood's scatter, as numpy's eigh gives
    d, j = cKDTree(xy).query(xy, k=8, distance_upper_bound=0.3)
    ok = np.isfinite(d)
    q = xy[np.where(ok, j, 0)]
    w = ok[..., None].astype(float)
    mean = (q * w).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)[:, None]
    r = (q - mean[:, None, :]) * w
    ref = np.linalg.eigh(np.einsum("mki,mkj->mij", r, r))[1][:, :, 0]
    ref[ok.sum(axis=1) < 3] = 0.0
    assert np.all(got[-1] == 0.0) and (ref[:-1] != 0).any()
    # normals have no sign: compare n n^T
    np.testing.assert_allclose(
        np.einsum("mi,mj->mij", got, got), np.einsum("mi,mj->mij", ref, ref), atol=1e-12
    )


@pytest.mark.parametrize("levels", [-1, 5, 1.5])
def test_loop_icp_levels_is_validated(levels):
    with pytest.raises(ConfigError, match="loop_icp_levels"):
        FusionParams(loop_icp_levels=levels)
