"""Running a spec: results as an xarray Dataset, determinism, and surviving a kill."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from foldframe.errors import StoreWarning

from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.results import open_run
from foldframe.experiments.spec_loader import spec_from_file


def test_a_run_writes_a_dataset_with_units_and_provenance(write_spec, tmp_path):
    spec = spec_from_file(write_spec(t_end=4.0, snapshot_every=1.0))
    result = run_experiment(spec, tmp_path / "run.zarr", progress=False)
    ds = xr.open_zarr(result.path)
    assert ds.sizes["time"] == 5 and list(ds.time.values) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert ds.position.dims == ("time", "vertex", "xyz")
    assert ds.faces.dims == ("face", "corner")
    assert ds.position.attrs["units"] == "mm" and ds.area.attrs["units"] == "mm^2"
    assert ds.attrs["status"] == "complete" and ds.attrs["seed"] == 0
    assert "elasticity" in ds.attrs["plugin_versions"] and ds.attrs["foldframe_version"]
    # every plugin's parameters as the run used them, the defaults its spec left out filled in
    used = json.loads(ds.attrs["plugin_params"])
    assert spec.forces["elasticity"] == {"Kc": 1.0} and used["forces"]["elasticity"]["tau_ce"] == 1000.0
    assert list(used["forces"]) == list(spec.forces) and used["constraints"]["skull"]["mode"] == "static"
    assert used["integrator"] == {"name": "newmark", **spec.integrator.params}
    assert float(ds.area[-1]) > float(ds.area[0])  # it grew
    assert np.isfinite(ds.position.values).all()


def test_same_spec_and_seed_give_the_same_numbers(write_spec, tmp_path):
    spec = spec_from_file(write_spec(t_end=3.0, snapshot_every=3.0))
    a = xr.open_zarr(run_experiment(spec, tmp_path / "a.zarr", progress=False).path).position.values
    b = xr.open_zarr(run_experiment(spec, tmp_path / "b.zarr", progress=False).path).position.values
    assert np.array_equal(a, b)
    other = spec.model_copy(update={"seed": 1})
    c = xr.open_zarr(run_experiment(other, tmp_path / "c.zarr", progress=False).path).position.values
    assert not np.array_equal(a[-1], c[-1])


def _n_snapshots(path):
    from foldframe.io.store_commit import read_commit

    try:
        return read_commit(path)["n_committed"]
    except Exception:
        return 0


@pytest.mark.slow
def test_sigkill_keeps_snapshots_and_resume_reaches_the_uninterrupted_state(write_spec, tmp_path):
    spec_path = write_spec(t_end=120.0, snapshot_every=10.0)
    whole = tmp_path / "whole.zarr"
    run_experiment(spec_from_file(spec_path), whole, progress=False)

    killed = tmp_path / "killed.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "foldframe.cli", "run", str(spec_path), "--out", str(killed),
                             "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while _n_snapshots(killed) < 3 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with pytest.warns(StoreWarning, match="no process writes it|left out"):  # killed, and said so
        partial = open_run(killed)
    n_kept = partial.sizes["time"]
    assert 3 <= n_kept < 13, "the kill should land mid-run"
    assert np.array_equal(partial.position.values, xr.open_zarr(whole).position.values[:n_kept])

    run_experiment(spec_from_file(spec_path), killed, progress=False, resume=True)
    resumed, reference = xr.open_zarr(killed), xr.open_zarr(whole)
    assert resumed.sizes["time"] == reference.sizes["time"] == 13
    assert resumed.attrs["status"] == "complete"
    np.testing.assert_array_equal(resumed.position.values, reference.position.values)
