"""The report of an experiment: its table, plots and the comparison with the paper's claim (the
findings, in words)."""

from __future__ import annotations

import json
import math
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

if typing.TYPE_CHECKING:  # pragma: no cover
    from chainscout.simulation.experiments.spec import Experiment


def _method_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(str(r.get("variant.method")), []).append(r)
    return groups


def write_experiment_report(
    exp: Experiment, rows: Sequence[Mapping[str, Any]], out_dir: str | Path, command: str | None
) -> Path:
    """Table, plots and the comparison with the paper's claim."""
    from chainscout.simulation.report import aggregate, plot_mean_curves, write_report

    out = Path(out_dir)
    notes = [f"**Claim.** {exp.claim}"] if exp.claim else []
    notes.append(seeds_note(rows))
    metrics, labels = list(exp.metrics), dict(exp.labels)
    groups = {g.label: g for g in aggregate(rows, exp.metrics, "variant.method")}
    if exp.name == "E1":
        metrics, labels = _e1_table(rows, metrics, labels)
        notes.append(_e1_findings(rows))
    if exp.name == "E3":
        notes.append(_e3_findings(groups))
    if exp.name == "FAULTS":
        from chainscout.simulation.experiments.faults import faults_findings

        notes.append(faults_findings(rows))
    if exp.name == "E2":
        notes.append(_e2_findings(groups))
        curves = {}
        for m, members in _method_rows(rows).items():
            cs = [json.loads(r["smoothness_curve"]) for r in members if r.get("smoothness_curve")]
            curves[m] = cs
        if any(curves.values()):
            plot_mean_curves(
                curves,
                out / "smoothness_curve.png",
                "time (s)",
                "smoothness cost per step",
                dt=0.1,
                window=10,
                logy=True,
            )
            notes.append("![per-step smoothness cost (mean, 25-75% band)](smoothness_curve.png)")
    return write_report(
        out,
        rows=rows,
        metrics=metrics,
        group_by="variant.method",
        title=exp.title,
        command=command,
        labels=labels,
        notes="\n\n".join(n for n in notes if n),
    )


