"""Sweeps: expanding grids, variants and seeds into runs, and running them on a pool or a Dask cluster."""
import json

import numpy as np
import pytest
import zarr

from foldframe.errors import SpecError
from foldframe.experiments.results import open_runs
from foldframe.experiments import load_spec
from foldframe.experiments.sweep_grid import coordinate_names
from foldframe.experiments.sweep_runner import run_sweep

GRID = """
[sweep.grid]
"constraints.skull.mode" = ["static", "none"]
"forces.logistic-growth.m" = [0.002, 0.004]
"""
VARIANTS = """
[sweep.variants]
slow = { "forces.logistic-growth.m" = 0.001, "forces.bending.Kb" = 5.0 }
fast = { "forces.logistic-growth.m" = 0.004, "forces.bending.Kb" = 5.0, "time.dt" = 0.025 }
"""
# dt = 5 breaks the start-of-run stability bound (dt < 0.735 on the small scene): InstabilityError at once
UNSTABLE = """
[sweep.variants]
ok = {}
unstable = { "time.dt" = 5.0, "time.snapshot_every" = 5.0 }
"""


def sweep_spec(write_spec, extra, t_end=2.0):
    """The plan of the small spec with ``extra`` (a sweep)."""
    return load_spec(write_spec(t_end=t_end, extra=extra))


def test_a_grid_expands_to_its_cartesian_product(write_spec):
    plans = sweep_spec(write_spec, GRID).runs
    assert [p.name for p in plans] == [
        "skull_mode=static,logistic_growth_m=0.002", "skull_mode=static,logistic_growth_m=0.004",
        "skull_mode=none,logistic_growth_m=0.002", "skull_mode=none,logistic_growth_m=0.004"]
    assert plans[1].coords == {"skull_mode": "static", "logistic_growth_m": 0.004}
    assert plans[1].store_name == "skull_mode=static,logistic_growth_m=0.004.zarr"
    spec = plans[2].spec
    assert spec.sweep is None and spec.constraints["skull"] == {"mode": "none"}
    assert spec.forces["logistic-growth"] == {"m": 0.002} and spec.forces["elasticity"] == {"Kc": 1.0}
    assert spec.name == "small/skull_mode=none,logistic_growth_m=0.002"


def test_variants_add_a_variant_coordinate_and_the_parameters_that_differ(write_spec):
    slow, fast = sweep_spec(write_spec, VARIANTS).runs
    assert (slow.name, fast.name) == ("slow", "fast")
    # Kb is 5.0 in both: not a coordinate; dt is only set in 'fast': the base value for 'slow'
    assert slow.coords == {"variant": "slow", "logistic_growth_m": 0.001, "time_dt": 0.05}
    assert fast.coords == {"variant": "fast", "logistic_growth_m": 0.004, "time_dt": 0.025}
    assert fast.spec.time.dt == 0.025 and slow.spec.time.dt == 0.05


def test_grid_times_variants_times_seeds(write_spec):
    extra = "[sweep]\nseeds = [0, 7]\n" + VARIANTS + '[sweep.grid]\n"constraints.skull.mode" = ["static", "none"]\n'
    plans = sweep_spec(write_spec, extra).runs
    assert len(plans) == 2 * 2 * 2
    assert [p.name for p in plans[:3]] == ["slow,skull_mode=static,seed=0", "slow,skull_mode=static,seed=7",
                                          "slow,skull_mode=none,seed=0"]
    last = plans[-1]
    assert last.name == "fast,skull_mode=none,seed=7"
    assert last.coords == {"variant": "fast", "logistic_growth_m": 0.004, "time_dt": 0.025,
                           "skull_mode": "none", "seed": 7}
    assert last.spec.seed == 7 and last.spec.constraints["skull"]["mode"] == "none"
    assert len({p.store_name for p in plans}) == 8


def test_coordinate_names_are_the_last_two_path_parts():
    assert coordinate_names(["constraints.skull.mode", "forces.logistic-growth.m", "time.dt", "seed",
                             "scene.params.subdivisions", "scene.push.depth"]) == {
        "constraints.skull.mode": "skull_mode", "forces.logistic-growth.m": "logistic_growth_m",
        "time.dt": "time_dt", "seed": "seed", "scene.params.subdivisions": "params_subdivisions",
        "scene.push.depth": "push_depth"}
    # a clash takes one more part for every path involved; a reserved name does too
    assert coordinate_names(["forces.a.sphere.radius", "forces.b.sphere.radius", "forces.c.x"]) == {
        "forces.a.sphere.radius": "a_sphere_radius", "forces.b.sphere.radius": "b_sphere_radius",
        "forces.c.x": "c_x"}
    assert coordinate_names(["forces.x.run"]) == {"forces.x.run": "x_run"}
    assert coordinate_names(["forces.foo.time"]) == {"forces.foo.time": "foo_time"}


