"""``chainscout paper E1|E2|E3 --out DIR``: one of the paper's claims as a seeded sweep + report."""

from __future__ import annotations

import argparse
import shlex

from chainscout.simulation.commands.sweep import add_job_timeout_option


def register(sub) -> None:
    p = sub.add_parser(
        "paper",
        help="reproduce a claim of the paper (E1 exploratory A*, E2 DWA + moving obstacles, E3 chain)",
        description=(
            "E1: exploratory A* vs full-map A* vs frontier (300x300, 25%). E2: exploratory A* + "
            "improved DWA vs A*-only tracking vs classic DWA (as published and tuned) vs NMPC "
            "with moving obstacles (150x150, 45%; a mecanum base tracking the discs itself). E3: chain deployment from several entry points vs a greedy "
            "placement on the true map. Results go to DIR/results.csv (resumable) and DIR/report.md."
        ),
    )
    p.add_argument(
        "experiment",
        metavar="E",
        help="E1, E2, E3 or faults (every fault kind on the team mission beside no fault)",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seeds", type=int, default=None, help="seeds (default: the experiment's)")
    p.add_argument(
        "--first-seed",
        type=int,
        default=None,
        metavar="N",
        help="run seeds N .. N+seeds-1 (default 0, faults: 1000; a later block holds out runs "
        "not tuned on)",
    )
    p.add_argument("--quick", action="store_true", help="tiny settings (seconds; for tests)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument("--scheduler", metavar="ADDR", help="submit to a running Dask scheduler")
    p.add_argument(
        "--scenario", default=None, help="run E2/E3 on another scenario (built-in name or YAML)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting: a dotted scenario key for E2/E3 (sim.max_time=60), an "
        "`experiment astar` option for E1 (rows=100)",
    )
    p.add_argument(
        "--methods",
        default=None,
        metavar="A,B",
        help="run only these methods of the experiment, comma-separated (default: all)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_job_timeout_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from chainscout.simulation.experiments import experiment, run_experiment
    from chainscout.simulation.sweep import parse_value

    exp = experiment(args.experiment)
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key.strip()] = parse_value(value.strip())
    if args.first_seed is None:
        args.first_seed = exp.first_seed
    if args.seeds is not None and args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {args.first_seed}")
    parts = ["chainscout", "paper", exp.name, "--out", args.out]
    if args.seeds is not None:
        parts += ["--seeds", str(args.seeds)]
    if args.first_seed:
        parts += ["--first-seed", str(args.first_seed)]
    if args.quick:
        parts.append("--quick")
    if args.scenario:
        parts += ["--scenario", args.scenario]
    for item in args.set:
        parts += ["--set", item]
    if args.job_timeout is not None:
        parts += ["--job-timeout", f"{args.job_timeout:g}"]
    methods = None
    if args.methods is not None:
        methods = [x.strip() for x in args.methods.split(",") if x.strip()]
        parts += ["--methods", ",".join(methods)]
    report = run_experiment(
        exp.name,
        args.out,
        seeds=args.seeds,
        quick=args.quick,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        command=" ".join(shlex.quote(a) for a in parts),
        scenario=args.scenario,
        overrides=overrides,
        first_seed=args.first_seed,
        job_timeout_s=args.job_timeout,
        methods=methods,
    )
    print(report.read_text())
    return 0
