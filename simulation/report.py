"""Aggregate a sweep's results table: per-variant means with 95% bootstrap confidence intervals,
success rates, a Markdown table and plots (box plots, success rates, mean curves)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chainscout.core.atomic import atomic_savefig, atomic_write_text
from chainscout.core.errors import ConfigError
from chainscout.simulation.sweep import is_failed

REPORT_FILE = "report.md"
AGGREGATE_FILE = "aggregate.json"
# Mission/runner statuses that count as a successful run when a row has no ``success`` column.
# ``explored-in-reach``: the held leader explored every frontier its link reaches, the chain's
# counterpart of ``explored``.
SUCCESS_STATUSES = frozenset(
    {
        "success",
        "succeeded",
        "goal_reached",
        "reached",
        "explored",
        "explored-in-reach",
        "complete",
        "completed",
        "ok",
    }
)
_NOT_METRICS = frozenset(
    {
        "run_id",
        "scenario",
        "seed",
        "variant",
        "runner",
        "status",
        "error",
        "scenario_sha",
        "success",
        "version_chainscout",
        "version_numpy",
        "version_casadi",
        "code_revision",
    }
)


@dataclass(frozen=True)
class Estimate:
    """A statistic with its bootstrap confidence interval.

    Attributes
    ----------
    value : float
        The statistic on the sample (NaN when the sample is empty).
    lo, hi : float
        Bounds of the percentile bootstrap interval.
    n : int
        Finite values used.
    """

    value: float
    lo: float
    hi: float
    n: int

    def format(self, digits: int = 3, percent: bool = False) -> str:
        """``value [lo, hi]`` with ``digits`` significant digits (as percentages with ``percent``)."""
        if self.n == 0 or not math.isfinite(self.value):
            return "–"
        if percent:
            return f"{100 * self.value:.1f}% [{100 * self.lo:.1f}, {100 * self.hi:.1f}]"
        return f"{_g(self.value, digits)} [{_g(self.lo, digits)}, {_g(self.hi, digits)}]"


@dataclass(frozen=True)
class GroupStats:
    """Aggregates of one group of runs (one variant).

    Attributes
    ----------
    label : str
        Human-readable group name.
    key : str
        The grouping column's raw value.
    n_runs : int
        Rows in the group (failed runs included).
    n_errors : int
        Rows without a result (the run raised, its process died or it hit the job timeout).
    success : Estimate
        Success rate (fraction) with its interval.
    metrics : dict of str to Estimate
        Mean of each metric with its interval.
    medians : dict of str to float
        Median of each metric.
    """

    label: str
    key: str
    n_runs: int
    n_errors: int
    success: Estimate
    metrics: dict[str, Estimate] = field(default_factory=dict)
    medians: dict[str, float] = field(default_factory=dict)


def _g(x: float, digits: int) -> str:
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    if abs(x) >= 10 ** (digits + 1) or abs(x) < 10 ** -(digits + 1):
        return f"{x:.{digits - 1}e}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
    return f"{x:.{decimals}f}"


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    n_boot: int = 2000,
    level: float = 0.95,
    statistic: str = "mean",
) -> Estimate:
    """Percentile bootstrap interval of the mean (or median) of the finite values.

    Parameters
    ----------
    values : array-like
        Sample; NaN and inf are left out.
    rng : numpy.random.Generator
        Source of the resamples (same generator state -> same interval).
    n_boot : int
        Resamples.
    level : float
        Coverage of the interval, in (0, 1).
    statistic : {"mean", "median"}
        What is estimated.

    Returns
    -------
    Estimate
    """
    if not 0.0 < level < 1.0:
        raise ConfigError(f"level must be in (0, 1), got {level}")
    if n_boot < 1:
        raise ConfigError(f"n_boot must be >= 1, got {n_boot}")
    fn = {"mean": np.mean, "median": np.median}.get(statistic)
    if fn is None:
        raise ConfigError(f"statistic must be 'mean' or 'median', got {statistic!r}")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    point = float(fn(x))
    if n == 1 or np.all(x == x[0]):
        return Estimate(point, point, point, n)
    idx = rng.integers(0, n, size=(n_boot, n))
    stats = fn(x[idx], axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [alpha, 1.0 - alpha])
    return Estimate(point, float(lo), float(hi), n)


def is_success(row: Mapping[str, Any]) -> bool:
    """A row's success: its ``success`` column when present, else its status."""
    if is_failed(row):
        return False
    s = row.get("success")
    if isinstance(s, bool):
        return s
    if isinstance(s, (int, float)) and not (isinstance(s, float) and math.isnan(s)):
        return bool(s)
    return str(row.get("status", "")).lower() in SUCCESS_STATUSES


