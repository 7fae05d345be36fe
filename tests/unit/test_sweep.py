"""Sweep engine: job expansion, stable ids, the atomic results table, failures, pool execution,
and resumption after the sweep process is killed mid-run."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.simulation.sweep import (
    RESULTS_FILE,
    Job,
    ResultsTable,
    apply_overrides,
    comparable,
    expand_jobs,
    flatten,
    load_rows,
    parse_vary,
    run_sweep,
    scenario_digest,
)

REPO = Path(__file__).resolve().parents[2]
RUNNER = "tests.unit.test_sweep:toy_runner"


def toy_runner(scenario: str, seed: int, params: dict) -> dict:
    """A seeded stand-in for a mission: a noisy mean, optional sleep and optional failure.

    With ``mark_dir`` it leaves ``SEED-PID.start`` and ``SEED-PID.done`` files there (which
    process ran it, and whether it finished); with ``grandchild`` it starts a ``sleep`` process
    of its own first and records its pid in ``SEED-PID.child``.
    """
    marks = Path(params["mark_dir"]) if params.get("mark_dir") else None
    if marks is not None:
        (marks / f"{seed}-{os.getpid()}.start").touch()
        if params.get("grandchild"):
            child = subprocess.Popen(["sleep", "120"])
            (marks / f"{seed}-{os.getpid()}.child").touch()
            (marks / f"{seed}-{os.getpid()}.child").write_text(str(child.pid))
    time.sleep(float(params.get("sleep", 0.0)))
    if marks is not None:
        (marks / f"{seed}-{os.getpid()}.done").touch()
    if params.get("fail_odd") and seed % 2 == 1:
        raise RuntimeError(f"seed {seed} is odd")
    rng = np.random.default_rng(seed)
    x = rng.normal(float(params.get("mu", 0.0)), 1.0, 40)
    return {
        "status": "success" if x.mean() > 0 else "timeout",
        "value": float(x.mean()),
        "count": int(np.sum(x > 0)),
        "robots": [{"path_length_m": float(abs(x[0]))}, {"path_length_m": float(abs(x[1]))}],
        "curve": list(np.round(x, 3)),
        "wall_time_s": 0.01,
    }


def test_parse_vary_scalars_and_errors():
    vary = parse_vary(["control.local=dwa,mpc", "team.n_robots=3,5", "x=0.5,true"])
    assert vary == {"control.local": ["dwa", "mpc"], "team.n_robots": [3, 5], "x": [0.5, True]}
    with pytest.raises(ConfigError, match="key=v1"):
        parse_vary(["novalue"])
    with pytest.raises(ConfigError, match="twice"):
        parse_vary(["a=1", "a=2"])


def test_expand_is_cartesian_with_stable_distinct_ids(tmp_path):
    sc = tmp_path / "s.yaml"
    sc.write_text("name: s\n")
    jobs = expand_jobs(str(sc), 3, {"a": [1, 2], "b": ["x", "y"]}, runner=RUNNER)
    assert len(jobs) == 12
    assert len({j.run_id for j in jobs}) == 12
    assert [j.seed for j in jobs[:3]] == [0, 1, 2]
    assert dict(jobs[0].variant) == {"a": 1, "b": "x"} and dict(jobs[-1].variant) == {
        "a": 2,
        "b": "y",
    }
    again = expand_jobs(str(sc), 3, {"a": [1, 2], "b": ["x", "y"]}, runner=RUNNER)
    assert [j.run_id for j in again] == [j.run_id for j in jobs]
    # the id follows the scenario's content, not its name
    sha = scenario_digest(str(sc))
    sc.write_text("name: s\nsim: {dt: 0.05}\n")
    assert scenario_digest(str(sc)) != sha
    changed = expand_jobs(str(sc), 3, {"a": [1, 2], "b": ["x", "y"]}, runner=RUNNER)
    assert not {j.run_id for j in changed} & {j.run_id for j in jobs}
    # variant order in the dict does not matter
    j1 = Job("s", 0, (("a", 1), ("b", 2)), RUNNER)
    j2 = Job("s", 0, (("b", 2), ("a", 1)), RUNNER)
    assert j1.run_id == j2.run_id
    with pytest.raises(ConfigError, match="seed"):
        Job("s", -1, (), RUNNER)


def test_flatten_nested_and_long_lists():
    flat = flatten(
        {"a": 1, "robots": [{"l": 2.0}, {"l": 3.0}], "c": list(range(20)), "d": {"e": None}}
    )
    assert flat["a"] == 1 and flat["robots.0.l"] == 2.0 and flat["robots.1.l"] == 3.0
    assert json.loads(flat["c"]) == list(range(20))
    assert flat["d.e"] is None
    assert flatten({"v": np.float64(1.5)})["v"] == 1.5


def test_apply_overrides_dotted_keys():
    cfg = {"control": {"local": "dwa"}, "sim": {"dt": 0.1}}
    out = apply_overrides(cfg, {"control.local": "mpc", "team.n_robots": 3})
    assert out == {"control": {"local": "mpc"}, "sim": {"dt": 0.1}, "team": {"n_robots": 3}}
    assert cfg["control"]["local"] == "dwa"  # the input is not modified
    with pytest.raises(ConfigError, match="not a section"):
        apply_overrides(cfg, {"sim.dt.x": 1})


def test_results_table_round_trip_is_atomic(tmp_path):
    t = ResultsTable(tmp_path / RESULTS_FILE)
    t.add({"run_id": "a", "seed": 0, "status": "success", "x": 1.25, "flag": True, "none": None})
    t.add({"run_id": "b", "seed": 1, "status": "error", "error": "boom, with comma"})
    t.save()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    back = ResultsTable(tmp_path / RESULTS_FILE)
    assert back.rows["a"]["x"] == 1.25 and back.rows["a"]["flag"] is True
    assert back.rows["a"]["none"] is None and back.rows["b"]["error"] == "boom, with comma"
    assert back.done_ids() == {"a", "b"} and back.done_ids(include_failed=False) == {"a"}
    # hex digests that look like numbers stay text (run ids are 16 hex digits)
    t.add({"run_id": "1234567890123456", "seed": 2, "status": "success", "scenario_sha": "12e4"})
    t.add({"run_id": "123e456789012345", "seed": 3, "status": "success", "code_revision": "0012"})
    t.save()
    back = ResultsTable(tmp_path / RESULTS_FILE)
    assert set(back.rows) == {"a", "b", "1234567890123456", "123e456789012345"}
    assert all(isinstance(r["run_id"], str) for r in back.rows.values())
    assert back.rows["1234567890123456"]["scenario_sha"] == "12e4"
    assert back.rows["123e456789012345"]["code_revision"] == "0012"
    assert back.rows["123e456789012345"]["seed"] == 3


def test_sequential_sweep_records_failures_and_skips_done(tmp_path):
    jobs = expand_jobs("toy", 4, {"fail_odd": [False, True]}, runner=RUNNER)
    out = run_sweep(jobs, tmp_path, progress=False)
    assert (out.n_run, out.n_skipped, out.n_failed) == (8, 0, 2)
    rows = load_rows(tmp_path)
    assert len(rows) == 8
    errs = [r for r in rows if r["status"] == "error"]
    assert sorted(r["seed"] for r in errs) == [1, 3]
    assert all("RuntimeError: seed" in r["error"] for r in errs)
    ok = [r for r in rows if r["status"] != "error"]
    assert all(isinstance(r["value"], float) and r["robots.1.path_length_m"] >= 0 for r in ok)
    assert all(r["version_numpy"] == np.__version__ for r in rows)
    rev = rows[0]["code_revision"]  # the checkout's commit, or "" outside git
    assert all(r["code_revision"] == rev for r in rows)
    assert rev == "" or len(rev.split("+")[0]) == 12
    assert all(r["variant.fail_odd"] in (True, False) for r in rows)
    again = run_sweep(jobs, tmp_path, progress=False)
    assert (again.n_run, again.n_skipped) == (0, 8)
    retry = run_sweep(jobs, tmp_path, progress=False, retry_failed=True)
    assert (retry.n_run, retry.n_skipped, retry.n_failed) == (2, 6, 2)
    assert len(load_rows(tmp_path)) == 8


def test_pool_equals_sequential(tmp_path):
    jobs = expand_jobs("toy", 5, {"mu": [0.0, 0.5]}, runner=RUNNER)
    seq = run_sweep(jobs, tmp_path / "seq", workers=1, progress=False)
    pool = run_sweep(jobs, tmp_path / "pool", workers=2, progress=False)
    assert comparable(seq.rows) == comparable(pool.rows)
    assert [r["run_id"] for r in load_rows(tmp_path / "pool")] == [j.run_id for j in jobs]


def _sweep_cmd(out: Path, seeds: int, workers: int) -> list[str]:
    return [
        str(REPO / ".venv" / "bin" / "chainscout"),
        "sweep",
        "toy",
        "--seeds",
        str(seeds),
        "--vary",
        "sleep=0.15",
        "--runner",
        RUNNER,
        "--workers",
        str(workers),
        "--no-progress",
        "--out",
        str(out),
    ]


def _count_rows(path: Path) -> int:
    if not path.is_file():
        return 0
    with path.open(newline="") as f:
        return sum(1 for _ in csv.DictReader(f))


def _kill_after_rows(cmd, table: Path, n_rows: int, sig: int) -> int:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        cmd,
        cwd=REPO,
        env=env,
        start_new_session=True,
        # a terminal's Ctrl-C: a parent started in the background (e.g. `make test &`) passes
        # SIGINT on ignored, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 40
    try:
        while _count_rows(table) < n_rows:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "sweep made no progress"
            time.sleep(0.02)
        os.killpg(proc.pid, sig)
        return proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_resume_after_interrupted_pool_sweep_has_no_duplicates_and_no_gaps(tmp_path):
    """Ctrl-C (SIGINT to the process group) of a 2-worker sweep; SIGKILL of a mission sweep is
    in test_sweep_mission."""
    workers, sig = 2, signal.SIGINT
    # 40 x 0.15 s on 2 workers: 3 s of work, so the interrupt after 3 rows lands mid-sweep even
    # when a loaded machine is slow to notice the rows
    seeds = 40
    table = tmp_path / RESULTS_FILE
    rc = _kill_after_rows(_sweep_cmd(tmp_path, seeds, workers), table, 3, sig)
    assert rc != 0  # killed (-9) or interrupted (130)
    partial = ResultsTable(table).rows
    assert 3 <= len(partial) < seeds
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        _sweep_cmd(tmp_path, seeds, workers),
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert f"{len(partial)} already done" in done.stdout
    with table.open(newline="") as f:
        ids = [r["run_id"] for r in csv.DictReader(f)]
    expected = [j.run_id for j in expand_jobs("toy", seeds, {"sleep": [0.15]}, runner=RUNNER)]
    assert len(ids) == len(set(ids)) == seeds
    assert ids == expected
    final = ResultsTable(table).rows
    for rid, row in partial.items():  # rows written before the kill are kept, not re-run
        assert final[rid]["job_wall_time_s"] == row["job_wall_time_s"]


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie waiting for its parent counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def test_job_timeout_kills_the_run_and_its_children_records_it_and_goes_on(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    fixed = {"mark_dir": str(marks), "grandchild": True}
    jobs = expand_jobs("toy", [0], {"sleep": [0.0, 120.0]}, runner=RUNNER, fixed=fixed)
    t0 = time.monotonic()
    out = run_sweep(jobs, tmp_path / "out", progress=False, job_timeout_s=5.0)
    took = time.monotonic() - t0
    assert (out.n_run, out.n_failed, out.n_timeout) == (2, 1, 1)
    fast, slow = (out.rows[0], out.rows[1]) if out.rows[0]["variant.sleep"] == 0 else out.rows[::-1]
    assert fast["status"] in ("success", "timeout") and not fast["error"]
    assert isinstance(fast["value"], float)
    assert slow["status"] == "timeout" and "job timeout" in slow["error"] and "5 s" in slow["error"]
    assert 5.0 <= slow["job_wall_time_s"] < 15.0 and took < 40.0
    # the job's process and the process it started are both gone
    starts = sorted(marks.glob("*.start"))
    assert len(starts) == 2 and len(list(marks.glob("*.done"))) == 1
    slow_pid = next(
        int(p.stem.split("-")[1]) for p in starts if not p.with_suffix(".done").exists()
    )
    grandchild = int((marks / f"0-{slow_pid}.child").read_text())
    assert not _alive(slow_pid) and not _alive(grandchild)
    # resumable: the timed-out row is kept (one row per job) and only retried on request
    table = ResultsTable(tmp_path / "out" / RESULTS_FILE)
    assert len(table.rows) == 2 and table.done_ids(include_failed=False) == {fast["run_id"]}
    again = run_sweep(jobs, tmp_path / "out", progress=False, job_timeout_s=5.0)
    assert (again.n_run, again.n_skipped) == (0, 2)


def test_cli_job_timeout_on_a_pool_sweep(tmp_path):
    cmd = [
        str(REPO / ".venv" / "bin" / "chainscout"),
        "sweep",
        "toy",
        "--seeds",
        "1",
        "--vary",
        "sleep=0,120",
        "--runner",
        RUNNER,
        "--workers",
        "2",
        "--job-timeout",
        "5",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    t0 = time.monotonic()
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - t0 < 60
    assert "2 runs: 2 executed (1 failed, 1 of them timed out)" in done.stdout
    rows = load_rows(tmp_path)
    assert sorted(
        (r["variant.sleep"], r["status"] == "timeout" and bool(r["error"])) for r in rows
    ) == [
        (0, False),
        (120, True),
    ]
    spec = json.loads((tmp_path / "sweep.json").read_text())
    assert "--job-timeout 5" in spec["command"]


def test_a_mission_out_of_time_is_a_result_a_job_timeout_is_a_failure():
    from chainscout.simulation.report import is_success
    from chainscout.simulation.sweep import is_failed, is_job_timeout

    mission_timeout = {"status": "timeout", "error": None, "value": 1.0}
    job_timeout = {"status": "timeout", "error": "job timeout: still running after 5 s, killed"}
    crashed = {"status": "error", "error": "RuntimeError: x"}
    assert not is_failed(mission_timeout) and not is_job_timeout(mission_timeout)
    assert is_failed(job_timeout) and is_job_timeout(job_timeout)
    assert is_failed(crashed) and not is_job_timeout(crashed)
    assert not any(is_success(r) for r in (mission_timeout, job_timeout, crashed))


def test_job_timeout_must_be_positive(tmp_path):
    jobs = expand_jobs("toy", 1, runner=RUNNER)
    for bad in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="job timeout"):
            run_sweep(jobs, tmp_path, progress=False, job_timeout_s=bad)
