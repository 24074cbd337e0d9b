"""Sweeps: one spec with a ``[sweep]`` table expanded into many runs, run in parallel.

A sweep is written in the spec as dotted parameter paths (the spec's TOML tables)::

    [sweep.grid]                                # cartesian product
    "constraints.skull.mode" = ["static", "none"]
    "forces.logistic-growth.m" = [0.002, 0.004]

    [sweep.variants]                            # named runs, each a set of overrides
    slow = { "forces.logistic-growth.m" = 0.001 }
    fast = { "forces.logistic-growth.m" = 0.004, "time.dt" = 0.025 }

    [sweep]
    seeds = [0, 1, 2]                           # every run once per seed

Grid and variants together give grid x variants runs; ``seeds`` multiplies that.
A path addresses ``forces.<plugin>.<param>`` / ``constraints.<plugin>.<param>``
(the plugin must be in the spec, the parameter one of the plugin's),
``scene.<key>`` (``scene.params.<x>``, ``scene.push.depth``, ``scene.noise``),
``time.<key>``, ``integrator.<key>`` (``name``, ``stability`` or a parameter of the
run's integrator: ``integrator.gamma``, ``integrator.tol`` of ``quasi-static``),
``seed`` or ``density``.

Every run is validated, when the spec loads, exactly as the spec that extends
this one and sets the run's values would be (:func:`foldframe.experiments.spec.load_spec`):
plugin and integrator parameters against their own models, and a mistake is one
line naming the file, the line of the sweep entry, the run, the key and the
value.  As with ``extends``, a run naming another integrator (``integrator.name``
swept) does not inherit the spec's integrator parameters, only ``stability``;
the integrator parameters swept with it are the run's own and must be
parameters of each integrator named.

Coordinate names (the ``coords`` of each run, the ``run`` coordinates of
:func:`foldframe.experiments.results.open_runs`): the last two parts of the path joined by
``_``, with ``-`` turned into ``_``: ``constraints.skull.mode`` -> ``skull_mode``,
``forces.logistic-growth.m`` -> ``logistic_growth_m``, ``time.dt`` -> ``time_dt``,
``scene.params.subdivisions`` -> ``params_subdivisions``, ``seed`` -> ``seed``.
When two paths would get the same name (or a reserved one: ``run``, ``time``,
``variant``...), both take one more part from the left, up to the whole path.
Named variants add a ``variant`` coordinate (the variant's name) plus one
coordinate for every parameter whose value differs between the variants.

:func:`run_sweep` runs every run into its own store ``<out_dir>/<run>.zarr`` on a
local process pool (one run per core) or on a Dask distributed cluster, and
keeps ``<out_dir>/sweep.json`` (runs, coordinates, stores, status) up to date.
"""
from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import os
import re
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from foldframe.errors import FoldframeError, SpecError
from foldframe.experiments.spec import Origin, Spec, drop_other_integrators_params, spec_from_dict

SWEEP_INDEX = "sweep.json"
#: coordinate names a swept parameter may not take (dims, variables and per-run coords of a combined Dataset)
RESERVED_NAMES = frozenset({
    "run", "variant", "time", "vertex", "face", "corner", "xyz", "position", "faces", "area",
    "gyrification_index", "mean_abs_gaussian_curvature", "mean_curvature", "status", "n_snapshots",
    "wall_time_s", "spec",
})
#: top-level spec keys that cannot be swept (they describe the family, not one run)
_NOT_SWEPT = frozenset({"name", "description", "extends", "sweep", "claims"})
_PLUGIN_SECTIONS = ("forces", "constraints")


@dataclass(frozen=True)
class RunPlan:
    """One run of a sweep.

    name : readable run id, e.g. ``"skull_mode=static,logistic_growth_m=0.004"`` or ``"fast,seed=1"``
    coords : swept parameters by coordinate name (``variant``, ``seed`` included when used)
    spec : the run's validated spec, without a sweep
    """

    name: str
    coords: dict[str, Any]
    spec: Spec

    @property
    def store_name(self) -> str:
        """The run's store folder name: ``name`` made filesystem-safe, plus ``.zarr``."""
        return f"{safe_filename(self.name)}.zarr"


