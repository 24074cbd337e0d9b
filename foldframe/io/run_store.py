"""`RunWriter`: one run's results as an xarray Dataset in a zarr store, written as snapshots are made.

Layout (dims ``time``, ``vertex``, ``face``, ``corner``, ``xyz``)::

    position(time, vertex, xyz)          mm
    faces(face, corner)                  vertex indices
    area(time)                           mm^2
    gyrification_index(time)             1
    mean_abs_gaussian_curvature(time)    1/mm^2
    mean_curvature(time, vertex)         1/mm
    <plugin reports>(time)               e.g. intracranial_volume from the dynamic skull

Each snapshot is appended along ``time`` (zarr appends whole chunks), so a run
killed at any moment keeps every snapshot written before.  Beside the arrays the
store keeps the full state at the last snapshot in one of two groups,
``checkpoint_a`` and ``checkpoint_b``, written alternately; the root attribute
``checkpoint`` names the last complete one and is set only after it is written,
so a kill during a checkpoint leaves the previous one usable.  ``foldframe run
--resume`` continues from it.  The store is zarr format 2 with consolidated
metadata, which every zarr reader opens without warnings.
"""
from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.core.state import State

CHECKPOINT_GROUPS = ("checkpoint_a", "checkpoint_b")
ZARR_FORMAT = 2

MEASURE_ATTRS = {
    "position": {"units": "mm", "description": "vertex positions"},
    "faces": {"units": "", "description": "vertex indices of each triangle, counter-clockwise from outside"},
    "area": {"units": "mm^2", "description": "total surface area"},
    "gyrification_index": {"units": "1", "description": "3D gyrification index: area / convex hull area"},
    "mean_abs_gaussian_curvature": {"units": "1/mm^2",
                                    "description": "mean over vertices of |angle defect / vertex area|"},
    "mean_curvature": {"units": "1/mm", "description": "signed mean curvature, positive on gyral crowns"},
}


class RunWriter:
    """Writes snapshots of one run to ``path`` (a zarr store folder)."""

    def __init__(self, path: str | Path, attrs: dict[str, Any], overwrite: bool = True,
                 variable_attrs: dict[str, dict[str, str]] | None = None) -> None:
        self.path = Path(path)
        self.variable_attrs = {**MEASURE_ATTRS, **(variable_attrs or {})}
        if self.path.exists():
            if not overwrite:
                raise FoldframeError(f"{self.path}: output exists; use --resume to continue it or choose another --out")
            if not (self.path / "zarr.json").exists() and not (self.path / ".zgroup").exists() and any(self.path.iterdir()):
                raise FoldframeError(f"{self.path}: exists and is not a foldframe result; refusing to overwrite it")
            shutil.rmtree(self.path)
        self.attrs = {k: _attr_value(v) for k, v in attrs.items()}
        self.started = time.perf_counter()
        self.n_written = 0

    @classmethod
    def resume(cls, path: str | Path) -> "RunWriter":
        """Reopen an existing store to append after its last complete snapshot.

        The store is read without its consolidated metadata (which a kill can leave
        stale); the newest complete checkpoint decides how many snapshots are kept.
        """
        import xarray as xr

        path = Path(path)
        if not path.exists():
            raise FoldframeError(f"{path}: no such result to resume")
        slot, n_complete = latest_checkpoint(path)
        truncate_to_snapshots(path, n_complete)
        ds = xr.open_zarr(path)
        writer = cls.__new__(cls)
        writer.path = path
        writer.attrs = dict(ds.attrs)
        writer.attrs.update(checkpoint=slot, n_snapshots=n_complete)
        writer.started = time.perf_counter() - float(ds.attrs.get("wall_time_s", 0.0))
        writer.n_written = n_complete
        writer.variable_attrs = dict(MEASURE_ATTRS)
        ds.close()
        return writer

    def write_snapshot(self, state: State, measures, reports: dict[str, float]) -> None:
        """Append one snapshot (and replace the checkpoint) at ``state.t``."""
        import xarray as xr

        from foldframe.geometry.fold_size import VARIABLE_ATTRS as FOLD_SIZE_ATTRS

        data = {
            "position": (("time", "vertex", "xyz"), state.position[None].copy()),
            "area": (("time",), [measures.area]),
            "gyrification_index": (("time",), [measures.gyrification_index]),
            "mean_abs_gaussian_curvature": (("time",), [measures.mean_abs_gaussian_curvature]),
            "mean_curvature": (("time", "vertex"), measures.mean_curvature[None]),
            **{name: (("time",), [getattr(measures, name)], attrs) for name, attrs in FOLD_SIZE_ATTRS.items()},
        }
        for name, value in reports.items():
            data[name] = (("time",), [float(value)])
        ds = xr.Dataset(data, coords={"time": ("time", [float(state.t)], {"units": "model time"})})
        for name, attrs in self.variable_attrs.items():
            if name in ds:
                ds[name].attrs.update(attrs)
        ds.attrs.update(self.attrs)  # xarray's append rewrites the group attrs: always give them all
        if self.n_written == 0:
            ds["faces"] = (("face", "corner"), state.surface.faces)
            ds["faces"].attrs.update(MEASURE_ATTRS["faces"])
            ds = ds.assign_coords(xyz=("xyz", ["x", "y", "z"]))
            ds.to_zarr(self.path, mode="w", consolidated=True, zarr_format=ZARR_FORMAT)
        else:
            ds.to_zarr(self.path, append_dim="time", consolidated=True)
        self.n_written += 1
        self._write_checkpoint(state)

    def _write_checkpoint(self, state: State) -> None:
        import zarr

        root = zarr.open_group(str(self.path), mode="r+")
        slot = CHECKPOINT_GROUPS[self.n_written % 2]
        group = root.require_group(slot)
        for name, value in state.arrays().items():
            group.create_array(name, data=np.ascontiguousarray(value), overwrite=True)
        group.attrs.update({"t": float(state.t), "step": int(state.step), "n_snapshots": self.n_written})
        # set last: these attrs say the snapshot and its checkpoint are complete
        self._set_attrs(checkpoint=slot, n_snapshots=self.n_written, status="running",
                        wall_time_s=time.perf_counter() - self.started)

    def close(self, status: str = "complete", **attrs: Any) -> None:
        """Record the final status (``complete`` or ``failed: <one line>``) and wall time."""
        if self.n_written == 0:
            return
        self._set_attrs(status=status, wall_time_s=time.perf_counter() - self.started, **attrs)

    def _set_attrs(self, **attrs: Any) -> None:
        import zarr

        self.attrs.update({k: _attr_value(v) for k, v in attrs.items()})
        group = zarr.open_group(str(self.path), mode="r+")
        group.attrs.update(self.attrs)
        zarr.consolidate_metadata(str(self.path))


