"""Exports for other viewers: a ParaView time series read back with meshio, GIFTI shape files with nibabel."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import meshio
import nibabel as nib
import numpy as np
import pytest
import xarray as xr
from folding_data import folding_runs

from foldframe.report.export import export_paraview, export_shapes


@pytest.fixture
def one_run() -> xr.Dataset:
    """One run (the folding one of the skull-like set) with a per-vertex vector and scalar besides curvature."""
    ds = folding_runs(n_times=5).isel(run=0).drop_vars(["run", "skull_mode", "status"])
    ds["displacement"] = ds.position - ds.position.isel(time=0)
    ds["thickness"] = 2.5 + 0 * ds.mean_curvature
    return ds.assign_attrs(title="static")


def test_paraview_series_reads_back_with_the_same_points_and_point_data(one_run, tmp_path):
    pvd = export_paraview(one_run, tmp_path)
    entries = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    assert [float(e.get("timestep")) for e in entries] == one_run.time.values.tolist()
    for i, entry in enumerate(entries):
        mesh = meshio.read(tmp_path / entry.get("file"))
        assert np.allclose(mesh.points, one_run.position.values[i], rtol=0, atol=1e-12)
        assert np.array_equal(mesh.cells_dict["triangle"], one_run.faces.values)
        assert set(mesh.point_data) == {"mean_curvature", "displacement", "thickness"}
        for name, values in mesh.point_data.items():
            assert np.allclose(values, one_run[name].values[i], rtol=0, atol=1e-12)


def test_shape_files_hold_each_snapshots_curvature_for_nibabel(one_run, tmp_path):
    paths = export_shapes(one_run, tmp_path, times=[0, 200])
    assert [p.name for p in paths] == ["static_t000.shape.gii", "static_t200.shape.gii"]
    for path, t in zip(paths, [0, -1]):
        image = nib.load(str(path))
        first = image.darrays[0]
        assert first.meta["Name"] == "mean_curvature" and first.meta["Units"] == "1/mm"
        assert nib.nifti1.intent_codes.label[first.intent] == "shape"
        assert np.allclose(first.data, one_run.mean_curvature.values[t], rtol=1e-6, atol=1e-7)
        assert [d.meta["Name"] for d in image.darrays] == ["mean_curvature", "thickness"]  # scalars only
