"""Opening results: many runs as one lazy Dataset along ``run``, or as a grid of parameters."""
import re

import dask.array
import numpy as np
import pytest

from foldframe.errors import FoldframeError
from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.results import open_run, open_runs
from foldframe.experiments import load_spec
from foldframe.experiments.spec_loader import spec_from_file
from foldframe.experiments.sweep_runner import run_sweep

GRID = """
[sweep.grid]
"constraints.skull.mode" = ["static", "none"]
"forces.logistic-growth.m" = [0.002, 0.004]
"""
MEASURES = ("area", "gyrification_index", "mean_abs_gaussian_curvature", "mean_curvature", "position")


def test_a_2x2_sweep_opens_lazily_along_run_with_the_numbers_of_each_store(write_spec, tmp_path):
    plan = load_spec(write_spec(t_end=2.0, extra=GRID))
    out = tmp_path / "sweep"
    result = run_sweep(plan, out, workers=2, progress=False)
    assert result.ok and sorted(p.name for p in out.glob("*.zarr")) == sorted(
        f"skull_mode={s},logistic_growth_m={m}.zarr" for s in ("static", "none") for m in (0.002, 0.004))

    ds = open_runs(out)
    assert ds.sizes == {"run": 4, "time": 3, "vertex": 642, "xyz": 3, "face": 1280, "corner": 3}
    assert isinstance(ds.position.data, dask.array.Array)  # nothing read yet
    assert ds.faces.dims == ("face", "corner") and ds.attrs["padded_runs"] == ""
    assert list(ds.status.values) == ["complete"] * 4 and ds.attrs["title"] == "small"
    for run in result.runs:
        one = open_run(run.store)
        for name in MEASURES:
            np.testing.assert_array_equal(ds[name].sel(run=run.name).values, one[name].values)

    static = ds.sel(skull_mode="static")
    assert list(static.run.values) == [r.name for r in result.runs[:2]]
    assert list(ds.where(ds.skull_mode == "static", drop=True).run.values) == list(static.run.values)
    chosen = static.sel(logistic_growth_m=0.004)
    assert chosen.run.item() == "skull_mode=static,logistic_growth_m=0.004"
    assert ds.gyrification_index.sel(time=2.0).sizes == {"run": 4}

    grid = open_runs(out, grid=True)
    assert dict(grid.gyrification_index.sizes) == {"skull_mode": 2, "logistic_growth_m": 2, "time": 3}
    assert list(grid.skull_mode.values) == ["static", "none"]  # sweep order, not sorted
    cell = grid.sel(skull_mode="static", logistic_growth_m=0.004)
    assert cell.run.item() == chosen.run.item()
    np.testing.assert_array_equal(cell.position.values, chosen.position.values)

    # the same spec run here, in this process, gives the numbers the pool wrote
    here = open_run(run_experiment(plan.runs[1].spec, tmp_path / "here.zarr", progress=False).path)
    np.testing.assert_array_equal(here.position.values, chosen.position.values)

    # a list of stores: coordinates from the specs that differ, named by the same rule
    listed = open_runs(sorted(out.glob("*.zarr")))
    assert {"skull_mode", "logistic_growth_m"} <= set(listed.coords) and "time_dt" not in listed.coords
    assert listed.sel(skull_mode="none").sizes["run"] == 2


def test_a_shorter_run_is_padded_with_nan_and_named_in_the_attrs(write_spec, tmp_path):
    long = run_experiment(spec_from_file(write_spec(t_end=2.0)), tmp_path / "long.zarr", progress=False).path
    short = run_experiment(spec_from_file(write_spec(t_end=1.0)), tmp_path / "short.zarr", progress=False).path
    ds = open_runs([long, short])
    assert list(ds.run.values) == ["long", "short"] and list(ds.time_t_end.values) == [2.0, 1.0]
    assert ds.sizes["time"] == 3 and list(ds.n_snapshots.values) == [3, 2]
    assert np.isnan(ds.position.sel(run="short", time=2.0).values).all()
    np.testing.assert_array_equal(ds.area.sel(run="short").values[:2], open_run(short).area.values)
    assert ds.attrs["padded_runs"] == "short (2 of 3 snapshots, complete)"
    assert open_runs([long, short], grid=True).area.dims == ("time_t_end", "time")
    read = open_runs([long, short], dask=False)  # the results page's reading: numpy, the same numbers
    assert read.position.chunks is None and read.attrs["padded_runs"] == ds.attrs["padded_runs"]
    for name in ds.variables:
        np.testing.assert_array_equal(read[name].values, ds[name].values, err_msg=name)


