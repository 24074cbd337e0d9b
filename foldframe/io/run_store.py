"""`RunWriter`: one run's results as an xarray Dataset in a zarr store, written as snapshots are made.

Layout (dims ``time``, ``vertex``, ``face``, ``corner``, ``xyz``)::

    position(time, vertex, xyz)          mm
    faces(face, corner)                  vertex indices
    area(time)                           mm^2
    gyrification_index(time)             1
    mean_abs_gaussian_curvature(time)    1/mm^2
    mean_curvature(time, vertex)         1/mm
    node_position(time, node, xyz)       mm, volumetric scenes only: every node, in the file's order
    vertex_node(vertex)                  volumetric scenes only: each surface vertex's node in that order
    <plugin reports>(time)               e.g. intracranial_volume from the dynamic skull

Each snapshot is appended along ``time``; beside the arrays the store keeps the full
state at the last snapshot in one of two groups, ``checkpoint_a`` and ``checkpoint_b``,
written alternately, from which ``foldframe run --resume`` continues.  A snapshot and its
checkpoint become visible together, when the commit record is rewritten
(:mod:`foldframe.io.store_commit`); :func:`open_committed` reads a store up to its last
commit and says when later data was left out.  One process at a time writes a store
(:mod:`foldframe.io.store_lock`).  The store is zarr format 2 with consolidated metadata,
which every zarr reader opens without warnings.
"""
from __future__ import annotations

import json
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from foldframe.core.state import State
from foldframe.geometry.fold_size import VARIABLE_ATTRS as FOLD_SIZE_ATTRS
from foldframe.errors import StoreError, StoreWarning
from foldframe.io.store_commit import (commit, read_commit, read_metadata, rollback,
                                       uncommitted_snapshots, verify)
from foldframe.io.store_lock import writer_alive
from foldframe.io.store_policy import store_status

CHECKPOINT_GROUPS = ("checkpoint_a", "checkpoint_b")
ZARR_FORMAT = 2

MEASURE_ATTRS = {
    "position": {"units": "mm", "description": "vertex positions"},
    "faces": {"units": "", "description": "vertex indices of each triangle, counter-clockwise from outside"},
    "node_position": {"units": "mm", "description": "every node of the volume, in its source file's node order"},
    "vertex_node": {"units": "", "description": "the volume node (0-based, file order) of each surface vertex"},
    "area": {"units": "mm^2", "description": "total surface area"},
    "gyrification_index": {"units": "1", "description": "3D gyrification index: area / convex hull area"},
    "mean_abs_gaussian_curvature": {"units": "1/mm^2",
                                    "description": "mean over vertices of |angle defect / vertex area|"},
    "mean_curvature": {"units": "1/mm", "description": "signed mean curvature, positive on gyral crowns"},
    **FOLD_SIZE_ATTRS,
}


def snapshot_variables(state: State, measures, reports: dict[str, float]) -> dict[str, tuple[tuple[str, ...], Any]]:
    """The variables of one snapshot: name -> (dims, data with a leading ``time`` axis of length 1).

    Add a variable here (and its units to :data:`MEASURE_ATTRS`) to store it with every snapshot.
    """
    data = {
        "position": (("time", "vertex", "xyz"), state.surface_position[None].copy()),
        "area": (("time",), [measures.area]),
        "gyrification_index": (("time",), [measures.gyrification_index]),
        "mean_abs_gaussian_curvature": (("time",), [measures.mean_abs_gaussian_curvature]),
        "mean_curvature": (("time", "vertex"), measures.mean_curvature[None]),
        **{name: (("time",), [getattr(measures, name)]) for name in FOLD_SIZE_ATTRS},
    }
    volume = state.scene.volume
    if volume is not None:  # every node, in the node order of the file the volume came from
        data["node_position"] = (("time", "node", "xyz"), volume.in_file_order(state.position)[None])
    for name, value in reports.items():
        data[name] = (("time",), [float(value)])
    return data


