"""Sweeps of the real mission (built-in ``demo``, a few simulated seconds): the CLI, a process
pool against a Dask LocalCluster, overrides through ``--vary``, and resumption after the sweep
process is killed."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from chainscout.simulation.cli import main
from chainscout.simulation.report import write_report
from chainscout.simulation.sweep import (
    RESULTS_FILE,
    ResultsTable,
    comparable,
    expand_jobs,
    load_rows,
    run_sweep,
)

REPO = Path(__file__).resolve().parents[2]
TINY = {"sim.max_time": 2.0, "output.animation": False}


def test_cli_sweep_of_the_demo_mission_with_a_varied_controller(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["sweep", "demo", "--seeds", "2", "--vary", "control.local=dwa,dwa-classic"]
    argv += ["--vary", "sim.max_time=2.0", "--workers", "2", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    assert "4 runs: 4 executed (0 failed), 0 already done" in capsys.readouterr().out
    rows = load_rows(out)
    assert len(rows) == 4
    for r in rows:
        assert r["status"] in ("reached", "timeout", "explored", "chain-limit", "unreachable")
        assert r["sim_time_s"] == pytest.approx(2.0, abs=0.11)
        assert r["controller"] == r["variant.control.local"]
        assert r["summary.seed"] == r["seed"] and r["n_robots"] == 4
        for key in ("collisions", "explored_fraction", "formation_error_rms_m", "smoothness_cost"):
            assert key in r
        assert r["robots.3.path_length_m"] > 0  # per-robot metrics flattened
    assert main(argv) == 0
    assert "0 executed (0 failed), 4 already done" in capsys.readouterr().out
    report = write_report(out, metrics=["smoothness_cost", "explored_fraction"]).read_text()
    assert "| control.local=dwa, sim.max_time=2.0 | 2 | 0 |" in report
    # a bad override is a recorded failure naming the field, not a crash
    bad = run_sweep(expand_jobs("demo", 1, {"team.n_robots": [1]}), tmp_path / "b", progress=False)
    (row,) = bad.rows
    assert bad.n_failed == 1 and "team.n_robots" in row["error"]


def test_dask_local_cluster_equals_local_pool_on_the_mission(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    jobs = expand_jobs("demo", 2, {"control.local": ["dwa", "dwa-classic"]}, fixed=TINY)
    pool = run_sweep(jobs, tmp_path / "pool", workers=2, progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = run_sweep(
            jobs, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    assert pool.n_failed == 0 and dask.n_run == 4
    a, b = comparable(load_rows(tmp_path / "pool")), comparable(load_rows(tmp_path / "dask"))
    assert a == b
    assert len({r["smoothness_cost"] for r in a.values()}) == 4  # the runs really differ


def _rows_on_disk(path: Path) -> int:
    if not path.is_file():
        return 0
    with path.open(newline="") as f:
        return sum(1 for _ in csv.DictReader(f))


def test_mission_sweep_killed_mid_run_resumes_without_duplicates(tmp_path):
    cmd = [str(REPO / ".venv" / "bin" / "chainscout"), "sweep", "demo", "--seeds", "6"]
    cmd += ["--vary", "sim.max_time=1.5", "--vary", "output.animation=false"]
    cmd += ["--workers", "2", "--no-progress", "--out", str(tmp_path)]
    table = tmp_path / RESULTS_FILE
    proc = subprocess.Popen(
        cmd, cwd=REPO, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 60
    try:
        while _rows_on_disk(table) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the sweep wrote no rows"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    partial = ResultsTable(table).rows
    assert 2 <= len(partial) < 6
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{len(partial)} already done" in done.stdout
    with table.open(newline="") as f:
        ids = [r["run_id"] for r in csv.DictReader(f)]
    jobs = expand_jobs("demo", 6, {"sim.max_time": [1.5], "output.animation": [False]})
    assert ids == [j.run_id for j in jobs]  # all six, once each, in job order
    final = ResultsTable(table).rows
    for rid, row in partial.items():
        assert final[rid]["job_wall_time_s"] == row["job_wall_time_s"]  # not run twice
