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
store keeps ``checkpoint.npz``, the full state at the last snapshot, replaced
atomically, from which ``foldframe run --resume`` continues.
"""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.state import State

CHECKPOINT = "checkpoint.npz"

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

    def __init__(self, path: str | Path, attrs: dict[str, Any], overwrite: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise FoldframeError(f"{self.path}: output exists; use --resume to continue it or choose another --out")
            if not (self.path / "zarr.json").exists() and not (self.path / ".zgroup").exists() and any(self.path.iterdir()):
                raise FoldframeError(f"{self.path}: exists and is not a foldframe result; refusing to overwrite it")
            shutil.rmtree(self.path)
        self.attrs = {k: _attr_value(v) for k, v in attrs.items()}
        self.started = time.perf_counter()
        self.n_written = 0
        self._resumed = False

    @classmethod
    def resume(cls, path: str | Path) -> "RunWriter":
        """Reopen an existing store to append after its last snapshot."""
        import xarray as xr

        path = Path(path)
        if not (path / CHECKPOINT).exists():
            raise FoldframeError(f"{path}: no {CHECKPOINT} in this result; it cannot be resumed")
        ds = xr.open_zarr(path)
        writer = cls.__new__(cls)
        writer.path = path
        writer.attrs = dict(ds.attrs)
        writer.started = time.perf_counter() - float(ds.attrs.get("wall_time_s", 0.0))
        writer.n_written = ds.sizes["time"]
        writer._resumed = True
        ds.close()
        return writer

    def write_snapshot(self, state: State, measures, reports: dict[str, float]) -> None:
        """Append one snapshot (and replace the checkpoint) at ``state.t``."""
        import xarray as xr

        data = {
            "position": (("time", "vertex", "xyz"), state.position[None].copy()),
            "area": (("time",), [measures.area]),
            "gyrification_index": (("time",), [measures.gyrification_index]),
            "mean_abs_gaussian_curvature": (("time",), [measures.mean_abs_gaussian_curvature]),
            "mean_curvature": (("time", "vertex"), measures.mean_curvature[None]),
        }
        for name, value in reports.items():
            data[name] = (("time",), [float(value)])
        ds = xr.Dataset(data, coords={"time": ("time", [float(state.t)], {"units": "model time"})})
        for name, attrs in MEASURE_ATTRS.items():
            if name in ds:
                ds[name].attrs.update(attrs)
        if self.n_written == 0:
            ds["faces"] = (("face", "corner"), state.surface.faces)
            ds["faces"].attrs.update(MEASURE_ATTRS["faces"])
            ds = ds.assign_coords(xyz=("xyz", ["x", "y", "z"]))
            ds.attrs.update(self.attrs)
            ds.attrs["status"] = "running"
            ds.to_zarr(self.path, mode="w", consolidated=False)
        else:
            ds.to_zarr(self.path, append_dim="time", consolidated=False)
        self.n_written += 1
        self._write_checkpoint(state)
        self._set_attrs(status="running", wall_time_s=time.perf_counter() - self.started, n_snapshots=self.n_written)

    def _write_checkpoint(self, state: State) -> None:
        tmp = self.path / (CHECKPOINT + ".tmp.npz")
        np.savez(tmp, t=state.t, step=state.step, **state.arrays())
        os.replace(tmp, self.path / CHECKPOINT)

    def close(self, status: str = "complete", **attrs: Any) -> None:
        """Record the final status (``complete`` or ``failed: <one line>``) and wall time."""
        if self.n_written == 0:
            return
        self._set_attrs(status=status, wall_time_s=time.perf_counter() - self.started, **attrs)

    def _set_attrs(self, **attrs: Any) -> None:
        import zarr

        group = zarr.open_group(str(self.path), mode="r+")
        group.attrs.update({k: _attr_value(v) for k, v in attrs.items()})


def load_checkpoint(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a result's checkpoint (the state at its last snapshot)."""
    with np.load(Path(path) / CHECKPOINT) as data:
        return {k: data[k] for k in data.files}


def _attr_value(value: Any) -> Any:
    """zarr attrs must be JSON: keep scalars and strings, encode the rest as JSON text."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    return json.dumps(value, default=str)
