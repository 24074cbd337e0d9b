"""Exporting a run's snapshots for other viewers: GIFTI (Connectome Workbench, freeview) and ParaView.

Each snapshot becomes ``<title>_t<time>.gii``: the surface (positions in mm, float32,
triangles) and its signed mean curvature (1/mm, positive on gyral crowns) as a data
array named ``mean_curvature``.  Times are zero-padded to the largest time's integer
digits (``t000``, ``t040``, ``t200``) so the files sort in time order.  :func:`export_shapes` writes the per-vertex
variables of each snapshot as a GIFTI shape file (``.shape.gii``) beside it, and
:func:`export_paraview` a ParaView time series (a ``.vtu`` per snapshot, through
meshio, and a ``.pvd`` collection naming each file's model time).
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.report.figures import snapshot_index
from foldframe.io.surface_files import save_gifti

if TYPE_CHECKING:
    import xarray as xr


def export_gifti(ds: xr.Dataset, out_dir: str | Path, times: Sequence[float] | None = None) -> list[Path]:
    """Write chosen snapshots of a result Dataset as GIFTI files in ``out_dir`` (created).

    ds : a result Dataset (``position(time, vertex, xyz)`` mm, ``faces(face, corner)``,
    ``mean_curvature(time, vertex)`` 1/mm; attr ``title`` names the files).
    times : model times to export (each must be a snapshot time); default every snapshot.
    Returns the paths written, in the order of ``times``.
    """
    available, indices, out_dir, stem, digits = _chosen(ds, out_dir, times)
    faces = np.asarray(ds["faces"].values)
    return [save_gifti(out_dir / f"{stem}_t{time_label(float(available[i]), digits)}.gii",
                       np.asarray(ds["position"][i].values), faces,
                       {"mean_curvature": np.asarray(ds["mean_curvature"][i].values)})
            for i in indices]


def _checked_index(available: np.ndarray, time: float) -> int:
    index = snapshot_index(available, time)
    if index is None:
        listed = ", ".join(f"{t:g}" for t in available)
        raise FoldframeError(f"no snapshot at time {time:g}; the run has times {listed}")
    return index


def time_label(time: float, digits: int = 1) -> str:
    """A snapshot time for a file name: integer part zero-padded to ``digits``, decimals kept (40 -> "040")."""
    whole = f"{abs(time):.6f}".rstrip("0").rstrip(".")
    integer, _, fraction = whole.partition(".")
    return ("-" if time < 0 else "") + integer.zfill(digits) + (f".{fraction}" if fraction else "")


def file_part(text: str) -> str:
    """``text`` made safe for a file name: each run of characters other than A-Z a-z 0-9 . - becomes "_"."""
    return re.sub(r"[^A-Za-z0-9.-]+", "_", str(text)).strip("_") or "run"


# ---------------------------------------------------------------------------------------------
# per-vertex variables as GIFTI shape files, and a ParaView time series
def vertex_variables(ds: xr.Dataset) -> dict[str, tuple[str, ...]]:
    """Per-vertex data variables of a run (name -> dims): ``(time, vertex)`` scalars and
    ``(time, vertex, xyz)`` vectors, ``position`` excepted (it is the points)."""
    out = {}
    for name, var in ds.data_vars.items():
        if name != "position" and var.dims in (("time", "vertex"), ("time", "vertex", "xyz")):
            out[name] = var.dims
    return out


def export_shapes(ds: xr.Dataset, out_dir: str | Path, times: Sequence[float] | None = None) -> list[Path]:
    """Write ``<title>_t<time>.shape.gii`` per snapshot: every per-vertex scalar (mean curvature first,
    1/mm) as a NIFTI_INTENT_SHAPE array named by its variable, the file Workbench and nibabel read as
    a shape (metric) file beside the surface.  Returns the paths written.
    """
    import nibabel as nib

    available, indices, out_dir, stem, digits = _chosen(ds, out_dir, times)
    names = sorted((n for n, dims in vertex_variables(ds).items() if len(dims) == 2),
                   key=lambda n: (n != "mean_curvature", n))
    paths = []
    for i in indices:
        arrays = []
        for name in names:
            da = nib.gifti.GiftiDataArray(np.asarray(ds[name][i].values, dtype=np.float32),
                                          intent="NIFTI_INTENT_SHAPE", datatype="NIFTI_TYPE_FLOAT32")
            da.meta = nib.gifti.GiftiMetaData({"Name": name, "Units": str(ds[name].attrs.get("units", "")),
                                               "Time": f"{float(available[i]):g}"})
            arrays.append(da)
        path = out_dir / f"{stem}_t{time_label(float(available[i]), digits)}.shape.gii"
        nib.save(nib.gifti.GiftiImage(darrays=arrays), str(path))
        paths.append(path)
    return paths


def export_paraview(ds: xr.Dataset, out_dir: str | Path, times: Sequence[float] | None = None) -> Path:
    """Write a ParaView time series through meshio: ``<title>_t<time>.vtu`` per snapshot (triangles,
    points in mm, every per-vertex variable as point data) and ``<title>.pvd`` listing them with their
    model times.  Returns the ``.pvd`` path (open it in ParaView to play the run).
    """
    import xml.etree.ElementTree as ET

    import meshio

    available, indices, out_dir, stem, digits = _chosen(ds, out_dir, times)
    faces = np.asarray(ds["faces"].values, dtype=np.int64)
    variables = vertex_variables(ds)
    collection = ET.Element("VTKFile", type="Collection", version="0.1")
    datasets = ET.SubElement(collection, "Collection")
    for i in indices:
        name = f"{stem}_t{time_label(float(available[i]), digits)}.vtu"
        point_data = {v: np.asarray(ds[v][i].values, dtype=np.float64) for v in variables}
        mesh = meshio.Mesh(np.asarray(ds["position"][i].values, dtype=np.float64), [("triangle", faces)],
                           point_data=point_data)
        meshio.write(out_dir / name, mesh, file_format="vtu")
        ET.SubElement(datasets, "DataSet", timestep=f"{float(available[i]):g}", group="", part="0", file=name)
    pvd = out_dir / f"{stem}.pvd"
    ET.ElementTree(collection).write(pvd, xml_declaration=True, encoding="utf-8")
    return pvd


def _chosen(ds: xr.Dataset, out_dir: str | Path, times: Sequence[float] | None):
    """(snapshot times, chosen indices, created out_dir, file stem, time digits) of an export."""
    available = np.asarray(ds["time"].values, dtype=float)
    chosen = available if times is None else np.asarray(times, dtype=float)
    indices = [_checked_index(available, t) for t in chosen]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = file_part(ds.attrs.get("title", "run"))
    digits = len(str(int(abs(available).max()))) if available.size else 1
    return available, indices, out_dir, stem, digits
