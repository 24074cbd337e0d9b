"""The user's entry points: a spec file loaded into a plan, and a plan run.

``foldframe run`` and the Python API go through :func:`run_plan`; :func:`load_spec` and
:func:`run` are what ``foldframe.experiments`` (and ``import foldframe``) give a user.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from foldframe.experiments.plan import Plan
from foldframe.experiments.spec_loader import load_plan

if TYPE_CHECKING:
    import xarray as xr

    from foldframe.experiments.experiment import RunResult
    from foldframe.experiments.sweep_runner import SweepResult


def load_spec(path: str | Path) -> Plan:
    """Read, merge (``extends``) and check a spec file against the installed plugins: its
    plugins and parameters, integrator, scene and regions, every run of its sweep and its
    claims; one :class:`~foldframe.errors.SpecError` line (file, line, key) for a mistake."""
    return load_plan(path)


def run(spec: str | Path | Plan, out: str | Path | None = None, *, resume: bool = False,
        overwrite: bool = False, workers: int | None = None, progress: bool = True,
        scheduler: str | None = None, threads: int | None = None) -> xr.Dataset | SweepResult:
    """Run a spec (a file, or a :class:`Plan` from :func:`load_spec`) into ``out``.

    Returns the run's Dataset (:func:`foldframe.experiments.results.open_run`) for a spec
    without a sweep, and the :class:`~foldframe.experiments.sweep_runner.SweepResult` of a
    sweep (each run's status and store; ``open_runs(result.out_dir)`` opens them all).

    out : the result store, or the sweep's folder (default :meth:`Plan.default_out`)
    resume : continue an unfinished run of this spec (a sweep always continues its unfinished runs)
    overwrite : replace what ``out`` holds (a sweep reruns every run)
    workers, scheduler : a sweep's local processes (1: in this process), or a Dask scheduler address
    threads : numba threads of the run (a sweep: of each local worker)
    """
    plan = spec if isinstance(spec, Plan) else load_spec(spec)
    result = run_plan(plan, out, resume=resume, overwrite=overwrite, workers=workers, progress=progress,
                      scheduler=scheduler, threads=threads)
    if plan.is_sweep:
        return result
    from foldframe.experiments.results import open_run

    return open_run(result.path)


def run_plan(plan: Plan, out: str | Path | None = None, *, resume: bool = False, overwrite: bool = False,
             workers: int | None = None, progress: bool = True, scheduler: str | None = None,
             threads: int | None = None) -> RunResult | SweepResult:
    """:func:`run`, returning what the command line reports: the :class:`RunResult` of one run
    (``note`` "already complete" when nothing was done), or the sweep's :class:`SweepResult`."""
    out = Path(out) if out is not None else plan.default_out()
    if plan.is_sweep:
        from foldframe.experiments.sweep_runner import run_sweep

        return run_sweep(plan, out, workers=workers, scheduler=scheduler, progress=progress,
                         overwrite=overwrite, threads=threads)
    from foldframe.core.threads import use_threads
    from foldframe.experiments.experiment import run_experiment

    out.parent.mkdir(parents=True, exist_ok=True)
    with use_threads(threads):
        return run_experiment(plan.runs[0].spec, out, progress=progress, resume=resume, overwrite=overwrite,
                              registry=plan.registry, base_dir=plan.base_dir)
