"""The data of the results page: runs' surfaces and variables quantised into a compact JSON payload.

Positions are stored as 16-bit offsets inside the bounding box of every run and
snapshot (one box, so runs share a scale and a step of ``box / 65535``: 0.6 um
for a 40 mm brain); each per-vertex variable as 16-bit (or 8-bit) steps between
its smallest and largest value over every run and time.  Arrays are
little-endian and base64-encoded.  Two runs quantised on the same grid give
bitwise-equal codes for equal values, so a run's difference with itself is
exactly zero on the page.

Meshes above a vertex limit are decimated for viewing by vertex clustering on
the first snapshot (one representative vertex per grid cell, triangles between
three different cells kept): the same vertices are followed through time, so
the decimated surface still moves with the run.  trimesh's quadric decimation
moves vertices (they no longer follow the run's vertices in time), which is why
the clustering is done here.
"""
from __future__ import annotations

import base64
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.errors import FoldframeError

if TYPE_CHECKING:
    import xarray as xr

#: meshes with more vertices than this are decimated for viewing
DEFAULT_MAX_VERTICES = 40_000
#: scalar measures drawn as time curves (first three always when present)
CURVE_MEASURES = ("gyrification_index", "area", "mean_abs_gaussian_curvature")
#: units and labels of the core's variables, for results whose attrs were dropped when combined
KNOWN = {
    "mean_curvature": ("1/mm", "mean curvature"),
    "gyrification_index": ("1", "gyrification index (3D)"),
    "area": ("mm^2", "area"),
    "mean_abs_gaussian_curvature": ("1/mm^2", "mean |Gaussian curvature|"),
    "intracranial_volume": ("mm^3", "intracranial volume"),
}
#: coordinates of ``run`` that describe a run but do not name it
_RUN_INFO_COORDS = ("run", "status", "n_snapshots", "wall_time_s", "spec")


@dataclass
class ViewData:
    """The payload of a page (``payload``, JSON-ready) and what it says about the runs."""

    payload: dict[str, Any]
    n_runs: int
    n_vertices: int
    n_vertices_original: int

    def to_json(self) -> str:
        return json.dumps(self.payload, separators=(",", ":"))


def b64(array: np.ndarray) -> str:
    """Little-endian bytes of ``array``, base64 text."""
    arr = np.ascontiguousarray(array)
    return base64.b64encode(arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()).decode("ascii")


def quantise(values: np.ndarray, lo: float, hi: float, bits: int = 16) -> np.ndarray:
    """``values`` as unsigned ``bits``-bit steps over ``[lo, hi]`` (NaN -> the top code, which never occurs
    otherwise: the top value maps one step below it)."""
    top = (1 << bits) - 1
    span = hi - lo if hi > lo else 1.0
    codes = np.rint((np.asarray(values, dtype=np.float64) - lo) / span * (top - 1))
    codes = np.where(np.isfinite(codes), np.clip(codes, 0, top - 1), top)
    return codes.astype(np.uint16 if bits == 16 else np.uint8)


def dequantise(codes: np.ndarray, lo: float, hi: float, bits: int = 16) -> np.ndarray:
    """Inverse of :func:`quantise` (the top code -> NaN), float64."""
    top = (1 << bits) - 1
    span = hi - lo if hi > lo else 1.0
    out = lo + codes.astype(np.float64) * (span / (top - 1))
    return np.where(codes == top, np.nan, out)


