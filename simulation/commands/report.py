"""``chainscout report DIR``: per-variant means with 95% bootstrap CIs, a Markdown table, plots."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="aggregate a sweep folder into report.md (bootstrap CIs) and plots",
        description=(
            "Read DIR/results.csv, group the runs (by variant unless --group-by), and write "
            "DIR/report.md, DIR/aggregate.json, DIR/boxplots.png and DIR/success.png."
        ),
    )
    p.add_argument("dir", help="sweep output folder")
    p.add_argument(
        "--metrics",
        default=None,
        help="comma-separated metric columns (default: every top-level numeric column)",
    )
    p.add_argument("--group-by", default="variant", help="grouping column (default: variant)")
    p.add_argument("--title", default=None, help="report heading")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    p.add_argument("--no-plots", action="store_true", help="write the table only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from chainscout.simulation.report import write_report
    from chainscout.simulation.sweep import load_rows

    rows = load_rows(args.dir)
    metrics = None
    if args.metrics:
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        known = set().union(*(r.keys() for r in rows))
        missing = [m for m in metrics if m not in known]
        if missing:
            raise ValueError(f"--metrics: no such column(s) {', '.join(missing)}")
    if args.group_by not in set().union(*(r.keys() for r in rows)):
        raise ValueError(f"--group-by: no such column {args.group_by!r}")
    path = write_report(
        args.dir,
        rows=rows,
        metrics=metrics,
        group_by=args.group_by,
        title=args.title,
        seed=args.seed,
        n_boot=args.resamples,
        plots=not args.no_plots,
    )
    print(path.read_text())
    return 0
