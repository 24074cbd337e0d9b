"""Exporting a run's snapshots as GIFTI surfaces for other viewers (Connectome Workbench, freeview).

Each snapshot becomes ``<title>_t<time>.gii``: the surface (positions in mm, float32,
triangles) and its signed mean curvature (1/mm, positive on gyral crowns) as a data
array named ``mean_curvature``.  Times are zero-padded to the largest time's integer
digits (``t000``, ``t040``, ``t200``) so the files sort in time order.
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
    available = np.asarray(ds["time"].values, dtype=float)
    chosen = available if times is None else np.asarray(times, dtype=float)
    indices = [_checked_index(available, t) for t in chosen]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = file_part(ds.attrs.get("title", "run"))
    digits = len(str(int(abs(available).max()))) if available.size else 1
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
