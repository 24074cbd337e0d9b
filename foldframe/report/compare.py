"""Comparing runs: a table of final measures and the paper's figures for a set of named runs.

``runs`` is always a mapping run name -> result Dataset (the layout of
:mod:`foldframe.io.run_store`); the names label the rows, lines and bars.  ``coords`` maps
run names to their sweep coordinates (e.g. ``{"static-m2": {"skull": "static", "m": 0.002}}``).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.report import figures
from foldframe.report.export import file_part

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

# column -> format of format_table; columns not listed use FALLBACK_FORMAT for numbers
COLUMN_FORMATS = {
    "time": "{:g}",
    "area": "{:.1f}",
    "area_ratio": "{:.3f}",
    "gyrification_index": "{:.3f}",
    "mean_abs_gaussian_curvature": "{:.4f}",
    "integral_abs_gaussian_curvature": "{:.1f}",
    "fold_wavelength": "{:.2f}",
}
# fold-size measures (foldframe.geometry.fold_size); NaN for a result written before they existed
FOLD_SIZE_COLUMNS = ("smoothed_abs_gaussian_curvature", "smoothed_abs_mean_curvature",
                     "integral_abs_gaussian_curvature", "fold_wavelength")
FALLBACK_FORMAT = "{:.4g}"


def final_measures(runs: Mapping[str, xr.Dataset]) -> pd.DataFrame:
    """One row per run (index: run name) with the measures at its last snapshot.

    Columns: ``time`` (model time of the last snapshot), ``area`` (mm^2), ``area_ratio``
    (last area / area at the first snapshot, t = 0), ``gyrification_index`` (1),
    ``mean_abs_gaussian_curvature`` (1/mm^2), the fold-size measures at the default
    smoothing scale (:data:`FOLD_SIZE_COLUMNS`: ``smoothed_abs_gaussian_curvature``
    1/mm^2, ``smoothed_abs_mean_curvature`` 1/mm, ``integral_abs_gaussian_curvature`` 1,
    ``fold_wavelength`` mm; missing for a run that lacks them) and ``status`` (the run's
    status attr, e.g. "complete" or "failed: ...").
    """
    import pandas as pd

    rows = {name: _final_row(ds) for name, ds in runs.items()}
    df = pd.DataFrame.from_dict(rows, orient="index", columns=list(figures.MEASURE_COLUMNS))
    df.index.name = "run"
    return df


def _final_row(ds: xr.Dataset) -> dict[str, Any]:
    area = np.asarray(ds["area"].values, dtype=float)
    return {
        "time": float(ds["time"].values[-1]),
        "area": float(area[-1]),
        "area_ratio": float(area[-1] / area[0]),
        "gyrification_index": float(ds["gyrification_index"].values[-1]),
        "mean_abs_gaussian_curvature": float(ds["mean_abs_gaussian_curvature"].values[-1]),
        **{name: float(ds[name].values[-1]) if name in ds else float("nan") for name in FOLD_SIZE_COLUMNS},
        "status": str(ds.attrs.get("status", "unknown")),
    }


def with_coordinates(df: pd.DataFrame, coords: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """``df`` (indexed by run name) with one column per sweep coordinate, placed first.

    Runs without an entry in ``coords`` get missing values; a ``coords`` entry naming no
    run, or a coordinate named like a measure column, is an error.
    """
    import pandas as pd

    unknown = sorted(set(coords) - set(df.index))
    if unknown:
        raise ValueError(f"coords name runs that are not given: {unknown}; runs are {list(df.index)}")
    table = pd.DataFrame.from_dict({name: dict(c) for name, c in coords.items()}, orient="index")
    clash = sorted(set(table.columns) & set(df.columns))
    if clash:
        raise ValueError(f"coordinate names {clash} clash with measure columns")
    return table.reindex(df.index).join(df)


def format_table(df: pd.DataFrame) -> str:
    """An aligned plain-text table of ``df``: a header line, a rule, one line per row.

    Numbers are right-aligned and formatted per column (:data:`COLUMN_FORMATS`), text is
    left-aligned; the index (run names) is the first column.
    """
    header = [df.index.name or "", *map(str, df.columns)]
    body = [[str(name), *(_cell(column, value) for column, value in row.items())] for name, row in df.iterrows()]
    numeric = [False, *(_is_number(df[c]) for c in df.columns)]
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    lines = [_join(header, widths, numeric), "  ".join("-" * w for w in widths)]
    lines += [_join(line, widths, numeric) for line in body]
    return "\n".join(lines)


def _cell(column: str, value: Any) -> str:
    if isinstance(value, (float, np.floating)) and np.isnan(value):
        return "-"
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return COLUMN_FORMATS.get(column, FALLBACK_FORMAT).format(value)
    return str(value)


def _is_number(series: pd.Series) -> bool:
    import pandas as pd

    return pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)


def _join(cells: list[str], widths: list[int], right: list[bool]) -> str:
    return "  ".join(c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right)).rstrip()


MAX_RUNS_WITH_TIME_SERIES = 6  # more runs than this: snapshots.png shows the final time only


def write_comparison(runs: Mapping[str, xr.Dataset], out_dir: str | Path,
                     coords: Mapping[str, Mapping[str, Any]] | None = None) -> list[Path]:
    """Write the comparison of ``runs`` into ``out_dir`` (created); returns the paths written.

    Files: ``final_measures.csv`` (:func:`final_measures`, with the coordinates when given),
    ``measures.png`` (Figure 4: area and mean |K| against time), ``snapshots.png``
    (Figure 3: curvature-coloured sagittal snapshots) and, when ``coords`` are given, one
    ``gi_bars_<coordinate>.png`` per coordinate that the ones before it do not fix (final GI
    grouped by that coordinate).
    """
    if not runs:
        raise ValueError("write_comparison: no runs given")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = final_measures(runs)
    if coords:
        table = with_coordinates(table, coords)
    table.to_csv(out_dir / "final_measures.csv")
    # a large sweep shows only its final snapshots: 6 times x 21 runs would take half a minute
    final_only = len(runs) > MAX_RUNS_WITH_TIME_SERIES
    last = [float(next(iter(runs.values())).time[-1])] if final_only else None
    written = [out_dir / "final_measures.csv",
               figures.plot_measures_over_time(runs, out_dir / "measures.png"),
               figures.render_snapshot_grid(runs, out_dir / "snapshots.png", times=last)]
    # a coordinate that another one fixes (Table 1's m, Kc, ... fixed by its variant) has no bars of its own
    for name in figures.independent_columns(table, _coordinate_names(coords or {})):
        written.append(figures.plot_gi_bars(table, out_dir / f"gi_bars_{file_part(name)}.png", by=name))
    return written


def _coordinate_names(coords: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Every coordinate name used by any run, in first-seen order."""
    return list(dict.fromkeys(name for c in coords.values() for name in c))