class RunWriter:
    """Writes snapshots of one run to ``path`` (a zarr store folder).

    The caller holds the store's lock (:class:`foldframe.io.store_lock.StoreLock`) and has
    decided that ``path`` may be written (:func:`foldframe.io.store_policy.run_decision`): a new
    writer replaces whatever store of foldframe's is there.
    """

    def __init__(self, path: str | Path, attrs: dict[str, Any],
                 variable_attrs: dict[str, dict[str, str]] | None = None) -> None:
        self.path = Path(path)
        self.variable_attrs = {**MEASURE_ATTRS, **(variable_attrs or {})}
        self._resumed = False  # a resumed writer checks its first append against the store
        if store_status(self.path).kind == "not_foldframe":  # the run decided; this never deletes another's
            raise StoreError(f"{self.path}: exists and is not a foldframe result store; refusing to overwrite it")
        if self.path.exists():
            shutil.rmtree(self.path)
        #: root attrs of the last commit (or, before the first, the ones it will have)
        self.attrs = {k: _attr_value(v) for k, v in attrs.items()}
        self.started = time.perf_counter()
        self.n_committed = 0
        self._checkpoint_arrays: dict[str, dict[str, Any]] = {}  # open arrays of each checkpoint slot
        self._series: dict[str, Any] | None = None  # open time-series arrays, after the first snapshot
        self._record: dict[str, Any] | None = None  # the last commit record this writer wrote
        self._changed: list[str] | None = None  # metadata written since it (None: unknown, consolidate all)

    @classmethod
    def resume(cls, path: str | Path) -> "RunWriter":
        """Reopen a store to append after its last committed snapshot (whose checkpoint is complete).

        Anything written after that commit (a snapshot a kill or a full disk interrupted) is cut off.
        """
        path = Path(path)
        meta = read_metadata(path)
        attrs = read_commit(path)
        n = attrs["n_committed"]
        slot = attrs.get("checkpoint")
        if n == 0 or slot not in CHECKPOINT_GROUPS:
            raise StoreError(f"{path}: the commit record names no checkpoint (checkpoint = {slot!r}); "
                             "it cannot be resumed; start it again with --overwrite")
        verify(path, meta, n, groups=(slot,))
        dropped = uncommitted_snapshots(path, n)
        rollback(path, n)
        if dropped:
            warnings.warn(f"{path}: {_snapshots(dropped)} written after the last commit (snapshot {n}) "
                          "discarded; continuing from the last committed one", StoreWarning, stacklevel=2)
        writer = cls.__new__(cls)
        writer.path = path
        writer.attrs = {k: v for k, v in attrs.items() if k != "n_snapshots"}
        writer.started = time.perf_counter() - float(attrs.get("wall_time_s", 0.0))
        writer.n_committed = n
        writer.variable_attrs = dict(MEASURE_ATTRS)
        writer._resumed = True
        writer._checkpoint_arrays = {}
        writer._series = None
        writer._record = writer._changed = None
        return writer

    def write_snapshot(self, state: State, measures, reports: dict[str, float]) -> None:
        """Append one snapshot at ``state.t`` with the full state as its checkpoint, then commit both."""
        import xarray as xr

        ds = xr.Dataset(snapshot_variables(state, measures, reports),
                        coords={"time": ("time", [float(state.t)], {"units": "model time"})})
        for name, attrs in self.variable_attrs.items():
            if name in ds:
                ds[name].attrs.update(attrs)
        ds.attrs.update(self.attrs)  # xarray's append rewrites the group attrs: always give them all
        if self.n_committed == 0:
            if self.path.exists():  # a first snapshot that did not commit
                shutil.rmtree(self.path)
            self._checkpoint_arrays = {}
            self._series = None
            ds["faces"] = (("face", "corner"), state.surface.faces)
            ds["faces"].attrs.update(MEASURE_ATTRS["faces"])
            if state.scene.volume is not None:
                ds["vertex_node"] = (("vertex",), state.scene.volume.file_order[:state.n_surface])
                ds["vertex_node"].attrs.update(MEASURE_ATTRS["vertex_node"])
            ds = ds.assign_coords(xyz=("xyz", ["x", "y", "z"]))
            ds.to_zarr(self.path, mode="w", consolidated=False, zarr_format=ZARR_FORMAT, write_empty_chunks=True)
            self._changed = None
        else:
            if self._resumed:
                self._check_same_variables(ds)
                self._resumed = False
            self._append(ds, float(state.t))
        n = self.n_committed + 1
        slot = self._write_checkpoint(state, n)
        self._commit(checkpoint=slot, n_committed=n, t_committed=float(state.t), status="running",
                     wall_time_s=time.perf_counter() - self.started)
        self.n_committed = n
        self._changed = []  # the next snapshot names what it writes

    def _append(self, ds, t: float) -> None:
        """Row ``n_committed`` of every time series and of the ``time`` coordinate, written with zarr on
        arrays kept open between snapshots: the store xarray's ``to_zarr(append_dim="time")`` makes
        (tests/io/test_run_store.py), without xarray re-reading every variable's metadata at each
        append (docs/results.md, "Where a snapshot write's time goes").  Like xarray's append it resizes
        an array before writing its row: a kill between leaves a row past the commit, which the next
        resume cuts (:func:`foldframe.io.store_commit.rollback`)."""
        import zarr

        names = [name for name, var in ds.data_vars.items() if "time" in var.dims] + ["time"]
        if self._series is None:
            root = zarr.open_group(str(self.path), mode="r+", use_consolidated=False)
            self._series = {name: root[name] for name in names}
        row = self.n_committed
        arrays = [self._series[name] for name in names]
        values = [np.asarray(ds[name].values if name != "time" else [t], dtype=array.dtype)[0]
                  for name, array in zip(names, arrays)]
        _concurrently([array.async_array.resize((row + 1, *array.shape[1:])) for array in arrays])
        _concurrently([array.async_array.setitem(row, value) for array, value in zip(arrays, values)])
        if self._changed is not None:
            self._changed += [f"{name}/.zarray" for name in names]

    def _check_same_variables(self, ds) -> None:
        """Appending needs the store to hold exactly the snapshot's time series (a store written by
        another version of foldframe may lack one): one line, before anything is written."""
        import xarray as xr

        stored = xr.open_zarr(self.path, consolidated=False)
        have = {name for name, var in stored.data_vars.items() if "time" in var.dims}
        want = {name for name, var in ds.data_vars.items() if "time" in var.dims}
        if have != want:
            differ = ", ".join(sorted(have ^ want))
            raise StoreError(f"{self.path}: cannot append: the store's time series differ from this version's "
                             f"snapshots ({differ}); it was written by another foldframe version or spec: rerun "
                             "with --overwrite (or open it as it is)")

    def _write_checkpoint(self, state: State, n: int) -> str:
        """The state into the group the last commit does not name; returns that group.

        The slot's arrays are kept open between snapshots and written in place (a new array only
        when a shape or dtype changed): creating its ~16 arrays at every snapshot was most of a
        snapshot's cost (docs/results.md)."""
        import zarr

        slot = CHECKPOINT_GROUPS[n % 2]
        arrays = self._checkpoint_arrays.get(slot)
        if arrays is None:
            group = zarr.open_group(str(self.path), mode="r+", use_consolidated=False).require_group(slot)
            arrays = self._checkpoint_arrays[slot] = {}
        else:
            group = arrays["__group__"]
        arrays["__group__"] = group
        writes = []
        for name, value in state.arrays().items():
            value = np.ascontiguousarray(value)
            array = arrays.get(name)
            if array is None or array.shape != value.shape or array.dtype != value.dtype:
                arrays[name] = group.create_array(name, data=value, overwrite=True,
                                                  config={"write_empty_chunks": True})
                self._changed = None  # a new array's documents: consolidate the whole store
            else:
                writes.append(array.async_array.setitem(Ellipsis, value))
        _concurrently(writes)
        group.attrs.put({"t": float(state.t), "step": int(state.step), "n_committed": n})
        if self._changed is not None:
            self._changed.append(f"{slot}/.zattrs")
        return slot

    def close(self, status: str = "complete", **attrs: Any) -> None:
        """Record the final status (``complete``, ``interrupted`` or ``failed: <one line>``) and wall time.

        Anything written after the last commit (the snapshot an error or a signal interrupted)
        is cut off first.  Never raises for a store the disk no longer lets us write: the last
        commit stands.
        """
        if self.n_committed == 0 or not self.path.exists():
            return
        try:
            rollback(self.path, self.n_committed)
            self._changed = None  # the rollback may have rewritten any array's metadata
            self._commit(status=status, wall_time_s=time.perf_counter() - self.started, **attrs)
        except OSError:
            if status == "complete":
                raise

    def _commit(self, **attrs: Any) -> None:
        """Commit with these root attrs: the record updated by what this writer names as written
        since its last commit (``_changed``), or consolidated from the whole store when that is not
        known (the first snapshot, a resume, a new array, a rollback)."""
        new = {**self.attrs, **{k: _attr_value(v) for k, v in attrs.items()}}
        known = self._record is not None and self._changed is not None
        self._record = commit(self.path, new, self._record if known else None, self._changed or ())
        self.attrs = new


