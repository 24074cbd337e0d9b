"""Opening results: one run's store, or many runs combined lazily along a ``run`` dimension.

``open_runs`` combines stores (a sweep folder written by :func:`foldframe.experiments.sweep_runner.run_sweep`,
or any list of stores) into one Dataset with dims ``run``, ``time``, ``vertex``,
``xyz`` (and ``face``, ``corner`` for the one shared copy of ``faces``).  Its
``run`` coordinates are the parameters that differ between runs, named by the
rule of :func:`foldframe.experiments.sweep_grid.coordinate_names` (``skull_mode``,
``logistic_growth_m``, ``variant``, ``seed``...), plus ``status``,
``n_snapshots``, ``wall_time_s`` and ``spec`` (the run's spec JSON)::

    ds = open_runs("results/hypothesis1")
    ds.sel(run="skull_mode=static,logistic_growth_m=0.004")
    ds.sel(skull_mode="static")                      # every run with a static skull
    ds.sel(skull_mode="static").sel(logistic_growth_m=0.004)
    ds.gyrification_index.sel(time=200)
    ds.where(ds.skull_mode == "static", drop=True)

Each swept coordinate has its own index along ``run`` (``set_xindex``), so
``sel`` works on it directly; xarray selects on one index per call, so chain
``sel`` calls for several parameters, or open the runs with ``grid=True`` to get
one dimension per parameter: ``open_runs(dir, grid=True).sel(skull_mode="static",
logistic_growth_m=0.004)``.

Nothing is read until used (dask arrays from ``xr.open_zarr``).  Runs must share
the vertex count and their snapshot times (a run that stopped early has a prefix
of them): a shorter run is padded with NaN along ``time`` and named in the attr
``padded_runs``; a run with no store at all (it failed before its first snapshot)
is all NaN, with its status.  Each store is read up to its last committed snapshot
(:func:`open_run`), so runs still being written, or stopped mid-write, can be combined.
Every variable keeps its attrs (units, description) as the stores have them.
"""
from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

import foldframe.report  # noqa: F401  (registers the ds.foldframe accessor)
from foldframe.errors import FoldframeError, StoreWarning
from foldframe.experiments.sweep_grid import SWEEP_INDEX, coordinate_names

#: attrs that belong to one run; they become ``run`` coordinates, not attrs of the combination
PER_RUN_ATTRS = ("spec", "plugin_params", "seed", "status", "wall_time_s", "checkpoint", "n_snapshots",
                 "n_committed", "t_committed", "title")
#: top-level spec keys that never make runs differ
_IGNORED_SPEC_KEYS = ("name", "description", "extends", "sweep", "claims")


@dataclass
class _Entry:
    """One run to combine: its name, swept coordinates, store and recorded status."""

    name: str
    coords: dict[str, Any]
    store: Path
    status: str | None = None


def open_run(path: str | Path, *, dask: bool = True) -> xr.Dataset:
    """One run's Dataset up to its last committed snapshot, lazily; dims time, vertex, xyz, face, corner.

    ``dask=False`` reads without dask (what is indexed, when it is indexed): cheaper for a few values.

    A snapshot a kill or a full disk left half written is left out, with a
    :class:`~foldframe.errors.StoreWarning` saying so; a damaged store raises
    :class:`~foldframe.errors.StoreError` naming what is wrong.
    """
    from foldframe.io.run_store import open_committed

    return open_committed(path, dask=dask)


def open_runs(source: str | Path | Sequence[str | Path], *, grid: bool = False, dask: bool = True) -> xr.Dataset:
    """Many runs as one lazy Dataset along ``run`` (or, with ``grid``, one dim per parameter).

    source : a sweep folder (or its ``sweep.json``), or a list of run stores; for a list the
        coordinates are the spec values that differ between the stores
    grid : reshape ``run`` into one dimension per independent swept parameter; the runs
        must then cover every combination exactly once (parameters that follow another,
        like a variant's, become coordinates along the dimension they follow)
    dask : ``False`` reads every run into memory (numpy) as it combines them, without dask's task
        graphs: for a reader that takes everything anyway (the results page), several times cheaper
    """
    entries, title = _entries(source)
    datasets = [_open_committed_run(e.store, dask) for e in entries]
    coord_names = list(dict.fromkeys(name for e in entries for name in e.coords))
    ds = _combine(entries, datasets, coord_names)
    if title:
        ds.attrs["title"] = title
    return to_grid(ds, coord_names) if grid else _index_runs(ds, coord_names)


