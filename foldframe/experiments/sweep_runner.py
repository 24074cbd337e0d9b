"""Sweep execution: every run of an expanded sweep into its own store, in parallel.

:func:`run_sweep` runs each run of a :class:`~foldframe.experiments.plan.Plan` into its own
store ``<out_dir>/<run>.zarr`` on a local process pool (one run per core), in this process,
or on a Dask distributed cluster, and keeps ``<out_dir>/sweep.json`` (runs, coordinates, stores,
status) up to date.  Workers claim a run by taking its store's lock
(:class:`foldframe.io.store_lock.StoreLock`), so several ``foldframe run`` of one sweep (or
several clusters) share the runs: a run another process is writing is reported as
"running elsewhere" and left to it, and no store is ever written by two processes.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from foldframe.errors import FoldframeError
from foldframe.core.threads import available_cores, resolve_threads, set_threads, threads_per_worker
from foldframe.experiments.plan import Plan
from foldframe.experiments.spec import Spec
from foldframe.experiments.sweep_grid import SWEEP_INDEX
from foldframe.io.store_policy import final_gi, store_status

@dataclass
class RunOutcome:
    """What happened to one run of a sweep.

    status : "complete", "failed", "elsewhere" (another process holds its store) or "pending"
    note : "" (ran), "resumed", "already complete" (skipped) or "running elsewhere"
    wall_time_s : wall time of the worker task, s (None when skipped)
    final_gi : gyrification index at the last snapshot written (None when there is none)
    """

    name: str
    coords: dict[str, Any]
    store: Path
    status: str = "pending"
    note: str = ""
    wall_time_s: float | None = None
    final_gi: float | None = None
    error: str | None = None
    traceback: str | None = None

    def record(self, out_dir: Path) -> dict[str, Any]:
        """The run's entry in sweep.json (store relative to the sweep folder)."""
        entry = {"name": self.name, "coords": self.coords, "store": os.path.relpath(self.store, out_dir),
                 "status": self.status, "note": self.note, "wall_time_s": self.wall_time_s,
                 "final_gi": self.final_gi, "error": self.error}
        if self.traceback:
            entry["traceback"] = self.traceback
        return entry

    def line(self) -> str:
        """One progress line: name, status, wall time, final GI (or the error)."""
        if self.status == "elsewhere":
            return f"{self.name}: running elsewhere ({self.error})"
        took = "" if self.wall_time_s is None else f" in {self.wall_time_s:.1f} s"
        gi = "" if self.final_gi is None else f", GI {self.final_gi:.4f}"
        note = f" ({self.note})" if self.note else ""
        error = f": {self.error}" if self.error else ""
        return f"{self.name}: {self.status}{note}{took}{gi}{error}"


@dataclass
class SweepResult:
    """All runs of a sweep, in expansion order."""

    out_dir: Path
    runs: list[RunOutcome] = field(default_factory=list)
    coords: dict[str, str] = field(default_factory=dict)  # coordinate name -> dotted path
    wall_time_s: float = 0.0

    @property
    def failures(self) -> dict[str, str]:
        """Run name -> one-line error of every run that failed (or never reported)."""
        return {r.name: r.error or r.status for r in self.runs if r.status in ("failed", "pending")}

    @property
    def elsewhere(self) -> list[str]:
        """Runs another process was writing when this sweep came to them (not waited for)."""
        return [r.name for r in self.runs if r.status == "elsewhere"]

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def index(self) -> Path:
        return self.out_dir / SWEEP_INDEX


@dataclass(frozen=True)
class RunTask:
    """One run for a worker, picklable: the run's validated spec, its store, what to do with what
    is there, and the folder relative scene files are relative to."""

    spec: Spec
    store: str
    resume: bool
    overwrite: bool
    base_dir: str | None