def cluster_vertices(positions: np.ndarray, faces: np.ndarray, max_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation: (kept vertex indices (k,), new faces (m, 3) into them), k <= max_vertices.

    positions : (n_vertices, 3) mm, the surface the grid is laid on; faces : (n_faces, 3).
    """
    n = len(positions)
    if n <= max_vertices:
        return np.arange(n), np.asarray(faces)
    extent = positions.max(axis=0) - positions.min(axis=0)
    area = float(np.sum(extent[[0, 1, 2]] * extent[[1, 2, 0]])) * 2.0  # box surface, mm^2
    cell = np.sqrt(area / max_vertices)
    while True:
        keys = np.floor((positions - positions.min(axis=0)) / cell).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        if len(first) <= max_vertices:
            break
        cell *= 1.1
    inverse = inverse.reshape(-1)
    tri = inverse[np.asarray(faces)]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = np.unique(tri[keep], axis=0)
    return first, tri


def _label(ds: xr.Dataset, i: int, coord_names: Sequence[str]) -> str:
    parts = [f"{name}={_text(ds[name].values[i])}" for name in coord_names]
    return ", ".join(parts) if parts else str(ds["run"].values[i])


def _text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (float, np.floating)) else str(value)


def as_runs(ds: xr.Dataset) -> xr.Dataset:
    """A Dataset along ``run``: a single run's Dataset gets a ``run`` dimension of one, named by its title."""
    if "run" in ds.dims:
        return ds
    name = str(ds.attrs.get("title", "run"))
    per_run = ds.drop_vars("faces", errors="ignore").expand_dims(run=[name])
    per_run = per_run.assign_coords(status=("run", [str(ds.attrs.get("status", ""))]))
    return per_run.assign(faces=ds["faces"]) if "faces" in ds else per_run


def per_vertex_variables(ds: xr.Dataset) -> list[str]:
    """Data variables with one value per vertex and snapshot (mean curvature first)."""
    names = [n for n, v in ds.data_vars.items() if set(v.dims) == {"run", "time", "vertex"}]
    return sorted(names, key=lambda n: (n != "mean_curvature", n))


def scalar_measures(ds: xr.Dataset) -> list[str]:
    """Data variables with one value per run and snapshot, the curve measures first."""
    names = [n for n, v in ds.data_vars.items() if set(v.dims) == {"run", "time"}]
    return [n for n in CURVE_MEASURES if n in names] + sorted(n for n in names if n not in CURVE_MEASURES)


def _units(ds: xr.Dataset, name: str) -> tuple[str, str]:
    units, label = KNOWN.get(name, ("", name.replace("_", " ")))
    return str(ds[name].attrs.get("units", units)), label


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]