def test_runs_that_do_not_fit_together_are_refused_in_one_line(write_spec, tmp_path):
    def run(name, **replace):
        text = write_spec(t_end=0.0, name=f"{name}.toml").read_text()
        for old, new in replace.items():
            text = re.sub(rf"\b{old} = [^\s}}]+", f"{old} = {new}", text)
        return run_experiment(spec_from_file(write_spec(text, name=f"{name}.toml")), tmp_path / f"{name}.zarr",
                              progress=False).path

    a = run("a")
    b = run("b", Kb=3.0)
    c = run("c", m=0.004)
    with pytest.raises(FoldframeError, match=r"do not form a full grid over \(bending_Kb, logistic_growth_m\)"):
        open_runs([a, b, c], grid=True)
    assert open_runs([a, b, c]).sizes["run"] == 3  # fine along run
    with pytest.raises(FoldframeError, match=r"d.zarr: 2562 vertices, but .*a.zarr has 642; .*share a scene"):
        open_runs([a, run("d", subdivisions=4)])
    with pytest.raises(FoldframeError, match="no sweep.json here"):
        open_runs(tmp_path)


def _rewrite_attrs(store, **attrs) -> None:
    """Change a store's root attrs and commit them (None deletes one), as another writer would have."""
    import zarr

    group = zarr.open_group(str(store), mode="r+", use_consolidated=False)
    for key, value in attrs.items():
        if value is None:
            del group.attrs[key]
        else:
            group.attrs[key] = value
    zarr.consolidate_metadata(str(store))


def test_stores_compare_the_parameters_each_run_recorded_not_todays_defaults(write_spec, tmp_path):
    import json

    a = run_experiment(spec_from_file(write_spec(t_end=0.0, name="a.toml")), tmp_path / "a.zarr",
                       progress=False).path
    b = run_experiment(spec_from_file(write_spec(t_end=0.0, name="b.toml")), tmp_path / "b.zarr",
                       progress=False).path
    # b was run when elasticity's default tau_ce was 500: its record says so, its spec does not name tau_ce
    used = json.loads(open_run(b).attrs["plugin_params"])
    used["forces"]["elasticity"]["tau_ce"] = 500.0
    _rewrite_attrs(b, plugin_params=json.dumps(used))
    ds = open_runs([a, b])
    assert list(ds.elasticity_tau_ce.values) == [1000.0, 500.0] and list(ds.run.values) == ["a", "b"]


def test_a_store_from_before_the_record_compares_what_its_spec_wrote_and_says_so(write_spec, tmp_path):
    from foldframe.errors import StoreWarning

    new = run_experiment(spec_from_file(write_spec(t_end=0.0, name="new.toml")), tmp_path / "new.zarr",
                         progress=False).path
    old = run_experiment(spec_from_file(write_spec(t_end=0.0, name="old.toml")), tmp_path / "old.zarr",
                         progress=False).path
    _rewrite_attrs(old, plugin_params=None)
    with pytest.warns(StoreWarning, match=r"old.zarr: written before runs recorded their plugins' parameters; "
                                          "its coordinates compare the parameters its spec wrote"):
        ds = open_runs([new, old])
    # the old run's spec never named tau_ce: it stays unknown, not filled with today's default
    assert ds.elasticity_tau_ce.values[0] == 1000.0 and np.isnan(ds.elasticity_tau_ce.values[1])
