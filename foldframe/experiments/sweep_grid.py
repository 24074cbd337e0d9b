"""Sweep expansion: one spec with a ``[sweep]`` table expanded into the specs of its runs.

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
this one and sets the run's values would be (:func:`foldframe.experiments.spec_loader.load_plan`):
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

:mod:`foldframe.experiments.sweep_runner` runs them.
"""
from __future__ import annotations

import itertools
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from foldframe.errors import FoldframeError, SpecError
from foldframe.experiments.spec import Origin, Spec, deep_merge, drop_other_integrators_params, parse_spec
from foldframe.experiments.spec_checks import SpecChecker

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
def expand_sweep(spec: Spec, registry, checker: SpecChecker, origin: Origin) -> tuple[list[RunPlan], dict[str, str]]:
    """The runs of ``spec``'s sweep (variants x grid x seeds, in that nesting order) and its
    coordinates (:func:`sweep_coordinates`).

    A spec without a sweep gives one run named after the spec.  Every dotted path is
    checked against the spec and ``registry``'s parameter models, and every run's spec is
    validated by ``checker`` as the spec extending ``spec`` with the run's values would be,
    before anything runs: a mistake is one :class:`SpecError` line naming ``origin`` (the
    spec's file) and the sweep entry's line.  :func:`foldframe.experiments.spec_loader.load_plan`
    calls this once per spec.
    """
    sweep = spec.sweep
    if sweep is None or not (sweep.grid or sweep.variants or sweep.seeds):  # the spec, checked already
        return [RunPlan(spec.name, {}, spec if sweep is None else spec.model_copy(update={"sweep": None}))], {}
    base = spec.model_dump(mode="json", exclude={"sweep"})
    names = sweep_coordinates(spec, registry, origin)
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
                run_spec = _run_spec(base, values, label, origin.for_run(label, entries), checker)
                coords: dict[str, Any] = {} if variant is None else {"variant": variant}
                # a parameter the run does not set: its value in the run (a default of the run's integrator)
                run_data = run_spec.model_dump(mode="json")
                coords.update({name: values[path] if path in values else get_path(run_data, path, registry)
                               for name, path in names.items() if name != "variant"})
                plans.append(RunPlan(label, coords, run_spec))
    _check_unique_stores(plans, origin)
    return plans, names


def sweep_coordinates(spec: Spec, registry, origin: Origin) -> dict[str, str]:
    """Coordinate name -> dotted path of every swept parameter, in the order runs list them:
    ``variant`` (-> "sweep.variants") and the parameters that differ between variants,
    then the grid's, then ``seed``.  Checks every path (one-line SpecError naming ``origin``)."""
    sweep = spec.sweep
    if sweep is None:
        return {}
    base = spec.model_dump(mode="json", exclude={"sweep"})
    _check_sweep(base, sweep, registry, origin)
    variant_paths = list(dict.fromkeys(p for overrides in sweep.variants.values() for p in overrides))
    differing = _differing_paths(base, sweep.variants, variant_paths, registry)
    paths = [*differing, *sweep.grid, *(["seed"] if sweep.seeds else [])]
    names = {"variant": "sweep.variants"} if sweep.variants else {}
    names.update({name: path for path, name in coordinate_names(paths).items()})
    return names


def _run_spec(base: dict, values: dict[str, Any], name: str, origin: Origin, checker: SpecChecker) -> Spec:
    """The checked spec of one run: ``values`` (dotted path -> value) set on a copy of ``base``
    (the spec without its sweep) as a spec extending it would set them (a run naming another
    integrator drops ``base``'s integrator parameters), then checked as that spec would be;
    errors name ``origin``."""
    data = deep_merge(base, {})
    point: dict[str, Any] = {}
    for path, value in values.items():
        set_path(point, path, value)
    drop_other_integrators_params(data, point)
    for path, value in values.items():
        set_path(data, path, value)
    if values:
        data["name"] = f"{base.get('name', 'experiment')}/{name}"
    run_spec = parse_spec(data, origin)
    checker.check(run_spec, origin)
    return run_spec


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
        check_sweep_key(base, key, registry, origin=origin)
        if not values:
            raise SpecError(origin.error(["sweep", "grid", key], "the list of values is empty",
                                         key=f"sweep.grid.{key}"))
    for variant, overrides in sweep.variants.items():
        for key in overrides:
            where = f"sweep.variants.{variant}"
            check_sweep_key(base, key, registry, where=where, origin=origin)
            if key in sweep.grid:
                raise SpecError(origin.error(["sweep", "variants", variant, key],
                                             f"'{key}' is also in sweep.grid; sweep it in one place", key=where))
    if sweep.seeds and ("seed" in sweep.grid or any("seed" in o for o in sweep.variants.values())):
        raise SpecError(origin.error(["sweep", "seeds"], "'seed' is also set in sweep.grid or a variant; "
                                     "sweep it in one place"))


def check_sweep_key(base: dict, key: str, registry, where: str = "sweep.grid", origin: Origin | None = None) -> None:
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