# ---------------------------------------------------------------------------------------------
# expansion
def expand_sweep(spec: Spec, registry=None) -> list[RunPlan]:
    """The runs of ``spec``'s sweep (variants x grid x seeds, in that nesting order).

    A spec without a sweep gives one run named after the spec.  Every dotted path is
    checked against the spec and the plugins' parameter models, and every run's spec
    is validated as the spec extending ``spec`` with the run's values would be, before
    anything runs: a mistake is one :class:`SpecError` line naming the spec's file
    (``spec`` loaded by :func:`foldframe.experiments.spec.load_spec`) and the sweep entry's line.
    """
    from foldframe.core.registry import discover

    registry = registry or discover()
    base = spec.model_dump(mode="json", exclude={"sweep"})
    sweep = spec.sweep
    if sweep is None or not (sweep.grid or sweep.variants or sweep.seeds):
        return [RunPlan(spec.name, {}, _run_spec(base, {}, spec.name, Origin(spec._source), registry))]
    names = sweep_coordinates(spec, registry)
    path_of = {path: name for name, path in names.items()}
    plans = []
    for variant, overrides in (sweep.variants or {None: {}}).items():
        for point in _grid_points(sweep.grid):
            for seed in sweep.seeds or [None]:
                axes = {**point, **({} if seed is None else {"seed": seed})}
                values = {**overrides, **axes}
                label = run_name(variant, {path_of[p]: v for p, v in axes.items()})
                entries = {path: ("sweep", "variants", str(variant), path) for path in overrides}
                entries.update({path: ("sweep", "grid", path) for path in point})
                if seed is not None:
                    entries["seed"] = ("sweep", "seeds")
                run_spec = _run_spec(base, values, label, Origin(spec._source, label, entries), registry)
                coords: dict[str, Any] = {} if variant is None else {"variant": variant}
                # a parameter the run does not set: its value in the run (a default of the run's integrator)
                run_data = run_spec.model_dump(mode="json")
                coords.update({name: values[path] if path in values else get_path(run_data, path, registry)
                               for name, path in names.items() if name != "variant"})
                plans.append(RunPlan(label, coords, run_spec))
    _check_unique_stores(plans, Origin(spec._source))
    return plans


def sweep_coordinates(spec: Spec, registry=None) -> dict[str, str]:
    """Coordinate name -> dotted path of every swept parameter, in the order runs list them:
    ``variant`` (-> "sweep.variants") and the parameters that differ between variants,
    then the grid's, then ``seed``.  Checks every path (one-line SpecError)."""
    from foldframe.core.registry import discover

    registry = registry or discover()
    sweep = spec.sweep
    if sweep is None:
        return {}
    base = spec.model_dump(mode="json", exclude={"sweep"})
    _check_sweep(base, sweep, registry, Origin(spec._source))
    variant_paths = list(dict.fromkeys(p for overrides in sweep.variants.values() for p in overrides))
    differing = _differing_paths(base, sweep.variants, variant_paths, registry)
    paths = [*differing, *sweep.grid, *(["seed"] if sweep.seeds else [])]
    names = {"variant": "sweep.variants"} if sweep.variants else {}
    names.update({name: path for path, name in coordinate_names(paths).items()})
    return names


def _run_spec(base: dict, values: dict[str, Any], name: str, origin: Origin, registry) -> Spec:
    """The validated spec of one run: ``values`` (dotted path -> value) set on a copy of ``base``
    as a spec extending ``base`` would set them (a run naming another integrator drops ``base``'s
    integrator parameters), then validated as that spec would be; errors name ``origin``."""
    from foldframe.experiments.spec import deep_merge

    data = deep_merge(base, {})
    point: dict[str, Any] = {}
    for path, value in values.items():
        set_path(point, path, value)
    drop_other_integrators_params(data, point)
    for path, value in values.items():
        set_path(data, path, value)
    if values:
        data["name"] = f"{base.get('name', 'experiment')}/{name}"
    return spec_from_dict(data, origin, registry)


