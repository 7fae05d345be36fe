"""Multi-view fusion: 10 views x 1000 points of a simulated room, registration + pose graph."""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("--views", type=int, default=10, help="views (10)")
    parser.add_argument("--points", type=int, default=1000, help="beams per view (1000)")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (7)")
    parser.add_argument(
        "--seed", type=int, default=7, help="seed of the scans' noise and the pose errors (7)"
    )
    parser.add_argument("--quick", action="store_true", help="3 views x 200 points, 2 repeats")


def run(args) -> list[dict]:
    import numpy as np

    from chainscout.estimation.fusion import (
        FusionParams,
        View,
        demo_room,
        fuse_views,
        perturb_poses,
        pose_errors,
        simulated_points,
    )
    from chainscout.simulation.benchmarking import result, time_calls

    k, n, reps = args.views, args.points, args.repeats
    if args.quick:
        k, n, reps = 3, 200, 2
    occ, res, origin = demo_room()
    s = np.linspace(0.0, 1.0, k)
    truth = np.column_stack([1.5 + 9.0 * s, 4.0 + 1.5 * np.sin(3.0 * s), 1.5 * s])
    rng = np.random.default_rng(args.seed)
    pts = simulated_points(occ, res, origin, truth, n, 10.0, 0.01, rng)
    noisy = perturb_poses(truth, 0.2, np.radians(3.0), rng)
    views = [View(p, q) for p, q in zip(pts, noisy, strict=True)]
    base = dict(prior_sigma_xy=0.2, prior_sigma_theta=float(np.radians(3.0)))
    variants = {
        "pose_graph": FusionParams(**base),
        "icp_chain": FusionParams(**base, use_pose_graph=False, max_pairs_per_view=0),
        "naive_merge": FusionParams(**base, register=False),
    }
    ms, err = {}, {}
    for name, p in variants.items():
        ms[name] = float(np.median(time_calls(lambda p=p: fuse_views(views, p), reps, 1))) * 1e3
        err[name] = float(np.median(pose_errors(fuse_views(views, p).poses, truth)[0]))
    case = f"{k}x{n}" if args.seed == 7 else f"{k}x{n}-seed{args.seed}"
    before = float(np.median(pose_errors(noisy, truth)[0]))
    return [
        result(case, "fuse_ms_median", ms["pose_graph"], "ms", "open3d_icp_chain", ms["icp_chain"]),
        result(
            case,
            "fuse_ms_median_vs_naive",
            ms["pose_graph"],
            "ms",
            "naive_merge",
            ms["naive_merge"],
        ),
        result(
            case,
            "translation_error_after_m",
            err["pose_graph"],
            "m",
            "open3d_icp_chain",
            err["icp_chain"],
        ),
        result(case, "translation_error_before_m", before, "m"),
        result(case, "target_fuse_ms", 300.0, "ms"),
    ]