@pytest.mark.parametrize("extra, expected", [
    ('[sweep.grid]\n"forces.elastisity.Kc" = [1.0]\n',
     "sweep.grid: 'forces.elastisity.Kc': force plugin 'elastisity' is not in the spec; "
     "in the spec: elasticity, bending, logistic-growth, damping"),
    ('[sweep.grid]\n"forces.axon-tension.k" = [1.0]\n', "force plugin 'axon-tension' is not in the spec"),
    ('[sweep.grid]\n"forces.bending.Kbb" = [1.0]\n',
     "sweep.grid: 'forces.bending.Kbb': unknown parameter of 'bending'; allowed: Kb, "),
    ('[sweep.grid]\n"constraints.skull" = ["none"]\n', "expected constraints.<plugin>.<parameter>"),
    ('[sweep.variants]\nv = { "time.dtt" = 0.1 }\n',
     "sweep.variants.v: 'time.dtt': unknown key 'dtt' in time; known: t_end, dt, snapshot_every, check_every"),
    ('[sweep.grid]\n"sceen.noise" = [0.0]\n', "'sceen.noise': unknown key 'sceen'; known: seed, density, scene"),
    ('[sweep.grid]\n"time.dt.x" = [0.1]\n', "'time.dt' is a value, not a table"),
    ('[sweep.grid]\n"time.dt" = []\n', "sweep.grid.time.dt: the list of values is empty"),
    ('[sweep.grid]\n"time.dt" = [0.05]\n[sweep.variants]\nv = { "time.dt" = 0.025 }\n',
     "'time.dt' is also in sweep.grid"),
    ('[sweep.grid]\n"time.dt" = [0.05, -1.0]\n',
     "sweep run 'time_dt=-1.0': time.dt: Input should be greater than 0 (got -1.0)"),
])
def test_bad_sweep_keys_are_one_line_errors(write_spec, extra, expected):
    path = write_spec(t_end=2.0, extra=extra)
    with pytest.raises(SpecError) as info:  # when the spec loads, before anything runs
        load_spec(path)
    message = str(info.value)
    assert "\n" not in message and expected in message, message
    assert message.startswith(f"{path}:") and message.split(":")[1].isdigit(), message


def test_a_sweep_of_a_spec_given_in_python_names_the_run(write_spec):
    from foldframe.experiments.spec_loader import plan_from_dict

    data = load_spec(write_spec(t_end=2.0)).spec.model_dump(mode="json")
    with pytest.raises(SpecError) as info:
        plan_from_dict({**data, "sweep": {"grid": {"time.dt": [0.05, -1.0]}}}, None)
    assert str(info.value) == "sweep run 'time_dt=-1.0': time.dt: Input should be greater than 0 (got -1.0)"


QUASI_STATIC = """
extends = "base.toml"
[integrator]
name = "quasi-static"
"""


def quasi_static_spec(write_spec, extra):
    """A spec on the small scene with the quasi-static integrator, and ``extra`` (a sweep)."""
    write_spec(t_end=2.0, name="base.toml")
    return write_spec(QUASI_STATIC + extra, name="child.toml")


def _line_of(path, text):
    return next(i for i, line in enumerate(path.read_text().splitlines(), start=1) if text in line)


def test_a_sweep_over_an_integrator_parameter_expands_and_every_run_carries_its_value(write_spec):
    import pickle

    path = quasi_static_spec(write_spec, '[sweep.grid]\n"integrator.tol" = [1e-3, 1e-5]\n'
                                         '"integrator.unconverged" = ["error"]\n')
    plans = load_spec(path).runs
    assert [p.name for p in plans] == ["integrator_tol=0.001,integrator_unconverged=error",
                                       "integrator_tol=1e-05,integrator_unconverged=error"]
    assert plans[1].coords == {"integrator_tol": 1e-5, "integrator_unconverged": "error"}
    for plan, tol in zip(plans, [1e-3, 1e-5]):
        assert plan.spec.integrator.name == "quasi-static"
        assert plan.spec.integrator.params["tol"] == tol and plan.spec.integrator.params["unconverged"] == "error"
        assert plan.spec.integrator.params["max_iterations"] == 5000  # the integrator's default
        worker = pickle.loads(pickle.dumps(plan.spec))  # what run_one gets (sweep_runner.RunTask)
        assert worker.integrator.params["tol"] == tol and worker == plan.spec


