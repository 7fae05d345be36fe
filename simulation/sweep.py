"""Parameter sweeps: many seeded runs, one results table, resumable, local or on a Dask cluster.

A *job* is ``(runner, scenario, seed, variant)``: ``runner`` names a function
``fn(scenario, seed, params) -> dict`` as ``"module:function"`` (by default the mission, see
:func:`run_mission`); ``variant`` is a mapping of dotted-key overrides (``controller.kind=dwa``).
Every job has a stable id hashed from the scenario's *content*, the seed, the variant and the
runner, so a re-run of the same sweep finds the rows it already has and skips them.

Rows are appended to ``results.csv`` in the output folder; the file is rewritten atomically (temp
file + :func:`os.replace`) after each completed run, so a crash or Ctrl-C loses at most the runs in
flight. A failing run becomes a row with ``status = "error"`` and its error string.

With a job timeout every job runs in a child process of its own (a fresh interpreter, started by
:func:`execute_isolated`, in its own process group): a job still running when the timeout expires
is killed with SIGKILL, with any process it started, and recorded with ``status = "timeout"`` and
the error text; the sweep goes on. A child whose parent dies (the sweep killed, a Dask worker lost)
exits by itself. On a Dask cluster a worker lost mid-run is replaced by the nanny and the scheduler
gives its job to another worker; rows stay keyed by run id, so no job has two rows.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import importlib
import io
import itertools
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from chainscout.core.atomic import atomic_write_text
from chainscout.core.errors import ConfigError

RESULTS_FILE = "results.csv"
SPEC_FILE = "sweep.json"
MISSION_RUNNER = "chainscout.simulation.sweep:run_mission"
REPO = Path(__file__).resolve().parents[1]
# Lists of scalars longer than this are stored as one JSON cell instead of one column per item.
MAX_LIST_COLUMNS = 16
# Columns every row has, first in the table.
META_COLUMNS = (
    "run_id",
    "scenario",
    "seed",
    "variant",
    "runner",
    "status",
    "error",
    "job_wall_time_s",
    "scenario_sha",
    "version_chainscout",
    "version_numpy",
    "version_casadi",
    "code_revision",
)
# Columns that are text whatever they look like: a hex digest such as "1234e567..." would
# otherwise read back as a number.
TEXT_COLUMNS = frozenset(
    {"run_id", "scenario", "runner", "status", "error", "scenario_sha", "code_revision"}
)
# Columns that measure the machine, not the run (left out when runs are compared): wall-clock
# timings of any kind and the versions.
TIMING_SUFFIXES = (
    "wall_time_s",
    "realtime_factor",
    "planning_time_s",
    "control_time_s",
    "solve_time_s",
    "_ms",
)


@dataclass(frozen=True)
class Job:
    """One run of a sweep.

    Attributes
    ----------
    scenario : str
        Scenario file path or built-in name (or, for non-mission runners, a label).
    seed : int
        Seed of the run.
    variant : tuple of (str, value)
        Sorted dotted-key overrides that distinguish this run's group.
    runner : str
        ``"module:function"`` called as ``fn(scenario, seed, params)``.
    fixed : tuple of (str, value)
        Sorted settings shared by every job of the sweep; passed to the runner with the variant.
    scenario_sha : str
        SHA-256 (hex, 16 chars) of the scenario's content.
    """

    scenario: str
    seed: int
    variant: tuple[tuple[str, Any], ...] = ()
    runner: str = MISSION_RUNNER
    fixed: tuple[tuple[str, Any], ...] = ()
    scenario_sha: str = ""
    run_id: str = field(default="", compare=False)

    def __post_init__(self):
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"Job.seed must be a non-negative int, got {self.seed!r}")
        if ":" not in self.runner:
            raise ConfigError(f"Job.runner must be 'module:function', got {self.runner!r}")
        object.__setattr__(self, "variant", tuple(sorted(dict(self.variant).items())))
        object.__setattr__(self, "fixed", tuple(sorted(dict(self.fixed).items())))
        if not self.scenario_sha:
            object.__setattr__(self, "scenario_sha", scenario_digest(self.scenario))
        object.__setattr__(self, "run_id", self._hash())

    def _hash(self) -> str:
        key = {
            "scenario_sha": self.scenario_sha,
            "seed": self.seed,
            "variant": dict(self.variant),
            "fixed": dict(self.fixed),
            "runner": self.runner,
        }
        blob = json.dumps(key, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    @property
    def params(self) -> dict[str, Any]:
        """Fixed settings overlaid with the variant: what the runner receives."""
        return {**dict(self.fixed), **dict(self.variant)}

    @property
    def variant_label(self) -> str:
        """The variant as compact JSON (``{}`` for the baseline); the report groups on it."""
        return json.dumps(dict(self.variant), sort_keys=True, default=str)


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    rows : list of dict
        Every row of the results table after the sweep (old and new).
    n_run, n_skipped, n_failed : int
        Jobs executed now, jobs skipped as already done, executed jobs that failed (an error or
        the job timeout).
    path : Path
        The results table.
    n_timeout : int
        Executed jobs stopped by the job timeout (counted in ``n_failed`` too).
    """

    rows: list[dict[str, Any]]
    n_run: int
    n_skipped: int
    n_failed: int
    path: Path
    n_timeout: int = 0


