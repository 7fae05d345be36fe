"""The same sweep submitted to a Dask distributed cluster gives the local pool's rows; a worker
killed mid-run loses no row and duplicates none; the job timeout works on the cluster."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from chainscout.simulation.sweep import comparable, expand_jobs, load_rows, run_sweep

distributed = pytest.importorskip("dask.distributed")

RUNNER = "tests.unit.test_sweep:toy_runner"


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


def test_dask_cluster_equals_local_pool(tmp_path, cluster):
    jobs = expand_jobs("toy", 4, {"mu": [0.0, 1.0], "fail_odd": [True]}, runner=RUNNER)
    dask_out = run_sweep(
        jobs, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
    )
    pool_out = run_sweep(jobs, tmp_path / "pool", workers=2, progress=False)
    assert dask_out.n_run == 8 and dask_out.n_failed == 4
    assert comparable(load_rows(tmp_path / "dask")) == comparable(load_rows(tmp_path / "pool"))
    assert comparable(dask_out.rows) == comparable(pool_out.rows)
    # and a second submission to the cluster skips everything
    again = run_sweep(jobs, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert (again.n_run, again.n_skipped) == (0, 8)


def test_unreachable_scheduler_is_a_config_error(tmp_path):
    from chainscout.core.errors import ConfigError

    jobs = expand_jobs("toy", 1, runner=RUNNER)
    with pytest.raises(ConfigError, match="Dask scheduler"):
        run_sweep(
            jobs, tmp_path, scheduler="tcp://127.0.0.1:9", progress=False, connect_timeout_s=1.0
        )


def _marks(folder):
    """``{seed: {"start": [pid, ...], "done": [pid, ...]}}`` from the toy runner's mark files."""
    out = {}
    for p in folder.iterdir():
        seed, pid = (int(v) for v in p.stem.split("-"))
        out.setdefault(seed, {"start": [], "done": []}).setdefault(p.suffix[1:], []).append(pid)
    return out


def test_worker_killed_mid_run_gets_its_job_rerun_elsewhere_with_one_row_per_job(tmp_path, cluster):
    with distributed.Client(cluster) as client:
        worker_pids = set(client.run(os.getpid).values())
    assert len(worker_pids) == 2
    marks = tmp_path / "marks"
    marks.mkdir()
    jobs = expand_jobs("toy", 4, {"sleep": [2.0]}, runner=RUNNER, fixed={"mark_dir": str(marks)})
    result = {}

    def sweep():
        result["out"] = run_sweep(
            jobs, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False
        )

    thread = threading.Thread(target=sweep)
    thread.start()
    deadline = time.monotonic() + 30
    while not list(marks.glob("*.start")):
        assert time.monotonic() < deadline, "no job started on the cluster"
        time.sleep(0.02)
    victim = next(marks.glob("*.start"))
    seed, pid = (int(v) for v in victim.stem.split("-"))
    assert pid in worker_pids  # the job runs inside a worker process: kill that process
    os.kill(pid, signal.SIGKILL)
    thread.join(timeout=90)
    assert not thread.is_alive(), "the sweep did not finish after the worker was lost"
    rows = load_rows(tmp_path / "out")
    assert len(rows) == 4 and len({r["run_id"] for r in rows}) == 4
    assert sorted(r["run_id"] for r in rows) == sorted(j.run_id for j in jobs)
    assert all(r["status"] != "error" and not r["error"] for r in rows)
    assert result["out"].n_run == 4 and result["out"].n_failed == 0
    m = _marks(marks)
    assert m[seed]["done"] and pid not in m[seed]["done"]  # killed before it finished ...
    assert [p for p in m[seed]["start"] if p != pid]  # ... and run again in another process
    assert all(len(m[s]["done"]) == 1 for s in range(4))  # every job completed exactly once


def test_job_timeout_on_the_cluster(tmp_path, cluster):
    jobs = expand_jobs("toy", 1, {"sleep": [0.0, 120.0]}, runner=RUNNER)
    t0 = time.monotonic()
    out = run_sweep(
        jobs,
        tmp_path,
        scheduler=cluster.scheduler_address,
        progress=False,
        job_timeout_s=6.0,
    )
    assert time.monotonic() - t0 < 60
    assert (out.n_run, out.n_failed, out.n_timeout) == (2, 1, 1)
    by_sleep = {r["variant.sleep"]: r for r in load_rows(tmp_path)}
    assert by_sleep[120]["status"] == "timeout" and "job timeout" in by_sleep[120]["error"]
    assert not by_sleep[0]["error"] and isinstance(by_sleep[0]["value"], float)