@pytest.mark.parametrize("extra, where, expected", [
    ('[sweep.grid]\n"integrator.toll" = [1e-3]\n', '"integrator.toll"',
     "sweep run 'integrator_toll=0.001': integrator.toll: unknown parameter of integrator 'quasi-static'; "
     "allowed: tol, max_iterations, "),
    ('[sweep.grid]\n"integrator.tol" = [1e-3, -1.0]\n', '"integrator.tol"',
     "sweep run 'integrator_tol=-1.0': integrator.tol: Input should be greater than 0 (got -1.0)"),
    ('[sweep.variants]\nok = {}\nnever = { "integrator.max_iterations" = 0 }\n', "never =",
     "sweep run 'never': integrator.max_iterations: Input should be greater than or equal to 1 (got 0)"),
    ('[sweep.grid]\n"integrator.unconverged" = ["stop"]\n', '"integrator.unconverged"',
     "integrator.unconverged: Input should be 'continue' or 'error' (got 'stop')"),
    # every other swept integrator key is checked against each integrator the sweep names
    ('[sweep.grid]\n"integrator.name" = ["quasi-static", "newmark"]\n"integrator.tol" = [1e-3]\n',
     '"integrator.tol"', "sweep run 'integrator_name=newmark,integrator_tol=0.001': integrator.tol: "
     "unknown parameter of integrator 'newmark'; allowed: beta, gamma, rest_update, damping_velocity (got 0.001)"),
    ('[sweep.grid]\n"integrator.name" = ["quasi-static", "newmarc"]\n', '"integrator.name"',
     "sweep run 'integrator_name=newmarc': integrator.name: unknown integrator plugin 'newmarc'; known: "),
])
def test_bad_swept_integrator_parameters_are_one_line_errors_at_load(write_spec, extra, where, expected):
    path = quasi_static_spec(write_spec, extra)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}:{_line_of(path, where)}: "), message
    assert expected in message, message


def test_a_sweep_over_the_integrator_name_gives_each_run_its_own_integrators_parameters(write_spec):
    # from the explicit Newmark (beta = 0 filled in): the implicit run gets its own beta = 0.25
    path = write_spec(t_end=2.0, extra='[sweep.grid]\n"integrator.name" = '
                                       '["newmark", "implicit-newmark", "quasi-static"]\n')
    newmark, implicit, quasi_static = load_spec(path).runs
    assert newmark.spec.integrator.params == {"beta": 0.0, "gamma": 0.5, "rest_update": "before-forces",
                                              "damping_velocity": "predictor"}
    assert implicit.spec.integrator.name == "implicit-newmark" and implicit.spec.integrator.params["beta"] == 0.25
    assert "beta" not in quasi_static.spec.integrator.params and "tol" in quasi_static.spec.integrator.params
    # from quasi-static (tol filled in): the Newmark run does not inherit tol; a swept gamma is the run's own
    path = quasi_static_spec(write_spec, '[sweep.variants]\nqs = {}\n'
                                         'nm = { "integrator.name" = "newmark", "integrator.gamma" = 0.6 }\n')
    qs, nm = load_spec(path).runs
    assert qs.spec.integrator.params["tol"] == 1e-4
    assert nm.spec.integrator.params == {"beta": 0.0, "gamma": 0.6, "rest_update": "before-forces",
                                         "damping_velocity": "predictor"}
    assert nm.coords == {"variant": "nm", "integrator_name": "newmark", "integrator_gamma": 0.6}
    assert qs.coords == {"variant": "qs", "integrator_name": "quasi-static", "integrator_gamma": None}