# ----------------------------------------------------------------------------------- job set-up


def resolve_scenario_path(scenario: str) -> Path | None:
    """The YAML file behind a scenario path or built-in name, or None when there is none."""
    p = Path(scenario)
    if p.is_file():
        return p
    builtin = REPO / "scenarios" / f"{scenario}.yaml"
    if builtin.is_file():
        return builtin
    return None


def scenario_digest(scenario: str) -> str:
    """16-hex SHA-256 of a scenario's file content (of the string itself when it is no file)."""
    path = resolve_scenario_path(scenario)
    blob = path.read_bytes() if path is not None else scenario.encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def parse_value(text: str) -> Any:
    """One ``--vary`` value parsed as a YAML scalar: ``0.5`` -> float, ``true`` -> bool."""
    value = yaml.safe_load(text)
    if isinstance(value, (dict, list)):
        raise ConfigError(f"--vary values must be scalars, got {text!r}")
    return text if value is None else value


def parse_vary(specs: Iterable[str]) -> dict[str, list[Any]]:
    """Parse ``["key=v1,v2", ...]`` into ``{key: [v1, v2]}`` (order kept, duplicates refused)."""
    out: dict[str, list[Any]] = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ConfigError(f"--vary expects key=v1,v2,..., got {spec!r}")
        if key in out:
            raise ConfigError(f"--vary key {key!r} given twice")
        out[key] = [parse_value(v.strip()) for v in values.split(",") if v.strip()]
    return out


def expand_jobs(
    scenario: str,
    seeds: int | Sequence[int],
    vary: Mapping[str, Sequence[Any]] | None = None,
    runner: str = MISSION_RUNNER,
    fixed: Mapping[str, Any] | None = None,
    first_seed: int = 0,
) -> list[Job]:
    """Cartesian product of the varied values, times the seeds.

    Parameters
    ----------
    scenario : str
        Scenario path or built-in name.
    seeds : int or sequence of int
        A count (seeds ``first_seed .. first_seed + seeds - 1``) or the seeds themselves.
    vary : mapping of str to sequence
        Dotted keys and the values each takes.
    runner : str
        ``"module:function"`` executing one job.
    fixed : mapping
        Settings shared by every job.
    first_seed : int
        First seed when ``seeds`` is a count.

    Returns
    -------
    list of Job
        Variants in the order given (last key fastest), seeds innermost.
    """
    seed_list = list(range(first_seed, first_seed + seeds)) if isinstance(seeds, int) else seeds
    if not seed_list:
        raise ConfigError("a sweep needs at least one seed")
    vary = dict(vary or {})
    for key, values in vary.items():
        if not values:
            raise ConfigError(f"--vary {key} has no values")
    sha = scenario_digest(scenario)
    keys = list(vary)
    jobs = []
    for combo in itertools.product(*(vary[k] for k in keys)):
        variant = tuple(zip(keys, combo, strict=True))
        for s in seed_list:
            jobs.append(Job(scenario, int(s), variant, runner, tuple((fixed or {}).items()), sha))
    ids = [j.run_id for j in jobs]
    if len(set(ids)) != len(ids):
        raise ConfigError("the sweep repeats a (seed, variant) combination")
    return jobs


