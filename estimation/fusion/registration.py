"""Pairwise ICP of overlapping views and the gates that accept or reject a pair
(step 1 of :mod:`estimation.fusion`)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from chainscout.core.angles import wrap_angle
from chainscout.core.se2 import compose, relative
from chainscout.estimation.fusion.homogeneous import matrix_to_se2, se2_to_matrix
from chainscout.estimation.fusion.types import FusionParams, PairResult


def _cloud(points2: np.ndarray, z: float, voxel: float | None):
    import open3d as o3d

    xyz = np.column_stack([points2, np.full(len(points2), z)])
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    return pc.voxel_down_sample(voxel) if voxel else pc


def _set_planar_normals(pc, radius: float) -> None:
    """Give each point of a planar cloud the in-plane normal of its local line fit (PCA)."""
    import open3d as o3d

    xy = np.asarray(pc.points)[:, :2]
    n = np.zeros((len(xy), 3))
    if len(xy) >= 2:
        tree = cKDTree(xy)
        nb = tree.query_ball_point(xy, radius)
        for i, js in enumerate(nb):
            if len(js) < 3:
                continue
            q = xy[js] - xy[js].mean(axis=0)
            w, v = np.linalg.eigh(q.T @ q)
            n[i, :2] = v[:, 0]
    pc.normals = o3d.utility.Vector3dVector(n)


def _planar_normals(xy: np.ndarray, radius: float, k: int = 8, tree=None) -> np.ndarray:
    """``(M, 2)`` unit in-plane normals of the line through each point's neighbours (zero where
    fewer than three neighbours lie within ``radius``); ``tree`` is ``xy``'s KD-tree if built."""
    n = np.zeros((len(xy), 2))
    if len(xy) < 3:
        return n
    k = min(k, len(xy))
    d, j = (tree if tree is not None else cKDTree(xy)).query(xy, k=k, distance_upper_bound=radius)
    ok = np.isfinite(d)
    jj = np.where(ok, j, 0)
    q = xy[jj]  # (M, k, 2)
    cnt = ok.sum(axis=1)
    w = ok[..., None].astype(float)
    mean = (q * w).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    r = (q - mean[:, None, :]) * w
    a = np.einsum("mk,mk->m", r[..., 0], r[..., 0])
    b = np.einsum("mk,mk->m", r[..., 0], r[..., 1])
    c = np.einsum("mk,mk->m", r[..., 1], r[..., 1])
    # the scatter's major axis of a 2x2 [[a, b], [b, c]] in closed form (a batched eigh costs
    # more than the rest of the fit); the normal is its perpendicular, the minor axis
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    n = np.column_stack([-np.sin(phi), np.cos(phi)])
    n[cnt < 3] = 0.0
    return n


def _match_stats(src_xy, tree, T, normals, fit_dist: float, normal_dist: float, tgt_xy=None):
    """Nearest-neighbour matches of the source under ``T`` in the target's KD-tree.

    Returns fitness and inlier RMSE within ``fit_dist`` (as Open3D's evaluate_registration),
    the mean ``n n^T`` (2x2) of the target normals matched within ``normal_dist`` with the
    number of those matches, and (given the target points ``tgt_xy``, else None) the 6x6
    information matrix of the matches within ``normal_dist`` (:func:`_information`).
    """
    c, s_ = T[0, 0], T[1, 0]
    p = src_xy @ np.array([[c, s_], [-s_, c]]) + T[:2, 3]
    d, j = tree.query(p, distance_upper_bound=max(fit_dist, normal_dist))
    inl = d <= fit_dist
    fitness = float(inl.mean()) if len(p) else 0.0
    rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else 0.0
    near = j[d <= normal_dist]
    info = None if tgt_xy is None else _information(tgt_xy[near])
    n = normals[near]
    n = n[(n[:, 0] != 0.0) | (n[:, 1] != 0.0)]
    N = n.T @ n / len(n) if len(n) else np.zeros((2, 2))
    return fitness, rmse, N, len(n), info


def _information(q: np.ndarray) -> np.ndarray:
    """Open3D's ``get_information_matrix_from_point_clouds`` of planar matches: the sum over the
    matched target points ``q`` (``(n, 2)``, z = 0) of ``G^T G`` with ``G = [-[q]x | I]`` in
    Open3D's (rx, ry, rz, tx, ty, tz) order. From the matches already found for the fitness,
    rather than a second correspondence search and 3-D cloud."""
    x, y = q[:, 0], q[:, 1]
    sx, sy = float(x.sum()), float(y.sum())
    sxx, syy, sxy = float(x @ x), float(y @ y), float(x @ y)
    info = np.zeros((6, 6))
    info[0, 0], info[1, 1], info[2, 2] = syy, sxx, sxx + syy
    info[0, 1] = -sxy
    info[0, 5], info[1, 5] = sy, -sx
    info[2, 3], info[2, 4] = -sy, sx
    info[3, 3] = info[4, 4] = info[5, 5] = float(len(q))
    return np.triu(info) + np.triu(info, 1).T


