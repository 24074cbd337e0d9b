"""Errors against a reference: zero for a rigid motion, the known value for a known perturbation."""
import numpy as np
import pytest
import trimesh
import xarray as xr
from scipy.spatial.transform import Rotation

from foldframe.studies.reference_error import measure_errors, relative_shape_error, rigid_align


@pytest.fixture
def sphere():
    return np.array(trimesh.creation.icosphere(subdivisions=3, radius=10.0).vertices)


def test_a_rigidly_moved_copy_has_no_shape_error(sphere):
    moved = Rotation.from_euler("xyz", [30, -50, 80], degrees=True).apply(sphere) + [5.0, -2.0, 7.0]
    np.testing.assert_allclose(rigid_align(moved, sphere), sphere, atol=1e-10)
    assert relative_shape_error(moved, sphere) < 1e-12


def test_a_known_radial_perturbation_gives_its_relative_size(sphere):
    rng = np.random.default_rng(0)
    bumped = sphere * (1.0 + 0.01 * rng.choice([-1.0, 1.0], size=(len(sphere), 1)))
    # each vertex moves 0.1 mm radially on a 10 mm sphere: relative error 0.01 (alignment cannot undo it)
    assert relative_shape_error(bumped, sphere) == pytest.approx(0.01, rel=0.02)


def test_measure_errors_between_two_datasets(sphere):
    def ds(scale, gi):
        return xr.Dataset({"position": (("time", "vertex", "xyz"), np.stack([sphere, scale * sphere])),
                           "gyrification_index": ("time", [1.0, gi]),
                           "mean_abs_gaussian_curvature": ("time", [0.01, 0.02])},
                          coords={"time": [0.0, 200.0]})
    error = measure_errors(ds(1.0, 1.12), ds(1.0, 1.10), 200.0)
    assert error.shape == pytest.approx(0.0, abs=1e-12)
    assert error.gyrification_index == pytest.approx(0.02)
    assert error.mean_abs_gaussian_curvature == pytest.approx(0.0)
