"""A run's units side by side: ``--jobs N`` worker processes on this machine, or a Dask cluster.

**Units.** A suite's work is the entries of its result cache (:mod:`sfmbench.runner.cache`): one
per (suite, row, dataset, sequence). Each entry missing from the cache is a *prediction unit*
(for a per-sequence fit, the paper's TUM protocol, the unit fits and predicts). A row that learns
once (on the training split, or on the test images) and has no checkpoint to load also needs a
*fit unit*, keyed by the fit's work folder: suites that train the same model on the same data
share the folder, so one fit unit serves all of them, and their rows' prediction units depend on
it (Dask runs them after it, handing them its outcome). A prediction unit then loads the fit from
its folder (a finished SfM-Net checkpoint is loaded, not trained again; a floor without shipped
statistics recomputes them, which is cheap); a row whose fit failed gets the fit's error on every
entry, as a serial run does.

**Client and workers.** The client (the ``sfmbench run`` process) resolves and checks the data,
plans every row of every suite (:func:`sfmbench.runner.run.prepare_suite` with
``Runner.deferred``), and submits the units through ``distributed.Client.submit``: to a
``LocalCluster`` of N worker processes for ``--jobs N``, or to the scheduler at ``--scheduler
ADDRESS``. A worker rebuilds the suite's runner from plain arguments (the suite and profile by
name: presets only; the data through the client's ``SFMBENCH_*`` variables, paths that must be the
same on every host), plans the one row again, checks that it finds the entry the client asked
for under the same key (else the worker runs other code or sees other data, and the unit fails
saying so), computes it and writes the entry into the shared ``--out`` (atomically, under the
entry's lock, :mod:`sfmbench.runner.unit_lock`). Only a short status comes back; the client reads
the entries from ``--out``, scores them and writes the tables as a serial run does.

**Threads.** Every unit runs with T CPU threads (torch, OpenCV; BLAS/OpenMP through the
environment of the LocalCluster's worker processes): ``--threads``, else the cores divided by
the jobs (:func:`~sfmbench.runner.threads.threads_per_worker`), else on a cluster the smallest of
each worker host's cores divided by the worker threads on that host. The classical rows and the
floors give the same numbers at any T, so their CSVs are byte-identical to a serial run's. The
rows whose results depend on the thread count (SfM-Net: ``threads_change_results``) are keyed by
T, and their CSVs equal those of a serial run with the same T (``--jobs 1 --threads T``).

**Faults.** A worker that dies in the middle of a unit (killed, out of memory) costs that unit
only: the scheduler runs it again on another worker (up to Dask's
``distributed.scheduler.allowed-failures`` times); past that the entry fails with the reason and
the next ``sfmbench run`` computes it. Finished entries are in the cache, whoever wrote them.
"""
from __future__ import annotations

import contextlib
import os
import socket
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError, OutputError, SfmbenchError
from ..longwork import RunDeclined
from ..suites.spec import FitScope, Profile, Suite
from .outcome import FailureKind

#: Seconds the client waits for a ``--scheduler`` to answer.
CONNECT_TIMEOUT_S = 20.0
#: Variables of the client's environment handed to the workers (data roots, calibration, scene cache).
ENV_PREFIX = "SFMBENCH_"
#: A unit's statuses (``UnitResult.status``).
OK, CACHED, FAILED, DECLINED, OUTPUT_ERROR = "ok", "cached", "failed", "declined", "output_error"


@dataclass(frozen=True)
class Execution:
    """How a run's units are executed: ``jobs`` local worker processes, or the Dask scheduler at
    ``scheduler``; ``threads`` per unit (None: the default, see the module docstring)."""

    jobs: int = 1
    scheduler: str | None = None
    threads: int | None = None

    def __post_init__(self) -> None:
        if int(self.jobs) < 1:
            raise InputError(f"--jobs must be at least 1, got {self.jobs}")
        if self.threads is not None and int(self.threads) < 1:
            raise InputError(f"--threads must be at least 1, got {self.threads}")
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise InputError("--scheduler needs an address, e.g. tcp://10.0.0.5:8786")

    @property
    def parallel(self) -> bool:
        return self.scheduler is not None or self.jobs > 1