# ------------------------------------------------------------------------------ one job's row


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts/lists into dotted columns; long scalar lists become one JSON cell."""
    out: dict[str, Any] = {}
    if isinstance(value, Mapping):
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(value, (list, tuple)):
        scalars = all(not isinstance(v, (Mapping, list, tuple)) for v in value)
        if scalars and len(value) > MAX_LIST_COLUMNS:
            out[prefix] = json.dumps([_scalar(v) for v in value])
            return out
        for i, v in enumerate(value):
            out.update(flatten(v, f"{prefix}.{i}"))
        return out
    out[prefix] = _scalar(value)
    return out


def _scalar(v: Any) -> Any:
    """Plain Python scalar from numpy scalars and friends."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if hasattr(v, "item"):
        return v.item()
    return str(v)


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Versions of chainscout, numpy and casadi recorded in every row."""
    from importlib import metadata

    out = {}
    for name in ("chainscout", "numpy", "casadi"):
        try:
            out[f"version_{name}"] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[f"version_{name}"] = ""
    out["code_revision"] = code_revision()
    return out


def code_revision() -> str:
    """Git commit of the source tree (``+dirty`` with uncommitted changes), or ``""`` outside a
    git checkout: rows of a resumed sweep say which code produced them."""
    import subprocess

    if not (REPO / ".git").exists():
        return ""

    def git(*args: str) -> str:
        cmd = ["git", "-C", str(REPO), *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=10, check=True).stdout

    try:
        head = git("rev-parse", "--short=12", "HEAD").strip()
        dirty = git("status", "--porcelain", "--untracked-files=no").strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+dirty" if dirty else "")


def resolve_runner(spec: str) -> Callable[[str, int, dict[str, Any]], Mapping[str, Any]]:
    """Import ``"module:function"``."""
    module, _, name = spec.partition(":")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as e:
        raise ConfigError(f"runner {spec!r} cannot be imported: {e}") from e
    return fn


def execute(job: Job) -> dict[str, Any]:
    """Run one job and return its row; never raises for a failing run (the row records it)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "run_id": job.run_id,
        "scenario": job.scenario,
        "seed": job.seed,
        "variant": job.variant_label,
        "runner": job.runner,
        "status": "",
        "error": "",
        "job_wall_time_s": 0.0,
        "scenario_sha": job.scenario_sha,
        **versions(),
    }
    for k, v in job.variant:
        row[f"variant.{k}"] = _scalar(v)
    try:
        summary = resolve_runner(job.runner)(job.scenario, job.seed, job.params)
        flat = flatten(dict(summary))
        for k in META_COLUMNS:
            if k in flat and k != "status":
                flat[f"summary.{k}"] = flat.pop(k)
        row.update(flat)
        row["status"] = str(flat.get("status", "ok"))
    except Exception as e:  # a failing run is data, recorded with its error
        row["status"] = "error"
        row["error"] = _error_string(e)
    row["job_wall_time_s"] = time.perf_counter() - t0
    return row


def _error_string(e: BaseException) -> str:
    where = traceback.extract_tb(e.__traceback__)
    tail = f" (at {Path(where[-1].filename).name}:{where[-1].lineno})" if where else ""
    return " ".join(f"{type(e).__name__}: {e}".split()) + tail


