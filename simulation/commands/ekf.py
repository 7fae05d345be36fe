"""``chainscout ekf --mrclam DIR``: relative EKF versus dead reckoning on the MRCLAM dataset."""

from __future__ import annotations

import argparse
import json
import math
import time


def register(sub) -> None:
    p = sub.add_parser(
        "ekf",
        help="relative-pose EKF on real MRCLAM data: RMSE vs ground truth and vs dead reckoning",
        description=(
            "Runs the relative EKF (pose of the target robot in the observer's frame) for every "
            "ordered robot pair with robot-robot detections, from the Vicon pose at the first "
            "common time, and scores it, the batch MAP smoother over the same data and "
            "odometry-only dead reckoning against the Vicon relative pose (evo APE and RPE)."
        ),
    )
    p.add_argument("--mrclam", required=True, metavar="DIR", help="MRCLAM dataset folder")
    p.add_argument(
        "--pair", nargs=2, type=int, metavar=("I", "J"), help="only observer I, target J"
    )
    p.add_argument("--duration", type=float, metavar="S", help="limit each run to S seconds")
    p.add_argument("--step", type=float, default=0.1, help="longest prediction step, s (0.1)")
    p.add_argument(
        "--odometry-delay",
        type=float,
        default=None,
        metavar="S",
        help="lag from a logged command to the motion, s (default 0.2, measured on Dataset6)",
    )
    p.add_argument("--lean", action="store_true", help="use the lean filter (same maths, faster)")
    p.add_argument(
        "--calibrate",
        action="store_true",
        help="instead of running the filter, calibrate its noise model and the odometry delay "
        "from residuals against the Vicon ground truth (estimation.calibration); with --out",
    )
    p.add_argument("--out", metavar="FILE.json", help="where --calibrate writes its result")
    p.add_argument(
        "--no-batch",
        action="store_true",
        help="skip the batch MAP smoother (the reference; about 1-8 s a pair)",
    )
    p.add_argument(
        "--rpe-delta",
        type=float,
        default=1.0,
        metavar="S",
        help="time between the two poses of each evo RPE pair, s (1.0)",
    )
    p.add_argument(
        "--plot",
        metavar="PNG",
        help="with --pair: draw dead reckoning, EKF and batch against the Vicon truth into PNG",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from chainscout.estimation.datasets.mrclam import (
        MRCLAM_ODOMETRY_DELAY,
        MRCLAM_PARAMS,
        load_mrclam,
        robot_pairs,
        run_pair,
    )
    from chainscout.simulation.cli import CliError

    if args.duration is not None and not args.duration > 0:
        raise CliError(f"--duration must be > 0, got {args.duration}")
    if not (math.isfinite(args.step) and args.step > 0):
        raise CliError(f"--step must be a finite number > 0 (s), got {args.step}")
    if args.calibrate and not args.out:
        raise CliError("--calibrate needs --out FILE.json")
    if not (math.isfinite(args.rpe_delta) and args.rpe_delta > 0):
        raise CliError(f"--rpe-delta must be a finite number > 0 (s), got {args.rpe_delta}")
    tic = time.perf_counter()
    ds = load_mrclam(args.mrclam)
    if args.calibrate:
        return _calibrate(ds, args.out)
    load_s = time.perf_counter() - tic
    pairs = robot_pairs(ds)
    if args.pair:
        i, j = args.pair
        if (i, j) not in pairs:
            raise CliError(f"--pair {i} {j}: robot {i} never detects robot {j} in {ds.name}")
        pairs = [(i, j)]
    if args.plot and not args.pair:
        raise CliError("--plot needs --pair I J (one pair a figure)")
    delay = MRCLAM_ODOMETRY_DELAY if args.odometry_delay is None else args.odometry_delay
    if not (0.0 <= delay <= 5.0):
        raise CliError(f"--odometry-delay must be in [0, 5] s, got {delay}")
    results = [
        run_pair(
            ds,
            i,
            j,
            MRCLAM_PARAMS,
            step=args.step,
            duration=args.duration,
            lean=args.lean,
            odometry_delay=delay,
            batch=not args.no_batch,
            rpe_delta=args.rpe_delta,
            return_traces=True,
        )
        for i, j in pairs
    ]
    traces = [tr for _, tr in results]
    results = [r for r, _ in results]
    if args.plot:
        _plot_pair(args.plot, ds.name, results[0], traces[0])
    total_s = time.perf_counter() - tic
    if args.json:
        out = {
            "dataset": ds.name,
            "filter": "lean" if args.lean else "filterpy",
            "params": {k: getattr(MRCLAM_PARAMS, k) for k in MRCLAM_PARAMS.__dataclass_fields__},
            "odometry_delay_s": delay,
            "prior": "Vicon relative pose at the first common time, sigma 0.02 m / 0.02 rad",
            "skipped_rows": ds.skipped,
            "load_time_s": load_s,
            "total_time_s": total_s,
            "ekf_beats_odometry_on_all_pairs": all(
                r.ekf_position_rmse_m < r.odometry_position_rmse_m for r in results
            ),
            "batch": None
            if args.no_batch
            else "MAP smoother over the same data, noise and prior (robust Huber loss)",
            "rpe_delta_s": args.rpe_delta,
            "pairs": [r.as_dict() for r in results],
        }
        print(json.dumps(out))
        return 0
    print(f"{ds.name}: {len(results)} pairs, skipped rows {ds.skipped}, {total_s:.1f} s")
    print(
        " i  j  dets  rev  pos m: EKF  batch     DR  head rad: EKF  batch     DR"
        f"  RPE {args.rpe_delta:g}s m: EKF  batch     DR   NEES  gated  time s"
    )
    nan = float("nan")
    for r in results:
        b_pos = nan if r.batch_position_rmse_m is None else r.batch_position_rmse_m
        b_head = nan if r.batch_heading_rmse_rad is None else r.batch_heading_rmse_rad
        rpe = [r.evo.get(k, {}).get("rpe_trans_rmse_m", nan) for k in ("ekf", "batch", "odometry")]
        print(
            f"{r.observer:2d} {r.target:2d} {r.detections:5d} {r.reverse_detections:4d}"
            f"  {r.ekf_position_rmse_m:10.3f} {b_pos:6.3f} {r.odometry_position_rmse_m:6.3f}"
            f"  {r.ekf_heading_rmse_rad:13.3f} {b_head:6.3f} {r.odometry_heading_rmse_rad:6.3f}"
            f"  {rpe[0]:14.3f} {rpe[1]:6.3f} {rpe[2]:6.3f}"
            f"  {r.nees_mean:5.2f}  {r.gated_fraction:5.3f}  {r.run_time_s:6.2f}"
        )
    return 0


def _calibrate(ds, out: str) -> int:
    """Write the calibration of ``ds`` to ``out`` (JSON) and print its headline numbers."""
    from chainscout.core.atomic import atomic_write_text
    from chainscout.estimation.calibration import calibrate_mrclam

    cal = calibrate_mrclam(ds)
    doc = {"dataset": ds.name, "command": f"chainscout ekf --mrclam DIR --calibrate --out {out}"}
    doc.update(cal.as_dict())
    atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    head = {k: v for k, v in cal.as_dict().items() if k != "diagnostics"}
    print(json.dumps(head))
    return 0


def _plot_pair(path: str, dataset: str, r, tr) -> None:
    """Relative trajectory (target in the observer's frame) and position error over time."""
    import matplotlib

    from chainscout.core.atomic import atomic_savefig

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = tr["time"] - tr["time"][0]
    truth = tr["truth"]
    runs = [("dead reckoning", tr["odometry"], "tab:gray"), ("EKF", tr["ekf"], "tab:blue")]
    if tr.get("batch") is not None:
        runs.append(("batch MAP", tr["batch"], "tab:red"))
    fig, (ax, ae) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1, 1.4]})
    ax.plot(truth[:, 0], truth[:, 1], color="k", lw=1.6, label="Vicon truth")
    for name, x, c in runs:
        ax.plot(x[:, 0], x[:, 1], color=c, lw=0.8, alpha=0.85, label=name)
    ax.plot(0.0, 0.0, marker="^", color="k", ms=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x in observer frame (m)")
    ax.set_ylabel("y in observer frame (m)")
    ax.set_title(f"robot {r.target} seen from robot {r.observer}")
    ax.legend(loc="best", fontsize=8)
    for name, x, c in runs:
        ae.plot(t, np.linalg.norm(x[:, :2] - truth[:, :2], axis=1), color=c, lw=0.8, label=name)
    ae.set_xlabel("time (s)")
    ae.set_ylabel("position error (m)")
    ae.set_yscale("log")
    batch = "" if r.batch_position_rmse_m is None else f", batch {r.batch_position_rmse_m:.2f}"
    ae.set_title(
        f"{dataset}: RMSE DR {r.odometry_position_rmse_m:.2f}, EKF {r.ekf_position_rmse_m:.2f}"
        f"{batch} m"
    )
    ae.legend(loc="best", fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