def run_sweep(plan: Plan, out_dir: str | Path, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, *, resume: bool = True, overwrite: bool = False,
              threads: int | None = None) -> SweepResult:
    """Run every run of ``plan`` into ``out_dir/<run>.zarr``; return what happened.

    workers : local processes (default: one per available core, never more than the runs to do);
        1 runs them one after the other in this process, with the plan's plugins and scene
    threads : numba threads of each local worker (default: the cores shared out, ``cores // workers``,
        at least 1: one per worker when every core has one); a Dask cluster's workers keep their own
    scheduler : a Dask scheduler address (``"tcp://host:8786"``) to run on instead of the pool;
        the workers must have foldframe and the plugins installed and see ``out_dir``
    progress : print one line per finished run (failures are printed to stderr regardless)
    resume : continue unfinished runs from their last committed checkpoint (False: an
        unfinished store is kept and its run reported as failed); runs whose store is
        complete are skipped either way, and a store made from a different spec is kept and
        its run reported as failed, with what to type
    overwrite : rerun every run from the start, replacing its store
    """
    started = time.perf_counter()
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    result = SweepResult(out_dir, [RunOutcome(r.name, r.coords, out_dir / r.store_name) for r in plan.runs],
                         dict(plan.coords))
    base = None if plan.base_dir is None else str(Path(plan.base_dir).resolve())
    tasks = []
    for run, outcome in zip(plan.runs, result.runs):
        # a hint: the worker decides under the lock
        if not overwrite and (status := store_status(outcome.store, run.spec.model_dump_json())).kind == "complete":
            outcome.status, outcome.note, outcome.final_gi = "complete", "already complete", final_gi(status)
        else:
            tasks.append((outcome, RunTask(run.spec, str(outcome.store), resume, overwrite, base)))
    write_index(result, plan.spec)
    done = len(plan.runs) - len(tasks)
    if progress and done:
        print(f"sweep {plan.spec.name}: {done} of {len(plan.runs)} runs already complete in {out_dir}")
    if threads is not None:
        resolve_threads(threads)  # before any run starts: a bad count is one line, not n failed runs
    if scheduler:
        runs = _execute_dask(tasks, scheduler)
    elif workers == 1:
        runs = _execute_here(tasks, plan.registry, threads)
    else:
        runs = _execute_local(tasks, workers, threads)
    for outcome, report in runs:
        _apply(outcome, report)
        done += 1
        write_index(result, plan.spec)
        if progress:
            print(f"[{done}/{len(plan.runs)}] {outcome.line()}", flush=True)
        elif outcome.status == "failed":
            print(f"foldframe: run {outcome.line()}", file=sys.stderr, flush=True)
    result.wall_time_s = time.perf_counter() - started
    return result


def run_one(task: RunTask) -> dict[str, Any]:
    """Worker task: claim the store (its lock) and run one run into it; never raises for a failed run.

    Plugins are discovered and the scene built once per worker process (both are kept by the
    process).  Returns ``{"status", "note", "error", "traceback", "wall_time_s", "final_gi"}``
    (plain, picklable); status "elsewhere" when another process holds the store; a signal
    stopping the worker fails its run.
    """
    from foldframe.experiments.worker_guard import running

    with running():  # a pool worker whose parent died stops this run with SIGTERM
        return _run_task(task, None, stop_is_failure=True)


def _run_task(task: RunTask, registry, stop_is_failure: bool) -> dict[str, Any]:
    """:func:`run_one` with ``registry`` (None: this process's); a stop signal raises unless ``stop_is_failure``."""
    started = time.perf_counter()
    from foldframe.errors import StoreBusyError
    from foldframe.experiments.experiment import run_experiment

    status, note, error, tb = "complete", "", None, None
    try:
        note = run_experiment(task.spec, task.store, progress=False, resume=task.resume, overwrite=task.overwrite,
                              registry=registry, base_dir=None if task.base_dir is None else Path(task.base_dir)).note
    except StoreBusyError as exc:
        status, note, error = "elsewhere", "running elsewhere", str(exc).split("; ")[0].split(": ", 1)[-1]
    except FoldframeError as exc:
        status, error = "failed", one_line(exc)
    except KeyboardInterrupt as exc:  # SIGTERM / SIGINT: the run stopped, the store is kept
        if not stop_is_failure:
            raise
        status, error = "failed", one_line(exc)
    except Exception as exc:  # a bug: keep the traceback for the report, let the other runs finish
        status, error, tb = "failed", one_line(exc), traceback.format_exc()
    store = store_status(task.store, task.spec.model_dump_json())  # another spec's store: no GI of ours
    return {"status": status, "note": note, "error": error, "traceback": tb,
            "wall_time_s": time.perf_counter() - started, "final_gi": final_gi(store)}


def one_line(exc: BaseException) -> str:
    """``ExceptionType: first line of the message``."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _apply(outcome: RunOutcome, report: dict[str, Any] | BaseException) -> None:
    """Record a worker's report (or the exception its task died of) on ``outcome``."""
    if isinstance(report, BaseException):  # the worker process itself died (or the cluster lost it)
        outcome.status, outcome.error = "failed", one_line(report)
        outcome.final_gi = final_gi(store_status(outcome.store))
        return
    outcome.status, outcome.error, outcome.note = report["status"], report["error"], report.get("note", "")
    outcome.traceback, outcome.wall_time_s, outcome.final_gi = (report["traceback"], report["wall_time_s"],
                                                                report["final_gi"])


