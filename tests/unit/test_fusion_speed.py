"""Fusion speed-ups: bookkeeping computed once per view or from matches already found gives what
the recomputing path gave (Open3D's information matrix, the eigen-decomposition's normals); loops
registered from the odometry chain keep the accuracy on the benchmark room."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from chainscout.core.errors import ConfigError
from chainscout.core.se2 import relative
from chainscout.estimation.fusion import (
    FusionParams,
    demo_room,
    pose_errors,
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


def _bench_room(seed: int, k: int = 10, n: int = 1000):
    """The scene of ``chainscout bench fusion``: k views x n beams, 0.2 m / 3 deg pose noise."""
    from chainscout.estimation.fusion import View, perturb_poses

    occ, res, origin = demo_room()
    s = np.linspace(0.0, 1.0, k)
    truth = np.column_stack([1.5 + 9.0 * s, 4.0 + 1.5 * np.sin(3.0 * s), 1.5 * s])
    rng = np.random.default_rng(seed)
    pts = simulated_points(occ, res, origin, truth, n, 10.0, 0.01, rng)
    noisy = perturb_poses(truth, 0.2, np.radians(3.0), rng)
    base = dict(prior_sigma_xy=0.2, prior_sigma_theta=float(np.radians(3.0)))
    return truth, [View(p, q) for p, q in zip(pts, noisy, strict=True)], base


def _loop_errors(res, truth) -> dict:
    out = {}
    for p in res.pairs:
        if p.kind == "loop" and p.accepted:
            out[(p.source, p.target)] = float(
                np.hypot(*(p.relative - relative(truth[p.target], truth[p.source]))[:2])
            )
    return out


def test_loops_from_the_odometry_chain_avoid_the_aliased_optimum():
    """Benchmark room, seed 7: views 3 and 7/8 see each other through the partition's door.
    Registered from the estimates over all levels, both loops lock 0.14 m off and the loop gate
    (at its conservative sigmas) lets them in; from the odometry chain they register right."""
    from chainscout.estimation.fusion import fuse_views

    truth, views, base = _bench_room(7)
    old = fuse_views(views, FusionParams(**base, loop_icp_levels=0))
    new = fuse_views(views, FusionParams(**base))
    chain = fuse_views(views, FusionParams(**base, use_pose_graph=False, max_pairs_per_view=0))
    e_old, e_new = _loop_errors(old, truth), _loop_errors(new, truth)
    assert e_old[(7, 3)] > 0.1 and e_old[(8, 3)] > 0.1
    assert e_new.keys() == e_old.keys()  # the same loops, accepted
    assert max(e_new.values()) < 0.015, e_new
    err = {
        n: np.median(pose_errors(r.poses, truth)[0])
        for n, r in [("old", old), ("new", new), ("chain", chain)]
    }
    # measured: 11.5 mm (loops from the estimates), 1.45 mm, ICP chain 3.0 mm
    assert err["new"] < 0.002 and err["new"] < err["chain"] < err["old"], err


@pytest.mark.parametrize("seed", [11, 123])
def test_pose_graph_beats_the_icp_chain_on_other_rooms(seed):
    """Other seeds of the benchmark room (measured: 2.6 / 2.4 mm against the chain's
    4.2 / 4.4 mm and 205 / 303 mm before registration)."""
    from chainscout.estimation.fusion import fuse_views

    truth, views, base = _bench_room(seed)
    pg = fuse_views(views, FusionParams(**base))
    chain = fuse_views(views, FusionParams(**base, use_pose_graph=False, max_pairs_per_view=0))
    e_pg = np.median(pose_errors(pg.poses, truth)[0])
    e_chain = np.median(pose_errors(chain.poses, truth)[0])
    assert e_pg < 0.0035 and e_pg < e_chain, (e_pg, e_chain)
    assert all(p.accepted for p in pg.pairs if p.kind == "odometry")


def test_pose_graph_drops_the_contradicted_edge_only():
    """A loop edge 0.5 m off is dropped (the worst chi-square, one per round) and the consistent
    ones are kept; the views end within a few mm of the truth."""
    from chainscout.estimation.fusion.posegraph import _optimise_graph

    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.1], [2.0, 0.3, 0.2], [3.0, 0.2, 0.1]])
    rng = np.random.default_rng(4)
    noisy = truth + rng.normal(size=truth.shape) * np.array([0.1, 0.1, 0.02])
    info = np.diag([1e6, 1e6, 1.0 / 0.003**2, 1.0 / 0.01**2, 1.0 / 0.01**2, 1.0 / 0.01**2])

    def edge(s, t, off=(0.0, 0.0, 0.0)):
        rel = relative(truth[t], truth[s]) + np.asarray(off)
        return (s, t, se2_to_matrix(rel), info, abs(s - t) > 1, len(edges))

    edges = []
    for s, t in [(1, 0), (2, 1), (3, 2), (2, 0), (3, 1)]:
        edges.append(edge(s, t))
    edges.append(edge(3, 0, (0.5, 0.0, 0.0)))
    params = FusionParams(prior_sigma_xy=0.1, prior_sigma_theta=0.02)
    poses, keep = _optimise_graph(noisy, edges, params)
    assert keep == [0, 1, 2, 3, 4]
    t_err, _ = pose_errors(poses, truth)
    assert t_err.max() < 0.005, t_err
    _, keep_all = _optimise_graph(noisy, edges[:5], params)
    assert keep_all == [0, 1, 2, 3, 4]