def seed_ranges(seeds) -> str:
    """``"0-4, 7, 10-11"``: sorted seeds as runs of consecutive values."""
    s = sorted({int(x) for x in seeds})
    parts, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        parts.append(str(s[i]) if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ", ".join(parts)


def seeds_note(rows: Sequence[Mapping[str, Any]]) -> str:
    """Which seeds ran (held-out seeds show here: ``--first-seed``)."""
    seeds = {r["seed"] for r in rows if r.get("seed") is not None}
    if not seeds:
        return ""
    return f"**Seeds.** {seed_ranges(seeds)} ({len(seeds)} seed{'s' if len(seeds) != 1 else ''})."


def _ratio(groups, a: str, b: str, metric: str) -> float:
    if a not in groups or b not in groups:
        return math.nan
    x, y = groups[a].metrics[metric].value, groups[b].metrics[metric].value
    return x / y if y and math.isfinite(x) and math.isfinite(y) else math.nan


E1_SAME_LENGTH = "planning_time_per_100m_optimal_s"


def _e1_table(rows, metrics: list, labels: dict) -> tuple[list, dict]:
    """E1's table columns: beside planning time per 100 m driven (each method divided by its
    own length), planning time per 100 m of the optimal length (every method divided by the
    same length), when the rows carry it (rows from before it was recorded do not)."""
    labels = {**labels, "planning_time_per_100m_s": "planning per 100 m driven (s)"}
    if E1_SAME_LENGTH not in metrics and any(r.get(E1_SAME_LENGTH) is not None for r in rows):
        i = (
            metrics.index("planning_time_per_100m_s") + 1
            if "planning_time_per_100m_s" in metrics
            else len(metrics)
        )
        metrics = [*metrics[:i], E1_SAME_LENGTH, *metrics[i:]]
        labels[E1_SAME_LENGTH] = "planning per 100 m optimal (s)"
    return metrics, labels


def _e1_pooled(rows: Sequence[Mapping[str, Any]], length_key: str) -> dict[str, float]:
    """Total planning time per 100 m of the summed ``length_key`` per method (error runs out)."""
    per100 = {}
    for m, members in _method_rows(rows).items():
        ok = [r for r in members if r.get("status") != "error"]
        dist = sum(float(r.get(length_key) or 0.0) for r in ok)
        t = sum(float(r.get("planning_time_s") or 0.0) for r in ok)
        if dist > 0:
            per100[m] = 100.0 * t / dist
    return per100


def _e1_findings(rows: Sequence[Mapping[str, Any]]) -> str:
    """Pooled planning time per 100 m per method, normalised two ways (by the distance each
    method drove, and by the same optimal length for every method), and the overhead of each
    explorer over full-map A* on both; then why the paper's figure is not comparable."""
    blocks = []
    for key, what in (
        ("length_m", "total planning time / total distance driven by the method"),
        ("optimal_m", "total planning time / total optimal length, the same for every method"),
    ):
        per100 = _e1_pooled(rows, key)
        if not per100:
            continue
        unit = "per 100 m driven" if key == "length_m" else "per 100 m of optimal length"
        lines = [f"**Measured, {unit}** (pooled over all runs: {what}):"]
        base = per100.get("full_astar")
        for m, v in per100.items():
            extra = ""
            if base is not None and m != "full_astar":
                extra = f", {v - base:+.3f} s {unit} vs full-map A*"
                if base > 0:
                    extra += f" ({100 * (v / base - 1):+.0f}%)"
            lines.append(f"- {m}: {v:.4f} s planning {unit}{extra}.")
        blocks.append("\n".join(lines))
    blocks.append(
        "**Against the paper's +0.2 s per 100 m: not comparable.** These figures come from this "
        "implementation on this machine with the normalisations stated above; the paper's comes "
        "from its own implementation and machine. The two compare only when the implementation, "
        "the machine and the normalisation are the same."
    )
    return "\n\n".join(blocks)


def _e3_findings(groups) -> str:
    lines = ["**Measured** (success = mission status reached or explored):"]
    for label, g in groups.items():
        c, gr = g.metrics["coverage_fraction"], g.metrics["greedy_coverage_fraction"]
        lines.append(
            f"- {label}: {g.metrics['monitors'].value:.1f} monitors, coverage {c.value:.1%} vs "
            f"greedy {gr.value:.1%} on the true map; LOS links held "
            f"{g.metrics['los_link_fraction'].format()} of the time."
        )
    return "\n".join(lines)


def _e2_findings(groups) -> str:
    lines = ["**Measured.**"]
    if "astar-only" in groups:
        g = groups["astar-only"]
        e = g.metrics["collisions_dynamic"]
        lines.append(
            f"- A*-only tracking of the static plan: {e.value:.2f} disc collisions per run "
            f"(95% CI {e.lo:.2f}-{e.hi:.2f})."
        )
    if "fused" in groups:
        e = groups["fused"].metrics["collisions_dynamic"]
        lines.append(
            f"- Exploratory A* + improved DWA: {e.value:.2f} disc collisions per run "
            f"(95% CI {e.lo:.2f}-{e.hi:.2f})."
        )
    for base in ("classic-dwa", "classic-dwa-tuned"):
        r = _ratio(groups, "fused", base, "smoothness_per_step")
        if math.isfinite(r):
            lines.append(
                f"- Smoothness cost per step, improved DWA / {base}: {r:.2f} "
                f"({100 * (1 - r):.0f}% lower; the paper reports about 50%)."
            )
    for label, g in groups.items():
        a, p = g.metrics.get("contacts_active"), g.metrics.get("contacts_passive")
        if a is not None and p is not None and math.isfinite(a.value) and math.isfinite(p.value):
            lines.append(
                f"- {label}: {a.value:.2f} active (the robot closed in) and {p.value:.2f} "
                "passive (the disc ran into it) disc contacts per run."
            )
    return "\n".join(lines)
