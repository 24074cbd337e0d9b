"""Figures: the paper's Figure 3 (snapshot grid), Figure 4 (measures over time) and GI bars.

The runs here are icospheres whose radius grows between snapshots, stored in the layout
foldframe.io.run_store writes, with the measures computed by foldframe.geometry.measures.  Every PNG is
read back and must have the expected pixel size and visible content (not a blank canvas).
"""
from __future__ import annotations

import time as clock

import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh
import xarray as xr

from foldframe.report import figures
from foldframe.geometry.snapshot_measures import measure_snapshot

DPI = 110


def sphere_run(radii=(10.0, 11.0, 12.0), times=(0.0, 40.0, 80.0), subdivisions: int = 3,
               title: str = "sphere", status: str = "complete") -> xr.Dataset:
    """A run Dataset (foldframe.io.run_store's layout) of a bumpy sphere growing through ``radii`` (mm).

    The bump (radius x (1 + 0.15 u_x^2)) varies the curvature without changing the sphere's
    extent in y and z, so a sagittal cell is exactly square.
    """
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    positions = [r * u * (1.0 + 0.15 * u[:, :1] ** 2) for r in radii]
    m = [measure_snapshot(p, faces) for p in positions]
    return xr.Dataset(
        {
            "position": (("time", "vertex", "xyz"), np.stack(positions)),
            "faces": (("face", "corner"), faces),
            "area": (("time",), [x.area for x in m]),
            "gyrification_index": (("time",), [x.gyrification_index for x in m]),
            "mean_abs_gaussian_curvature": (("time",), [x.mean_abs_gaussian_curvature for x in m]),
            "mean_curvature": (("time", "vertex"), np.stack([x.mean_curvature for x in m])),
        },
        coords={"time": ("time", np.asarray(times, dtype=float)), "xyz": ("xyz", ["x", "y", "z"])},
        attrs={"title": title, "status": status, "seed": 0},
    )


def read_png(path) -> np.ndarray:
    """(height, width, 3) RGB floats in 0..1."""
    return mpimg.imread(path)[..., :3]


