"""Registration experiment: perturb known poses, fuse, measure what registration recovers."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from chainscout.core.se2 import transform_points
from chainscout.estimation.fusion.metrics import crispness, pose_errors
from chainscout.estimation.fusion.pipeline import fuse_views
from chainscout.estimation.fusion.synthetic import perturb_poses
from chainscout.estimation.fusion.types import FusionParams, FusionResult, View


def registration_experiment(
    points: Sequence[np.ndarray],
    reference_poses,
    sigma_xy: float,
    sigma_theta: float,
    rng: np.random.Generator,
    params: FusionParams | None = None,
    sensor_height: float = 0.0,
) -> tuple[FusionResult, dict]:
    """Perturb reference poses, fuse, and measure what registration recovers.

    Pose errors are medians over the used views after removing the gauge freedom with the
    best-fit rigid transform of each estimated set onto the reference (``align="rigid"``); the
    ``*_unaligned_*`` keys compare in the world frame as they are. Crispness is
    :func:`crispness` of the views at the estimated, registered and reference poses.

    Returns
    -------
    FusionResult, dict
        The fusion and its metrics (JSON-ready).
    """
    ref = np.asarray(reference_poses, dtype=float).reshape(-1, 3)
    if len(points) != len(ref):
        raise ValueError(f"{len(points)} scans but {len(ref)} reference poses")
    noisy = perturb_poses(ref, sigma_xy, sigma_theta, rng)
    params = params or FusionParams(
        prior_sigma_xy=max(sigma_xy, 1e-3), prior_sigma_theta=max(sigma_theta, 1e-4)
    )
    views = [
        View(p, q, sensor_height, name=str(k))
        for k, (p, q) in enumerate(zip(points, noisy, strict=True))
    ]
    res = fuse_views(views, params)
    u = res.used
    # one view has no relative geometry to judge: compare it as it is
    align = "rigid" if u.sum() >= 2 else "none"
    tb, rb = pose_errors(res.poses_initial[u], ref[u], align)
    ta, ra = pose_errors(res.poses[u], ref[u], align)
    tbu, _ = pose_errors(res.poses_initial[u], ref[u], "none")
    tau, _ = pose_errors(res.poses[u], ref[u], "none")
    ref_world = [
        transform_points(ref[i], p) for i, p in zip(np.flatnonzero(u), res.view_points, strict=True)
    ]
    s = res.summary()
    metrics = {
        "views": int(u.sum()),
        "gauge": align,
        "translation_error_before_m": float(np.median(tb)),
        "translation_error_after_m": float(np.median(ta)),
        "rotation_error_before_rad": float(np.median(rb)),
        "rotation_error_after_rad": float(np.median(ra)),
        "translation_error_unaligned_before_m": float(np.median(tbu)),
        "translation_error_unaligned_after_m": float(np.median(tau)),
        "translation_reduction": float(1.0 - np.median(ta) / np.median(tb))
        if np.median(tb) > 0
        else None,
        "crispness_before_m": crispness(res.world_points(registered=False)),
        "crispness_after_m": crispness(res.world_points(registered=True)),
        "crispness_reference_m": crispness(ref_world),
        "points": int(len(res.cloud)),
        "status": res.status,
        "pairs_attempted": s["pairs_attempted"],
        "pairs_accepted": s["pairs_accepted"],
        "pair_fitness_median": s["pair_fitness_median"],
        "pair_inlier_rmse_median_m": s["pair_inlier_rmse_median_m"],
        "fuse_time_s": float(res.timings["total"]),
    }
    return res, metrics