def error_row(job: Job, message: str, status: str = "error") -> dict[str, Any]:
    """The row of a job that returned none: its worker or process died, or it timed out."""
    row = {
        "run_id": job.run_id,
        "scenario": job.scenario,
        "seed": job.seed,
        "variant": job.variant_label,
        "runner": job.runner,
        "status": status,
        "error": " ".join(message.split()),
        "job_wall_time_s": float("nan"),
        "scenario_sha": job.scenario_sha,
        **versions(),
    }
    for k, v in job.variant:
        row[f"variant.{k}"] = _scalar(v)
    return row


def is_failed(row: Mapping[str, Any]) -> bool:
    """A row without a result: the job raised, its process died, or it hit the job timeout.

    A mission that ran out of simulated time (its own ``status = "timeout"``, no error text) is a
    result, not a failure.
    """
    return row.get("status") == "error" or bool(row.get("error"))


def is_job_timeout(row: Mapping[str, Any]) -> bool:
    """A row of a job killed by the sweep's job timeout."""
    return row.get("status") == "timeout" and bool(row.get("error"))


# The child's whole program: read (sys.path, job) pickled on stdin, write the row pickled on stdout.
_CHILD = "from chainscout.simulation.sweep import _child_main; _child_main()"
# How often a child checks that its parent is still there, s.
_ORPHAN_POLL_S = 0.5
_live: set[subprocess.Popen] = set()
_live_lock = threading.Lock()


def execute_isolated(job: Job, timeout_s: float | None = None) -> dict[str, Any]:
    """Run one job in a child process and return its row; kill the child after ``timeout_s``.

    The child is a fresh interpreter (``sys.executable``) in a process group of its own, so it
    can be started from a daemonic Dask worker and killed with whatever it started. The timeout
    counts from the child's start (its imports included: about 1-2 s for a mission). Never
    raises for a failing run: a timeout gives ``status = "timeout"``, a child that dies without
    a row (a crash, the OOM killer) gives ``status = "error"``; both carry the error text.

    Parameters
    ----------
    job : Job
        The run.
    timeout_s : float or None
        Wall-clock limit of the child, s; None waits for ever.
    """
    if timeout_s is not None and not timeout_s > 0:
        raise ConfigError(f"job timeout must be > 0 s, got {timeout_s!r}")
    t0 = time.perf_counter()
    payload = pickle.dumps((list(sys.path), job))
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    with _live_lock:
        _live.add(proc)
    # Readers drain both pipes; the child's end is reached only once every process holding it
    # (the child and anything it started) is gone, which the group kill below guarantees.
    out, err = bytearray(), bytearray()
    readers = [
        threading.Thread(target=_drain, args=(proc.stdout, out, None), daemon=True),
        threading.Thread(target=_drain, args=(proc.stderr, err, 65536), daemon=True),
    ]
    for r in readers:
        r.start()
    timed_out = False
    try:
        try:
            proc.stdin.write(payload)
            proc.stdin.close()
        except BrokenPipeError:
            pass  # the child died at once; its exit status tells why
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not _exited(proc.pid):
            if deadline is not None and time.monotonic() > deadline:
                timed_out = True
                break
            time.sleep(0.02)
    finally:
        # the child is a zombie or still running, so its group id cannot have been reused:
        # kill whatever of the group is left (a timed-out job, processes a job left behind)
        _kill_group(proc)
        for r in readers:
            # bounded: a process the job moved into a session of its own may keep a pipe open
            r.join(timeout=5.0)
        with _live_lock:
            _live.discard(proc)
    wall = time.perf_counter() - t0
    if timed_out:
        row = error_row(
            job, f"job timeout: still running after {timeout_s:g} s, killed", status="timeout"
        )
    elif proc.returncode == 0:
        try:
            return pickle.loads(bytes(out))
        except Exception as e:  # noqa: BLE001 - a garbled reply is the job's failure
            row = error_row(job, f"job process returned no row: {type(e).__name__}: {e}")
    else:
        rc = proc.returncode
        how = f"killed by signal {-rc}" if rc < 0 else f"exit code {rc}"
        last = bytes(err).decode(errors="replace").strip().splitlines()[-1:] or [""]
        row = error_row(job, f"job process died ({how}) {last[0]}")
    row["job_wall_time_s"] = wall
    return row