# ---------------------------------------------------------------------------------------------
# what to combine
def _entries(source: str | Path | Sequence[str | Path]) -> tuple[list[_Entry], str | None]:
    if isinstance(source, (str, Path)):
        path = Path(source)
        index = path if path.name == SWEEP_INDEX else path / SWEEP_INDEX
        if index.exists():
            return _entries_from_index(index)
        if path.is_dir() and not _is_store(path):
            raise FoldframeError(f"{path}: no {SWEEP_INDEX} here; give a sweep folder or a list of stores")
        source = [path]
    if not source:
        raise FoldframeError("open_runs: no runs given")
    return _entries_from_stores([Path(p) for p in source]), None


def _open_committed_run(store: Path, dask: bool = True) -> xr.Dataset | None:
    """The run's Dataset; None for a run with no store, or none committed yet (it stopped, or is
    starting, before its first snapshot): such a run is all NaN in the combination, with its status."""
    from foldframe.io.store_policy import store_status

    status = store_status(store)
    if status.kind == "absent":
        return None
    if status.kind == "not_foldframe":
        raise FoldframeError(f"{store}: not a foldframe result store")
    return open_run(store, dask=dask)  # a damaged store: its one-line StoreError


def _is_store(path: Path) -> bool:
    from foldframe.io.store_commit import is_store

    return is_store(path)


def _entries_from_index(index: Path) -> tuple[list[_Entry], str | None]:
    """The runs ``sweep.json`` lists, with their coordinates and status."""
    try:
        data = json.loads(index.read_text())
        runs = data["runs"]
    except (OSError, ValueError, KeyError) as exc:
        raise FoldframeError(f"{index}: not a readable sweep index ({type(exc).__name__}: {exc})") from None
    entries = [_Entry(r["name"], dict(r.get("coords", {})), index.parent / r["store"], r.get("status"))
               for r in runs]
    return entries, data.get("name")


def _entries_from_stores(paths: list[Path]) -> list[_Entry]:
    """Runs named after their stores; coordinates = the spec values that differ between them."""
    specs = [_flat_spec(open_run(p, dask=False).attrs, p) for p in paths]
    differing = [key for key in dict.fromkeys(k for s in specs for k in s)
                 if len({json.dumps(s.get(key), sort_keys=True) for s in specs}) > 1]
    names = coordinate_names(differing)
    labels = [p.name.removesuffix(".zarr") for p in paths]
    if len(set(labels)) < len(labels):
        labels = [str(p) for p in paths]
    return [_Entry(label, {names[k]: s.get(k) for k in differing}, p) for label, s, p in zip(labels, specs, paths)]


def _flat_spec(attrs: dict[str, Any], path: Path) -> dict[str, Any]:
    """A store's spec as dotted path -> value, every plugin's parameters as the run recorded them
    (attr ``plugin_params``: defaults filled in when it was written, never today's).

    A store written before runs recorded them has only what its spec wrote: its parameters are
    compared as written, and a :class:`~foldframe.errors.StoreWarning` says so."""
    if not attrs.get("spec"):
        raise FoldframeError(f"{path}: has no 'spec' attr; is it a foldframe result?")
    try:
        spec = json.loads(attrs["spec"])
        recorded = attrs.get("plugin_params")
        recorded = json.loads(recorded) if isinstance(recorded, str) else recorded
    except ValueError as exc:
        raise FoldframeError(f"{path}: its 'spec' or 'plugin_params' attr is not JSON ({exc})") from None
    for key in _IGNORED_SPEC_KEYS:
        spec.pop(key, None)
    if isinstance(recorded, dict):
        for section in ("forces", "constraints"):
            spec[section] = recorded.get(section, {})
    else:
        warnings.warn(f"{path}: written before runs recorded their plugins' parameters; its coordinates "
                      "compare the parameters its spec wrote, defaults not filled in", StoreWarning, stacklevel=3)
    return _flatten(spec)


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(_flatten(value, f"{path}."))
        else:
            out[path] = value
    return out