@dataclass(frozen=True)
class SuiteJob:
    """One suite of the run: the test datasets it runs (None: all) and its ``--results`` rows as
    (name, folder, scale) as :func:`sfmbench.evaluate.results_rows.parse_results_arg` gives them."""

    suite: Suite
    only_datasets: tuple[str, ...] | None = None
    results: tuple[tuple[str, Path, Any], ...] = ()


@dataclass(frozen=True)
class RunArgs:
    """What a worker needs to rebuild one suite's runner (plain, picklable data)."""

    run_id: str
    suite: str
    profile: str
    out: str
    data_root: str | None
    seed: int
    device: str
    retrain: bool
    models: tuple[str, ...] | None
    data_options: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]
    only_datasets: tuple[str, ...] | None
    sequences: tuple[str, ...] | None
    weights: tuple[tuple[str, str], ...]
    results: tuple[tuple[str, str, Any], ...]
    assume_yes: bool
    threads: int
    environ: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Unit:
    """One unit: ``kind`` "fit" (``key``: the fit's work folder name) or "entry" (``key``: the
    cache key) of row ``row``; ``what`` names it in progress lines."""

    kind: str
    args: RunArgs
    row: str
    key: str
    what: str


@dataclass
class UnitResult:
    """What a worker sends back (the predictions stay in ``--out``)."""

    status: str
    error: str | None = None
    error_kind: str | None = None
    #: the error of the fit the unit needed (the row's error), None where it was fitted or had none
    fit_error: str | None = None
    seconds: float = 0.0
    timing_s: float | None = None
    fit_s: float | None = None
    path: str | None = None
    where: str = ""
    log: list[str] = field(default_factory=list)


# --- the client -------------------------------------------------------------------------------------
def run_suites(jobs: SequenceABC[SuiteJob], profile: Profile, *, execution: Execution, out: str | Path,
               data_root: str | Path | None = None, seed: int = 0, device: str = "cpu", retrain: bool = False,
               models: SequenceABC[str] | None = None, progress: bool = True,
               environ: Mapping[str, str] | None = None, log: Callable[[str], None] | None = None,
               data_options: Mapping[str, Mapping[str, Any]] | None = None,
               sequences: SequenceABC[str] | None = None, assume_yes: bool = False,
               weights: Mapping[str, str] | None = None) -> list[tuple[Suite, Any]]:
    """Run ``jobs``' suites with their units on ``execution``'s workers; per suite, in order, its
    :class:`~sfmbench.runner.run.SuiteRun` or the :class:`SfmbenchError` that stopped it (its data
    missing). The other arguments are :func:`~sfmbench.runner.run.run_suite`'s (``assume_yes``:
    ``--yes``, the workers' answer to a long fit's estimate: they have no terminal to ask on).

    Raises :class:`OutputError` (the output cannot be written), :class:`RunDeclined` (a long fit
    not confirmed) and :class:`InputError` (a suite that is not a preset; a scheduler that does not
    answer) for the whole run."""
    from .output import output_session

    log = log or (lambda msg: print(msg, file=sys.stderr))
    for job in jobs:
        _check_preset(job.suite)
    with output_session(out, [j.suite.name for j in jobs], log), _connect(execution) as (client, threads, about):
        return _run(client, threads, about, jobs, profile, execution=execution, out=out, data_root=data_root,
                    seed=seed, device=device, retrain=retrain, models=models, progress=progress, environ=environ,
                    log=log, data_options=data_options, sequences=sequences, assume_yes=assume_yes,
                    weights=weights)


def _check_preset(suite: Suite) -> None:
    from ..suites import SUITES

    if SUITES.get(suite.name) != suite:
        raise InputError(f"suite {suite.name!r} is not a preset: workers find a suite by its name, so --jobs and "
                         f"--scheduler run presets only ({', '.join(SUITES)})")