def latest_checkpoint(path: str | Path) -> tuple[str, int]:
    """The newest complete checkpoint group of a store and how many snapshots it covers."""
    import zarr

    try:
        root = zarr.open_group(str(path), mode="r", use_consolidated=False)
    except Exception as exc:
        raise FoldframeError(f"{path}: not a readable foldframe result ({type(exc).__name__})") from None
    found = []
    for slot in CHECKPOINT_GROUPS:
        if slot in root and "n_snapshots" in root[slot].attrs:  # attrs are written after the arrays
            found.append((int(root[slot].attrs["n_snapshots"]), slot))
    if not found:
        raise FoldframeError(f"{path}: this result has no checkpoint; it cannot be resumed")
    n, slot = max(found)
    return slot, n


def truncate_to_snapshots(path: str | Path, n: int) -> None:
    """Cut every ``time`` array of a store back to its first ``n`` snapshots.

    A run killed in the middle of an append can leave some arrays one snapshot longer
    than others; the ``n_snapshots`` attr, written after the checkpoint, says how many
    are complete.
    """
    import zarr

    for partial in Path(path).rglob("*.partial"):  # a write the kill interrupted
        partial.unlink()
    root = zarr.open_group(str(path), mode="r+", use_consolidated=False)
    for _, array in root.arrays():
        dims = array.attrs.get("_ARRAY_DIMENSIONS", [])
        if dims and dims[0] == "time" and array.shape[0] > n:
            array.resize((n, *array.shape[1:]))
    zarr.consolidate_metadata(str(path))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The state arrays at a result's last snapshot, plus ``t`` and ``step``."""
    import zarr

    slot, _ = latest_checkpoint(path)
    group = zarr.open_group(str(path), mode="r", use_consolidated=False)[slot]
    out: dict[str, Any] = {name: np.asarray(array[...]) for name, array in group.arrays()}
    out.pop("n_snapshots", None)
    out["t"] = float(group.attrs["t"])
    out["step"] = int(group.attrs["step"])
    return out


def _attr_value(value: Any) -> Any:
    """zarr attrs must be JSON: keep scalars and strings, encode the rest as JSON text."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    return json.dumps(value, default=str)