def run_name(variant: str | None, axes: dict[str, Any]) -> str:
    """``variant,name=value,...``: the variant's name, then the grid's and the seed's coordinates
    (the parameters a variant sets are implied by its name)."""
    parts = [] if variant is None else [variant]
    parts += [f"{k}={format_value(v)}" for k, v in axes.items()]
    return ",".join(parts) or "base"


def format_value(value: Any) -> str:
    """A value as written in run names: TOML-like booleans, shortest float repr, JSON for tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return repr(value) if isinstance(value, float) else str(value)
    return json.dumps(value, separators=(",", ":"), sort_keys=True)


def safe_filename(name: str, max_length: int = 150) -> str:
    """``name`` with every character outside ``[A-Za-z0-9._,=+-]`` replaced by ``_``."""
    safe = re.sub(r"[^A-Za-z0-9._,=+-]", "_", name).lstrip(".-") or "run"
    if len(safe) > max_length:
        import hashlib
        safe = f"{safe[:max_length - 9]}-{hashlib.sha1(name.encode()).hexdigest()[:8]}"
    return safe


def _check_unique_stores(plans: list[RunPlan], origin: Origin) -> None:
    seen: dict[str, str] = {}
    for plan in plans:
        other = seen.setdefault(plan.store_name, plan.name)
        if other != plan.name:
            raise SpecError(origin.error(["sweep"], f"runs '{other}' and '{plan.name}' would write the same "
                                         f"store '{plan.store_name}'; rename a variant"))


def _grid_points(grid: dict[str, list[Any]]) -> Iterator[dict[str, Any]]:
    """Every point of the cartesian product of ``grid`` (the first key varies slowest)."""
    for combo in itertools.product(*grid.values()):
        yield dict(zip(grid, combo))


def _differing_paths(base: dict, variants: dict[str, dict[str, Any]], paths: list[str], registry) -> list[str]:
    """The variant paths whose value is not the same in every variant."""
    out = []
    for path in paths:
        values = [json.dumps(o[path] if path in o else get_path(base, path, registry), sort_keys=True)
                  for o in variants.values()]
        if len(set(values)) > 1:
            out.append(path)
    return out


def coordinate_names(paths: list[str]) -> dict[str, str]:
    """Short coordinate names of dotted paths (module docstring): path -> name, unique."""
    parts = {p: p.replace("-", "_").split(".") for p in paths}
    depth = {p: min(2, len(parts[p])) for p in paths}
    while True:
        names = {p: "_".join(parts[p][-depth[p]:]) for p in paths}
        clashing = [p for p in paths if depth[p] < len(parts[p])
                    and (names[p] in RESERVED_NAMES or list(names.values()).count(names[p]) > 1)]
        if not clashing:
            return names
        for p in clashing:
            depth[p] += 1


# ---------------------------------------------------------------------------------------------
# dotted paths
def _check_sweep(base: dict, sweep, registry, origin: Origin) -> None:
    """Every sweep key is a known path; grid lists are not empty; no path is swept twice."""
    for key, values in sweep.grid.items():
        check_path(base, key, registry, origin=origin)
        if not values:
            raise SpecError(origin.error(["sweep", "grid", key], "the list of values is empty",
                                         key=f"sweep.grid.{key}"))
    for variant, overrides in sweep.variants.items():
        for key in overrides:
            where = f"sweep.variants.{variant}"
            check_path(base, key, registry, where=where, origin=origin)
            if key in sweep.grid:
                raise SpecError(origin.error(["sweep", "variants", variant, key],
                                             f"'{key}' is also in sweep.grid; sweep it in one place", key=where))
    if sweep.seeds and ("seed" in sweep.grid or any("seed" in o for o in sweep.variants.values())):
        raise SpecError(origin.error(["sweep", "seeds"], "'seed' is also set in sweep.grid or a variant; "
                                     "sweep it in one place"))


def check_path(base: dict, key: str, registry, where: str = "sweep.grid", origin: Origin | None = None) -> None:
    """Raise a one-line SpecError naming ``key`` and what is known when ``key`` addresses nothing
    (``origin``: the spec's file, whose line of the sweep entry the error names).

    Paths into a table of free keys (``scene.params.<x>``, ``integrator.<param>``) are checked
    when each run's spec is validated, against the scene's or the run's integrator's parameters.
    """
    parts = key.split(".")
    origin = origin or Origin(None)

    def fail(text: str) -> SpecError:
        return SpecError(origin.error([*where.split("."), key], f"'{key}': {text}", key=where))

    if parts[0] in _PLUGIN_SECTIONS:
        _check_plugin_path(base, parts, registry, fail)
    else:
        _check_model_path(parts, fail)


def _check_plugin_path(base: dict, parts: list[str], registry, fail) -> None:
    section = parts[0]
    in_spec = base.get(section, {})
    if len(parts) < 3:
        raise fail(f"expected {section}.<plugin>.<parameter>; "
                   f"plugins in the spec: {', '.join(in_spec) or 'none'}")
    if parts[1] not in in_spec:
        raise fail(f"{section[:-1]} plugin '{parts[1]}' is not in the spec; "
                   f"in the spec: {', '.join(in_spec) or 'none'}")
    lookup = registry.force if section == "forces" else registry.constraint
    fields = lookup(parts[1]).cls.Params.model_fields
    if parts[2] not in fields:
        raise fail(f"unknown parameter of '{parts[1]}'; allowed: {', '.join(fields)}")
    # deeper parts (a nested parameter model) are checked when each run's spec is validated


def _check_model_path(parts: list[str], fail) -> None:
    """Walk the pydantic models of the core spec along ``parts``; a model taking other keys
    (the integrator's parameters) leaves the rest of the path to each run's validation."""
    model: Any = Spec
    for i, part in enumerate(parts):
        fields = {k: f for k, f in model.model_fields.items() if not (model is Spec and k in _NOT_SWEPT)}
        if part not in fields:
            if model.model_config.get("extra") == "allow":
                return
            known = ", ".join(f"{k}.<plugin>.<param>" if k in _PLUGIN_SECTIONS else k for k in fields)
            prefix = ".".join(parts[:i])
            raise fail(f"unknown key '{part}'{f' in {prefix}' if prefix else ''}; known: {known}")
        sub = _submodel(fields[part].annotation)
        if sub is None:
            if i + 1 < len(parts) and not _is_table(fields[part].annotation):
                raise fail(f"'{'.'.join(parts[:i + 1])}' is a value, not a table")
            return
        model = sub


def _submodel(annotation: Any) -> type | None:
    """The pydantic model in ``annotation`` (``PushSpec | None`` -> PushSpec), else None."""
    from typing import get_args

    from pydantic import BaseModel

    for candidate in (annotation, *get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def _is_table(annotation: Any) -> bool:
    from typing import get_origin

    return annotation is dict or get_origin(annotation) is dict


def set_path(data: dict, key: str, value: Any) -> None:
    """Set dotted ``key`` in nested ``data`` (in place), making missing or None tables."""
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[parts[-1]] = value


def get_path(data: dict, key: str, registry=None) -> Any:
    """The value at dotted ``key`` of ``data``; a plugin parameter not given is its default; else None."""
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _plugin_default(key, registry)
        node = node[part]
    return node


def _plugin_default(key: str, registry) -> Any:
    parts = key.split(".")
    if registry is None or len(parts) != 3 or parts[0] not in _PLUGIN_SECTIONS:
        return None
    lookup = registry.force if parts[0] == "forces" else registry.constraint
    try:
        default = lookup(parts[1]).cls.Params.model_fields[parts[2]].get_default(call_default_factory=True)
    except (FoldframeError, KeyError):
        return None
    return list(default) if isinstance(default, tuple) else default


# ---------------------------------------------------------------------------------------------
# running
@dataclass
class RunOutcome:
    """What happened to one run of a sweep.

    status : "complete", "failed" or "pending" (not finished yet)
    note : "" (ran), "resumed" or "already complete" (skipped)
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
        """Run name -> one-line error of every run that failed."""
        return {r.name: r.error or r.status for r in self.runs if r.status != "complete"}

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def index(self) -> Path:
        return self.out_dir / SWEEP_INDEX


def run_sweep(spec: Spec, out_dir: str | Path, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, *, base_dir: Path | None = None, resume: bool = True,
              registry=None) -> SweepResult:
    """Run every run of ``spec``'s sweep into ``out_dir/<run>.zarr``; return what happened.

    workers : local processes (default: one per available core, never more than the runs to do)
    scheduler : a Dask scheduler address (``"tcp://host:8786"``) to run on instead of the pool;
        the workers must have foldframe and the plugins installed and see ``out_dir``
    progress : print one line per finished run (failures are printed to stderr regardless)
    resume : skip runs whose store is complete and continue unfinished ones from their
        checkpoint (a store made from a different spec is rerun from the start);
        False reruns everything
    base_dir : folder that relative scene files are relative to
    """
    started = time.perf_counter()
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    plans = expand_sweep(spec, registry)
    result = SweepResult(out_dir, [RunOutcome(p.name, p.coords, out_dir / p.store_name) for p in plans],
                         sweep_coordinates(spec, registry))
    tasks = []
    for plan, outcome in zip(plans, result.runs):
        spec_json = plan.spec.model_dump_json()
        action = store_action(outcome.store, spec_json) if resume else "fresh"
        if action == "skip":
            outcome.status, outcome.note, outcome.final_gi = "complete", "already complete", final_gi(outcome.store)
        else:
            outcome.note = "resumed" if action == "resume" else ""
            base = None if base_dir is None else str(Path(base_dir).resolve())
            tasks.append((outcome, (spec_json, str(outcome.store), action == "resume", base)))
    write_index(result, spec)
    done = len(plans) - len(tasks)
    if progress and done:
        print(f"sweep {spec.name}: {done} of {len(plans)} runs already complete in {out_dir}")
    execute = _execute_dask if scheduler else _execute_local
    for outcome, report in execute(tasks, scheduler or workers):
        _apply(outcome, report)
        done += 1
        write_index(result, spec)
        if progress:
            print(f"[{done}/{len(plans)}] {outcome.line()}", flush=True)
        elif outcome.status != "complete":
            print(f"foldframe: run {outcome.line()}", file=sys.stderr, flush=True)
    result.wall_time_s = time.perf_counter() - started
    return result


def store_action(store: Path, spec_json: str) -> str:
    """What to do with a run's store: "skip" (complete, same spec), "resume" (unfinished, same spec,
    has a checkpoint) or "fresh" (missing, unreadable, no checkpoint, or made from another spec)."""
    import zarr

    if not store.exists():
        return "fresh"
    try:
        attrs = dict(zarr.open_group(str(store), mode="r", use_consolidated=False).attrs)
    except Exception:
        return "fresh"
    if json.loads(attrs.get("spec", "null") or "null") != json.loads(spec_json):
        return "fresh"
    if attrs.get("status") == "complete":
        return "skip"
    return "resume" if attrs.get("checkpoint") else "fresh"


def final_gi(store: str | Path) -> float | None:
    """The gyrification index at a store's last snapshot (None without a readable one)."""
    import zarr

    try:
        gi = zarr.open_group(str(store), mode="r", use_consolidated=False)["gyrification_index"]
        value = float(gi[-1]) if gi.shape[0] else None
    except Exception:
        return None
    return None if value is None or math.isnan(value) else value


def run_one(spec_json: str, store: str, resume: bool, base_dir: str | None) -> dict[str, Any]:
    """Worker task: run one spec (JSON text) into ``store``; never raises for a failed run.

    Returns ``{"status", "error", "traceback", "wall_time_s", "final_gi"}`` (plain, picklable).
    """
    started = time.perf_counter()
    from foldframe.experiments.experiment import run_experiment

    status, error, tb = "complete", None, None
    try:
        spec = Spec.model_validate_json(spec_json)
        run_experiment(spec, store, progress=False, resume=resume,
                       base_dir=None if base_dir is None else Path(base_dir))
    except FoldframeError as exc:
        status, error = "failed", one_line(exc)
    except Exception as exc:  # a bug: keep the traceback for the report, let the other runs finish
        status, error, tb = "failed", one_line(exc), traceback.format_exc()
    return {"status": status, "error": error, "traceback": tb,
            "wall_time_s": time.perf_counter() - started, "final_gi": final_gi(store)}


def one_line(exc: BaseException) -> str:
    """``ExceptionType: first line of the message``."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _apply(outcome: RunOutcome, report: dict[str, Any] | BaseException) -> None:
    """Record a worker's report (or the exception its task died of) on ``outcome``."""
    if isinstance(report, BaseException):  # the worker process itself died (or the cluster lost it)
        outcome.status, outcome.error, outcome.final_gi = "failed", one_line(report), final_gi(outcome.store)
        return
    outcome.status, outcome.error = report["status"], report["error"]
    outcome.traceback, outcome.wall_time_s, outcome.final_gi = (report["traceback"], report["wall_time_s"],
                                                                report["final_gi"])


def write_index(result: SweepResult, spec: Spec) -> None:
    """Write ``sweep.json`` (atomically: a reader never sees half a file)."""
    index = {
        "name": spec.name,
        "coords": result.coords,
        "spec": spec.model_dump(mode="json"),
        "runs": [r.record(result.out_dir) for r in result.runs],
    }
    tmp = result.index.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(index, indent=1, default=str))
    tmp.replace(result.index)


Task = tuple[RunOutcome, tuple[str, str, bool, str | None]]


def _execute_local(tasks: list[Task], workers: int | None) -> Iterator[tuple[RunOutcome, Any]]:
    """Run ``tasks`` on a local process pool; yield (outcome, report or exception) as they finish."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    if not tasks:
        return
    n = max(1, min(workers or available_cores(), len(tasks)))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=pool_context())
    try:
        futures = {pool.submit(run_one, *args): outcome for outcome, args in tasks}
        for future in as_completed(futures):
            error = future.exception()
            if isinstance(error, BrokenProcessPool):
                error = BrokenProcessPool("a worker process died (killed, out of memory, a crash in native code, "
                                          "or a script calling run_sweep without `if __name__ == '__main__':`)")
            yield futures[future], error if error is not None else future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


#: modules a run imports on its first snapshot (about 2 s): the fork server imports them once
PRELOAD = ("foldframe.experiments.sweep", "foldframe.experiments.experiment", "foldframe.geometry.measures", "foldframe.io.run_store", "foldframe.io.scenes",
           "xarray", "zarr", "numcodecs", "dask.array", "scipy.spatial", "trimesh")


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one, else os.cpu_count())."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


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
        futures = {client.submit(run_one, *args, key=f"foldframe-run-{os.getpid()}-{time.time_ns()}-{i}",
                                 pure=False): outcome
                   for i, (outcome, args) in enumerate(tasks)}
        for future in as_completed(futures):
            if future.status == "error":
                yield futures[future], future.exception()
            else:
                yield futures[future], future.result()