@contextlib.contextmanager
def _connect(execution: Execution) -> Iterator[tuple[Any, int, dict[str, Any]]]:
    """(a ``distributed.Client``, the threads per unit, the execution as the manifest states it)."""
    import logging

    from distributed import Client, LocalCluster

    from .threads import cpu_cores, thread_env, threads_per_worker

    if execution.scheduler is None:
        threads = execution.threads or threads_per_worker(execution.jobs)
        with LocalCluster(n_workers=execution.jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR, env=thread_env(threads)) as cluster, \
                Client(cluster, set_as_default=False) as client:
            yield client, threads, {"jobs": execution.jobs, "scheduler": "LocalCluster", "workers": execution.jobs,
                                    "threads_per_worker": threads, "cores": cpu_cores()}
        return
    address = execution.scheduler
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: no Dask scheduler answered there within {CONNECT_TIMEOUT_S:.0f} s "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())[:300]}); start one with `dask scheduler` "
                         "and workers with `dask worker ADDRESS` (README, 'A cluster')") from exc
    with client:
        workers = client.scheduler_info(n_workers=-1).get("workers", {}) if _takes_n_workers(client) else \
            client.scheduler_info().get("workers", {})
        if not workers:
            raise InputError(f"--scheduler {address}: the scheduler has no workers; start some with "
                             f"`dask worker {address}`")
        threads = execution.threads or _cluster_threads(client, workers)
        yield client, threads, {"jobs": None, "scheduler": address, "workers": len(workers),
                                "threads_per_worker": threads}


def _takes_n_workers(client) -> bool:
    import inspect

    return "n_workers" in inspect.signature(client.scheduler_info).parameters


