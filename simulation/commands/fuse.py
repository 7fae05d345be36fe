"""``chainscout fuse``: fuse scans of a CARMEN log taken at perturbed poses, measure registration.

K scans ``--spacing`` metres apart along the logged trajectory become the views (where the run
starts is drawn from ``--seed``). Their reference poses are perturbed with Gaussian noise
(``--pose-noise SIGMA_XY SIGMA_THETA``, metres and DEGREES), fused with registration, and the
poses before and after registration are compared with the reference: medians over the views,
after removing the gauge freedom by the best-fit planar rigid transform of each pose set onto the
reference (``*_unaligned_*`` keys compare without it; a single view is compared as it is).
JSON ``gauge`` names the alignment used (``rigid`` or ``none``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("fuse", help="fuse CARMEN scans at perturbed poses; report registration")
    p.add_argument("--carmen", required=True, metavar="LOG", help="CARMEN log (.log or .log.gz)")
    p.add_argument("--views", type=int, default=20, metavar="K", help="number of views (20)")
    p.add_argument(
        "--spacing", type=float, default=1.5, metavar="M", help="path distance between views, m"
    )
    p.add_argument(
        "--pose-noise",
        type=float,
        nargs=2,
        default=(0.2, 3.0),
        metavar=("SIGMA_XY", "SIGMA_THETA"),
        help="pose noise: SIGMA_XY in m per axis, SIGMA_THETA in degrees (0.2 3)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the view choice and the noise")
    p.add_argument("--sensor-height", type=float, default=0.3, help="scan plane height, m")
    p.add_argument("--no-register", action="store_true", help="merge without registration")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", help="write fused.ply, fused.pcd, fused.png here")
    p.set_defaults(func=run)


def _finite_or_none(v):
    """NaN / inf (e.g. crispness of a single view) become null: strict JSON has no NaN."""
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite_or_none(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def run(args) -> int:
    import numpy as np

    from chainscout.estimation.datasets.carmen import read_carmen, spread_indices
    from chainscout.estimation.fusion import FusionParams, registration_experiment, write_outputs

    sxy, sth_deg = args.pose_noise
    if not (math.isfinite(sxy) and sxy >= 0 and math.isfinite(sth_deg) and sth_deg >= 0):
        raise ValueError(f"--pose-noise must be two numbers >= 0, got {sxy} {sth_deg}")
    if args.views < 1:
        raise ValueError(f"--views must be >= 1, got {args.views}")
    if not (math.isfinite(args.spacing) and args.spacing > 0):
        raise ValueError(f"--spacing must be a finite number > 0 (m), got {args.spacing}")
    if not math.isfinite(args.sensor_height):
        raise ValueError(f"--sensor-height must be finite (m), got {args.sensor_height}")
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        raise ValueError(f"--out {args.out}: exists and is not a directory")
    sth = math.radians(sth_deg)
    log = read_carmen(args.carmen)
    rng = np.random.default_rng(args.seed)
    idx = spread_indices(log, args.views, args.spacing, rng)
    points = [log.points_sensor(i) for i in idx]
    params = FusionParams(
        prior_sigma_xy=max(sxy, 1e-3),
        prior_sigma_theta=max(sth, 1e-4),
        register=not args.no_register,
    )
    res, metrics = registration_experiment(
        points, log.poses[idx], sxy, sth, rng, params, sensor_height=args.sensor_height
    )
    out = {
        "log": str(args.carmen),
        "seed": args.seed,
        "pose_noise": {"sigma_xy_m": sxy, "sigma_theta_rad": sth, "sigma_theta_deg": sth_deg},
        "scan_indices": [int(i) for i in idx],
        **metrics,
        "corrections": res.summary()["corrections"],
        "skipped": {str(k): v for k, v in res.skipped.items()},
    }
    if args.out:
        out["files"] = write_outputs(res, Path(args.out), "fused", reference=log.poses[idx])
    if args.json:
        print(json.dumps(_finite_or_none(out)))
        return 0
    print(f"{args.carmen}: {out['views']} views, {out['points']} points, {res.status}")
    print(
        f"  translation error median: {out['translation_error_before_m']:.3f} m -> "
        f"{out['translation_error_after_m']:.3f} m"
    )
    print(
        f"  rotation error median:    {out['rotation_error_before_rad']:.4f} rad -> "
        f"{out['rotation_error_after_rad']:.4f} rad"
    )
    print(
        f"  crispness: {out['crispness_before_m']:.3f} m -> {out['crispness_after_m']:.3f} m "
        f"(reference poses {out['crispness_reference_m']:.3f} m)"
    )
    print(f"  pairs accepted {out['pairs_accepted']} / {out['pairs_attempted']}")
    for k, v in out.get("files", {}).items():
        print(f"  wrote {k}: {v}")
    return 0