def _candidate_pairs(poses: np.ndarray, params: FusionParams) -> list[tuple[int, int, str]]:
    n = len(poses)
    out = [(i + 1, i, "odometry") for i in range(n - 1)]
    if params.max_pairs_per_view == 0 or n < 3:
        return out
    d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
    seen = set()
    for i in range(n):
        near = [
            j for j in np.argsort(d[i]) if abs(j - i) > 1 and d[i, j] < params.pair_max_distance
        ]
        for j in near[: params.max_pairs_per_view]:
            a, b = (int(max(i, j)), int(min(i, j)))
            if (a, b) not in seen:
                seen.add((a, b))
                out.append((a, b, "loop"))
    return out


def _register_pairs(down, poses: np.ndarray, params: FusionParams):
    """Pairwise ICP; returns all pair results and the accepted edges (source, target, T, info)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    p2p = (
        reg.TransformationEstimationPointToPlane()
        if params.icp_method == "point_to_line"
        else reg.TransformationEstimationPointToPoint()
    )
    crit = reg.ICPConvergenceCriteria(
        relative_fitness=1e-4, relative_rmse=1e-4, max_iteration=params.icp_max_iterations
    )
    # coarse levels match on coarser clouds (a voxel a quarter of the correspondence distance):
    # as accurate at that level and several times cheaper
    levels = {}
    for dist in params.icp_distances:
        vox = max(params.voxel_size, dist / 4.0)
        if vox not in levels:
            levels[vox] = [
                pc.voxel_down_sample(vox) if vox > params.voxel_size else pc for pc in down
            ]
            if params.icp_method == "point_to_line":
                for pc in levels[vox]:
                    _set_planar_normals(pc, max(params.normal_radius, 2.5 * vox))
    level_of = {dist: levels[max(params.voxel_size, dist / 4.0)] for dist in params.icp_distances}
    results, edges = [], []
    # accepted odometry: source -> (relative pose, heading sigma, degenerate geometry)
    odo: dict[int, tuple[np.ndarray, float, bool]] = {}
    # per view once, shared by every pair it is in: points, KD-tree, wall normals
    xy = [np.asarray(pc.points)[:, :2] for pc in down]
    trees = [cKDTree(q) for q in xy]
    normals = [
        _planar_normals(q, params.normal_radius, tree=tr) for q, tr in zip(xy, trees, strict=True)
    ]
    fine = params.icp_distances[-1]
    loop_levels = params.icp_distances[len(params.icp_distances) - params.loop_icp_levels :]
    # odometry pairs come first in the candidates, so a loop sees every odometry result
    for s, t, kind in _candidate_pairs(poses, params):
        rel0 = relative(poses[t], poses[s])
        if kind == "loop" and np.hypot(*rel0[:2]) >= params.pair_max_distance:
            continue
        start, dists = rel0, params.icp_distances
        chain = _odometry_prediction(s, t, odo, params) if kind == "loop" else None
        if chain is not None and loop_levels:
            # the accepted odometry between the two views predicts their relative pose far
            # better than the two independent estimates do (millimetres against the estimates'
            # decimetres): start there and run only the fine levels. Several times cheaper, and
            # coarse levels started from the estimates can lock onto an aliased optimum (a wall
            # seen through a door) that the loop gate, at its conservative sigmas, lets through.
            start, dists = chain[0], loop_levels
        T = se2_to_matrix(start)
        for dist in dists:
            r = reg.registration_icp(level_of[dist][s], level_of[dist][t], dist, T, p2p, crit)
            T = se2_to_matrix(matrix_to_se2(r.transformation))
        fitness, rmse, N, n_ok, info = _match_stats(
            xy[s], trees[t], T, normals[t], params.fitness_distance, fine, xy[t]
        )
        rel = matrix_to_se2(T)
        dxy = float(np.hypot(*(rel[:2] - rel0[:2])))
        dth = abs(wrap_angle(rel[2] - rel0[2]))
        reason = ""
        n_inl = int(round(fitness * len(xy[s])))
        if fitness < params.min_fitness:
            reason = f"fitness {fitness:.2f} < {params.min_fitness}"
        elif rmse > params.max_inlier_rmse:
            reason = f"inlier RMSE {rmse:.3f} m > {params.max_inlier_rmse}"
        elif n_inl < params.min_correspondences:
            reason = f"{n_inl} correspondences < {params.min_correspondences}"
        elif dxy > params.max_correction_m:
            reason = f"translation correction {dxy:.2f} m > {params.max_correction_m}"
        elif dth > params.max_correction_rad:
            reason = f"heading correction {dth:.2f} rad > {params.max_correction_rad}"
        elif (why := _prior_check(rel, rel0, params)) != "":
            reason = why
        elif kind == "loop":
            reason = _loop_check(rel, rel0, chain, params)
        ok = not reason
        results.append(PairResult(s, t, kind, fitness, rmse, ok, rel, reason))
        if ok:
            # Open3D sums one unit-weight term per correspondence: its translation block is
            # n_corr * I. Correspondences of two scans share systematic errors, so n_corr-fold
            # confidence is far too much; normalise to one correspondence and give the pair the
            # translation uncertainty pair_sigma_xy (rotation follows from the points' spread).
            n_corr = max(float(info[3, 3]), 1.0)
            info = info / (n_corr * params.pair_sigma_xy**2)
            # Point-to-point information is isotropic in translation, blind to a corridor's
            # sliding direction. Reweight the translation coordinates by the distribution of the
            # matched wall normals (a congruence, so the matrix stays positive semi-definite).
            w, v = np.linalg.eigh(2.0 * N)
            degenerate = n_ok == 0 or w[0] < params.degenerate_ratio * w[1]
            if degenerate:
                # the few normals along a corridor come from clutter; the slide stays unknown
                w[0] = 0.0
            S = np.eye(6)
            S[3:5, 3:5] = v @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ v.T
            info = S.T @ info @ S
            edges.append((s, t, T, info, kind == "loop", len(results) - 1))
            if kind == "odometry":
                sub = np.linalg.pinv(info[np.ix_([3, 4, 2], [3, 4, 2])])
                odo[s] = (rel, float(np.sqrt(max(sub[2, 2], 0.0))), degenerate)
    return results, edges


def _odometry_prediction(s: int, t: int, odo, params: FusionParams):
    """Relative pose of view ``s`` in view ``t``'s frame composed from the accepted odometry
    registrations between them, with its translation and heading variances (m^2, rad^2); None
    when that chain is broken or runs through a degenerate (corridor-like) pair."""
    if not all(k in odo and not odo[k][2] for k in range(t + 1, s + 1)):
        return None
    pred = np.zeros(3)
    var_th = 0.0
    for k in range(t + 1, s + 1):
        pred = compose(pred, odo[k][0])
        var_th += odo[k][1] ** 2
    var_xy = (s - t) * params.pair_sigma_xy**2 + float(pred[:2] @ pred[:2]) * var_th
    return pred, var_xy, var_th


def _prior_check(rel, rel0, params: FusionParams) -> str:
    """The registration's change of the estimated relative pose must be plausible under the
    estimates' own uncertainty (``loop_gate_sigma`` standard deviations): a match one door
    further along a corridor is not."""
    miss = _gate(rel, rel0, *_prior_variances(rel0, params), params.loop_gate_sigma)
    return f"correction {miss} implausible under the pose estimates" if miss else ""


def _prior_variances(rel0, params: FusionParams) -> tuple[float, float]:
    """Variances (m^2, rad^2) of a relative pose ``rel0`` between two views taken from their
    pose estimates (each with the prior sigmas; heading error swings the far view sideways)."""
    var_th = 2.0 * params.prior_sigma_theta**2
    return 2.0 * params.prior_sigma_xy**2 + float(rel0[:2] @ rel0[:2]) * var_th, var_th


def _gate(rel, pred, var_xy: float, var_th: float, g: float) -> str:
    """How far ``rel`` misses ``pred`` ("0.42 m", "0.120 rad") when outside ``g`` standard
    deviations in translation or heading; "" inside both gates."""
    dxy = float(np.hypot(*(rel[:2] - pred[:2])))
    dth = abs(wrap_angle(rel[2] - pred[2]))
    if dxy > g * np.sqrt(var_xy):
        return f"{dxy:.2f} m"
    if dth > g * np.sqrt(var_th):
        return f"{dth:.3f} rad"
    return ""


def _loop_check(rel, rel0, chain, params: FusionParams) -> str:
    """Verify a loop registration against the chain of odometry registrations between its views
    (``chain``, :func:`_odometry_prediction`; None where that chain is broken: then against the
    estimated poses ``rel0``): 3-sigma gates on translation and heading. Aliased matches (a
    corridor slid by a door's width) fail it."""
    g = params.loop_gate_sigma
    if chain is not None:
        pred, var_xy, var_th = chain
        source = "odometry chain"
    else:
        pred = rel0
        var_xy, var_th = _prior_variances(rel0, params)
        source = "estimated poses"
    miss = _gate(rel, pred, var_xy, var_th, g)
    return f"loop disagrees with the {source} by {miss}" if miss else ""