def write_index(result: SweepResult, spec: Spec) -> None:
    """Write ``sweep.json``, merged with what other processes of this sweep recorded.

    Under the sweep's lock (``sweep.json.lock``), atomically (a reader never sees half a
    file): a run this process has not finished, or left to another process, keeps the
    entry already there.
    """
    from foldframe.io.store_lock import DeletedOnRelease, write_json_atomic

    with DeletedOnRelease(result.index.with_name(SWEEP_INDEX + ".lock"), timeout=60):
        known = _recorded_runs(result.index, spec.name)
        runs = []
        for outcome in result.runs:
            entry = outcome.record(result.out_dir)
            if outcome.status in ("pending", "elsewhere") and outcome.name in known:
                entry = known[outcome.name]
            runs.append(entry)
        index = {"name": spec.name, "coords": result.coords, "spec": spec.model_dump(mode="json"), "runs": runs}
        write_json_atomic(result.index, index, indent=1, default=str)


def _recorded_runs(index: Path, name: str) -> dict[str, dict[str, Any]]:
    """Run name -> entry of an existing ``sweep.json`` of the sweep ``name`` (empty when none)."""
    try:
        data = json.loads(index.read_text())
    except (OSError, ValueError):
        return {}
    if data.get("name") != name:
        return {}
    return {r["name"]: r for r in data.get("runs", []) if isinstance(r, dict) and "name" in r}


Task = tuple[RunOutcome, RunTask]


def _execute_here(tasks: list[Task], registry, threads: int | None) -> Iterator[tuple[RunOutcome, Any]]:
    """Run ``tasks`` one after the other in this process, with ``registry`` and this process's scenes;
    a signal stops the sweep (the stopped run keeps its committed snapshots)."""
    from foldframe.core.threads import use_threads

    with use_threads(threads_per_worker(1, threads)):
        for outcome, task in tasks:
            yield outcome, _run_task(task, registry, stop_is_failure=False)


def _execute_local(tasks: list[Task], workers: int | None,
                   threads: int | None = None) -> Iterator[tuple[RunOutcome, Any]]:
    """Run ``tasks`` on a local process pool; yield (outcome, report or exception) as they finish.

    Each worker sets its numba threads as it starts (:func:`foldframe.core.threads.threads_per_worker`)
    and ends when this process dies (:mod:`foldframe.experiments.worker_guard`)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    if not tasks:
        return
    n = max(1, min(workers or available_cores(), len(tasks)))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=pool_context(), initializer=start_worker,
                               initargs=(threads_per_worker(n, threads),))
    try:
        futures = {pool.submit(run_one, task): outcome for outcome, task in tasks}
        for future in as_completed(futures):
            error = future.exception()
            if isinstance(error, BrokenProcessPool):
                error = BrokenProcessPool("a worker process died (killed, out of memory, a crash in native code, "
                                          "or a script calling run_sweep without `if __name__ == '__main__':`)")
            yield futures[future], error if error is not None else future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def start_worker(threads: int) -> None:
    """A pool worker's initializer: its numba threads, and a watcher that ends it when the pool's
    owner dies (a ``kill -9`` of ``foldframe run`` or ``fit`` leaves no worker behind)."""
    from foldframe.experiments.worker_guard import exit_with_parent

    set_threads(threads)
    exit_with_parent()


#: modules a run imports on its first snapshot (about 2 s): the fork server imports them once
PRELOAD = ("foldframe.experiments.sweep_runner", "foldframe.experiments.worker_guard", "foldframe.experiments.experiment",
           "foldframe.geometry.measures", "foldframe.io.run_store", "foldframe.io.scenes",
           "xarray", "zarr", "numcodecs", "dask.array", "scipy.spatial", "trimesh", "filelock")


def pool_context() -> multiprocessing.context.BaseContext:
    """"forkserver" where it exists, else "spawn".

    Workers never fork from the caller (which may hold numba's or zarr's threads); they fork
    from a single-threaded server that has imported :data:`PRELOAD` and the plugin modules
    once, so a new worker starts in milliseconds instead of re-importing for seconds.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    from importlib.metadata import entry_points

    from foldframe.core.registry import ENTRY_POINT_GROUP

    ctx = multiprocessing.get_context("forkserver")
    plugins = [ep.value.split(":")[0] for ep in entry_points(group=ENTRY_POINT_GROUP)]
    ctx.set_forkserver_preload([*PRELOAD, *plugins])  # a module that fails to import is skipped
    return ctx


def _execute_dask(tasks: list[Task], scheduler: str) -> Iterator[tuple[RunOutcome, Any]]:
    """Run ``tasks`` on the Dask cluster at ``scheduler``; yield as they finish."""
    if not tasks:
        return
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise FoldframeError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise FoldframeError(f"scheduler {scheduler}: cannot connect ({one_line(exc)})") from None
    with client:
        futures = {client.submit(run_one, task, key=f"foldframe-run-{os.getpid()}-{time.time_ns()}-{i}",
                                 pure=False): outcome
                   for i, (outcome, task) in enumerate(tasks)}
        for future in as_completed(futures):
            if future.status == "error":
                yield futures[future], future.exception()
            else:
                yield futures[future], future.result()