def _cluster_threads(client, workers: Mapping[str, Mapping[str, Any]]) -> int:
    """The smallest, over the worker hosts, of a host's cores // the Dask worker processes on it
    (a worker process runs one unit at a time, :func:`run_unit`)."""
    cores = client.run(_cores)   # worker address -> its cores
    slots: dict[str, int] = {}
    for address, info in workers.items():
        host = str(info.get("host", address))
        slots[host] = slots.get(host, 0) + 1
    per_host = {str(workers[a].get("host", a)): n for a, n in cores.items() if a in workers}
    return max(1, min(per_host[h] // slots[h] for h in per_host))


def _cores() -> int:
    from .threads import cpu_cores

    return cpu_cores()


def _run(client, threads: int, about: dict[str, Any], jobs: SequenceABC[SuiteJob], profile: Profile, *,
         execution, out, data_root, seed, device, retrain, models, progress, environ, log, data_options, sequences,
         assume_yes, weights) -> list[tuple[Suite, Any]]:
    from ..evaluate.results_rows import results_spec
    from ..longwork import Confirmation
    from .run import prepare_suite

    run_id = uuid.uuid4().hex
    env = dict(os.environ if environ is None else environ)
    passed_env = tuple(sorted((k, v) for k, v in env.items() if k.startswith(ENV_PREFIX)))
    planned: list[tuple[SuiteJob, Any, list, RunArgs] | tuple[SuiteJob, SfmbenchError]] = []
    for job in jobs:
        specs_results = [results_spec(job.suite, name, folder, scale) for name, folder, scale in job.results]
        try:
            runner, specs = prepare_suite(
                job.suite, profile, out=out, data_root=data_root, seed=seed, device=device, retrain=retrain,
                models=models, progress=False, environ=environ, log=log, datasets=None, data_options=data_options,
                only_datasets=job.only_datasets, sequences=sequences, confirm=Confirmation(assume_yes=assume_yes),
                weights=weights, threads=threads)
            runner.deferred = []
            rows = runner.run_rows([*specs, *specs_results])
        except OutputError:
            raise
        except SfmbenchError as exc:
            planned.append((job, exc))
            continue
        args = RunArgs(run_id, job.suite.name, profile.name, str(out), None if data_root is None else str(data_root),
                       int(seed), device, bool(retrain), tuple(models) if models else None,
                       tuple(sorted((f, tuple(sorted(o.items()))) for f, o in (data_options or {}).items())),
                       tuple(job.only_datasets) if job.only_datasets else None,
                       tuple(sequences) if sequences else None, tuple(sorted((weights or {}).items())),
                       tuple((n, str(f), s) for n, f, s in job.results), bool(assume_yes), int(threads), passed_env)
        planned.append((job, runner, rows, args))
    units, targets = _units([p for p in planned if len(p) == 4])
    t0 = time.perf_counter()
    seconds = _execute(client, units, targets, progress=progress, log=log)
    about = {**about, "units": len(units), "units_wall_s": time.perf_counter() - t0}
    results: list[tuple[Suite, Any]] = []
    for item in planned:
        if len(item) == 2:
            results.append((item[0].suite, item[1]))
            continue
        job, runner, rows, _args = item
        for row in rows:   # the row's time is the compute of its units (in the workers), not its planning
            if f"row:{row.spec.label}" in seconds:
                runner.timings[f"row:{row.spec.label}_s"] += seconds[f"row:{row.spec.label}"]
        run = runner.finish(rows)
        run.execution = {**about, "suite_units": seconds.get(f"suite:{job.suite.name}", 0)}
        results.append((job.suite, run))
    return results


@dataclass
class _Target:
    """What a unit's outcome is applied to, in the client."""

    suite: str
    rows: list = field(default_factory=list)      # (row,) for a fit unit: every row that needs the fit
    entry: Any = None                             # the Entry of a prediction unit
    store: Any = None
    depends_on: str | None = None                 # a prediction unit's fit unit


def _units(planned) -> tuple[list[Unit], dict[str, _Target]]:
    """The fit units (one per work folder, first) and prediction units of every planned row."""
    units: list[Unit] = []
    targets: dict[str, _Target] = {}
    for job, runner, _rows, args in planned:
        for row, _method, _granted, fit_ident, missing in runner.deferred:
            fit_id = None
            work = runner.fit_work(row, fit_ident)
            if work is not None and not row.config.get("checkpoint"):
                fit_id = f"fit-{work.name}"
                if fit_id not in targets:
                    units.append(Unit("fit", args, row.spec.label, work.name, f"fit of {row.spec.label}"))
                    targets[fit_id] = _Target(job.suite.name)
                targets[fit_id].rows.append(row)
            for e in missing:
                units.append(Unit("entry", args, row.spec.label, e.key,
                                  f"{row.spec.label} on {e.fmt}/{e.sequence.name}"))
                targets[f"entry-{e.key}"] = _Target(job.suite.name, [row], e, runner.store, fit_id)
    return units, targets


def _unit_id(unit: Unit) -> str:
    return f"{unit.kind}-{unit.key}"


def _execute(client, units: list[Unit], targets: dict[str, _Target], *, progress: bool,
             log: Callable[[str], None]) -> dict[str, float]:
    """Submit ``units`` (prediction units after the fit they need), apply each outcome as it
    arrives; the seconds computed per row and per suite."""
    from distributed import as_completed

    from .unit_progress import UnitProgress

    totals: dict[str, int] = {}
    for unit in units:
        totals[targets[_unit_id(unit)].suite] = totals.get(targets[_unit_id(unit)].suite, 0) + 1
    bars = UnitProgress(totals, enabled=progress)
    futures: dict[str, Any] = {}
    run_id = units[0].args.run_id if units else ""
    # The most frames first: the longest units do not start last and leave the other workers idle.
    order = sorted(units, key=lambda u: (u.kind != "fit", -_frames(targets[_unit_id(u)])))
    for rank, unit in enumerate(order):
        uid = _unit_id(unit)
        dep = targets[uid].depends_on
        futures[uid] = client.submit(run_unit, unit, futures[dep] if dep else None, key=f"sfmbench-{uid}-{run_id[:8]}",
                                     pure=False, priority=len(order) - rank)
    by_future = {f.key: uid for uid, f in futures.items()}
    units_by_id = {_unit_id(u): u for u in units}
    seconds: dict[str, float] = {}
    said: set[str] = set()
    stop: BaseException | None = None
    try:
        for future in as_completed(list(futures.values()), loop=client.loop):
            uid = by_future[future.key]
            unit, target = units_by_id[uid], targets[uid]
            try:
                res = future.result()
            except Exception as exc:  # noqa: BLE001 - a worker that died too often (KilledWorker), a lost scheduler
                res = UnitResult(FAILED, _died(exc), FailureKind.METHOD.value)
                if unit.kind == "entry" and target.depends_on:
                    res.fit_error = res.error   # its fit's worker died: the fit is what failed
            for line in res.log:   # a row's repeated notices ("loading X's checkpoint") once
                if line not in said:
                    said.add(line)
                    log(line)
            if res.status == DECLINED and stop is None:
                stop = RunDeclined(res.error)
            elif res.status == OUTPUT_ERROR and stop is None:
                stop = OutputError(res.error or "an output could not be written", path=res.path)
            _apply(unit, target, res)
            for key in (f"row:{unit.row}", f"suite:{target.suite}"):
                seconds[key] = seconds.get(key, 0.0) + res.seconds
            status = res.status if res.status != FAILED else f"failed: {res.error}"
            bars.finished(target.suite, unit.what, status, res.seconds, res.where)
            if stop is not None:
                break
    finally:
        bars.close()
        client.cancel(list(futures.values()))
    if stop is not None:
        raise stop
    return seconds


def _frames(target: _Target) -> int:
    return len(target.entry.sequence.frames) if target.entry is not None else 1 << 30


def _died(exc: BaseException) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
    if type(exc).__name__ == "KilledWorker":
        return (f"the workers computing it died each time it ran ({text}); rerun the same command to compute it "
                "again")
    return f"the unit did not come back from the cluster ({text}); rerun the same command to compute it"


def _apply(unit: Unit, target: _Target, res: UnitResult) -> None:
    """A unit's outcome onto the client's rows and entries (what the serial run would have set)."""
    if unit.kind == "fit":
        for row in target.rows:
            if res.fit_s is not None:
                row.fit_s = res.fit_s
            if res.status == FAILED:
                row.error, row.fit_kind = res.fit_error or res.error, FailureKind(res.error_kind or "method")
        return
    entry, row = target.entry, target.rows[0]
    if res.fit_error:
        row.error = res.fit_error
    if row.fit_s is None and res.fit_s is not None:
        row.fit_s = res.fit_s
    entry.timing_s = res.timing_s
    if res.status in (OK, CACHED):
        entry.loaded = target.store.load_intact(entry.key, len(entry.sequence.frames))
        if entry.loaded is None:
            entry.error = (f"a worker ({res.where}) stored this entry, but it is not in {target.store.root}: do the "
                           "workers write to the same --out (a shared file system)?")
            entry.kind = FailureKind.METHOD
        entry.cached = res.status == CACHED
        return
    entry.error = res.error or "failed"
    entry.kind = FailureKind(res.error_kind or FailureKind.METHOD.value)


# --- the workers ------------------------------------------------------------------------------------
#: Per worker process: run_id -> {"runners": suite -> Runner, "plans": (suite, row) -> _Plan}, the newest runs.
_STATE: dict[str, dict[str, dict]] = {}
#: Runs whose runners a worker keeps (two clients may share a cluster).
_KEEP_RUNS = 4
#: The log lines of the unit being run.
_LOG: list[str] = []
#: A worker process runs one unit at a time, whatever its Dask threads: torch's and OpenCV's thread
#: counts are the process's, and a row's planned model is shared by its units.
_ONE_AT_A_TIME = threading.Lock()


@dataclass
class _Plan:
    runner: Any
    row: Any
    method: Any
    granted: Any
    fit_ident: Any
    entries: dict[str, Any]
    fitted: bool = False


def run_unit(unit: Unit, fit: UnitResult | None = None) -> UnitResult:
    """Compute one unit in this (worker) process and store it in ``--out``; ``fit`` is the outcome
    of the fit unit it depends on. Never raises: every outcome is a :class:`UnitResult`."""
    with _ONE_AT_A_TIME:
        return _run_unit(unit, fit)


def _run_unit(unit: Unit, fit: UnitResult | None) -> UnitResult:
    from .threads import apply_threads

    t0 = time.perf_counter()
    where = f"{socket.gethostname()} pid {os.getpid()}"
    _LOG.clear()
    try:
        if fit is not None and fit.status == FAILED:   # the row's fit failed: so does each of its entries
            return UnitResult(FAILED, fit.fit_error or fit.error, fit.error_kind, fit.fit_error or fit.error)
        apply_threads(unit.args.threads)
        plan = _plan(unit)
        res = _fit_unit(plan) if unit.kind == "fit" else _entry_unit(plan, unit)
    except RunDeclined as exc:
        res = UnitResult(DECLINED, str(exc))
    except OutputError as exc:
        res = UnitResult(OUTPUT_ERROR, str(exc), path=exc.path)
    except Exception as exc:  # noqa: BLE001 - the unit fails, the worker goes on
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
        res = UnitResult(FAILED, f"worker {where}: {detail}", FailureKind.METHOD.value)
        _LOG.append(f"[{unit.args.suite}] {unit.what} on worker {where}: {detail}\n{traceback.format_exc()}")
    res.seconds, res.where, res.log = time.perf_counter() - t0, where, list(_LOG)
    _LOG.clear()
    return res


def _fit_unit(plan: _Plan) -> UnitResult:
    row = plan.row
    row.error = row.fit_kind = None
    plan.runner._compute(row, plan.method, plan.granted, plan.fit_ident, [])
    plan.fitted = row.error is None
    if row.error:
        kind = (row.fit_kind or FailureKind.METHOD).value
        return UnitResult(FAILED, row.error, kind, row.error, fit_s=row.fit_s)
    return UnitResult(OK, fit_s=row.fit_s)


def _entry_unit(plan: _Plan, unit: Unit) -> UnitResult:
    entry = plan.entries.get(unit.key)
    if entry is None:
        raise SfmbenchError(f"planned {unit.what} under another cache key than the client's ({unit.key}): this worker "
                            "runs other code or sees other data (install the same sfmbench on every worker and give "
                            "them the same data paths)")
    row = plan.row
    entry.error = entry.kind = entry.timing_s = entry.loaded = None
    entry.cached = False
    row.error = row.fit_kind = None
    per_sequence = plan.runner.suite.fit_scope is FitScope.PER_SEQUENCE
    fit_ident = plan.fit_ident if per_sequence or not plan.fitted else None   # fitted here already: not again
    plan.runner._compute(row, plan.method, plan.granted, fit_ident, [entry])
    if not per_sequence and plan.fit_ident is not None and row.error is None:
        plan.fitted = True
    if row.error:   # the fit (or the checkpoint's load) failed
        kind = (row.fit_kind or FailureKind.METHOD).value
        return UnitResult(FAILED, entry.error or row.error, kind, row.error, fit_s=row.fit_s)
    if entry.error:
        return UnitResult(FAILED, entry.error, (entry.kind or FailureKind.METHOD).value, fit_s=row.fit_s)
    return UnitResult(CACHED if entry.cached else OK, timing_s=entry.timing_s, fit_s=row.fit_s)


def _plan(unit: Unit) -> _Plan:
    """The unit's row planned in this process (once per run, suite and row)."""
    args = unit.args
    state = _STATE.setdefault(args.run_id, {"runners": {}, "plans": {}})
    while len(_STATE) > _KEEP_RUNS:
        _STATE.pop(next(iter(_STATE)))
    plan = state["plans"].get((args.suite, unit.row))
    if plan is not None:
        return plan
    runner = state["runners"].get(args.suite)
    if runner is None:
        runner = state["runners"][args.suite] = _runner(args)
    spec = next((s for s in _row_specs(runner, args) if s.label == unit.row), None)
    if spec is None:
        raise SfmbenchError(f"suite {args.suite} has no row {unit.row!r} on this worker (it runs other code?)")
    runner.deferred = []
    row = runner.run_row(spec)
    if not runner.deferred:
        raise SfmbenchError(f"row {unit.row} could not be planned on this worker: {row.error or row.status}")
    row, method, granted, fit_ident, missing = runner.deferred.pop()
    plan = state["plans"][(args.suite, unit.row)] = _Plan(runner, row, method, granted, fit_ident,
                                                          {e.key: e for e in missing})
    return plan


def _runner(args: RunArgs):
    """The suite's runner in this worker, its test data resolved (not checked again: the client did)."""
    from ..longwork import Confirmation
    from ..suites import get_profile, get_suites
    from .data import CACHE_ENV
    from .run import Runner

    environ = dict(args.environ)
    if CACHE_ENV in environ:   # the built-in scenes where the client has them
        os.environ[CACHE_ENV] = environ[CACHE_ENV]
    suite = get_suites(args.suite)[0]
    runner = Runner(suite, get_profile(args.profile), out=Path(args.out), data_root=args.data_root, seed=args.seed,
                    device=args.device, retrain=args.retrain, models=list(args.models) if args.models else None,
                    progress=False, environ=environ, log=_LOG.append,
                    data_options={f: dict(o) for f, o in args.data_options},
                    only_datasets=list(args.only_datasets) if args.only_datasets else None,
                    sequences=list(args.sequences) if args.sequences else None,
                    confirm=Confirmation(assume_yes=args.assume_yes), weights=dict(args.weights),
                    threads=args.threads)
    runner.read_cache = False
    runner.resolve(None, preflight=False)
    return runner


def _row_specs(runner, args: RunArgs) -> list:
    from ..evaluate.results_rows import results_spec
    from .run import select_rows

    return [*select_rows(runner.suite, runner.models),
            *(results_spec(runner.suite, name, Path(folder), scale) for name, folder, scale in args.results)]


__all__ = ["Execution", "SuiteJob", "run_suites", "run_unit", "UnitResult", "Unit", "RunArgs"]