def assert_not_blank(image: np.ndarray, min_std: float = 0.05, min_colours: int = 50) -> None:
    assert image.std() > min_std
    assert len(np.unique((image * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)) > min_colours


def saturation(rgb: np.ndarray) -> np.ndarray:
    return rgb.max(axis=-1) - rgb.min(axis=-1)


def has_colour(image: np.ndarray, colour: str, tolerance: float = 0.02) -> bool:
    """Whether some pixel has (nearly) the matplotlib colour ``colour``."""
    from matplotlib.colors import to_rgb

    return bool((np.abs(image - np.asarray(to_rgb(colour))).max(axis=-1) < tolerance).any())


@pytest.fixture
def runs():
    return {"static": sphere_run(), "none": sphere_run(radii=(10.0, 10.5, 11.0))}


# --------------------------------------------------------------------------
# Figure 4
# --------------------------------------------------------------------------


def test_measures_over_time_draws_one_line_per_run_in_both_panels(runs, tmp_path):
    path = figures.plot_measures_over_time(runs, tmp_path / "measures.png")
    image = read_png(path)
    assert image.shape[:2] == (round(4.2 * DPI), round(11 * DPI))
    assert_not_blank(image)
    half = image.shape[1] // 2
    for panel in (image[:, :half], image[:, half:]):
        assert has_colour(panel, "C0") and has_colour(panel, "C1")  # both runs' lines in each panel


# --------------------------------------------------------------------------
# Figure 3
# --------------------------------------------------------------------------


def expected_grid_pixels(n_rows: int, n_cols: int, cell: float) -> tuple[int, int]:
    """(height, width) in pixels of a grid of square cells ``cell`` inches wide."""
    m = figures.GRID_MARGINS_INCHES
    return (round((m["title"] + n_rows * cell + m["bottom"]) * DPI),
            round((m["label"] + n_cols * cell + m["colorbar"]) * DPI))


def cell_centre(row: int, col: int, cell: float) -> tuple[int, int]:
    """(y, x) pixel of the centre of a cell of the grid."""
    m = figures.GRID_MARGINS_INCHES
    return int((m["title"] + (row + 0.5) * cell) * DPI), int((m["label"] + (col + 0.5) * cell) * DPI)


def test_snapshot_grid_has_a_coloured_surface_in_every_cell(runs, tmp_path):
    cell = 2.0
    path = figures.render_snapshot_grid(runs, tmp_path / "grid.png", cell_inches=cell, dpi=DPI)
    image = read_png(path)
    assert image.shape[:2] == expected_grid_pixels(2, 3, cell)
    assert_not_blank(image)
    for row in range(2):
        for col in range(3):
            y, x = cell_centre(row, col, cell)
            assert saturation(image[y - 3:y + 4, x - 3:x + 4]).min() > 0.2, (row, col)


def test_snapshot_grid_shows_growth_on_one_scale(tmp_path):
    cell = 2.0
    path = figures.render_snapshot_grid({"grows": sphere_run(radii=(6.0, 9.0, 12.0))}, tmp_path / "grid.png",
                                        cell_inches=cell, dpi=DPI)
    image = read_png(path)
    y, _ = cell_centre(0, 0, cell)
    widths = []
    for col in range(3):
        _, x = cell_centre(0, col, cell)
        half = int(cell * DPI / 2)
        widths.append(int((saturation(image[y, x - half:x + half]) > 0.2).sum()))
    assert widths[0] < widths[1] < widths[2]
    assert widths[0] / widths[2] == pytest.approx(6.0 / 12.0, abs=0.06)


def test_snapshot_grid_leaves_a_cell_empty_where_a_run_has_no_snapshot(tmp_path):
    cell = 2.0
    runs = {"long": sphere_run(), "short": sphere_run(radii=(10.0, 11.0), times=(0.0, 40.0))}
    image = read_png(figures.render_snapshot_grid(runs, tmp_path / "grid.png", cell_inches=cell, dpi=DPI))
    y, x = cell_centre(1, 2, cell)
    assert saturation(image[y - 3:y + 4, x - 3:x + 4]).max() < 0.05  # "no snapshot": grey text on white
    y, x = cell_centre(0, 2, cell)
    assert saturation(image[y - 3:y + 4, x - 3:x + 4]).min() > 0.2


def test_snapshot_grid_takes_explicit_times(runs, tmp_path):
    cell = 2.0
    path = figures.render_snapshot_grid(runs, tmp_path / "grid.png", times=[80.0], cell_inches=cell, dpi=DPI)
    assert read_png(path).shape[:2] == expected_grid_pixels(2, 1, cell)


def test_a_20k_triangle_cell_renders_in_well_under_a_second(tmp_path):
    run = sphere_run(radii=(10.0,), times=(0.0,), subdivisions=5)
    assert run.sizes["face"] == 20480
    figures.render_snapshot_grid({"warm-up": sphere_run(radii=(10.0,), times=(0.0,))}, tmp_path / "w.png")
    start = clock.perf_counter()
    figures.render_snapshot_grid({"big": run}, tmp_path / "big.png")
    elapsed = clock.perf_counter() - start
    assert elapsed < 2.0  # measured about 0.2 s; the bound leaves room for a loaded machine
    assert_not_blank(read_png(tmp_path / "big.png"))


def test_sagittal_view_puts_anterior_on_the_left_as_the_paper(tmp_path):
    run = sphere_run(radii=(10.0,), times=(0.0,))
    anterior = run.position.values[0, :, 1]  # y, mm: the colour rises towards anterior
    run["mean_curvature"] = (("time", "vertex"), (anterior / 10.0 * 0.7 + 0.1)[None])
    cell = 2.0
    image = read_png(figures.render_snapshot_grid({"y": run}, tmp_path / "y.png", cell_inches=cell, dpi=DPI))
    y, x = cell_centre(0, 0, cell)
    offset = int(0.3 * cell * DPI)
    left, right = image[y, x - offset], image[y, x + offset]
    assert left[0] > left[2] and right[2] > right[0]  # red (high, anterior) on the left, blue on the right


@pytest.mark.parametrize("times, expected", [
    (np.arange(0.0, 201.0, 10.0), [0.0, 40.0, 80.0, 120.0, 160.0, 200.0]),
    (np.arange(0.0, 101.0, 10.0), [0.0, 40.0, 80.0]),
    (np.array([0.0, 1.0, 2.0]), [0.0, 1.0, 2.0]),
    (np.arange(0.0, 11.0), [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]),
])
def test_default_snapshot_times_are_the_papers_where_they_exist(times, expected):
    assert figures.default_snapshot_times(times) == pytest.approx(expected)


def test_snapshot_index_matches_within_rounding():
    times = np.array([0.0, 40.000000001, 80.0])
    assert figures.snapshot_index(times, 40.0) == 1
    assert figures.snapshot_index(times, 41.0) is None


# --------------------------------------------------------------------------
# GI bars
# --------------------------------------------------------------------------


def gi_table():
    import pandas as pd

    rows = [("static", 0.002, 1.19), ("none", 0.002, 1.11), ("dynamic", 0.002, 1.18),
            ("static", 0.004, 1.30), ("none", 0.004, 1.17), ("dynamic", 0.004, 1.32)]
    return pd.DataFrame([{"skull": s, "m": m, "gyrification_index": gi, "status": "complete"} for s, m, gi in rows],
                        index=[f"{s}-{m}" for s, m, _ in rows])


def test_gi_bars_group_by_a_coordinate_with_a_colour_per_other_coordinate(tmp_path):
    image = read_png(figures.plot_gi_bars(gi_table(), tmp_path / "gi.png", by="skull"))
    assert_not_blank(image, min_colours=20)
    assert has_colour(image, "C0") and has_colour(image, "C1") and not has_colour(image, "C2")


def test_gi_bars_keep_their_legend_off_the_bars(tmp_path, monkeypatch):
    """Seven long labels (Table 1's columns) under the axes: the legend covers no bar and no value."""
    import pandas as pd

    rows = [{"skull": s, "variant": v, "m": 0.002, "Kc": 1.0, "gyrification_index": gi}
            for s in ("static", "dynamic") for v, gi in zip("abcdefg", (1.12, 1.40, 1.10, 1.11, 1.12, 1.13, 1.28))]
    figs = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: figs.append(fig) or path)
    figures.plot_gi_bars(pd.DataFrame(rows), tmp_path / "gi.png", by="skull")
    fig = figs[0]
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    assert len(ax.get_legend().get_texts()) == 7
    assert legend.y1 < ax.get_window_extent().y0  # wholly below the plotting area
    assert legend.y0 >= 0  # and inside the figure