def _drain(pipe, buf: bytearray, keep: int | None) -> None:
    """Read a pipe to its end into ``buf``, keeping only the last ``keep`` bytes if given."""
    with pipe:
        while chunk := pipe.read1(65536):
            buf += chunk
            if keep is not None and len(buf) > keep:
                del buf[:-keep]


def _exited(pid: int) -> bool:
    """True once the child has exited; it is left unreaped (a zombie) for the group kill."""
    try:
        return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    except ChildProcessError:  # already reaped
        return True


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL a child's process group (the child leads it), then reap the child."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def kill_live_children() -> None:
    """Kill every job child still running (the sweep is being interrupted)."""
    with _live_lock:
        procs = list(_live)
    for p in procs:
        # the thread waiting on the child reaps it; here only the signal is sent
        if p.returncode is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(_ORPHAN_POLL_S)
        if os.getppid() != parent:  # re-parented: the sweep or the worker is gone
            os._exit(70)


def _child_main() -> None:
    """Entry of a job's child process (see :func:`execute_isolated`)."""
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    path, job = pickle.loads(sys.stdin.buffer.read())
    sys.path[:] = path
    # the reply pipe is kept aside: whatever the job prints (Python or C) goes to stderr
    reply = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    data = pickle.dumps(execute(job))
    while data:
        data = data[os.write(reply, data) :]
    os.close(reply)


# ------------------------------------------------------------------------------ results table


