"""The paper's experiments as sweeps: E1 (exploratory A*), E2 (improved DWA + exploratory A* with
moving obstacles), E3 (chain deployment from several entry points against a greedy reference).

Each experiment is a set of jobs for :mod:`chainscout.simulation.sweep` (so it is resumable and
can run on a Dask cluster) and a report written with :mod:`chainscout.simulation.report`; every
run goes through the one mission loop, configured. ``quick`` settings are tiny versions used by
the tests.

Modules: :mod:`.spec` (what each experiment runs, its jobs), :mod:`.e1`, :mod:`.e2`, :mod:`.e3`
(the runners), :mod:`.greedy` (E3's reference placement), :mod:`.report` (tables, plots,
findings), :mod:`.seeds` (map seed replacement).
"""

from chainscout.simulation.experiments.e1 import E1_METHODS, run_e1
from chainscout.simulation.experiments.e2 import (
    CONTROLLERS,
    E2_METHOD_SETTINGS,
    E2_METHODS,
    GUIDANCE,
    e2_scenario,
    e2_settings,
    run_e2,
)
from chainscout.simulation.experiments.e3 import E3_ENTRIES, e3_scenario, run_e3
from chainscout.simulation.experiments.greedy import greedy_chain_placement
from chainscout.simulation.experiments.report import write_experiment_report
from chainscout.simulation.experiments.seeds import MAP_SEED_STRIDE, MAP_SEED_TRIES
from chainscout.simulation.experiments.spec import (
    E1,
    E2,
    E3,
    EXPERIMENTS,
    Experiment,
    experiment,
    experiment_jobs,
    run_experiment,
)

__all__ = [
    "CONTROLLERS",
    "E1",
    "E1_METHODS",
    "E2",
    "E2_METHODS",
    "E2_METHOD_SETTINGS",
    "E3",
    "E3_ENTRIES",
    "EXPERIMENTS",
    "GUIDANCE",
    "MAP_SEED_STRIDE",
    "MAP_SEED_TRIES",
    "Experiment",
    "e2_scenario",
    "e2_settings",
    "e3_scenario",
    "experiment",
    "experiment_jobs",
    "greedy_chain_placement",
    "run_e1",
    "run_e2",
    "run_e3",
    "run_experiment",
    "write_experiment_report",
]
