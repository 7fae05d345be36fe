"""Report: bootstrap intervals with numbers, aggregation by variant, Markdown table, plots, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.simulation.cli import main
from chainscout.simulation.report import (
    aggregate,
    bootstrap_ci,
    default_metrics,
    group_label,
    is_success,
    markdown_table,
    plot_mean_curves,
    write_report,
)
from chainscout.simulation.sweep import expand_jobs, run_sweep

RUNNER = "tests.unit.test_sweep:toy_runner"


def test_bootstrap_ci_covers_the_mean_and_is_seeded():
    x = np.random.default_rng(1).normal(10.0, 2.0, 200)
    e = bootstrap_ci(x, np.random.default_rng(0))
    assert e.n == 200 and e.value == pytest.approx(x.mean())
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)  # normal-theory half width, ~0.28
    assert e.lo < e.value < e.hi
    assert (e.hi - e.lo) / 2 == pytest.approx(half, rel=0.15)
    again = bootstrap_ci(x, np.random.default_rng(0))
    assert (again.lo, again.hi) == (e.lo, e.hi)
    assert bootstrap_ci([np.nan, 3.0, 3.0], np.random.default_rng(0)) == (
        bootstrap_ci([3.0, 3.0], np.random.default_rng(5))
    )
    empty = bootstrap_ci([], np.random.default_rng(0))
    assert empty.n == 0 and np.isnan(empty.value)
    assert empty.format() == "–"
    with pytest.raises(ConfigError, match="level"):
        bootstrap_ci(x, np.random.default_rng(0), level=1.5)


def test_success_rate_interval_of_a_binary_sample():
    rows = [{"variant": "{}", "status": "success"}] * 30 + [
        {"variant": "{}", "status": "timeout"}
    ] * 10
    (g,) = aggregate(rows, metrics=[], seed=0)
    assert g.success.value == pytest.approx(0.75)
    assert 0.6 < g.success.lo < 0.75 < g.success.hi < 0.9
    assert is_success({"status": "timeout", "success": True})
    assert not is_success({"status": "error", "success": True})
    assert is_success({"status": "explored-in-reach"})
    assert not is_success({"status": "chain-limit"})


def test_aggregate_groups_in_order_and_skips_errors():
    rows = [
        {"variant": '{"k": 1}', "status": "success", "m": 1.0, "seed": 0},
        {"variant": '{"k": 1}', "status": "success", "m": 3.0, "seed": 1},
        {"variant": '{"k": 2}', "status": "error", "m": None, "seed": 0, "error": "x"},
        {"variant": '{"k": 2}', "status": "timeout", "m": 10.0, "seed": 1},
    ]
    assert default_metrics(rows) == ["m"]
    g1, g2 = aggregate(rows, seed=0)
    assert (g1.label, g2.label) == ("k=1", "k=2")
    assert g1.metrics["m"].value == 2.0 and g1.metrics["m"].n == 2
    assert g2.metrics["m"].value == 10.0 and g2.n_errors == 1 and g2.success.value == 0.0
    table = markdown_table([g1, g2], ["m"], labels={"m": "metric m"})
    lines = table.strip().splitlines()
    assert lines[0] == "| variant | runs | errors | success | metric m |"
    assert lines[2].startswith("| k=1 | 2 | 0 | 100.0% [100.0, 100.0] | 2.00 [1.00, 3.00]")
    assert group_label("{}") == "baseline"


def test_write_report_from_a_sweep_and_cli(tmp_path, capsys):
    jobs = expand_jobs("toy", 6, {"mu": [0.0, 2.0]}, runner=RUNNER)
    run_sweep(jobs, tmp_path, progress=False, spec={"command": "chainscout sweep toy"})
    path = write_report(tmp_path, title="Toy")
    text = path.read_text()
    assert "# Toy" in text and "chainscout sweep toy" in text
    assert "| mu=0.0 | 6 | 0 |" in text and "| mu=2.0 | 6 | 0 | 100.0% [100.0, 100.0]" in text
    for png in ("boxplots.png", "success.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    agg = json.loads((tmp_path / "aggregate.json").read_text())
    assert [a["label"] for a in agg] == ["mu=0.0", "mu=2.0"]
    assert agg[1]["metrics"]["value"]["value"] == pytest.approx(2.0, abs=0.5)
    assert main(["report", str(tmp_path), "--metrics", "value,count", "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "| variant | runs | errors | success | value | count |" in out
    assert main(["report", str(tmp_path), "--metrics", "nope"]) == 2
    assert "no such column" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing")]) == 2


def test_mean_curves_png(tmp_path):
    curves = {"a": [[1, 2, 3], [1, 2]], "b": [[0.5] * 10]}
    p = plot_mean_curves(curves, tmp_path / "c.png", "step", "cost", dt=0.1)
    assert p.read_bytes()[:4] == b"\x89PNG"
