"""``chainscout sweep SCENARIO --seeds N [--vary key=v1,v2 ...] --out DIR``: many seeded missions."""

from __future__ import annotations

import argparse
import shlex


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a scenario over seeds and varied parameters (local pool or Dask cluster)",
        description=(
            "Run every (seed, variant) combination of a scenario and append one row per run to "
            "DIR/results.csv. Re-running the same command skips the runs already done."
        ),
    )
    p.add_argument(
        "scenario", help="scenario YAML file or built-in name (see `chainscout scenarios`)"
    )
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="dotted scenario key and its values; repeat for a cartesian product",
    )
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="submit to a running Dask scheduler, e.g. tcp://host:8786",
    )
    p.add_argument("--out", required=True, help="output folder (results.csv, sweep.json)")
    p.add_argument(
        "--retry-failed", action="store_true", help="run failed and timed-out runs again"
    )
    add_job_timeout_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--runner",
        default=None,
        metavar="MODULE:FUNCTION",
        help="function fn(scenario, seed, params) -> dict run per job (default: the mission)",
    )
    p.set_defaults(func=run)


def add_job_timeout_option(p) -> None:
    """``--job-timeout S``, shared by ``sweep`` and ``paper``."""
    p.add_argument(
        "--job-timeout",
        type=float,
        default=None,
        metavar="S",
        help="wall-clock limit of one run, s: each run gets a child process of its own, killed "
        "when over the limit and recorded with status 'timeout' (default: no limit)",
    )


def run(args: argparse.Namespace) -> int:
    from chainscout.simulation.sweep import MISSION_RUNNER, expand_jobs, parse_vary, run_sweep

    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    vary = parse_vary(args.vary)
    runner = args.runner or MISSION_RUNNER
    jobs = expand_jobs(args.scenario, args.seeds, vary, runner=runner, first_seed=args.first_seed)
    spec = {
        "command": _command_line(args),
        "scenario": args.scenario,
        "seeds": args.seeds,
        "first_seed": args.first_seed,
        "vary": vary,
        "runner": runner,
    }
    outcome = run_sweep(
        jobs,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        retry_failed=args.retry_failed,
        spec=spec,
        job_timeout_s=args.job_timeout,
    )
    timed_out = f", {outcome.n_timeout} of them timed out" if outcome.n_timeout else ""
    print(
        f"{len(jobs)} runs: {outcome.n_run} executed ({outcome.n_failed} failed{timed_out}), "
        f"{outcome.n_skipped} already done -> {outcome.path}"
    )
    return 0


def _command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this sweep (without machine-specific options)."""
    parts = ["chainscout", "sweep", args.scenario, "--seeds", str(args.seeds)]
    if args.first_seed:
        parts += ["--first-seed", str(args.first_seed)]
    for v in args.vary:
        parts += ["--vary", v]
    if args.runner:
        parts += ["--runner", args.runner]
    if args.job_timeout is not None:
        parts += ["--job-timeout", f"{args.job_timeout:g}"]
    parts += ["--out", args.out]
    return " ".join(shlex.quote(p) for p in parts)