def _number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    return math.nan


def default_metrics(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """Top-level numeric columns (no dotted per-robot or variant columns, no bookkeeping)."""
    names: list[str] = []
    seen: set[str] = set()
    rows = list(rows)
    for r in rows:
        for k in r:
            if k in seen:
                continue
            seen.add(k)
            if k in _NOT_METRICS or "." in k or k.endswith("wall_time_s"):
                continue
            names.append(k)
    out = []
    for k in names:
        vals = [r.get(k) for r in rows]
        nums = [v for v in vals if v is not None]
        if nums and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in nums):
            out.append(k)
    return out


def group_label(key: Any) -> str:
    """``{"a.b": 1, "c": "x"}`` (JSON) -> ``a.b=1, c=x``; the empty variant is ``baseline``."""
    if isinstance(key, str) and key.startswith("{"):
        try:
            d = json.loads(key)
        except json.JSONDecodeError:
            return key
        return ", ".join(f"{k}={v}" for k, v in d.items()) or "baseline"
    return str(key)


def aggregate(
    rows: Sequence[Mapping[str, Any]],
    metrics: Sequence[str] | None = None,
    group_by: str = "variant",
    seed: int = 0,
    n_boot: int = 2000,
    level: float = 0.95,
) -> list[GroupStats]:
    """Group rows by a column and estimate each metric's mean and the success rate.

    Parameters
    ----------
    rows : sequence of mapping
        Results rows (see :func:`simulation.sweep.load_rows`).
    metrics : sequence of str, optional
        Columns to aggregate (default: :func:`default_metrics`).
    group_by : str
        Column whose values form the groups, in order of first appearance.
    seed : int
        Seed of the bootstrap generator (one generator for the whole report).
    n_boot : int
        Bootstrap resamples.
    level : float
        Interval coverage.

    Returns
    -------
    list of GroupStats
    """
    if not rows:
        raise ConfigError("no rows to aggregate")
    metrics = list(metrics) if metrics is not None else default_metrics(rows)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(str(r.get(group_by, "")), []).append(r)
    rng = np.random.default_rng(seed)
    out = []
    for key, members in groups.items():
        succ = bootstrap_ci([float(is_success(r)) for r in members], rng, n_boot, level)
        stats, medians = {}, {}
        for m in metrics:
            vals = np.array([_number(r.get(m)) for r in members if not is_failed(r)])
            stats[m] = bootstrap_ci(vals, rng, n_boot, level)
            finite = vals[np.isfinite(vals)] if vals.size else vals
            medians[m] = float(np.median(finite)) if finite.size else math.nan
        out.append(
            GroupStats(
                label=group_label(key),
                key=key,
                n_runs=len(members),
                n_errors=sum(is_failed(r) for r in members),
                success=succ,
                metrics=stats,
                medians=medians,
            )
        )
    return out


