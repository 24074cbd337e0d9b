"""Fold-size measures on surfaces whose fold size is known exactly.

The wavelength is ``2 A / L`` with ``L`` the length of the zero lines of the
smoothed mean curvature minus its mean.  On a sphere of radius R carrying a
small real spherical harmonic, ``r = R (1 + eps Y_lm)``, the mean curvature is
``H = 1/R + eps (l (l+1) - 2) Y_lm / (2 R) + O(eps^2)``, and Y_lm is an
eigenfunction of the smoothing, so the zero lines of ``H - <H>`` are the nodal
lines of ``Y_lm ~ P_l^m(cos theta) cos(m phi)``: ``2 m`` half meridians (length
``pi R`` each) and the ``l - m`` circles of latitude at the roots ``theta_k`` of
``P_l^m`` (length ``2 pi R sin theta_k``).  Hence

    lambda = 2 (4 pi R^2) / L = 4 R / (m + sum_k sin theta_k).

For a zonal harmonic (m = 0: parallel stripes) this is within 1% of
``2 pi R / sqrt(l (l+1))`` (l = 6: 0.9604 R against 0.9695 R).
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from numpy.polynomial import legendre
from scipy.special import lpmv

from foldframe.geometry import fold_size
from foldframe.geometry.fold_size import (
    DEFAULT_SIGMA_MM,
    FoldSizeMeasures,
    fold_wavelength,
    measure_fold_size,
    smooth_at_scale,
    zero_line_length,
)
from foldframe.geometry.measures import _face_geometry, _mean_curvature_and_areas
from foldframe.geometry.measures import mean_abs_gaussian_curvature
from foldframe.geometry.snapshot_measures import measure_snapshot

RADIUS = 30.0  # mm: a fetal-brain-sized sphere; icosphere level 4 / 5 have edges of 2.3 / 1.1 mm


def icosphere(level: int, radius: float = RADIUS) -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.creation.icosphere(subdivisions=level, radius=radius)
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def real_harmonic(directions: np.ndarray, degree: int, order: int) -> np.ndarray:
    """``P_l^m(cos theta) cos(m phi)`` at unit ``directions (n, 3)``, scaled to max |Y| = 1."""
    theta = np.arccos(np.clip(directions[:, 2], -1.0, 1.0))
    phi = np.arctan2(directions[:, 1], directions[:, 0])
    y = lpmv(order, degree, np.cos(theta)) * np.cos(order * phi)
    return y / np.abs(y).max()


def harmonic_sphere(level: int, degree: int, order: int, eps: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """``r = R (1 + eps Y_lm)`` on an icosphere of the given level."""
    unit, faces = icosphere(level, 1.0)
    return RADIUS * (1.0 + eps * real_harmonic(unit, degree, order))[:, None] * unit, faces


def nodal_wavelength(degree: int, order: int, radius: float = RADIUS) -> float:
    """``4 R / (m + sum_k sin theta_k)``, theta_k the roots of P_l^m in (0, pi) (module docstring)."""
    roots = legendre.Legendre.basis(degree).deriv(order).roots()
    roots = roots.real[np.abs(roots.real) < 1.0]
    assert len(roots) == degree - order
    return 4.0 * radius / (order + np.sqrt(1.0 - roots ** 2).sum())


def torus(major: float, minor: float, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Regular grid torus: vertices crowd on the inner side (per-vertex means are biased there)."""
    mesh = trimesh.creation.torus(major_radius=major, minor_radius=minor,
                                  major_sections=sections, minor_sections=sections)
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def plane_patch(n: int = 40, size: float = 20.0, jitter: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """An irregular triangulation of a flat square (z = 0), vertices jittered within the plane."""
    rng = np.random.default_rng(1)
    x, y = np.meshgrid(np.linspace(0.0, size, n), np.linspace(0.0, size, n))
    points = np.column_stack([x.ravel(), y.ravel()])
    inner = (points > 0.0).all(axis=1) & (points < size).all(axis=1)
    points[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) * size / (n - 1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    faces = np.concatenate([np.column_stack([i, i + 1, i + n + 1]), np.column_stack([i, i + n + 1, i + n])])
    return np.column_stack([points, np.zeros(len(points))]), faces.astype(np.int64)


# --------------------------------------------------------------------------
# wavelength
# --------------------------------------------------------------------------


@pytest.mark.parametrize("degree", [6, 10])
def test_zonal_harmonic_wavelength_is_the_spacing_of_its_nodal_circles(degree):
    expected = nodal_wavelength(degree, 0)
    errors = [abs(fold_wavelength(*harmonic_sphere(level, degree, 0)) / expected - 1.0) for level in (4, 5)]
    # measured: l = 6: 0.09% / 0.01%, l = 10: 0.11% / 0.002%
    assert errors[0] < 5e-3 and errors[1] < 1e-3
    assert errors[1] < errors[0] / 2  # converges with the mesh
    assert expected == pytest.approx(2 * np.pi * RADIUS / np.sqrt(degree * (degree + 1)), rel=0.01)


def test_tesseral_harmonic_wavelength_counts_meridians_and_circles():
    # Y_63: 6 half meridians and 3 circles; 2 pi R / sqrt(l (l+1)) would be 29.1 mm, the nodal lines give 21.0
    expected = nodal_wavelength(6, 3)
    errors = [abs(fold_wavelength(*harmonic_sphere(level, 6, 3)) / expected - 1.0) for level in (4, 5)]
    # measured 0.52% / 0.17%: the zero lines near the poles, where P_6^3 ~ sin^3 theta is small, are the last to settle
    assert errors[0] < 0.01 and errors[1] < 0.005
    assert errors[1] < errors[0]


def test_torus_wavelength_is_its_tube_circumference():
    # H - <H> = cos v / (2 (R + r cos v)) vanishes on the top and bottom circles (radius R):
    # L = 4 pi R, A = 4 pi^2 R r, so 2 A / L = 2 pi r: one gyrus (outside) and one sulcus (inside).
    major, minor = 30.0, 10.0
    assert fold_wavelength(*torus(major, minor, 64)) == pytest.approx(2 * np.pi * minor, rel=2e-3)


def test_wavelength_is_in_mm_and_scales_with_the_surface():
    vertices, faces = harmonic_sphere(4, 6, 0)
    small = fold_wavelength(vertices / 3.0, faces, sigma_mm=DEFAULT_SIGMA_MM / 3.0)
    assert small == pytest.approx(fold_wavelength(vertices, faces) / 3.0, rel=1e-6)


def test_zero_line_length_of_a_linear_field_on_a_plane():
    vertices, faces = plane_patch(size=20.0)
    # the line x = 7.3 crosses the whole 20 mm square; linear interpolation is exact for a linear field
    assert zero_line_length(vertices, faces, vertices[:, 0] - 7.3) == pytest.approx(20.0, rel=1e-12)
    assert zero_line_length(vertices, faces, np.ones(len(vertices))) == 0.0


# --------------------------------------------------------------------------
# smoothed curvatures
# --------------------------------------------------------------------------


@pytest.mark.parametrize("level", [3, 4, 5])
def test_sphere_smoothed_curvatures_are_one_over_r_at_every_resolution(level):
    measures = measure_fold_size(*icosphere(level))
    # measured relative error 0.5% / 0.1% / 0.03% for K (the inscribed polyhedron's area is below 4 pi R^2)
    assert measures.smoothed_abs_gaussian_curvature == pytest.approx(1.0 / RADIUS ** 2, rel=0.01)
    assert measures.smoothed_abs_mean_curvature == pytest.approx(1.0 / RADIUS, rel=0.01)
    # K stays positive after smoothing, so its integral is the Gauss-Bonnet 4 pi
    assert measures.integral_abs_gaussian_curvature == pytest.approx(4 * np.pi, rel=1e-8)


def test_torus_area_weighted_curvature_is_unbiased_where_the_vertex_mean_is_not():
    major, minor = 30.0, 10.0
    vertices, faces = torus(major, minor, 64)
    exact = 2.0 / (np.pi * major * minor)  # int |K| dA = 8 pi over the area 4 pi^2 R r
    # The grid crowds vertices on the inner (saddle) side: the per-vertex mean is 8% high.
    assert mean_abs_gaussian_curvature(vertices, faces) / exact - 1.0 > 0.05
    # Smoothing damps K ~ cos v (wavelength 2 pi r) by 1 / (1 + t / r^2) = 0.995; measured 0.9953.
    damping = 1.0 / (1.0 + 0.5 * DEFAULT_SIGMA_MM ** 2 / minor ** 2)
    measures = measure_fold_size(vertices, faces)
    assert measures.smoothed_abs_gaussian_curvature == pytest.approx(exact * damping, rel=2e-3)
    assert measures.integral_abs_gaussian_curvature == pytest.approx(8 * np.pi * damping, rel=2e-3)
    assert measures.smoothed_abs_mean_curvature == pytest.approx(1.0 / (2.0 * minor), rel=1e-3)


def test_plane_patch_has_no_curvature_and_no_wavelength():
    measures = measure_fold_size(*plane_patch())
    assert measures.smoothed_abs_gaussian_curvature == pytest.approx(0.0, abs=1e-12)
    assert measures.smoothed_abs_mean_curvature == pytest.approx(0.0, abs=1e-12)
    assert measures.integral_abs_gaussian_curvature == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(measures.fold_wavelength)


def test_bent_plane_patch_has_the_curvature_of_its_cylinder():
    # the boundary carries no curvature, the interior that of a cylinder of radius 40 mm: |H| = 1 / 80
    vertices, faces = plane_patch(size=20.0)
    angle = vertices[:, 0] / 40.0
    bent = np.column_stack([40.0 * np.sin(angle), vertices[:, 1], 40.0 * (1.0 - np.cos(angle))])
    measures = measure_fold_size(bent, faces)
    # K of the jittered mesh of a developable surface is not zero at each vertex, but small against H^2
    # (measured 1.1% of it); without the boundary's angle defects removed it would be ~ pi per boundary vertex
    assert measures.smoothed_abs_gaussian_curvature < 0.03 / 80.0 ** 2
    # the boundary ring (1/40 of the vertices' area on each side) holds no H: allow 10%
    assert measures.smoothed_abs_mean_curvature == pytest.approx(1.0 / 80.0, rel=0.1)


# --------------------------------------------------------------------------
# smoothing
# --------------------------------------------------------------------------


def mixed_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return _mean_curvature_and_areas(_face_geometry(vertices, faces))[1]


def test_smoothing_keeps_the_area_weighted_mean_of_a_field():
    vertices, faces = harmonic_sphere(4, 6, 3)
    values = np.random.default_rng(0).normal(size=(len(vertices), 2)) + [3.0, -1.0]
    smoothed = smooth_at_scale(vertices, faces, values)
    mass = mixed_areas(vertices, faces)
    np.testing.assert_allclose(mass @ smoothed, mass @ values, rtol=1e-9)
    assert not np.allclose(smoothed, values, rtol=0.1)  # while the field itself changes


@pytest.mark.parametrize("degree", [2, 20])
def test_smoothing_damps_a_mode_by_one_over_one_plus_t_k2(degree):
    # On a 2 mm sphere, Y_l0 is a Laplace-Beltrami eigenfunction with k^2 = l (l+1) / R^2:
    # l = 2 has wavelength 5.1 mm (damped to 0.57), l = 20 0.61 mm << sigma = 1 mm (damped to 0.019).
    radius = 2.0
    vertices, faces = icosphere(5, radius)
    mode = real_harmonic(vertices / radius, degree, 0)
    smoothed = smooth_at_scale(vertices, faces, mode)
    mass = mixed_areas(vertices, faces)
    measured = (mass @ (smoothed * mode)) / (mass @ (mode * mode))
    expected = 1.0 / (1.0 + 0.5 * DEFAULT_SIGMA_MM ** 2 * degree * (degree + 1) / radius ** 2)
    # the discrete eigenvalue of l = 20 (8 edges per wavelength) is 4% low: measured 0.0194 against 0.0187
    assert measured == pytest.approx(expected, rel=0.02 if degree == 2 else 0.06)
    assert np.abs(smoothed - measured * mode).max() < 0.05 * measured  # it stays that mode


def test_solver_agrees_with_the_sparse_factorisation(monkeypatch):
    vertices, faces = harmonic_sphere(3, 6, 3)
    values = np.random.default_rng(2).normal(size=len(vertices))
    iterative = smooth_at_scale(vertices, faces, values)
    monkeypatch.setattr(fold_size, "SOLVER_MAX_ITERATIONS", 1)  # force the SuperLU fallback
    direct = smooth_at_scale(vertices, faces, values)
    # the iteration stops at a relative residual of SOLVER_RTOL = 1e-7 (measured difference 1e-7 of the field)
    np.testing.assert_allclose(iterative, direct, rtol=0, atol=10 * fold_size.SOLVER_RTOL * np.abs(values).max())


def test_zero_scale_leaves_a_field_unchanged():
    vertices, faces = icosphere(3)
    values = np.random.default_rng(3).normal(size=len(vertices))
    np.testing.assert_allclose(smooth_at_scale(vertices, faces, values, sigma_mm=0.0), values, rtol=1e-9)


@pytest.mark.parametrize("sigma", [-1.0, float("nan"), float("inf")])
def test_bad_scale_is_rejected(sigma):
    with pytest.raises(ValueError, match="sigma_mm"):
        measure_fold_size(*icosphere(2), sigma_mm=sigma)


def test_field_of_the_wrong_shape_is_rejected():
    vertices, faces = icosphere(2)
    with pytest.raises(ValueError, match="n_vertices"):
        smooth_at_scale(vertices, faces, np.zeros(len(vertices) + 1))


# --------------------------------------------------------------------------
# in every snapshot
# --------------------------------------------------------------------------


def test_snapshot_carries_the_fold_size_measures():
    vertices, faces = harmonic_sphere(4, 6, 3)
    snapshot = measure_snapshot(vertices, faces)
    alone = measure_fold_size(vertices, faces)
    assert isinstance(alone, FoldSizeMeasures) and alone.sigma_mm == DEFAULT_SIGMA_MM
    for name in ("smoothed_abs_gaussian_curvature", "smoothed_abs_mean_curvature",
                 "integral_abs_gaussian_curvature", "fold_wavelength"):
        assert getattr(snapshot, name) == pytest.approx(getattr(alone, name), rel=1e-12)
        assert name in fold_size.VARIABLE_ATTRS
