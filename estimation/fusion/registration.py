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


def _planar_normals(xy: np.ndarray, radius: float, k: int = 8) -> np.ndarray:
    """``(M, 2)`` unit in-plane normals of the line through each point's neighbours (zero where
    fewer than three neighbours lie within ``radius``)."""
    n = np.zeros((len(xy), 2))
    if len(xy) < 3:
        return n
    k = min(k, len(xy))
    d, j = cKDTree(xy).query(xy, k=k, distance_upper_bound=radius)
    ok = np.isfinite(d)
    jj = np.where(ok, j, 0)
    q = xy[jj]  # (M, k, 2)
    cnt = ok.sum(axis=1)
    w = ok[..., None].astype(float)
    mean = (q * w).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    r = (q - mean[:, None, :]) * w
    cov = np.einsum("mki,mkj->mij", r, r)
    _, vec = np.linalg.eigh(cov)
    n = vec[:, :, 0]
    n[cnt < 3] = 0.0
    return n


def _match_stats(src_xy, tree, T, normals, fit_dist: float, normal_dist: float):
    """Nearest-neighbour matches of the source under ``T`` in the target's KD-tree.

    Returns fitness and inlier RMSE within ``fit_dist`` (as Open3D's evaluate_registration),
    and the mean ``n n^T`` (2x2) of the target normals matched within ``normal_dist`` with the
    number of those matches.
    """
    c, s_ = T[0, 0], T[1, 0]
    p = src_xy @ np.array([[c, s_], [-s_, c]]) + T[:2, 3]
    d, j = tree.query(p, distance_upper_bound=max(fit_dist, normal_dist))
    inl = d <= fit_dist
    fitness = float(inl.mean()) if len(p) else 0.0
    rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else 0.0
    n = normals[j[d <= normal_dist]]
    n = n[np.any(n != 0.0, axis=1)]
    N = n.T @ n / len(n) if len(n) else np.zeros((2, 2))
    return fitness, rmse, N, len(n)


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
    xy = [np.asarray(pc.points)[:, :2] for pc in down]
    normals = [_planar_normals(q, params.normal_radius) for q in xy]
    trees = [cKDTree(q) for q in xy]
    for s, t, kind in _candidate_pairs(poses, params):
        rel0 = relative(poses[t], poses[s])
        if kind == "loop" and np.hypot(*rel0[:2]) >= params.pair_max_distance:
            continue
        T = se2_to_matrix(rel0)
        for dist in params.icp_distances:
            lv = level_of[dist]
            r = reg.registration_icp(lv[s], lv[t], dist, T, p2p, crit)
            T = se2_to_matrix(matrix_to_se2(r.transformation))
        fine = params.icp_distances[-1]
        fitness, rmse, N, n_ok = _match_stats(
            xy[s], trees[t], T, normals[t], params.fitness_distance, fine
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
            reason = _loop_check(s, t, rel, rel0, odo, params)
        ok = not reason
        results.append(PairResult(s, t, kind, fitness, rmse, ok, rel, reason))
        if ok:
            info = reg.get_information_matrix_from_point_clouds(down[s], down[t], fine, T)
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


def _loop_check(s, t, rel, rel0, odo, params: FusionParams) -> str:
    """Verify a loop registration against the chain of odometry registrations between its views
    (or, where that chain is broken, against the estimated poses): 3-sigma gates on translation
    and heading. Aliased matches (a corridor slid by a door's width) fail it."""
    g = params.loop_gate_sigma
    if all(k in odo and not odo[k][2] for k in range(t + 1, s + 1)):
        pred = np.zeros(3)
        var_th = 0.0
        for k in range(t + 1, s + 1):
            pred = compose(pred, odo[k][0])
            var_th += odo[k][1] ** 2
        n = s - t
        var_xy = n * params.pair_sigma_xy**2 + float(pred[:2] @ pred[:2]) * var_th
        source = "odometry chain"
    else:
        pred = rel0
        var_xy, var_th = _prior_variances(rel0, params)
        source = "estimated poses"
    miss = _gate(rel, pred, var_xy, var_th, g)
    return f"loop disagrees with the {source} by {miss}" if miss else ""