def test_a_failed_run_is_reported_while_the_others_complete_and_reruns_skip_or_resume(write_spec, tmp_path,
                                                                                       capsys):
    spec = sweep_spec(write_spec, UNSTABLE, t_end=2.0)
    out = tmp_path / "sweep"
    result = run_sweep(spec, out, workers=2)
    assert list(result.failures) == ["unstable"]
    assert result.failures["unstable"].startswith("InstabilityError: Newmark") and "dt=5" in result.failures["unstable"]
    ok = result.runs[0]
    assert ok.status == "complete" and ok.final_gi > 1.0 and (out / "ok.zarr").exists()
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and any(l.startswith("[") and "ok: complete in" in l and "GI 1.0" in l for l in lines)
    assert any("unstable: failed" in l and "InstabilityError" in l for l in lines)
    index = json.loads((out / "sweep.json").read_text())
    assert [(r["name"], r["status"], r["store"]) for r in index["runs"]] == [
        ("ok", "complete", "ok.zarr"), ("unstable", "failed", "unstable.zarr")]
    assert index["coords"] == {"variant": "sweep.variants", "time_dt": "time.dt",
                               "time_snapshot_every": "time.snapshot_every"}

    # the failed run stopped before its first snapshot: all NaN in the combination, and said so
    ds = open_runs(out)
    assert list(ds.status.values) == ["complete", "failed"] and ds.sizes["time"] == 3
    assert np.isnan(ds.gyrification_index.sel(variant="unstable").values).all()
    assert "unstable (0 of 3 snapshots, failed)" in ds.attrs["padded_runs"]
    grid = open_runs(out, grid=True)  # the variant's parameters follow the variant
    assert grid.time_dt.dims == ("variant",) and float(grid.time_dt.sel(variant="unstable")) == 5.0

    # a rerun skips the complete store; an unfinished one continues from its checkpoint
    again = run_sweep(spec, out, workers=2, progress=False)
    assert again.runs[0].note == "already complete" and list(again.failures) == ["unstable"]
    assert "foldframe: run unstable: failed" in capsys.readouterr().err
    group = zarr.open_group(str(out / "ok.zarr"), mode="r+", use_consolidated=False)
    group.attrs["status"] = "running"
    zarr.consolidate_metadata(str(out / "ok.zarr"))  # what a run stopped after its last snapshot leaves
    resumed = run_sweep(spec, out, workers=1, progress=False)
    assert resumed.runs[0].note == "resumed" and resumed.runs[0].status == "complete"
    assert open_runs([out / "ok.zarr"]).sizes["time"] == 3


def test_a_sweep_runs_on_a_dask_cluster(write_spec, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    spec = sweep_spec(write_spec, '[sweep.grid]\n"constraints.skull.mode" = ["static", "none"]\n', t_end=1.0)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        result = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert result.ok, result.failures
    ds = open_runs(tmp_path / "dask")
    assert list(ds.skull_mode.values) == ["static", "none"] and ds.sizes == {
        "run": 2, "time": 2, "vertex": 642, "xyz": 3, "face": 1280, "corner": 3}
    assert np.isfinite(ds.position.values).all() and (ds.area.isel(time=-1) > ds.area.isel(time=0)).all()


def test_the_cli_runs_a_sweep_into_a_folder(write_spec, tmp_path, capsys):
    from foldframe.cli import main

    spec = write_spec(t_end=1.0, extra='[sweep.grid]\n"constraints.skull.mode" = ["none"]\n')
    code = main(["run", str(spec), "--out", str(tmp_path / "cli"), "--workers", "1", "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0 and "cli: 1 of 1 runs complete" in out and "open_runs(" in out
    assert (tmp_path / "cli" / "skull_mode=none.zarr").exists() and (tmp_path / "cli" / "sweep.json").exists()


def test_a_store_of_another_spec_is_kept_and_its_run_reported_while_the_others_finish(write_spec, tmp_path):
    from foldframe.experiments.experiment import run_experiment

    spec = sweep_spec(write_spec, '[sweep.grid]\n"constraints.skull.mode" = ["static", "none"]\n', t_end=1.0)
    out = tmp_path / "sweep"
    foreign = run_experiment(load_spec(write_spec(t_end=0.0, name="other.toml")).spec, out / "skull_mode=none.zarr",
                             progress=False).path
    result = run_sweep(spec, out, workers=1, progress=False)
    assert list(result.failures) == ["skull_mode=none"]
    assert result.failures["skull_mode=none"] == (
        f"StoreError: {foreign}: holds a result of a different spec ('small', complete, 1 snapshot); "
        "keep it and choose another --out, or replace it with --overwrite")
    assert result.runs[0].status == "complete" and open_runs([out / "skull_mode=static.zarr"]).sizes["time"] == 2
    assert zarr.open_group(str(foreign), mode="r").attrs["n_committed"] == 1  # untouched

    again = run_sweep(spec, out, workers=1, progress=False, overwrite=True)
    assert again.ok and [r.note for r in again.runs] == ["", ""]
    assert json.loads(open_runs(out).spec.sel(skull_mode="none").item())["constraints"]["skull"]["mode"] == "none"
