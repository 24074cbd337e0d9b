"""Comparing runs: the final-measures table, its text form, and the files write_comparison makes."""
from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from foldframe.report.compare import final_measures, format_table, with_coordinates, write_comparison
from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.spec_loader import spec_from_file as load_spec


def measures_run(areas, gis, ks, times=None, status="complete") -> xr.Dataset:
    """A Dataset with only the per-time measures (area mm^2, GI, mean |K| 1/mm^2) of a run."""
    times = np.arange(len(areas), dtype=float) * 10.0 if times is None else np.asarray(times, dtype=float)
    return xr.Dataset({"area": ("time", np.asarray(areas, float)),
                       "gyrification_index": ("time", np.asarray(gis, float)),
                       "mean_abs_gaussian_curvature": ("time", np.asarray(ks, float))},
                      coords={"time": times}, attrs={"status": status})


@pytest.fixture
def table_runs():
    return {"static": measures_run([100.0, 150.0, 200.0], [1.0, 1.1, 1.2], [0.0, 0.05, 0.1]),
            "none": measures_run([100.0, 130.0], [1.0, 1.05], [0.0, 0.01], status="failed: blew up at t = 10")}


def test_final_measures_has_one_row_per_run_with_the_last_snapshot(table_runs):
    df = final_measures(table_runs)
    assert list(df.index) == ["static", "none"]
    assert df.loc["static", "time"] == 20.0 and df.loc["none", "time"] == 10.0
    assert df.loc["static", "area"] == 200.0
    assert df.loc["static", "area_ratio"] == pytest.approx(2.0)
    assert df.loc["none", "area_ratio"] == pytest.approx(1.3)
    assert df.loc["static", "gyrification_index"] == pytest.approx(1.2)
    assert df.loc["none", "mean_abs_gaussian_curvature"] == pytest.approx(0.01)
    assert df.loc["none", "status"].startswith("failed")


def test_format_table_aligns_columns(table_runs):
    text = format_table(final_measures(table_runs))
    lines = text.splitlines()
    assert len(lines) == 4 and set(lines[1]) <= {"-", " "}
    assert lines[0].split()[:3] == ["run", "time", "area"]
    assert "2.000" in lines[2] and "1.300" in lines[3] and "failed: blew up" in lines[3]
    # numbers are right-aligned: each number column ends where its header ends
    for header in ("area", "area_ratio", "gyrification_index"):
        end = lines[0].index(header) + len(header)
        assert lines[2][end - 1] != " " and lines[3][end - 1] != " "
        assert lines[2][end:end + 1] in (" ", "") and lines[3][end:end + 1] in (" ", "")


def test_with_coordinates_joins_and_checks_run_names(table_runs):
    df = with_coordinates(final_measures(table_runs), {"static": {"skull": "static"}, "none": {"skull": "none"}})
    assert list(df.columns[:2]) == ["skull", "time"] and df.loc["none", "skull"] == "none"
    with pytest.raises(ValueError, match="typo"):
        with_coordinates(final_measures(table_runs), {"typo": {"skull": "static"}})
    with pytest.raises(ValueError, match="clash"):
        with_coordinates(final_measures(table_runs), {"static": {"area": 1.0}})


@pytest.fixture
def real_runs(write_spec, tmp_path):
    """Two tiny real runs (642 vertices, t = 0..2): static skull and none."""
    spec = load_spec(write_spec(t_end=2.0, snapshot_every=1.0))
    none = spec.model_copy(update={"name": "none", "constraints": {"skull": {"mode": "none"}}})
    paths = {"static": run_experiment(spec, tmp_path / "static.zarr", progress=False).path,
             "none": run_experiment(none, tmp_path / "none.zarr", progress=False).path}
    return {name: xr.open_zarr(path) for name, path in paths.items()}


def assert_png_not_blank(path) -> None:
    image = mpimg.imread(path)[..., :3]
    assert image.shape[0] > 200 and image.shape[1] > 300
    assert image.std() > 0.05
    assert len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 20


def test_write_comparison_writes_the_table_and_figures(real_runs, tmp_path):
    coords = {"static": {"skull": "static"}, "none": {"skull": "none"}}
    paths = write_comparison(real_runs, tmp_path / "cmp", coords)
    assert sorted(p.name for p in paths) == ["final_measures.csv", "gi_bars_skull.png", "measures.png",
                                             "snapshots.png"]
    assert all(p.exists() and p.parent == tmp_path / "cmp" for p in paths)
    for path in paths:
        if path.suffix == ".png":
            assert_png_not_blank(path)
    csv = pd.read_csv(tmp_path / "cmp" / "final_measures.csv", index_col="run")
    assert list(csv.index) == ["static", "none"] and list(csv["skull"]) == ["static", "none"]
    for name, ds in real_runs.items():
        assert csv.loc[name, "area_ratio"] == pytest.approx(float(ds.area[-1] / ds.area[0]))
        assert csv.loc[name, "gyrification_index"] == pytest.approx(float(ds.gyrification_index[-1]))
        assert csv.loc[name, "time"] == 2.0 and csv.loc[name, "status"] == "complete"


def test_final_measures_show_the_fold_size_measures_of_a_run(real_runs, table_runs):
    df = final_measures(real_runs)
    for name, ds in real_runs.items():
        assert ds["fold_wavelength"].attrs["units"] == "mm"
        assert ds["smoothed_abs_gaussian_curvature"].attrs["units"] == "1/mm^2"
        assert df.loc[name, "fold_wavelength"] == pytest.approx(float(ds.fold_wavelength[-1])) and \
            df.loc[name, "fold_wavelength"] > 0
        # a closed sphere-like surface: the integral of |K| is at least the Gauss-Bonnet 4 pi
        assert df.loc[name, "integral_abs_gaussian_curvature"] >= 4 * np.pi * (1 - 1e-9)
    # results written before these measures existed show them as missing
    old = final_measures(table_runs)
    assert old["fold_wavelength"].isna().all()
    assert " - " in format_table(old).splitlines()[2] + " "


def test_write_comparison_without_coords_makes_no_bars(real_runs, tmp_path):
    names = {p.name for p in write_comparison(real_runs, tmp_path / "cmp")}
    assert names == {"final_measures.csv", "measures.png", "snapshots.png"}


def test_write_comparison_draws_bars_only_for_coordinates_no_other_fixes(real_runs, tmp_path):
    # the variant fixes m: bars by variant, none by m
    coords = {name: {"variant": v, "m": m} for name, v, m in zip(real_runs, ("a", "b"), (0.002, 0.004))}
    names = {p.name for p in write_comparison(real_runs, tmp_path / "cmp", coords=coords)}
    assert "gi_bars_variant.png" in names and "gi_bars_m.png" not in names