def _concurrently(writes: list) -> None:
    """Await zarr's coroutines (array writes, resizes) together on zarr's event loop: one round trip
    to its I/O thread for all of them, where the synchronous API makes one per call (docs/results.md).
    All of them finish before it returns."""
    if not writes:
        return
    import asyncio

    from zarr.core.sync import sync  # what zarr's own synchronous Array methods call

    async def together() -> None:
        await asyncio.gather(*writes)

    sync(together())


def open_committed(path: str | Path, *, dask: bool = True):
    """A store's Dataset up to its last commit, lazily; one :class:`StoreWarning` when later data is
    left out.  Raises :class:`StoreError` (one line) naming what is wrong.

    ``dask=True``: every variable a dask array (chunked as stored), for computations over many runs.
    ``dask=False``: xarray's own lazy indexing of the zarr arrays, which reads what is indexed when it is
    indexed; a report reading a few values of each of many runs is several times cheaper so (each dask
    ``.values`` builds and schedules a task graph)."""
    import xarray as xr

    path = Path(path)
    meta = read_metadata(path)
    attrs = read_commit(path)
    n = attrs["n_committed"]
    verify(path, meta, n)
    try:
        ds = xr.open_zarr(path, consolidated=True, **({} if dask else {"chunks": None}))
    except Exception as exc:
        raise StoreError(f"{path}: not a readable foldframe result ({type(exc).__name__}: {exc})") from None
    if "time" in ds.dims and ds.sizes["time"] != n:
        ds = ds.isel(time=slice(0, n))
    ds.attrs = attrs
    extra = uncommitted_snapshots(path, n)
    alive = writer_alive(path)
    if extra and alive is False:
        warnings.warn(f"{path}: {_snapshots(extra)} after the last commit (snapshot {n}, t = "
                      f"{_last_time(ds)}) left out: the run stopped while writing; status '{attrs.get('status')}'",
                      StoreWarning, stacklevel=2)
    elif attrs.get("status") == "running" and alive is False:
        warnings.warn(f"{path}: status 'running' but no process writes it: the run stopped after snapshot {n} "
                      f"(t = {_last_time(ds)}); continue it with --resume", StoreWarning, stacklevel=2)
    return ds


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The state arrays at a result's last committed snapshot, plus ``t`` and ``step``."""
    import zarr

    attrs = read_commit(path)
    slot = attrs.get("checkpoint")
    if slot not in CHECKPOINT_GROUPS:
        raise StoreError(f"{path}: this result has no checkpoint; it cannot be resumed")
    group = zarr.open_group(str(path), mode="r", use_consolidated=True)[slot]
    if int(group.attrs.get("n_committed", group.attrs.get("n_snapshots", -1))) != attrs["n_committed"]:
        raise StoreError(f"{path}: checkpoint '{slot}' is not the one of snapshot {attrs['n_committed']}; "
                         "the store is damaged")
    out: dict[str, Any] = {name: np.asarray(array[...]) for name, array in group.arrays()}
    out["t"] = float(group.attrs["t"])
    out["step"] = int(group.attrs["step"])
    return out


def _snapshots(n: int) -> str:
    return "1 snapshot" if n == 1 else f"{n} snapshots"


def _last_time(ds) -> str:
    return f"{float(ds.time[-1]):g}" if "time" in ds.coords and ds.sizes.get("time") else "none"


def _attr_value(value: Any) -> Any:
    """zarr attrs must be JSON: keep scalars and strings, encode the rest as JSON text."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    return json.dumps(value, default=str)