# ---------------------------------------------------------------------------------------------
# combining
def _combine(entries: list[_Entry], datasets: list[xr.Dataset | None], coord_names: list[str]) -> xr.Dataset:
    """Concatenate along ``run``: check sizes, pad short runs, one copy of the faces."""
    present = [(e, d) for e, d in zip(entries, datasets) if d is not None]
    if not present:
        raise FoldframeError(f"none of the {len(entries)} runs has a result store (first: {entries[0].store})")
    times = _shared_times(present)
    template = _template(present, times)
    faces = _faces(datasets)
    padded, parts = [], []
    for entry, ds in zip(entries, datasets):
        n = 0 if ds is None else ds.sizes["time"]
        if n < len(times):
            padded.append(f"{entry.name} ({n} of {len(times)} snapshots, {_status(entry, ds)})")
        parts.append(_conform(ds, template, times))
    combined = xr.concat(parts, dim="run", data_vars="all", coords="minimal", compat="override",
                         join="override", combine_attrs="drop")
    combined = combined.assign_coords(_run_coords(entries, datasets, coord_names))
    combined["faces"] = faces
    for name in combined.variables:  # concat dropped them: units and descriptions as each store has them
        attrs = next((d[name].attrs for _, d in present if name in d.variables and d[name].attrs), None)
        if attrs:
            combined[name].attrs = dict(attrs)
    combined.attrs = _common_attrs([d for _, d in present])
    combined.attrs["padded_runs"] = "; ".join(padded)
    return combined


def _shared_times(present: list[tuple[_Entry, xr.Dataset]]) -> np.ndarray:
    """The longest run's snapshot times; every run must have a prefix of them and the same vertices."""
    longest_entry, longest = max(present, key=lambda p: p[1].sizes["time"])
    times = longest["time"].values
    for entry, ds in present:
        if ds.sizes["vertex"] != longest.sizes["vertex"]:
            raise FoldframeError(f"{entry.store}: {ds.sizes['vertex']} vertices, but {longest_entry.store} has "
                                 f"{longest.sizes['vertex']}; runs combined along 'run' must share a scene")
        own = ds["time"].values
        if not np.allclose(own, times[:len(own)]):
            raise FoldframeError(f"{entry.store}: snapshot times {own[:3].tolist()}... differ from "
                                 f"{longest_entry.store}'s {times[:3].tolist()}...; "
                                 "runs must share time.snapshot_every")
    return times


def _template(present: list[tuple[_Entry, xr.Dataset]], times: np.ndarray) -> xr.Dataset:
    """All NaN, every variable of any run, on the shared times (the shape a missing run takes)."""
    variables: dict[str, xr.DataArray] = {}
    for _, ds in present:
        if all(var.chunks is None for var in ds.data_vars.values()):  # opened without dask: nothing read
            for name, var in ds.drop_vars("faces", errors="ignore").data_vars.items():
                if name not in variables:
                    shape = tuple(len(times) if dim == "time" else n for dim, n in zip(var.dims, var.shape))
                    coords = {"time": times} if "time" in var.dims else {}
                    variables[name] = xr.DataArray(np.full(shape, np.nan), dims=var.dims, coords=coords)
            continue
        full = ds.drop_vars("faces", errors="ignore").reindex(time=times)
        for name, var in full.data_vars.items():
            variables.setdefault(name, xr.full_like(var, np.nan, dtype=float))
    return xr.Dataset(variables)


def _conform(ds: xr.Dataset | None, template: xr.Dataset, times: np.ndarray) -> xr.Dataset:
    """``ds`` on the shared times, with every variable (NaN where it has none); template when None."""
    if ds is None:
        return template
    ds = ds.drop_vars("faces", errors="ignore")
    if ds.sizes["time"] < len(times):
        ds = ds.reindex(time=times)  # NaN after the last snapshot written (lazy)
    missing = {name: var for name, var in template.data_vars.items() if name not in ds}
    return ds.assign(missing) if missing else ds


def _faces(datasets: list[xr.Dataset | None]) -> xr.DataArray:
    """``faces(face, corner)`` when every run has the same ones (one scene), else
    ``faces(run, face, corner)`` (-1 where a run has fewer faces or no store)."""
    faces = [None if d is None else d["faces"].load() for d in datasets]
    known = [f for f in faces if f is not None]
    if all(f.shape == known[0].shape and np.array_equal(f.values, known[0].values) for f in known[1:]):
        return known[0]
    filler = xr.full_like(known[0], -1)
    return xr.concat([filler if f is None else f for f in faces], dim="run", join="outer", fill_value=-1)


def _run_coords(entries: list[_Entry], datasets: list[xr.Dataset | None], coord_names: list[str]) -> dict:
    """``run`` (names), the swept coordinates, and status / n_snapshots / wall_time_s / spec."""
    coords: dict[str, Any] = {"run": ("run", [e.name for e in entries])}
    for name in coord_names:
        coords[name] = ("run", coordinate_values([e.coords.get(name) for e in entries]))
    attrs = [{} if d is None else d.attrs for d in datasets]
    coords["status"] = ("run", [_status(e, d) for e, d in zip(entries, datasets)])
    coords["n_snapshots"] = ("run", [0 if d is None else d.sizes["time"] for d in datasets])
    coords["wall_time_s"] = ("run", [float(a.get("wall_time_s", np.nan)) for a in attrs])
    coords["spec"] = ("run", [str(a.get("spec", "")) for a in attrs])
    return coords