def markdown_table(
    groups: Sequence[GroupStats],
    metrics: Sequence[str],
    labels: Mapping[str, str] | None = None,
    digits: int = 3,
) -> str:
    """One row per group: runs, errors, success rate and each metric's ``mean [95% CI]``."""
    labels = dict(labels or {})
    head = ["variant", "runs", "errors", "success"] + [labels.get(m, m) for m in metrics]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|",
    ]
    for g in groups:
        cells = [
            g.label.replace("|", "\\|"),
            str(g.n_runs),
            str(g.n_errors),
            g.success.format(percent=True),
        ]
        cells += [g.metrics[m].format(digits) for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figure(n_panels: int, width: float = 4.0, height: float = 3.2):
    from matplotlib.figure import Figure

    cols = min(3, max(1, n_panels))
    rows = math.ceil(max(1, n_panels) / cols)
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    return fig, axes


def plot_boxplots(
    rows: Sequence[Mapping[str, Any]],
    groups: Sequence[GroupStats],
    metrics: Sequence[str],
    path: str | Path,
    group_by: str = "variant",
    labels: Mapping[str, str] | None = None,
) -> Path:
    """Box plot of each metric across groups, one panel per metric (PNG)."""
    labels = dict(labels or {})
    fig, axes = _figure(len(metrics))
    names = [g.label for g in groups]
    for ax, m in zip(axes, metrics, strict=False):
        data = []
        for g in groups:
            vals = np.array(
                [
                    _number(r.get(m))
                    for r in rows
                    if str(r.get(group_by, "")) == g.key and not is_failed(r)
                ]
            )
            data.append(vals[np.isfinite(vals)])
        ax.boxplot(data, showmeans=True)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20, ha="right", fontsize=8)
        ax.set_title(labels.get(m, m), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    return atomic_savefig(fig, path, dpi=110)


def plot_success(groups: Sequence[GroupStats], path: str | Path) -> Path:
    """Bar chart of success rates with their 95% intervals (PNG)."""
    fig, axes = _figure(1, width=max(4.0, 1.1 * len(groups) + 1.5))
    ax = axes[0]
    x = np.arange(len(groups))
    val = np.array([g.success.value for g in groups]) * 100
    lo = np.array([g.success.lo for g in groups]) * 100
    hi = np.array([g.success.hi for g in groups]) * 100
    ax.bar(x, val, color="#4c78a8")
    ax.errorbar(x, val, yerr=[val - lo, hi - val], fmt="none", ecolor="black", capsize=4)
    ax.set_xticks(x, [g.label for g in groups], rotation=20, ha="right", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate, % (95% CI)")
    ax.grid(axis="y", alpha=0.3)
    return atomic_savefig(fig, path, dpi=110)


def plot_mean_curves(
    curves: Mapping[str, Sequence[Sequence[float]]],
    path: str | Path,
    xlabel: str,
    ylabel: str,
    dt: float = 1.0,
    window: int = 1,
    logy: bool = False,
) -> Path:
    """Mean curve per label with its 25-75 percentile band; curves of unequal length are padded.

    Parameters
    ----------
    curves : mapping of str to list of sequences
        For each label, one curve per run.
    path : path
        PNG written.
    xlabel, ylabel : str
        Axis labels.
    dt : float
        x spacing of consecutive samples (e.g. the control period, s).
    window : int
        Moving-average window applied to each run's curve first, samples (1 = none).
    logy : bool
        Logarithmic y axis.
    """
    if window < 1:
        raise ConfigError(f"window must be >= 1, got {window}")
    fig, axes = _figure(1, width=6.0, height=3.6)
    ax = axes[0]
    drawn = []
    for label, runs in curves.items():
        runs = [np.asarray(c, dtype=float) for c in runs if len(c)]
        if window > 1:
            k = np.ones(window) / window
            runs = [np.convolve(c, k, mode="valid") if len(c) >= window else c for c in runs]
        if not runs:
            continue
        t = max(len(c) for c in runs)
        arr = np.full((len(runs), t), np.nan)
        for i, c in enumerate(runs):
            arr[i, : len(c)] = c
        count = np.sum(np.isfinite(arr), axis=0)
        keep = count >= max(1, len(runs) // 2)  # the tail where few runs remain is noise
        x = np.arange(t)[keep] * dt
        with np.errstate(all="ignore"):
            mean = np.nanmean(arr[:, keep], axis=0)
            q25, q75 = np.nanpercentile(arr[:, keep], [25, 75], axis=0)
        drawn.append((label, len(runs), x, mean, q25, q75))
    positive = [np.nanmin(m[m > 0]) for *_, m, _, _ in drawn if np.any(m > 0)]
    floor = min(positive) / 10.0 if (logy and positive) else None
    for label, n, x, mean, q25, q75 in drawn:
        (line,) = ax.plot(x, mean, label=f"{label} (n={n})")
        lo = np.maximum(q25, floor) if floor is not None else q25
        ax.fill_between(x, lo, q75, color=line.get_color(), alpha=0.15)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel + (f" ({window}-sample mean)" if window > 1 else ""))
    if logy:
        ax.set_yscale("log")
        if floor is not None:
            ax.set_ylim(bottom=floor)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return atomic_savefig(fig, path, dpi=110)


def write_report(
    out_dir: str | Path,
    rows: Sequence[Mapping[str, Any]] | None = None,
    metrics: Sequence[str] | None = None,
    group_by: str = "variant",
    title: str | None = None,
    command: str | None = None,
    labels: Mapping[str, str] | None = None,
    notes: str = "",
    seed: int = 0,
    n_boot: int = 2000,
    plots: bool = True,
) -> Path:
    """Write ``report.md``, ``aggregate.json`` and the PNG plots of a results folder.

    Parameters
    ----------
    out_dir : path
        Folder with ``results.csv`` (and ``sweep.json``); the report is written there.
    rows : sequence of mapping, optional
        Rows to use instead of reading ``results.csv``.
    metrics : sequence of str, optional
        Metric columns (default: every top-level numeric column).
    group_by : str
        Grouping column.
    title : str, optional
        Heading of the report.
    command : str, optional
        The command that produced the results (default: from ``sweep.json``).
    labels : mapping, optional
        Display names of metric columns.
    notes : str
        Markdown appended under the table.
    seed : int
        Bootstrap seed.
    n_boot : int
        Bootstrap resamples.
    plots : bool
        Write ``boxplots.png`` and ``success.png``.

    Returns
    -------
    Path
        The Markdown report.
    """
    from chainscout.simulation.sweep import SPEC_FILE, load_rows

    out = Path(out_dir)
    if rows is None:
        rows = load_rows(out)
    spec_path = out / SPEC_FILE
    spec = json.loads(spec_path.read_text()) if spec_path.is_file() else {}
    if command is None:
        command = spec.get("command")
    metrics = list(metrics) if metrics is not None else default_metrics(rows)
    groups = aggregate(rows, metrics, group_by, seed=seed, n_boot=n_boot)
    parts = [f"# {title or 'Sweep report'}\n"]
    if command:
        parts.append(f"Produced by:\n\n```\n{command}\n```\n")
    seeds = sorted({r.get("seed") for r in rows if isinstance(r.get("seed"), int)})
    n_err = sum(g.n_errors for g in groups)
    parts.append(
        f"{len(rows)} runs, {len(seeds)} seeds, {len(groups)} groups, {n_err} failed runs. "
        f"Cells: mean [95% bootstrap CI, {n_boot} resamples, seed {seed}].\n"
    )
    parts.append(markdown_table(groups, metrics, labels))
    errors = [r for r in rows if is_failed(r)]
    if errors:
        parts.append("\nFailed runs:\n")
        for r in errors[:20]:
            parts.append(
                f"- seed {r.get('seed')}, {group_label(r.get(group_by))}: {r.get('error')}"
            )
        if len(errors) > 20:
            parts.append(f"- ... and {len(errors) - 20} more (see results.csv)")
        parts.append("")
    if notes:
        parts.append("\n" + notes.strip() + "\n")
    if plots and metrics:
        plot_boxplots(rows, groups, metrics, out / "boxplots.png", group_by, labels)
        plot_success(groups, out / "success.png")
        parts.append("\n![box plots](boxplots.png)\n\n![success rates](success.png)\n")
    report = out / REPORT_FILE
    atomic_write_text(report, "\n".join(parts))
    agg = [
        {
            "label": g.label,
            "key": g.key,
            "n_runs": g.n_runs,
            "n_errors": g.n_errors,
            "success": vars(g.success),
            "metrics": {m: vars(e) for m, e in g.metrics.items()},
            "medians": g.medians,
        }
        for g in groups
    ]
    atomic_write_text(out / AGGREGATE_FILE, json.dumps(agg, indent=2, default=str) + "\n")
    return report
