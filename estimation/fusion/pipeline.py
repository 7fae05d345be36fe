"""The entry points: :func:`fuse_views` (and :func:`fuse_scans`) register views and merge them
into one world-frame cloud."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from chainscout.core.se2 import transform_points
from chainscout.estimation.fusion.posegraph import (
    _best_view_gauge,
    _chain,
    _guard_corrections,
    _optimise_graph,
)
from chainscout.estimation.fusion.registration import _cloud, _register_pairs
from chainscout.estimation.fusion.types import (
    FusionInputError,
    FusionParams,
    FusionResult,
    PairResult,
    View,
)


def fuse_views(views: Sequence[View], params: FusionParams | None = None) -> FusionResult:
    """Register and merge monitors' views into one world-frame point cloud.

    Parameters
    ----------
    views : sequence of View
        The views, in acquisition order (consecutive views are registered as odometry pairs).
    params : FusionParams, optional

    Returns
    -------
    FusionResult

    Raises
    ------
    FusionInputError
        No view given, or no view with at least ``params.min_points`` finite points.
    """
    import open3d as o3d

    params = params or FusionParams()
    views = list(views)
    if not views:
        raise FusionInputError("fusion needs at least one view, got none")
    for k, v in enumerate(views):
        if not isinstance(v, View):
            raise FusionInputError(f"view {k} is a {type(v).__name__}, expected View")
    t0 = time.perf_counter()
    K = len(views)
    init = np.array([v.pose for v in views])
    used = np.zeros(K, dtype=bool)
    skipped: dict[int, str] = {}
    pts: list[np.ndarray] = []
    for k, v in enumerate(views):
        p = v.finite_points()
        if len(v.points) == 0:
            skipped[k] = "empty scan"
        elif len(p) == 0:
            skipped[k] = "no finite points (all NaN/inf)"
        elif len(p) < params.min_points:
            skipped[k] = f"only {len(p)} finite points (< min_points {params.min_points})"
        else:
            used[k] = True
            pts.append(p)
    if not used.any():
        raise FusionInputError(
            "no view has usable points: "
            + "; ".join(f"view {k}: {r}" for k, r in sorted(skipped.items()))
        )
    idx = np.flatnonzero(used)

    default = np.diag([params.prior_sigma_xy**2] * 2 + [params.prior_sigma_theta**2])
    covs = np.array([default if v.covariance is None else v.covariance for v in views])
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(params.threads)
    try:
        return _fuse(views, init, covs, used, skipped, pts, idx, params, t0)
    finally:
        o3d.utility.set_max_threads(threads)


def fuse_scans(scans, sensor_height: float = 0.0, params: FusionParams | None = None):
    """Fuse monitors' :class:`core.types.LidarScan` objects (returns at each scan's ``pose``,
    the robot's estimate) with :func:`fuse_views`."""
    views = [View.from_scan(s, sensor_height, name=str(k)) for k, s in enumerate(scans)]
    return fuse_views(views, params)


def _fuse(
    views, init, covs, used, skipped, pts, idx, params: FusionParams, t0: float
) -> FusionResult:
    import open3d as o3d

    heights = np.array([views[k].sensor_height for k in idx])
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        down = [_cloud(p, 0.0, params.voxel_size) for p in pts]
        timings = {"prepare": time.perf_counter() - t0}
        poses = init.copy()
        pairs: list[PairResult] = []
        rejected: dict[int, str] = {}
        if not params.register:
            status = "registration disabled"
        elif len(idx) == 1:
            status = "single view: no registration"
        else:
            t1 = time.perf_counter()
            pairs, edges = _register_pairs(down, init[idx], params)
            timings["pairwise_icp"] = time.perf_counter() - t1
            t1 = time.perf_counter()
            if not edges:
                status = "no pair registered"
            elif params.use_pose_graph:
                poses[idx], keep = _optimise_graph(init[idx], edges, params, covs[idx])
                if params.gauge == "best-view":
                    poses[idx] = _best_view_gauge(
                        init[idx], poses[idx], covs[idx], [edges[i] for i in keep]
                    )
                dropped = {edges[i][5] for i in range(len(edges)) if i not in set(keep)}
                pairs = [
                    replace(p, accepted=False, reason="contradicted by the pose graph solution")
                    if k in dropped
                    else p
                    for k, p in enumerate(pairs)
                ]
                status = "registered"
            else:
                poses[idx] = _chain(init[idx], edges)
                status = "registered"
            timings["pose_graph"] = time.perf_counter() - t1
            if params.use_pose_graph:
                # (the plain ICP chain has no world anchor: its poses are relative to the first
                # view, so their differences from the priors are not corrections to judge)
                rejected = _guard_corrections(init, poses, covs, idx, params)
                poses[list(rejected)] = init[list(rejected)]
            pairs = [
                PairResult(
                    int(idx[p.source]),
                    int(idx[p.target]),
                    p.kind,
                    p.fitness,
                    p.inlier_rmse,
                    p.accepted,
                    p.relative,
                    p.reason,
                )
                for p in pairs
            ]
        t1 = time.perf_counter()
        cloud = _merge(pts, poses[idx], heights, params)
        cloud_initial = _merge(pts, init[idx], heights, params)
        timings["merge"] = time.perf_counter() - t1
    timings["total"] = time.perf_counter() - t0
    return FusionResult(
        poses_initial=init,
        poses=poses,
        used=used,
        skipped=skipped,
        pairs=pairs,
        cloud=cloud,
        cloud_initial=cloud_initial,
        view_points=pts,
        status=status,
        timings=timings,
        rejected=rejected,
    )


def _merge(pts, poses: np.ndarray, heights: np.ndarray, params: FusionParams) -> np.ndarray:
    import open3d as o3d

    world = [
        np.column_stack([transform_points(q, p), np.full(len(p), h)])
        for p, q, h in zip(pts, poses, heights, strict=True)
    ]
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(world)))
    pc = pc.voxel_down_sample(params.voxel_size)
    if params.outlier_method == "statistical" and len(pc.points) > params.outlier_neighbors:
        pc, _ = pc.remove_statistical_outlier(params.outlier_neighbors, params.outlier_std_ratio)
    elif params.outlier_method == "radius" and len(pc.points) > 0:
        pc, _ = pc.remove_radius_outlier(params.radius_min_points, params.radius_m)
    return np.asarray(pc.points).copy()
