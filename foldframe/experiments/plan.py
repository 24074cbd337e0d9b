"""A spec loaded once: its checked runs, its folder, its plugins, its scene; and running it.

:func:`load_spec` reads and checks a spec file (every run of its sweep, its claims) and
returns a :class:`Plan`; checking (``foldframe run SPEC --check``), running (one run, a
process pool, a Dask cluster) and reporting take the plan as it is, so a spec is expanded
once and its plugins discovered once per process.  The scene is built once per process
(:func:`foldframe.experiments.experiment.scene_for`); a worker in another process gets
each run's validated spec and the spec's folder, picklable, and builds its scene once.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from foldframe.experiments.spec import Origin, Spec
from foldframe.experiments.sweep_grid import RunPlan

if TYPE_CHECKING:
    import xarray as xr

    from foldframe.core.registry import PluginRegistry
    from foldframe.core.scene import Scene
    from foldframe.experiments.experiment import RunResult
    from foldframe.experiments.sweep_runner import SweepResult


@dataclass(frozen=True)
class Plan:
    """A checked spec and everything running it needs.

    spec : the validated spec (with its ``[sweep]``, if any)
    runs : the validated spec of every run, in sweep order (one run without a sweep)
    coords : coordinate name -> dotted path of every swept parameter (empty without a sweep)
    base_dir : the folder relative scene files are relative to (None: the working directory)
    registry : the plugins the spec was checked against, and runs with
    origin : where the spec's keys were written, for errors
    """

    spec: Spec
    runs: tuple[RunPlan, ...]
    coords: dict[str, str]
    base_dir: Path | None
    registry: PluginRegistry
    origin: Origin

    @property
    def is_sweep(self) -> bool:
        """Whether the spec has a ``[sweep]`` table: its runs go to a folder of stores."""
        return self.spec.sweep is not None

    def scene(self, run: RunPlan | None = None) -> Scene:
        """The scene of ``run`` (default: the spec's), built once per process."""
        from foldframe.experiments.experiment import scene_for

        return scene_for((run.spec if run is not None else self.spec), self.base_dir)

    def default_out(self) -> Path:
        """``results/<spec file stem>.zarr``, or ``results/<stem>/`` for a sweep."""
        stem = Path(str(self.origin.file)).stem if self.origin.file is not None else self.spec.name
        return Path("results") / (stem if self.is_sweep else f"{stem}.zarr")


def load_spec(path: str | Path) -> Plan:
    """Read, merge (``extends``) and check a spec file against the installed plugins: its
    plugins and parameters, integrator, scene and regions, every run of its sweep and its
    claims; one :class:`~foldframe.errors.SpecError` line (file, line, key) for a mistake."""
    from foldframe.experiments.spec_loader import load_plan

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
