"""The same sweep submitted to a Dask distributed cluster gives the local pool's rows."""

from __future__ import annotations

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
