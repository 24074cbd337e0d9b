"""The continuum preset folds: hypotheses/continuum/base.toml on a coarse mesh (2,562 vertices)."""
from __future__ import annotations

from pathlib import Path

import xarray as xr

from foldframe.experiments.experiment import run_experiment
from foldframe.experiments.spec_loader import spec_from_file

BASE = Path(__file__).parents[2] / "hypotheses" / "continuum" / "base.toml"


def test_continuum_base_folds_on_a_coarse_mesh(tmp_path):
    spec_file = tmp_path / "coarse.toml"
    spec_file.write_text(f'extends = "{BASE.as_posix()}"\nname = "coarse"\n'
                         "[scene.params]\nsubdivisions = 4\n[time]\nt_end = 120.0\nsnapshot_every = 40.0\n")
    ds = xr.open_zarr(run_experiment(spec_from_file(spec_file), tmp_path / "run.zarr", progress=False).path)
    gi = ds["gyrification_index"].values
    assert gi[0] < 1.01 < 1.03 < gi[-1]  # starts smooth, folds
    # folds of a physical size (classical 12.7 mm; mean edge ~2.2 mm here), shorter than the scene's shape
    wavelength = ds["fold_wavelength"].values
    assert 6.0 < wavelength[-1] < min(20.0, 0.75 * wavelength[0])
