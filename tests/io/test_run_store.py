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


def test_each_commit_record_is_what_zarr_would_consolidate_from_the_whole_store(tmp_path):
    """The record is updated from the documents a snapshot wrote (not re-read from the whole store);
    after every snapshot, and after a resume and a close, it equals zarr's own consolidation."""
    import json
    import shutil

    import zarr

    from foldframe.io.store_commit import COMMIT_FILE

    def consolidated_copy(path):
        copy = tmp_path / f"copy{len(list(tmp_path.iterdir()))}.zarr"
        shutil.copytree(path, copy)
        (copy / COMMIT_FILE).unlink()
        zarr.consolidate_metadata(str(copy))
        return json.loads((copy / COMMIT_FILE).read_text())

    state = make_state(subdivisions=2)
    path = tmp_path / "run.zarr"
    writer = RunWriter(path, {"spec": "test"})
    for k in range(6):
        if k == 4:  # a resume starts from the store on disk
            writer = RunWriter.resume(path)
        state.t, state.step = 10.0 * k, 200 * k
        writer.write_snapshot(state, measure_snapshot(state.position, state.surface.faces), {"enclosed_volume": 1.0})
        assert json.loads((path / COMMIT_FILE).read_text()) == consolidated_copy(path), k
    writer.close()
    assert json.loads((path / COMMIT_FILE).read_text()) == consolidated_copy(path)
    assert xr.open_zarr(path).sizes["time"] == 6 and not list(path.glob("*.partial"))


def test_a_volumetric_store_holds_every_node_in_the_files_order_and_which_are_the_surface(tmp_path):
    from foldframe.core.state import State
    from foldframe.testing import make_volume_scene

    scene = make_volume_scene(3)
    volume = scene.volume
    state = State.initial(scene)
    state.position += 0.01 * np.random.default_rng(1).normal(size=state.position.shape)
    writer = RunWriter(tmp_path / "run.zarr", {"spec": "test"})
    writer.write_snapshot(state, measure_snapshot(state.surface_position, state.surface.faces), {})
    stored = xr.open_zarr(tmp_path / "run.zarr")
    nodes = stored["node_position"].isel(time=0).values
    assert nodes.shape == (volume.n_nodes, 3) and stored["position"].shape == (1, volume.n_surface, 3)
    np.testing.assert_array_equal(nodes[volume.file_order], state.position)  # file node k is foldframe's node
    np.testing.assert_array_equal(nodes[stored["vertex_node"].values], stored["position"].isel(time=0).values)
