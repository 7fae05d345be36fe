"""The paper's claims as experiments: what each runs (runner, methods, seeds, settings), what its
report shows, and how a set of seeded jobs is made and run as a resumable sweep."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from chainscout.core.errors import ConfigError
from chainscout.simulation.experiments.e1 import E1_METHODS
from chainscout.simulation.experiments.e2 import E2_METHODS
from chainscout.simulation.experiments.e3 import E3_ENTRIES
from chainscout.simulation.experiments.faults import FAULT_METHODS
from chainscout.simulation.experiments.report import write_experiment_report


@dataclass(frozen=True)
class Experiment:
    """One of the paper's claims as a sweep.

    Attributes
    ----------
    name : str
        ``E1``, ``E2`` or ``E3``.
    title : str
        Report heading.
    runner : str
        Sweep runner ``module:function``.
    methods : tuple of str
        Values of the ``method`` variant key.
    seeds : int
        Default number of seeds.
    fixed : dict
        Settings shared by every run.
    quick_seeds : int
        Seeds with ``--quick``.
    quick_fixed : dict
        Settings overriding ``fixed`` with ``--quick``.
    metrics : tuple of str
        Report columns.
    labels : dict
        Display names of the metrics.
    claim : str
        What the paper says (quoted in the report, in our words).
    scenario, quick_scenario : str
        Scenario (built-in name or file) of the runs, full and ``--quick``; empty for
        experiments that build their own maps (the job's scenario is then a label).
    first_seed : int
        Default first seed (``--first-seed``).
    """

    name: str
    title: str
    runner: str
    methods: tuple[str, ...]
    seeds: int
    fixed: dict = field(default_factory=dict)
    quick_seeds: int = 2
    quick_fixed: dict = field(default_factory=dict)
    metrics: tuple[str, ...] = ()
    labels: dict = field(default_factory=dict)
    claim: str = ""
    scenario: str = ""
    quick_scenario: str = ""
    first_seed: int = 0


E2 = Experiment(
    name="E2",
    title="E2: exploratory A* + improved DWA vs A*-only, classic DWA and NMPC (paper-150-dynamic: 150x150, 45%, moving discs)",
    runner="chainscout.simulation.experiments.e2:run_e2",
    methods=tuple(E2_METHODS),
    seeds=100,
    fixed={"sim.max_time": 240.0},
    quick_seeds=2,
    quick_fixed={"sim.max_time": 12.0},
    scenario="paper-150-dynamic",
    quick_scenario="demo",
    metrics=(
        "reached",
        "collisions_dynamic",
        "contacts_active",
        "contacts_passive",
        "min_time_to_collision_s",
        "collisions_static",
        "time_s",
        "path_length_m",
        "smoothness_cost",
        "smoothness_per_step",
        "min_clearance_m",
        "solve_time_p50_ms",
    ),
    labels={
        "reached": "goal reached",
        "collisions_dynamic": "disc collisions",
        "contacts_active": "active contacts",
        "contacts_passive": "passive contacts",
        "min_time_to_collision_s": "min TTC (s)",
        "collisions_static": "wall collisions",
        "time_s": "time (s)",
        "path_length_m": "path (m)",
        "smoothness_cost": "smoothness",
        "smoothness_per_step": "smoothness/step",
        "min_clearance_m": "min clearance (m)",
        "solve_time_p50_ms": "solve p50 (ms)",
    },
    claim=(
        "Paper (section 3.1.2, Figs. 8-10): following a static A* plan drives through the moving "
        "obstacles, while exploratory A* fused with the improved DWA avoids them; the improved "
        "DWA lowers the smoothness cost by about 50% against the classic DWA."
    ),
)

E1 = Experiment(
    name="E1",
    title="E1: full-map A* vs exploratory A* (goal known / unknown) vs frontier (300x300, 25%)",
    runner="chainscout.simulation.experiments.e1:run_e1",
    methods=E1_METHODS,
    seeds=100,
    fixed={},
    quick_seeds=2,
    quick_fixed={"rows": 40, "cols": 40, "range": 4.0, "beams": 90},
    metrics=(
        "length_ratio",
        "length_m",
        "planning_time_s",
        "planning_time_per_100m_s",
        "planning_time_per_100m_optimal_s",
        "replans",
    ),
    labels={
        "length_ratio": "length / optimal",
        "length_m": "length (m)",
        "planning_time_s": "planning (s)",
        "planning_time_per_100m_s": "planning per 100 m (s)",
        "planning_time_per_100m_optimal_s": "planning per 100 m optimal (s)",
        "replans": "replans",
    },
    claim=(
        "Paper (section 3.1.1, Table 1, conclusion): exploring with no map costs about 0.2 s "
        "more planning time per 100 m than full-map A*, and the response time grows by at most 30%."
    ),
)

E3 = Experiment(
    name="E3",
    title="E3: chain deployment from four entry directions vs a greedy placement on the true map",
    runner="chainscout.simulation.experiments.e3:run_e3",
    methods=tuple(E3_ENTRIES),
    seeds=100,
    fixed={"output.animation": False},
    quick_seeds=1,
    quick_fixed={"output.animation": False, "sim.max_time": 8.0},
    metrics=(
        "monitors",
        "los_link_fraction",
        "explored_fraction",
        "coverage_fraction",
        "greedy_coverage_fraction",
        "coverage_vs_greedy",
        "coverage_t90_s",
        "sim_time_s",
    ),
    labels={
        "monitors": "monitors",
        "los_link_fraction": "LOS links",
        "explored_fraction": "explored",
        "coverage_fraction": "coverage",
        "greedy_coverage_fraction": "greedy coverage",
        "coverage_vs_greedy": "coverage / greedy",
        "coverage_t90_s": "90 % coverage by (s)",
        "sim_time_s": "time (s)",
    },
    claim=(
        "Paper (Figs. 8 and 11): from many entry directions and start/end points the team spreads "
        "into a chain whose members keep line of sight to each other (grey dotted links)."
    ),
    scenario="paper-150-dynamic",
    quick_scenario="demo",
)

FAULTS = Experiment(
    name="FAULTS",
    title="FAULTS: every fault kind on the team mission (paper-150-dynamic), beside no fault",
    runner="chainscout.simulation.experiments.faults:run_faults",
    methods=FAULT_METHODS,
    seeds=20,
    fixed={"output.animation": False},
    quick_seeds=1,
    quick_fixed={"output.animation": False, "sim.max_time": 6.0},
    metrics=(
        "crash",
        "reached",
        "contacts_active",
        "collisions_static",
        "links_restored",
        "time_to_restore_s",
        "stale_during",
        "nees_back_s",
        "nees_back_5s",
        "fresh_back_5s",
        "fallbacks",
        "sim_time_s",
    ),
    labels={
        "crash": "crashes",
        "reached": "goal reached",
        "contacts_active": "active contacts",
        "collisions_static": "wall contacts",
        "links_restored": "links restored",
        "time_to_restore_s": "time to restore (s)",
        "stale_during": "stale while cut",
        "nees_back_s": "NEES back after (s)",
        "nees_back_5s": "NEES back in 5 s",
        "fresh_back_5s": "fresh in 5 s",
        "fallbacks": "fallbacks",
        "sim_time_s": "time (s)",
    },
    claim=(
        "Issue targets (200 missions per kind): no crash, hang or active contact; a lost "
        "monitor's links restored in >= 95 % of runs; a 10 s link cut flagged stale and the NEES "
        "back in bound within 5 s of the return; 30 % missing beams with 1 % NaN/inf leave the "
        "goal status as without the fault in >= 90 % of runs."
    ),
    scenario="paper-150-dynamic",
    quick_scenario="demo",
    first_seed=1000,
)

EXPERIMENTS: dict[str, Experiment] = {"E1": E1, "E2": E2, "E3": E3, "FAULTS": FAULTS}


def experiment(name: str) -> Experiment:
    """The experiment called ``name`` (case-insensitive)."""
    key = name.upper()
    if key not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}; choose {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[key]


def experiment_jobs(
    exp: Experiment,
    seeds: int | None = None,
    quick: bool = False,
    scenario: str | None = None,
    first_seed: int = 0,
    methods=None,
    **overrides,
):
    """The sweep jobs of an experiment: ``method`` x seeds with its fixed settings.

    Parameters
    ----------
    exp : Experiment
        The experiment.
    seeds : int, optional
        Number of seeds (default: the experiment's, or its quick count).
    quick : bool
        Tiny settings.
    scenario : str, optional
        Another scenario for experiments that run on one (E2, E3).
    first_seed : int
        The seeds are ``first_seed .. first_seed + seeds - 1`` (a later block of seeds holds
        out runs the settings were not tuned on).
    methods : sequence of str, optional
        Run only these of the experiment's methods (default: all).
    **overrides
        Settings added to the fixed ones (dotted scenario keys for E2/E3, ``experiment astar``
        options for E1).
    """
    from chainscout.simulation.sweep import expand_jobs

    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise ConfigError(f"first seed must be an integer >= 0, got {first_seed!r}")
    chosen = list(exp.methods) if methods is None else list(methods)
    bad = [x for x in chosen if x not in exp.methods]
    if bad or not chosen:
        raise ConfigError(
            f"{exp.name} methods must be among {', '.join(exp.methods)}, got {chosen!r}"
        )
    n = seeds if seeds is not None else (exp.quick_seeds if quick else exp.seeds)
    fixed = {**exp.fixed, **(exp.quick_fixed if quick else {}), **overrides}
    default = exp.quick_scenario if quick else exp.scenario
    if scenario is not None and not default:
        raise ConfigError(f"{exp.name} builds its own maps; it takes no scenario")
    label = scenario or default or (f"paper-{exp.name}" + ("-quick" if quick else ""))
    return expand_jobs(
        label,
        n,
        {"method": chosen},
        runner=exp.runner,
        fixed=fixed,
        first_seed=first_seed,
    )


def run_experiment(
    name: str,
    out_dir: str | Path,
    seeds: int | None = None,
    quick: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    command: str | None = None,
    scenario: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    first_seed: int = 0,
    job_timeout_s: float | None = None,
    methods=None,
) -> Path:
    """Run (or resume) one experiment into ``out_dir`` and write its report; returns report.md.

    ``scenario``, ``first_seed``, ``methods`` and ``overrides`` are passed to
    :func:`experiment_jobs`; the
    report lists the seeds that ran. ``job_timeout_s`` (s) limits each run (see
    :func:`chainscout.simulation.sweep.run_sweep`).
    """
    from chainscout.simulation.sweep import run_sweep

    exp = experiment(name)
    jobs = experiment_jobs(
        exp, seeds, quick, scenario, first_seed, methods=methods, **dict(overrides or {})
    )
    spec = {
        "command": command,
        "experiment": exp.name,
        "scenario": jobs[0].scenario,
        "quick": quick,
        "seeds": len({j.seed for j in jobs}),
        "first_seed": first_seed,
        "fixed": dict(jobs[0].fixed),
        "methods": sorted({j.params["method"] for j in jobs}, key=list(exp.methods).index),
    }
    out = run_sweep(
        jobs,
        out_dir,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        spec=spec,
        job_timeout_s=job_timeout_s,
    )
    ids = {j.run_id for j in jobs}
    rows = [r for r in out.rows if r["run_id"] in ids]
    if scenario is not None:
        exp = replace(exp, title=f"{exp.title.split(' (')[0]} (scenario {scenario})")
    return write_experiment_report(exp, rows, out_dir, command)
