"""Animations of runs: every snapshot a frame, runs side by side, written as GIF or MP4 with imageio.

Frames are drawn with matplotlib (Agg) by :func:`foldframe.report.figures.draw_surface`,
coloured by mean curvature on one symmetric range for every run and time (the 99th
percentile of |H|, as on the results page), and written by imageio: GIF through
Pillow, MP4 (H.264) through the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.report.figures import VIEWS, _matplotlib, draw_surface
from foldframe.report.view_data import as_runs

if TYPE_CHECKING:
    import xarray as xr

FORMATS = (".gif", ".mp4")


def animate(ds: xr.Dataset, out: str | Path, fps: float = 4.0, view: str = "sagittal", variable: str = "mean_curvature",
            panel_inches: float = 3.0, dpi: int = 90, progress: bool = True) -> Path:
    """Write an animation of a result (one run, or runs along ``run`` side by side) to ``out`` (.gif or .mp4).

    ds : ``position(run, time, vertex, xyz)`` mm, ``faces``, ``variable(run, time, vertex)``
        (default mean curvature, 1/mm); a single run's Dataset works too.
    fps : frames (snapshots) per second; view : one of :data:`foldframe.report.figures.VIEWS`.
    Returns ``out``.
    """
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise FoldframeError(f"{out}: animations are written as {' or '.join(FORMATS)}, not {out.suffix or 'no suffix'!r}")
    if view not in VIEWS:
        raise FoldframeError(f"view {view!r}: expected one of {', '.join(VIEWS)}")
    ds = as_runs(ds)
    if variable not in ds:
        raise FoldframeError(f"{variable!r}: no such per-vertex variable in the result")
    frames = list(_frames(ds, variable, view, panel_inches, dpi, progress))
    out.parent.mkdir(parents=True, exist_ok=True)
    _write(out, frames, fps)
    return out


def _frames(ds: xr.Dataset, variable: str, view: str, panel_inches: float, dpi: int, progress: bool):
    """RGB frames (height, width, 3) uint8, one per snapshot."""
    from tqdm.auto import tqdm

    _, plt = _matplotlib()
    positions = np.asarray(ds["position"].values, dtype=float)            # (R, T, V, 3)
    values = np.asarray(ds[variable].values, dtype=float)                 # (R, T, V)
    faces = np.asarray(ds["faces"].values)
    limit = float(np.nanpercentile(np.abs(values), 99)) or 1.0
    names = [_label(ds, r) for r in range(ds.sizes["run"])]
    right, up = VIEWS[view]
    xs, ys = positions @ right, positions @ up
    xlim = (np.nanmin(xs) - 1, np.nanmax(xs) + 1)
    ylim = (np.nanmin(ys) - 1, np.nanmax(ys) + 1)
    n = len(names)
    aspect = (xlim[1] - xlim[0]) / (ylim[1] - ylim[0])
    fig = plt.figure(figsize=(panel_inches * n + 1.4, panel_inches / aspect + 0.8), dpi=dpi)
    width, height = fig.get_size_inches()
    axes = [fig.add_axes([(0.1 + i * panel_inches + 0.05) / width, 0.1 / height, (panel_inches - 0.1) / width,
                          (panel_inches / aspect) / height]) for i in range(n)]
    cax = fig.add_axes([(width - 1.1) / width, 0.25 / height, 0.12 / width, (panel_inches / aspect - 0.3) / height])
    units = ds[variable].attrs.get("units", "1/mm" if variable == "mean_curvature" else "")
    times = ds["time"].values
    try:
        for t in tqdm(range(len(times)), desc="frames", unit="frame", disable=not progress):
            title = fig.suptitle(f"t = {float(times[t]):g} (model time)", y=1 - 0.12 / height, va="top", fontsize=11)
            mappable = None
            for r, ax in enumerate(axes):
                ax.clear()
                if np.all(np.isfinite(positions[r, t])):
                    mappable = draw_surface(ax, positions[r, t], faces, values[r, t], view, vmin=-limit, vmax=limit,
                                            cmap="coolwarm")
                else:
                    ax.axis("off")
                    ax.text(0.5, 0.5, "no snapshot", ha="center", va="center", color="0.5", transform=ax.transAxes)
                ax.set_xlim(*xlim)
                ax.set_ylim(*ylim)
                ax.set_title(names[r], fontsize=9)
            if mappable is not None and t == 0:
                fig.colorbar(mappable, cax=cax, label=f"{variable.replace('_', ' ')} ({units})")
            fig.canvas.draw()
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
            title.remove()
    finally:
        plt.close(fig)


def _label(ds: xr.Dataset, r: int) -> str:
    skip = {"run", "status", "n_snapshots", "wall_time_s", "spec"}
    coords = [c for c, v in ds.coords.items() if v.dims == ("run",) and c not in skip]
    return ", ".join(f"{c}={ds[c].values[r]}" for c in coords) or str(ds["run"].values[r])


def _write(out: Path, frames: list[np.ndarray], fps: float) -> None:
    import imageio.v3 as iio

    if out.suffix.lower() == ".gif":
        iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        return
    even = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]  # H.264 wants even sizes
    import imageio.v2 as iio2

    with iio2.get_writer(out, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=1,
                         ffmpeg_log_level="error", pixelformat="yuv420p") as writer:
        for frame in even:
            writer.append_data(frame)