def _encode(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def decode(text: str) -> Any:
    """A CSV cell back to int / float / bool / str (empty -> None)."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


class ResultsTable:
    """The rows of one sweep folder, keyed by run id, saved atomically as CSV.

    Parameters
    ----------
    path : Path
        The CSV file (created on the first save).
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows: dict[str, dict[str, Any]] = {}
        self.columns: list[str] = list(META_COLUMNS)
        if self.path.is_file():
            self._load()

    def _load(self) -> None:
        with self.path.open(newline="") as f:
            reader = csv.DictReader(f)
            for name in reader.fieldnames or []:
                if name not in self.columns:
                    self.columns.append(name)
            for raw in reader:
                row = {
                    k: (v if k in TEXT_COLUMNS and v != "" else decode(v))
                    for k, v in raw.items()
                    if k is not None and v is not None
                }
                if row.get("run_id"):
                    self.rows[str(row["run_id"])] = row

    def done_ids(self, include_failed: bool = True) -> set[str]:
        """Run ids with a row (optionally leaving out failed and timed-out runs, so they are
        retried)."""
        return {rid for rid, r in self.rows.items() if include_failed or not is_failed(r)}

    def add(self, row: Mapping[str, Any]) -> None:
        """Insert or replace the row of one run (not yet saved)."""
        for k in row:
            if k not in self.columns:
                self.columns.append(k)
        self.rows[str(row["run_id"])] = dict(row)

    def reorder(self, run_ids: Sequence[str]) -> None:
        """Put the given runs first, in that order (the sweep's job order); others follow."""
        first = {rid: self.rows[rid] for rid in run_ids if rid in self.rows}
        self.rows = {**first, **{k: v for k, v in self.rows.items() if k not in first}}

    def save(self) -> None:
        """Write every row to a temp file in the same folder, then rename it over the table."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        for r in self.rows.values():
            writer.writerow({k: _encode(r.get(k)) for k in self.columns})
        atomic_write_text(self.path, buf.getvalue())


def load_rows(out_dir: str | Path) -> list[dict[str, Any]]:
    """Rows of a sweep folder's results table, cells decoded."""
    path = Path(out_dir) / RESULTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no results table (run `chainscout sweep` first)")
    return list(ResultsTable(path).rows.values())


def _write_json_atomic(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


# ---------------------------------------------------------------------------------- execution


def run_sweep(
    jobs: Sequence[Job],
    out_dir: str | Path,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    spec: Mapping[str, Any] | None = None,
    connect_timeout_s: float = 10.0,
    job_timeout_s: float | None = None,
) -> SweepOutcome:
    """Run the jobs not yet in ``out_dir/results.csv`` and append their rows.

    Parameters
    ----------
    jobs : sequence of Job
        The sweep (see :func:`expand_jobs`).
    out_dir : path
        Folder of the results table (created).
    workers : int
        Local worker processes; 1 runs in this process. Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask distributed scheduler (``tcp://host:8786``); jobs are submitted
        there instead of to the local pool.
    progress : bool
        Show a tqdm bar on stderr.
    retry_failed : bool
        Run again the jobs whose earlier row is an error (the new row replaces it).
    spec : mapping, optional
        Description of the sweep saved as ``sweep.json`` (command, scenario, vary, ...).
    connect_timeout_s : float
        How long to wait for the Dask scheduler, s.
    job_timeout_s : float, optional
        Wall-clock limit of one job, s. Each job then runs in a child process of its own
        (:func:`execute_isolated`, also under Dask), killed when over the limit and recorded
        with ``status = "timeout"``; without it jobs run in this process, the pool's worker
        processes or the Dask workers themselves.

    Returns
    -------
    SweepOutcome
    """
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if job_timeout_s is not None and not (
        isinstance(job_timeout_s, (int, float))
        and math.isfinite(job_timeout_s)
        and job_timeout_s > 0
    ):
        raise ConfigError(
            f"job timeout must be a finite number of seconds > 0, got {job_timeout_s!r}"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = ResultsTable(out / RESULTS_FILE)
    done = table.done_ids(include_failed=not retry_failed)
    todo = [j for j in jobs if j.run_id not in done]
    n_skipped = len(jobs) - len(todo)
    if spec is not None:
        _write_json_atomic(out / SPEC_FILE, {**spec, "n_jobs": len(jobs)})
    n_failed = n_timeout = 0

    def record(row: dict[str, Any]) -> None:
        nonlocal n_failed, n_timeout
        n_failed += is_failed(row)
        n_timeout += is_job_timeout(row)
        table.add(row)
        table.save()

    if todo:
        if scheduler:
            _run_dask(todo, scheduler, record, progress, connect_timeout_s, job_timeout_s)
        elif workers == 1:
            try:
                with _bar(len(todo), progress, n_skipped) as bar:
                    for job in todo:
                        if job_timeout_s is None:
                            record(execute(job))
                        else:
                            record(execute_isolated(job, job_timeout_s))
                        bar.update(1)
            finally:
                kill_live_children()
        else:
            _run_pool(todo, workers, record, progress, n_skipped, job_timeout_s)
        table.reorder([j.run_id for j in jobs])
        table.save()
    return SweepOutcome(
        list(table.rows.values()), len(todo), n_skipped, n_failed, table.path, n_timeout
    )


def _bar(total: int, enabled: bool, skipped: int = 0):
    from tqdm import tqdm

    desc = f"sweep ({skipped} done before)" if skipped else "sweep"
    return tqdm(total=total, desc=desc, unit="run", file=sys.stderr, disable=not enabled)


def _run_pool(
    todo: Sequence[Job],
    workers: int,
    record,
    progress: bool,
    skipped: int,
    job_timeout_s: float | None = None,
) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait

    n = min(workers, len(todo))
    if job_timeout_s is None:
        # fork: workers inherit the imported modules (fast start); the pool starts before any
        # thread.
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
        run = execute
    else:
        # each job is a child process of its own; a thread per slot waits on it
        pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="sweep-job")
        run = functools.partial(execute_isolated, timeout_s=job_timeout_s)
    try:
        pending = {pool.submit(run, j): j for j in todo}
        with _bar(len(todo), progress, skipped) as bar:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    job = pending.pop(fut)
                    try:
                        row = fut.result()
                    except Exception as e:  # a dead worker, not the job's error
                        row = error_row(job, f"worker failed: {type(e).__name__}: {e}")
                    record(row)
                    bar.update(1)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        kill_live_children()
        raise
    pool.shutdown(wait=True)


def _run_dask(
    todo: Sequence[Job],
    address: str,
    record,
    progress: bool,
    timeout_s: float,
    job_timeout_s: float | None = None,
) -> None:
    """Submit the jobs to a Dask scheduler and record each row as it arrives.

    A worker lost mid-run (killed, out of memory) is replaced by its nanny and the scheduler
    gives the job to a live worker; only a job that has brought down more workers than the
    cluster allows (``distributed.scheduler.allowed-failures``) comes back as ``KilledWorker``
    and becomes an error row. Each job's future is recorded exactly once.
    """
    from dask.distributed import Client, as_completed

    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except OSError as e:
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: {e}") from e
    futures = []
    try:
        by_key = {f"chainscout-run-{j.run_id}": j for j in todo}
        if job_timeout_s is None:
            fn, kwargs = execute, {}
        else:
            fn, kwargs = execute_isolated, {"timeout_s": job_timeout_s}
        futures = client.map(fn, list(todo), key=list(by_key), pure=False, retries=0, **kwargs)
        with _bar(len(todo), progress) as bar:
            for fut in as_completed(futures):
                job = by_key[fut.key]
                try:
                    row = fut.result()
                except Exception as e:  # a lost worker, recorded per job
                    row = error_row(job, f"worker failed: {type(e).__name__}: {e}")
                record(row)
                bar.update(1)
                fut.release()
    except BaseException:
        # Ctrl-C or a failing write: do not leave the cluster busy with this sweep
        client.cancel(futures)
        raise
    finally:
        client.close()


def is_timing_column(name: str) -> bool:
    """True for wall-clock measurements (``wall_time_s``, ``solve_time_p50_ms``, ...)."""
    return str(name).endswith(TIMING_SUFFIXES)


def comparable(rows: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Rows keyed by run id without wall-clock timings and versions, NaN as None: two runs of the
    same job on different machines (or pools) give equal entries."""
    out = {}
    for r in rows:
        out[str(r["run_id"])] = {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in r.items()
            if not is_timing_column(k)
            and not str(k).startswith("version_")
            and k != "code_revision"
        }
    return out


# --------------------------------------------------------------------------- the mission runner


def apply_overrides(config: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Copy of a nested mapping with dotted-key overrides set (``a.b.c=1`` -> ``cfg[a][b][c]``).

    Intermediate mappings are created when missing; validation is left to the scenario loader,
    which names an unknown key.
    """
    out = json.loads(json.dumps(dict(config), default=str))
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(f"override {dotted!r}: {p!r} is not a section")
            node = nxt
        node[parts[-1]] = value
    return out


def run_mission(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """Runner of mission sweeps: load the scenario, set the overrides, run one seeded mission.

    Parameters
    ----------
    scenario : str
        Scenario YAML path or built-in name.
    seed : int
        Mission seed.
    params : mapping
        Dotted-key overrides of the scenario.

    Returns
    -------
    dict
        The mission's summary (``Mission.run()``).
    """
    from chainscout.simulation.mission import Mission
    from chainscout.simulation.scenario import scenario_from_dict

    path = resolve_scenario_path(scenario)
    if path is None:
        raise ConfigError(f"scenario {scenario!r}: no such file or built-in scenario")
    raw = yaml.safe_load(path.read_text()) or {}
    if "name" not in raw:
        raw["name"] = path.stem
    # source = the original file, so relative map paths and error messages still refer to it
    config = scenario_from_dict(apply_overrides(raw, params), source=str(path))
    mission = Mission(config, record_frames=False)  # a sweep writes no animation
    mission.reset(seed)
    return mission.run()