def _status(entry: _Entry, ds: xr.Dataset | None) -> str:
    """The store's status attr (``complete``, ``failed: ...``), else what sweep.json says."""
    if ds is not None and ds.attrs.get("status"):
        return str(ds.attrs["status"])
    return entry.status or "missing"


def coordinate_values(values: list[Any]) -> np.ndarray:
    """A coordinate array of parameter values: scalars as they are (None -> NaN among numbers),
    tables and lists as JSON text."""
    if any(isinstance(v, (dict, list, tuple)) for v in values):
        return np.array([json.dumps(v, sort_keys=True) for v in values])
    if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
        return np.array([np.nan if v is None else v for v in values])
    if any(v is None for v in values):
        return np.array(values, dtype=object)
    return np.array(values)


def _common_attrs(datasets: list[xr.Dataset]) -> dict[str, Any]:
    """Attrs equal in every run (versions, ...), without the per-run ones."""
    first = datasets[0].attrs
    return {k: v for k, v in first.items()
            if k not in PER_RUN_ATTRS and all(d.attrs.get(k) == v for d in datasets[1:])}


# ---------------------------------------------------------------------------------------------
# indexes
def _index_runs(ds: xr.Dataset, coord_names: list[str]) -> xr.Dataset:
    """An index on every swept coordinate along ``run``, so ``ds.sel(skull_mode="static")`` works."""
    for name in coord_names:
        ds = ds.set_xindex(name)
    return ds


def to_grid(ds: xr.Dataset, coord_names: list[str]) -> xr.Dataset:
    """``run`` reshaped into one dimension per independent coordinate (in sweep order of values).

    Coordinates that follow others (a variant's parameters) stay coordinates, along the
    dimensions they depend on.  Raises when the runs are not a full grid.
    """
    dims = independent_coordinates(ds, coord_names)
    if not dims:
        return ds.squeeze("run")
    _check_full_grid(ds, dims)
    dependents = [c for c in coord_names if c not in dims]
    order = {d: list(dict.fromkeys(ds[d].values.tolist())) for d in dims}
    grid = ds.rename_vars(run="run_name").drop_indexes("run_name")
    if len(dims) == 1:
        grid = grid.swap_dims(run=dims[0])
    else:  # unstack sorts the values; reindex puts them back in sweep order
        grid = grid.set_index(run=dims).unstack("run").reindex(order)
    grid = grid.rename_vars(run_name="run").transpose(*dims, ...)
    for name in dependents:
        grid = grid.assign_coords({name: _reduce_constant_dims(grid[name])})
    return grid


def independent_coordinates(ds: xr.Dataset, coord_names: list[str]) -> list[str]:
    """Coordinates, in order, that are not a function of the ones kept before them."""
    dims: list[str] = []
    for name in coord_names:
        keys = [tuple(_hashable(ds[d].values[i]) for d in dims) for i in range(ds.sizes["run"])]
        value_of: dict[tuple, set] = {}
        for key, value in zip(keys, ds[name].values):
            value_of.setdefault(key, set()).add(_hashable(value))
        if any(len(values) > 1 for values in value_of.values()):
            dims.append(name)
    return dims


def _hashable(value: Any) -> Any:
    return "nan" if isinstance(value, float) and np.isnan(value) else value


def _check_full_grid(ds: xr.Dataset, dims: list[str]) -> None:
    combos = {tuple(_hashable(ds[d].values[i]) for d in dims) for i in range(ds.sizes["run"])}
    size = int(np.prod([len(set(map(_hashable, ds[d].values))) for d in dims]))
    if len(combos) != ds.sizes["run"] or size != ds.sizes["run"]:
        raise FoldframeError(f"runs do not form a full grid over ({', '.join(dims)}): {ds.sizes['run']} runs, "
                             f"{len(combos)} distinct combinations of {size}; open them without grid=True")


def _reduce_constant_dims(coord: xr.DataArray) -> xr.DataArray:
    """``coord`` without the dimensions along which it does not change."""
    for dim in list(coord.dims):
        first = coord.isel({dim: 0}, drop=True)
        if bool((coord == first).all()):
            coord = first
    return coord.reset_coords(drop=True)
