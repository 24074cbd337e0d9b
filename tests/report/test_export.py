"""GIFTI export of a run's snapshots: file names, positions and curvature survive the round trip."""
from __future__ import annotations

import nibabel as nib
import numpy as np
import pytest
import xarray as xr

from foldframe.errors import FoldframeError
from foldframe.experiments.experiment import run_experiment
from foldframe.report.export import export_gifti, file_part, time_label
from foldframe.experiments.spec_loader import spec_from_file as load_spec
from foldframe.io.surface_files import load_surface


@pytest.fixture
def run(write_spec, tmp_path) -> xr.Dataset:
    """A tiny real run (642 vertices) with snapshots at t = 0, 1, 2."""
    spec = load_spec(write_spec(t_end=2.0, snapshot_every=1.0))
    return xr.open_zarr(run_experiment(spec, tmp_path / "run.zarr", progress=False).path)


def shape_array(path, name: str) -> np.ndarray:
    img = nib.load(str(path))
    (array,) = [d for d in img.darrays if d.meta.get("Name") == name]
    return np.asarray(array.data)


def test_every_snapshot_round_trips_positions_and_curvature(run, tmp_path):
    paths = export_gifti(run, tmp_path / "gii")
    assert [p.name for p in paths] == ["small_t0.gii", "small_t1.gii", "small_t2.gii"]
    for i, path in enumerate(paths):
        surface = load_surface(path)
        expected = run.position.values[i]
        assert np.allclose(surface.vertices, expected, rtol=0, atol=1e-6 * np.abs(expected).max())
        assert np.array_equal(surface.faces, run.faces.values)
        curvature = run.mean_curvature.values[i]
        assert np.allclose(shape_array(path, "mean_curvature"), curvature, rtol=1e-6, atol=1e-7)


def test_chosen_times_only(run, tmp_path):
    paths = export_gifti(run, tmp_path, times=[2.0, 0.0])
    assert [p.name for p in paths] == ["small_t2.gii", "small_t0.gii"]
    assert np.allclose(load_surface(paths[0]).vertices, run.position.values[2], atol=1e-4)


def test_a_time_without_a_snapshot_is_an_error_naming_the_times(run, tmp_path):
    with pytest.raises(FoldframeError, match="no snapshot at time 1.5.*0, 1, 2"):
        export_gifti(run, tmp_path, times=[1.5])


@pytest.mark.parametrize("time, digits, label", [(40.0, 3, "040"), (0.0, 3, "000"), (200.0, 3, "200"),
                                                 (2.5, 1, "2.5"), (12.25, 3, "012.25")])
def test_time_labels_sort_in_time_order(time, digits, label):
    assert time_label(time, digits) == label


def test_titles_become_safe_file_names():
    assert file_part("skull: none / m=0.004") == "skull_none_m_0.004"
    assert file_part("") == "run"
