"""Figures, made headless with matplotlib (Agg): surface renders and the paper's plots.

Surfaces are drawn by projecting the triangles onto the view plane and painting
them back to front with a 2D ``PolyCollection`` (flat-shaded by the light
direction, coloured by a per-vertex value).  That is far faster than
``mplot3d``'s ``plot_trisurf`` on 20k triangles and looks the same for a closed
surface seen from outside; we wrote it ourselves for that reason.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

# view name -> (right, up) world axes (RAS) of the image; right x up points towards the viewer
VIEWS = {
    # the paper's figures: from the left (-x), anterior on the left, superior up
    "sagittal": (np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])),
    "sagittal-right": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])),  # from the right (+x)
    "axial": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),      # from above
    "coronal": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),    # from behind
}
PAPER_CURVATURE_RANGE = (-0.6, 0.8)  # the paper's colour bar for mean curvature, 1/mm
PAPER_SNAPSHOT_TIMES = (0.0, 40.0, 80.0, 120.0, 160.0, 200.0)  # Figure 3's columns, paper iterations
MAX_SNAPSHOT_COLUMNS = 6
CURVATURE_LABEL = "mean curvature (1/mm)"
TIME_LABEL = "time (paper iterations)"
# render_snapshot_grid's margins around the cells: row labels (left), colour bar (right), column titles, bottom
GRID_MARGINS_INCHES = {"label": 0.45, "colorbar": 0.95, "title": 0.35, "bottom": 0.08}
# columns of foldframe.report.compare.final_measures: measures, not sweep coordinates
MEASURE_COLUMNS = ("time", "area", "area_ratio", "gyrification_index", "mean_abs_gaussian_curvature",
                   "smoothed_abs_gaussian_curvature", "smoothed_abs_mean_curvature",
                   "integral_abs_gaussian_curvature", "fold_wavelength", "status")


def _matplotlib():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return matplotlib, plt


def draw_surface(ax, positions: np.ndarray, faces: np.ndarray, values: np.ndarray | None = None,
                 view: str = "sagittal", vmin: float = PAPER_CURVATURE_RANGE[0],
                 vmax: float = PAPER_CURVATURE_RANGE[1], cmap: str = "jet"):
    """Paint a surface into a matplotlib Axes; returns the ScalarMappable for a colour bar.

    positions : (n_vertices, 3) mm; faces : (n_faces, 3); values : (n_vertices,) per-vertex
    colour values (e.g. mean curvature, 1/mm) or None for plain grey.
    """
    matplotlib, _ = _matplotlib()
    from matplotlib.collections import PolyCollection

    right, up = VIEWS[view]
    toward_viewer = np.cross(right, up)
    tri = positions[faces]                                   # (F, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    facing = normals @ toward_viewer
    keep = facing > 0
    depth = (tri[keep].mean(axis=1) @ toward_viewer)
    order = np.argsort(depth)
    kept = np.flatnonzero(keep)[order]
    xy = np.stack([tri[kept] @ right, tri[kept] @ up], axis=-1)
    light = 0.35 + 0.65 * np.clip(facing[kept], 0.0, 1.0)
    norm = matplotlib.colors.Normalize(vmin=vmin, vmax=vmax)
    cm = matplotlib.colormaps[cmap]
    if values is None:
        rgb = np.full((len(kept), 3), 0.8)
    else:
        rgb = cm(norm(values[faces[kept]].mean(axis=1)))[:, :3]
    colors = np.clip(rgb * light[:, None], 0, 1)
    ax.add_collection(PolyCollection(xy, facecolors=colors, edgecolors="none", antialiased=False))
    ax.set_xlim(xy[..., 0].min() - 1, xy[..., 0].max() + 1)
    ax.set_ylim(xy[..., 1].min() - 1, xy[..., 1].max() + 1)
    ax.set_aspect("equal")
    ax.axis("off")
    return matplotlib.cm.ScalarMappable(norm=norm, cmap=cm)


def render_surface(path: str | Path, positions: np.ndarray, faces: np.ndarray,
                   values: np.ndarray | None = None, view: str = "sagittal", title: str = "",
                   colorbar_label: str = "mean curvature (1/mm)") -> Path:
    """Write a PNG of one surface, coloured by ``values`` in the paper's range (-0.6..0.8)."""
    _, plt = _matplotlib()
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    mappable = draw_surface(ax, positions, faces, values, view)
    if values is not None:
        fig.colorbar(mappable, ax=ax, shrink=0.7, label=colorbar_label)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


