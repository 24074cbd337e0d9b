"""The results page of a fit: the target beside the best fit, their distance, the loss over evaluations.

The page is the results page (:mod:`foldframe.report.view`) of two runs, the target and the best
fit, at the times the loss compares them (one camera for both, the time slider over those times),
with its difference view showing the distance between the two surfaces per vertex
(``|x_best - x_target|``, mm, painted on the target; or, given, the distance the loss sees, of the
positions smoothed: it opens on that one), and a fit panel: the loss of every
evaluation in order (by phase, the best so far as a line, the best evaluation marked, the
persistence baseline, the band of the seed noise above the best loss) and the table of the free
parameters (bounds, start, best and its uncertainty) with the baseline and the verdict.

    write_fit_view(record, target, best, "fit.html")

``record`` is the fit's ``fit.json`` as read (:mod:`foldframe.experiments.fit_runner`), ``target``
and ``best`` the two runs' Datasets (the experiments layer opens them: this module reads no store).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.report.view import page_html
from foldframe.report.view_data import DEFAULT_MAX_VERTICES, ViewData, b64, build_view_data, cluster_vertices, quantise

if TYPE_CHECKING:
    import xarray as xr

#: the two runs of the page, in order (the difference view paints the first)
TARGET, BEST = "target", "best fit"


def at_times(ds: xr.Dataset, times: Sequence[float]) -> xr.Dataset:
    """The snapshots of one run at ``times`` (model time; each must be a snapshot, to 1e-6 relative),
    with only what the page draws: positions, faces, per-vertex variables and scalar measures."""
    stamps = np.asarray(ds.time.values, dtype=float)
    picks = []
    for t in times:
        i = int(np.argmin(np.abs(stamps - float(t))))
        if abs(stamps[i] - float(t)) > 1e-6 * max(1.0, abs(float(t))):
            raise FoldframeError(f"fit view: {ds.attrs.get('title', 'a run')} has no snapshot at t = {float(t):g}")
        picks.append(i)
    keep = [n for n, v in ds.data_vars.items() if set(v.dims) <= {"time", "vertex", "xyz"} and "time" in v.dims]
    return ds[keep].isel(time=picks)


def pair_dataset(target: xr.Dataset, best: xr.Dataset, times: Sequence[float]) -> xr.Dataset:
    """The target and the best fit along ``run`` (``"target"``, ``"best fit"``) at ``times``; they
    must share the mesh (the same faces)."""
    import xarray as xr

    faces = np.asarray(target.faces.values)
    if target.sizes["vertex"] != best.sizes["vertex"] or not np.array_equal(faces, np.asarray(best.faces.values)):
        raise FoldframeError("fit view: the target and the best fit do not share the mesh; "
                             "see the fit's figures instead")
    a, b = at_times(target, times), at_times(best, times)
    common = [n for n in a.data_vars if n in b.data_vars]
    pair = xr.concat([a[common], b[common]], dim="run", coords="minimal", compat="override", join="override")
    pair = pair.assign_coords(run=[TARGET, BEST], status=("run", ["complete", "complete"]))
    return pair.assign(faces=(("face", "corner"), faces))


def fit_panel(record: Mapping[str, Any]) -> dict[str, Any]:
    """The fit panel's data (JSON-ready) from a fit's ``fit.json``: every evaluation (number, phase,
    loss or None when its run failed), the parameter table and the summary numbers."""
    summary = record.get("summary") or {}
    table = record.get("fit") or {}
    names = record.get("coords") or {}
    unc = summary.get("uncertainty") or {}
    best = summary.get("best_params") or {}
    bounds, start = table.get("parameters") or {}, table.get("start") or {}
    rows = [{"path": path, "name": names.get(path, path), "low": low, "high": high,
             "start": start.get(path, (low + high) / 2), "best": best.get(path),
             "uncertainty": unc.get(path)} for path, (low, high) in bounds.items()]
    evaluations = [{"n": int(e["index"]) + 1, "phase": str(e["phase"]), "loss": _number(e.get("loss")),
                    "error": e.get("error")} for e in record.get("evaluations", [])]
    numbers = {k: _number(summary.get(k, record.get(k))) for k in
               ("best_loss", "loss_noise", "baseline_loss", "run_wall_time_s")}
    return {"name": str(record.get("name", "")), "rows": rows, "evaluations": evaluations,
            "best_n": None if summary.get("best_index") is None else int(summary["best_index"]) + 1,
            "credited": summary.get("credited"), "stopped": str(summary.get("stopped", "not finished")),
            "n_runs": summary.get("n_runs"), "runs_ran": summary.get("runs_ran"),
            "uncertainty_note": summary.get("uncertainty_note"), **numbers}


def _number(value: Any) -> float | None:
    """A finite float, or None (a failed run's infinite loss, a missing number)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def build_fit_view(record: Mapping[str, Any], target: xr.Dataset, best: xr.Dataset, times: Sequence[float],
                   max_vertices: int = DEFAULT_MAX_VERTICES, loss_distance: np.ndarray | None = None,
                   smooth_mm: float = 0.0) -> ViewData:
    """The page's data: the pair at the compared ``times`` (:func:`pair_dataset`) and the fit panel.

    loss_distance : (n_times, n_vertices) mm, the distance the loss sees per vertex (the positions
        smoothed over ``smooth_mm``), offered in the difference view beside the raw distance
    """
    title = f"fit {record.get('name', '')}: the target and the best fit"
    pair = pair_dataset(target, best, times)
    data = build_view_data(pair, title=title, max_vertices=max_vertices)
    data.payload["fit"] = fit_panel(record)
    data.payload["difference"] = "distance"  # the difference view opens on the surfaces' distance ...
    if loss_distance is not None:
        data.payload["difference"] = "loss"  # ... or on the one the loss sees
        values = np.asarray(loss_distance, dtype=np.float64)
        if values.shape != (len(times), target.sizes["vertex"]):
            raise FoldframeError(f"fit view: loss_distance has shape {values.shape}; expected "
                                 f"({len(times)}, {target.sizes['vertex']})")
        keep, _ = cluster_vertices(np.asarray(pair.position.values[0, 0]), np.asarray(pair.faces.values),
                                   max_vertices)  # the vertices build_view_data kept
        values = values[:, keep]
        hi = float(np.nanmax(values)) if np.isfinite(values).any() else 1.0
        data.payload["loss_distance"] = {"smooth_mm": float(smooth_mm), "lo": 0.0, "hi": hi, "bits": 16,
                                         "data": b64(quantise(values, 0.0, hi))}
    return data


def write_fit_view(record: Mapping[str, Any], target: xr.Dataset, best: xr.Dataset, times: Sequence[float],
                   out: str | Path, max_vertices: int = DEFAULT_MAX_VERTICES, loss_distance: np.ndarray | None = None,
                   smooth_mm: float = 0.0) -> Path:
    """Write the fit's page (one self-contained HTML file) to ``out``; return its path.

    record : the fit's ``fit.json`` as read; target, best : the two runs' Datasets (sharing the mesh,
        ``position (time, vertex, xyz)`` mm); times : the compared model times (snapshots of both);
        loss_distance, smooth_mm : see :func:`build_fit_view`
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = build_fit_view(record, target, best, times, max_vertices, loss_distance, smooth_mm)
    out.write_text(page_html(data), encoding="utf-8")
    return out
