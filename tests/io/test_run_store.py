"""RunWriter's store: what xarray reads back is the run's snapshots, one row per snapshot."""
from __future__ import annotations

import numpy as np
import xarray as xr

from foldframe.geometry.snapshot_measures import measure_snapshot
from foldframe.io.run_store import RunWriter, snapshot_variables
from foldframe.testing import make_state


def test_appended_snapshots_read_back_as_xarray_would_have_concatenated_them(tmp_path):
    state = make_state(subdivisions=2)
    writer = RunWriter(tmp_path / "run.zarr", {"spec": "test"})
    expected = []
    rng = np.random.default_rng(0)
    for k in range(4):
        state.position += 0.01 * rng.normal(size=state.position.shape)
        state.t, state.step = 10.0 * k, 200 * k
        measures = measure_snapshot(state.position, state.surface.faces)
        reports = {"enclosed_volume": 100.0 + k}
        writer.write_snapshot(state, measures, reports)
        expected.append(xr.Dataset(snapshot_variables(state, measures, reports),
                                   coords={"time": ("time", [state.t])}))
    stored = xr.open_zarr(tmp_path / "run.zarr")
    want = xr.concat(expected, dim="time")
    for name in want.data_vars:
        np.testing.assert_array_equal(stored[name].values, want[name].values, err_msg=name)
    np.testing.assert_array_equal(stored["time"].values, [0.0, 10.0, 20.0, 30.0])
    assert stored["position"].attrs["units"] == "mm" and stored["time"].attrs["units"] == "model time"
    assert stored.attrs["n_committed"] == 4