def build_view_data(ds: xr.Dataset, claims: Sequence[Mapping[str, Any]] = (), title: str | None = None,
                    max_vertices: int = DEFAULT_MAX_VERTICES, bits: int = 16) -> ViewData:
    """Quantise a result (one run, or many along ``run``) for the page.

    ds : ``position(run, time, vertex, xyz)`` mm, ``faces(face, corner)``, per-vertex variables
        ``(run, time, vertex)`` (mean curvature 1/mm ...), scalar measures ``(run, time)``;
        a single run's Dataset (no ``run`` dim) works too.
    claims : the verdicts of a hypothesis sweep, each ``{"description", "supported", "lines"}``.
    max_vertices : meshes above this are decimated for viewing (the payload says so).
    bits : 16 or 8, the resolution of per-vertex variables.
    """
    if max_vertices < 4:
        raise FoldframeError(f"view: max_vertices = {max_vertices}; expected at least 4")
    ds = as_runs(ds)
    if "faces" not in ds or "position" not in ds:
        raise FoldframeError("view: the result has no 'position' or 'faces'; is it a foldframe result?")
    if ds["faces"].ndim != 2:
        raise FoldframeError("view: the runs do not share one mesh (faces differ); view them separately")
    coord_names = [c for c, v in ds.coords.items() if v.dims == ("run",) and c not in _RUN_INFO_COORDS]
    positions = np.asarray(ds["position"].values, dtype=np.float64)          # (R, T, V, 3)
    n_runs, n_times, n_original = positions.shape[:3]
    n_valid = [int(np.sum(np.all(np.isfinite(positions[r]), axis=(1, 2)))) for r in range(n_runs)]
    shown = [r for r in range(n_runs) if n_valid[r] > 0]
    if not shown:
        raise FoldframeError("view: none of the runs has a snapshot")
    faces = np.asarray(ds["faces"].values, dtype=np.int64)
    keep, faces = cluster_vertices(positions[shown[0], 0], faces, max_vertices)
    positions = positions[:, :, keep]
    box_lo = np.nanmin(positions[shown].reshape(-1, 3), axis=0)  # every shown run has a finite snapshot
    box_hi = np.nanmax(positions[shown].reshape(-1, 3), axis=0)
    status = ds["status"].values if "status" in ds.coords else [""] * n_runs
    runs = [{"name": str(ds["run"].values[r]), "label": _label(ds, r, coord_names),
             "coords": {c: _text(ds[c].values[r]) for c in coord_names}, "status": str(status[r]),
             "n_valid": n_valid[r],
             "positions": b64(np.stack([quantise(positions[r, ..., k], box_lo[k], box_hi[k]) for k in range(3)],
                                       axis=-1))} for r in shown]
    variables = {name: _vertex_variable(ds, name, keep, shown, bits) for name in per_vertex_variables(ds)}
    scalars = {}
    for name in scalar_measures(ds):
        values = np.asarray(ds[name].values, dtype=np.float64)
        units, label = _units(ds, name)
        scalars[name] = {"units": units, "label": label,
                         "values": [[None if not np.isfinite(v) else float(v) for v in values[r]] for r in shown]}
    n_vertices = len(keep)
    index_dtype = np.uint16 if n_vertices < 65536 else np.uint32
    payload = {
        "title": title or str(ds.attrs.get("title", "foldframe result")),
        "times": [float(t) for t in ds["time"].values],
        "time_units": str(ds["time"].attrs.get("units", "model time")),
        "n_vertices": n_vertices, "n_vertices_original": int(n_original),
        "max_vertices": int(max_vertices), "decimated": bool(n_vertices < n_original),
        "box": [box_lo.tolist(), box_hi.tolist()],
        "faces": b64(faces.astype(index_dtype)), "index_bits": 16 if index_dtype == np.uint16 else 32,
        "runs": runs, "variables": variables, "scalars": scalars,
        "claims": [{"description": str(c["description"]), "supported": bool(c["supported"]),
                    "lines": [str(line) for line in c.get("lines", [])]} for c in claims],
        "skipped_runs": [str(ds["run"].values[r]) for r in range(n_runs) if r not in shown],
        "colormaps": _colormaps(),
    }
    return ViewData(payload, len(shown), n_vertices, int(n_original))


def _vertex_variable(ds: xr.Dataset, name: str, keep: np.ndarray, shown: list[int], bits: int) -> dict[str, Any]:
    """One per-vertex variable of the shown runs at the kept vertices, quantised to ``bits``, with its
    value range, its colour range (symmetric when it changes sign; 1st-99th percentile) and units."""
    values = np.asarray(ds[name].values, dtype=np.float64)[:, :, keep]
    data = _finite(values[shown])
    lo, hi = (float(data.min()), float(data.max())) if data.size else (0.0, 1.0)
    units, label = _units(ds, name)
    signed = lo < 0 < hi
    if not data.size:
        colour = [0.0, 1.0]
    elif signed:
        limit = float(np.percentile(np.abs(data), 99))
        colour = [-limit, limit]
    else:
        colour = [float(np.percentile(data, 1)), float(np.percentile(data, 99))]
    return {"units": units, "label": label, "lo": lo, "hi": hi, "bits": bits, "signed": signed,
            "range": colour, "data": [b64(quantise(values[r], lo, hi, bits)) for r in shown]}


def _colormaps() -> dict[str, list[int]]:
    """256-entry RGB tables (flat uint8 lists) of the page's colour maps, from matplotlib."""
    import matplotlib

    out = {}
    for key, name in (("signed", "coolwarm"), ("unsigned", "viridis"), ("difference", "PuOr_r"),
                      ("distance", "magma_r")):
        table = matplotlib.colormaps[name](np.linspace(0, 1, 256))[:, :3]
        out[key] = np.rint(table * 255).astype(int).reshape(-1).tolist()
    return out