def test_gi_bars_accept_a_mapping_and_a_single_coordinate(tmp_path):
    table = {"a": {"skull": "static", "gyrification_index": 1.2}, "b": {"skull": "none", "gyrification_index": 1.1}}
    image = read_png(figures.plot_gi_bars(table, tmp_path / "gi.png", by="skull"))
    assert has_colour(image, "C0") and not has_colour(image, "C1")


def test_gi_bars_name_a_missing_column():
    with pytest.raises(ValueError, match="Kb"):
        figures.plot_gi_bars(gi_table(), "unused.png", by="Kb")


def test_render_surface_still_writes_a_coloured_png(tmp_path):
    run = sphere_run(radii=(10.0,), times=(0.0,))
    path = figures.render_surface(tmp_path / "one.png", run.position.values[0], run.faces.values,
                                  run.mean_curvature.values[0], title="one")
    assert_not_blank(read_png(path))


def test_gi_bars_label_only_what_the_group_leaves_free():
    import pandas as pd

    # Table 1's shape: the variant fixes m and Kc, the skull mode is free
    rows = [{"skull": s, "variant": v, "m": m, "Kc": kc, "gyrification_index": 1.1}
            for s in ("static", "none") for v, m, kc in (("a", 0.002, 1.0), ("b", 0.004, 1.0), ("c", 0.002, 4.0))]
    df = pd.DataFrame(rows)
    assert figures.independent_columns(df, ["variant", "m", "Kc", "skull"]) == ["variant", "skull"]
    assert figures._hue_labels(df, "skull", "gyrification_index")[:3] == ["variant=a", "variant=b", "variant=c"]
    assert figures._hue_labels(df, "variant", "gyrification_index")[:3] == ["skull=static"] * 3
    # grouped by m, the variant is still free (two variants share m = 0.002), and Kc is fixed by it
    assert figures.independent_columns(df, ["variant", "Kc", "skull"], given=["m"]) == ["variant", "skull"]