# --------------------------------------------------------------------------
# snapshot times
# --------------------------------------------------------------------------


def snapshot_index(times: np.ndarray, time: float) -> int | None:
    """Index of ``time`` in a run's snapshot ``times`` (model time), or None if it has none there.

    Times match to 1e-6 of the largest time's magnitude (or 1e-9), so 40 matches 40.000000001.
    """
    times = np.asarray(times, dtype=float)
    if times.size == 0:
        return None
    tolerance = max(1e-9, 1e-6 * float(np.abs(times).max()))
    nearest = int(np.argmin(np.abs(times - time)))
    return nearest if abs(times[nearest] - time) <= tolerance else None


def default_snapshot_times(times: np.ndarray, n_max: int = MAX_SNAPSHOT_COLUMNS) -> list[float]:
    """Figure 3's times (0, 40, ..., 200) among ``times``; if fewer than two, up to ``n_max`` evenly spaced.

    times : (n,) snapshot times, model time (one unit = one paper iteration).
    """
    times = np.unique(np.asarray(times, dtype=float))
    paper = [t for t in PAPER_SNAPSHOT_TIMES if snapshot_index(times, t) is not None]
    if len(paper) >= 2:
        return paper
    picks = np.unique(np.linspace(0, len(times) - 1, min(n_max, len(times))).round().astype(int))
    return [float(times[i]) for i in picks]


# --------------------------------------------------------------------------
# Figure 4: measures over time
# --------------------------------------------------------------------------


def plot_measures_over_time(runs: Mapping[str, xr.Dataset], path: str | Path) -> Path:
    """Write the paper's Figure 4: (a) total area and (b) mean |Gaussian curvature| against time.

    runs : run name -> result Dataset (``area(time)`` mm^2,
    ``mean_abs_gaussian_curvature(time)`` 1/mm^2); one line per run, labelled by its name.
    """
    _require_runs(runs)
    _, plt = _matplotlib()
    fig, (ax_area, ax_k) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    for name, ds in runs.items():
        time = np.asarray(ds["time"].values, dtype=float)
        ax_area.plot(time, np.asarray(ds["area"].values), marker=".", label=name)
        ax_k.plot(time, np.asarray(ds["mean_abs_gaussian_curvature"].values), marker=".", label=name)
    _label_axes(ax_area, "(a) total cortical area", "total area (mm$^2$)")
    _label_axes(ax_k, "(b) average absolute Gaussian curvature", "mean |Gaussian curvature| (1/mm$^2$)")
    ax_area.legend(title="run")
    fig.tight_layout()
    return _save(fig, path)


def _require_runs(runs: Mapping[str, xr.Dataset]) -> None:
    if not runs:
        raise ValueError("no runs given to plot")


def _label_axes(ax, title: str, ylabel: str) -> None:
    ax.set_title(title)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _save(fig, path: str | Path) -> Path:
    """Save and close a figure; returns the path."""
    _, plt = _matplotlib()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------
# Figure 3: snapshot grid
# --------------------------------------------------------------------------


def render_snapshot_grid(runs: Mapping[str, xr.Dataset], path: str | Path, times: Sequence[float] | None = None,
                         view: str = "sagittal", cell_inches: float = 2.4, dpi: int = 110) -> Path:
    """Write the paper's Figure 3: rows = runs, columns = snapshot times, coloured by mean curvature.

    runs : run name -> result Dataset (``position(time, vertex, xyz)`` mm, ``faces(face, corner)``,
    ``mean_curvature(time, vertex)`` 1/mm).  times : model times of the columns; by default
    Figure 3's 0, 40, ..., 200 found in the runs, else up to six evenly spaced.  Every cell uses
    the same scale (so growth shows) and the paper's colour range -0.6..0.8 1/mm, with one
    shared colour bar.  A run without a snapshot at a column's time gets an empty cell.
    """
    _require_runs(runs)
    _, plt = _matplotlib()
    if times is None:
        times = default_snapshot_times(np.concatenate([np.asarray(ds["time"].values, float) for ds in runs.values()]))
    times = [float(t) for t in times]
    cells = {(r, c): _cell_surface(ds, t) for r, ds in enumerate(runs.values()) for c, t in enumerate(times)}
    xlim, ylim = _view_limits([cell[0] for cell in cells.values() if cell is not None], view)
    fig, axes, cax = _grid_figure(len(runs), len(times), (xlim[1] - xlim[0]) / (ylim[1] - ylim[0]), cell_inches, dpi)
    mappable = None
    for (r, c), cell in cells.items():
        ax = axes[r][c]
        if cell is None:
            ax.axis("off")
            ax.text(0.5, 0.5, "no snapshot", ha="center", va="center", color="0.5", transform=ax.transAxes)
        else:
            mappable = draw_surface(ax, cell[0], cell[1], cell[2], view)
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
    _label_grid(axes, list(runs), times)
    if mappable is not None:
        fig.colorbar(mappable, cax=cax, label=CURVATURE_LABEL)
    return _save(fig, path)


def _cell_surface(ds: xr.Dataset, time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(positions (n_v, 3) mm, faces (n_f, 3), mean curvature (n_v,) 1/mm) of one snapshot, or None."""
    i = snapshot_index(ds["time"].values, time)
    if i is None:
        return None
    return (np.asarray(ds["position"][i].values, dtype=float), np.asarray(ds["faces"].values),
            np.asarray(ds["mean_curvature"][i].values, dtype=float))


def _view_limits(position_sets: Sequence[np.ndarray], view: str, margin: float = 1.0):
    """Shared (xlim, ylim) in mm of all surfaces projected on the view plane, with ``margin`` mm."""
    right, up = VIEWS[view]
    if not position_sets:
        return (0.0, 1.0), (0.0, 1.0)
    xs = np.concatenate([p @ right for p in position_sets])
    ys = np.concatenate([p @ up for p in position_sets])
    return (xs.min() - margin, xs.max() + margin), (ys.min() - margin, ys.max() + margin)


def _grid_figure(n_rows: int, n_cols: int, aspect: float, cell_inches: float, dpi: int):
    """A figure of n_rows x n_cols cells of width/height ``aspect``, with room for row labels and a colour bar.

    Returns (figure, axes[row][col], colour bar axes); the margins are :data:`GRID_MARGINS_INCHES`.
    """
    _, plt = _matplotlib()
    m = GRID_MARGINS_INCHES
    cell_w, cell_h = cell_inches, cell_inches / aspect
    width = m["label"] + n_cols * cell_w + m["colorbar"]
    height = m["title"] + n_rows * cell_h + m["bottom"]
    fig = plt.figure(figsize=(width, height), dpi=dpi)
    axes = [[fig.add_axes([(m["label"] + c * cell_w) / width, 1 - (m["title"] + (r + 1) * cell_h) / height,
                           cell_w / width, cell_h / height]) for c in range(n_cols)] for r in range(n_rows)]
    bar_h = min(n_rows * cell_h * 0.8, 3.2)
    bar_bottom = (m["bottom"] + n_rows * cell_h / 2 - bar_h / 2) / height
    cax = fig.add_axes([(width - m["colorbar"] + 0.12) / width, bar_bottom, 0.15 / width, bar_h / height])
    return fig, axes, cax


def _label_grid(axes, row_names: Sequence[str], times: Sequence[float]) -> None:
    """Run names beside the rows, ``t = <time>`` above the columns."""
    for c, t in enumerate(times):
        axes[0][c].set_title(f"t = {t:g}", fontsize=10)
    for r, name in enumerate(row_names):
        axes[r][0].text(-0.04, 0.5, name, rotation=90, ha="right", va="center", fontsize=10,
                        transform=axes[r][0].transAxes)


# --------------------------------------------------------------------------
# Table 1: GI bars
# --------------------------------------------------------------------------


def plot_gi_bars(table: pd.DataFrame | Mapping[str, Mapping[str, Any]], path: str | Path, by: str,
                 value: str = "gyrification_index") -> Path:
    """Write a bar chart of the final 3D GI per run, grouped by the sweep coordinate ``by``.

    table : pandas DataFrame (one row per run) or a mapping run name -> {column: value}, with
    a ``value`` column (GI, area / hull area, dimensionless) and one column per coordinate.
    The values of ``by`` go along the x axis; the other coordinate columns (every column
    other than ``value`` and :data:`MEASURE_COLUMNS`) pick one bar colour per combination.
    Bars rise from GI = 1 (a convex surface) and carry their value; runs whose ``status``
    is not "complete" are hatched.
    """
    _, plt = _matplotlib()
    df = _as_frame(table)
    if by not in df.columns or value not in df.columns:
        raise ValueError(f"plot_gi_bars: needs columns {by!r} and {value!r}; the table has {list(df.columns)}")
    df = df[df[by].notna()]
    groups = list(dict.fromkeys(df[by].tolist()))
    hues = _hue_labels(df, by, value)
    hue_names = list(dict.fromkeys(hues))
    any_failed = bool(_failed(df).any())
    entries = len([h for h in hue_names if h]) + int(any_failed)
    # the legend goes below the axes (a line per entry), so that it never covers a bar or its value
    fig, ax = plt.subplots(figsize=(max(5.0, 1.5 + 0.5 * len(groups) * len(hue_names)), 4.2 + 0.18 * entries),
                           dpi=110)
    width = 0.8 / max(1, len(hue_names))
    for k, hue in enumerate(hue_names):
        rows = df[[h == hue for h in hues]]
        x = np.array([groups.index(g) for g in rows[by]]) - 0.4 + (k + 0.5) * width
        _draw_bars(ax, x, rows[value].to_numpy(dtype=float), width, f"C{k}", hue, _failed(rows))
    ax.set_xticks(range(len(groups)), [str(g) for g in groups])
    ax.set_xlabel(by)
    ax.set_ylabel("3D gyrification index (area / hull area)")
    ax.set_ylim(*_gi_limits(df[value].to_numpy(dtype=float)))
    ax.axhline(1.0, color="0.3", lw=0.8)
    ax.set_title(f"final gyrification index by {by}")
    _gi_legend(ax, any_failed)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def _draw_bars(ax, x: np.ndarray, gi: np.ndarray, width: float, colour: str, label: str,
               failed: np.ndarray) -> None:
    """Bars from GI = 1 to ``gi`` at ``x``, each labelled with its value (3 decimals, as Table 1)."""
    bars = ax.bar(x, gi - 1.0, width * 0.95, bottom=1.0, color=colour, label=label or None)
    for bar, g, is_failed in zip(bars, gi, failed):
        if is_failed:
            bar.set_hatch("//")
        ax.annotate(f"{g:.3f}", (bar.get_x() + bar.get_width() / 2, max(g, 1.0)), ha="center", va="bottom",
                    fontsize=8)


def _gi_legend(ax, any_failed: bool) -> None:
    """A legend of the bar colours (if they are labelled), plus the hatch when some run did not complete."""
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    if any_failed:
        handles.append(Patch(facecolor="white", edgecolor="0.2", hatch="//"))
        labels.append("run not complete")
    if handles:
        ax.legend(handles, labels, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)


def _failed(rows: pd.DataFrame) -> np.ndarray:
    """(n_rows,) bool: the run's status is known and is not "complete"."""
    if "status" not in rows.columns:
        return np.zeros(len(rows), dtype=bool)
    return np.array([str(s) != "complete" for s in rows["status"]])


def _gi_limits(gi: np.ndarray) -> tuple[float, float]:
    """y limits showing every GI with room for the value labels above the bars."""
    finite = gi[np.isfinite(gi)]
    low = min(1.0, float(finite.min())) if finite.size else 1.0
    high = max(1.0, float(finite.max())) if finite.size else 1.1
    return low - 0.01 * max(high - low, 0.1), high + 0.15 * max(high - low, 0.05)


def _as_frame(table: pd.DataFrame | Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """A DataFrame from a DataFrame or a mapping run name -> {column: value}."""
    import pandas as pd

    if isinstance(table, pd.DataFrame):
        return table
    return pd.DataFrame.from_dict({name: dict(row) for name, row in table.items()}, orient="index")


def _hue_labels(df: pd.DataFrame, by: str, value: str) -> list[str]:
    """One label per row naming its other coordinates, e.g. "m=0.004, Kc=4" ("" if there are none):
    only those that ``by`` and the ones named before them leave free (Table 1's variant fixes its
    m, Kc, Kb, ...: grouped by skull mode its bars are labelled "variant=b", not by all seven)."""
    others = [c for c in df.columns if c not in (by, value) and c not in MEASURE_COLUMNS]
    named = independent_columns(df, others, given=(by,))
    return [", ".join(f"{c}={row[c]}" for c in named) for _, row in df.iterrows()]


def independent_columns(df: pd.DataFrame, columns: Sequence[str], given: Sequence[str] = ()) -> list[str]:
    """``columns``, in order, that are not a function of ``given`` and of the ones kept before
    them (a column with one value per combination of those is said by them already)."""
    kept = list(given)
    free = []
    for column in columns:
        if kept:
            key = df[kept].astype(str).agg("|".join, axis=1)
            varies = bool((df[column].astype(str).groupby(key).nunique() > 1).any())
        else:
            varies = df[column].astype(str).nunique() > 1
        if varies:
            kept.append(column)
            free.append(column)
    return free
