"""Measures of fold size in physical units that converge with the mesh.

The per-vertex curvatures of :mod:`foldframe.geometry.measures` see the mesh as
much as the folds: a per-vertex mean of ``|K_i|`` weights dense regions more,
and its value grows with the resolution wherever there is vertex-level noise.
The measures here look at the surface through a fixed physical scale instead.

Smoothing at a scale ``sigma`` (mm) is one implicit step of the heat equation
with the cotangent Laplacian ``L`` (positive semi-definite, the P1 stiffness
matrix) and the lumped mass ``M`` (mixed Voronoi areas):

    (M + t L) u = M u0,   t = sigma^2 / 2   [mm^2]

(``t = sigma^2 / 2`` is the heat time whose kernel is a Gaussian of standard
deviation ``sigma``.)  A mode of wavenumber ``k`` (wavelength ``2 pi / k``) is
multiplied by ``1 / (1 + t k^2)``, and ``1^T M u = 1^T M u0`` exactly, so the
area-weighted mean of a field is kept.  Curvatures enter as their integrals over
the vertex areas (the angle defect for K, ``H A_mixed`` for H), so the smoothed
K integrates to ``2 pi chi`` whatever the vertex areas.

Measures (:func:`measure_fold_size`), all at the scale ``sigma``:

* ``smoothed_abs_gaussian_curvature``: ``sum_i M_i |K_s,i| / sum_i M_i``, 1/mm^2;
* ``smoothed_abs_mean_curvature``: ``sum_i M_i |H_s,i| / sum_i M_i``, 1/mm;
* ``integral_abs_gaussian_curvature``: ``sum_i M_i |K_s,i|`` (dimensionless):
  ``4 pi`` for a convex closed surface, and what the saddles of the folds add;
* ``fold_wavelength``: ``2 A / L`` in mm, with ``A`` the surface area and ``L``
  the total length of the zero lines of ``H_s - <H_s>`` (smoothed mean
  curvature minus its area-weighted mean, which removes the curvature of the
  brain's overall shape), found by linear interpolation in each face.  For
  parallel stripes of wavelength ``lambda`` the zero lines are ``lambda / 2``
  apart, so ``2 A / L = lambda`` exactly; for an isotropic random pattern of
  wavenumber ``k`` it gives ``4 sqrt(2) / k``, 0.90 of ``2 pi / k`` (nodal-line
  density ``k / (2 sqrt 2)`` of random waves, Berry 2002, J. Phys. A 35, 3025).
  It is the mean spacing between gyral and sulcal halves, counted along the
  surface; it needs no eigen-decomposition and no reference surface, so it costs
  one face loop.  NaN when the smoothed mean curvature is uniform (a plane, or a
  surface without any variation above rounding).

On an open mesh the boundary vertices carry no curvature (their angle defect
and Laplacian measure the boundary, not the surface); they still take part in
the smoothing (natural, no-flux boundary).

Solver: the system is symmetric positive definite and well conditioned
(``cond ~ 1 + 8 t / h^2``); a Jacobi-preconditioned conjugate gradient written
as a numba kernel around the measures' cotangent-Laplacian kernel solves it to
a relative residual of 1e-7 in a few dozen iterations.  scipy ships no sparse
Cholesky; its SuperLU ``splu`` factorisation cost more than all the other
per-snapshot measures together, and ``scipy.sparse.linalg.cg`` spent most of
its time in threaded BLAS dot products on a busy machine (docs/speed.md,
"Numbers behind design choices").  SuperLU stays as the fallback should the
iteration not converge.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from foldframe.geometry.measures import (
    _angle_defects,
    _cotangent_laplacian_kernel,
    _face_geometry,
    _FaceGeometry,
    _mean_curvature_and_areas,
    _scatter_corners_kernel,
)

__all__ = [
    "DEFAULT_SIGMA_MM",
    "VARIABLE_ATTRS",
    "FoldSizeMeasures",
    "smooth_at_scale",
    "zero_line_length",
    "fold_wavelength",
    "measure_fold_size",
]

# Smoothing scale of the fold-size measures, mm: well below the folds of a
# fetal cortex (several mm wide) and above the edges of a 41k-vertex surface
# (about 0.5 mm), so the measures stop changing once the mesh resolves 1 mm.
DEFAULT_SIGMA_MM = 1.0

# Relative residual |r| / |b| at which the heat step's solve stops.
SOLVER_RTOL = 1e-7
SOLVER_MAX_ITERATIONS = 5000

# fold_wavelength is NaN when the RMS of H_s - <H_s> times sqrt(area) (a
# dimensionless curvature variation) is below this: rounding noise, not folds.
MIN_CURVATURE_VARIATION = 1e-8


# Units and descriptions of the fold-size variables of a run's Dataset (attrs).
VARIABLE_ATTRS = {
    "smoothed_abs_gaussian_curvature": {
        "units": "1/mm^2",
        "description": f"area-weighted mean |K| after heat smoothing at sigma = {DEFAULT_SIGMA_MM:g} mm"},
    "smoothed_abs_mean_curvature": {
        "units": "1/mm",
        "description": f"area-weighted mean |H| after heat smoothing at sigma = {DEFAULT_SIGMA_MM:g} mm"},
    "integral_abs_gaussian_curvature": {
        "units": "1",
        "description": f"integral of |K| smoothed at sigma = {DEFAULT_SIGMA_MM:g} mm (4 pi if convex)"},
    "fold_wavelength": {
        "units": "mm",
        "description": f"2 area / length of the zero lines of H smoothed at sigma = {DEFAULT_SIGMA_MM:g} mm "
                       "minus its mean (NaN if H is uniform)"},
}


# --------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------


@njit(cache=True)
def _heat_step_cg_kernel(faces, cotangents, mass, inverse_diagonal, t, rhs, rtol, max_iterations):
    """Solve ``(diag(mass) + t L) x = rhs`` for the 3 columns of ``rhs (n_v, 3)`` by Jacobi-PCG.

    ``L x`` is :func:`_cotangent_laplacian_kernel` applied to the field ``x``
    (it computes ``sum_j w_ij (x_i - x_j)`` for any ``(n_v, 3)`` array).
    Returns ``x (n_v, 3)`` and the number of iterations (``max_iterations`` if
    some column did not reach ``|r| <= rtol |rhs|``).
    """
    n = rhs.shape[0]
    x = np.zeros((n, 3))
    r = rhs.copy()
    p = np.empty((n, 3))
    ap = np.empty((n, 3))
    rz = np.zeros(3)
    rr = np.zeros(3)
    for i in range(n):
        for c in range(3):
            z = r[i, c] * inverse_diagonal[i]
            p[i, c] = z
            rz[c] += r[i, c] * z
            rr[c] += r[i, c] * r[i, c]
    tolerance = rtol * rtol * rr
    for iteration in range(max_iterations):
        converged = True
        for c in range(3):
            if rr[c] > tolerance[c]:
                converged = False
        if converged:
            return x, iteration
        lp = _cotangent_laplacian_kernel(p, faces, cotangents)
        pap = np.zeros(3)
        for i in range(n):
            for c in range(3):
                ap[i, c] = mass[i] * p[i, c] + t * lp[i, c]
                pap[c] += p[i, c] * ap[i, c]
        alpha = np.zeros(3)
        for c in range(3):
            if pap[c] > 0.0:
                alpha[c] = rz[c] / pap[c]
            elif rr[c] > tolerance[c]:
                return x, max_iterations  # breakdown: the matrix is singular along p
        rz_new = np.zeros(3)
        rr[:] = 0.0
        for i in range(n):
            for c in range(3):
                x[i, c] += alpha[c] * p[i, c]
                r[i, c] -= alpha[c] * ap[i, c]
                z = r[i, c] * inverse_diagonal[i]
                rz_new[c] += r[i, c] * z
                rr[c] += r[i, c] * r[i, c]
        beta = np.zeros(3)
        for c in range(3):
            if rz[c] > 0.0:
                beta[c] = rz_new[c] / rz[c]
        for i in range(n):
            for c in range(3):
                p[i, c] = r[i, c] * inverse_diagonal[i] + beta[c] * p[i, c]
        rz = rz_new
    return x, max_iterations


@njit(cache=True)
def _zero_line_length_kernel(vertices, faces, values):
    """Total length (mm) of the zero level set of the per-face linear interpolant of ``values (n_v,)``.

    A vertex value ``>= 0`` counts as positive, so each face crossed by the
    zero line holds exactly one segment, between two of its edges.
    """
    total = 0.0
    point = np.empty((2, 3))
    for f in range(faces.shape[0]):
        found = 0
        for c in range(3):
            i = faces[f, c]
            j = faces[f, (c + 1) % 3]
            if (values[i] >= 0.0) != (values[j] >= 0.0):
                s = values[i] / (values[i] - values[j])
                for d in range(3):
                    point[found, d] = vertices[i, d] + s * (vertices[j, d] - vertices[i, d])
                found += 1
        if found == 2:
            dx = point[0, 0] - point[1, 0]
            dy = point[0, 1] - point[1, 1]
            dz = point[0, 2] - point[1, 2]
            total += np.sqrt(dx * dx + dy * dy + dz * dz)
    return total


# --------------------------------------------------------------------------
# heat smoothing
# --------------------------------------------------------------------------


def _boundary_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Boolean ``(n_v,)``: vertices on the mesh boundary.

    Around an interior vertex of an oriented manifold mesh the incident faces
    form a closed fan, so the next and previous corners of those faces are the
    same vertices and ``sum(next - prev)`` is zero; around a boundary vertex the
    fan is open and the sum is ``last - first``, never zero.
    """
    step = (np.roll(faces, -1, axis=1) - np.roll(faces, 1, axis=1)).astype(np.float64)
    return _scatter_corners_kernel(faces, step, n_vertices) != 0.0


def _heat_matrix(geometry: _FaceGeometry, mass: np.ndarray, t: float):
    """``diag(mass) + t L`` as a scipy CSC matrix (the factorised fallback, and a reference for tests)."""
    import scipy.sparse as sp

    faces, n = geometry.faces, geometry.n_vertices
    # edge (faces[:, c+1], faces[:, c+2]) is opposite corner c and weighs cot(c) / 2
    i = np.roll(faces, -1, axis=1).T.ravel()
    j = np.roll(faces, -2, axis=1).T.ravel()
    w = 0.5 * geometry.cotangents.T.ravel()
    off = sp.csc_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    degree = np.bincount(i, w, n) + np.bincount(j, w, n)
    return (sp.diags(mass + t * degree) - t * off).tocsc()


def _heat_step(geometry: _FaceGeometry, mass: np.ndarray, rhs: np.ndarray, sigma_mm: float) -> np.ndarray:
    """Solve ``(M + t L) u = rhs`` with ``t = sigma^2 / 2`` for ``rhs (n_v, 3)``; returns ``u (n_v, 3)``."""
    t = 0.5 * sigma_mm ** 2
    cot = geometry.cotangents
    # L_ii: each face gives vertex faces[f, c] the weights of its two edges, cot of the other two corners / 2
    degree = _scatter_corners_kernel(geometry.faces, 0.5 * (cot.sum(axis=1, keepdims=True) - cot),
                                     geometry.n_vertices)
    diagonal = mass + t * degree
    inverse_diagonal = np.zeros_like(diagonal)
    np.divide(1.0, diagonal, out=inverse_diagonal, where=diagonal > 0.0)
    inverse_diagonal[diagonal <= 0.0] = 1.0
    rhs = np.ascontiguousarray(rhs, dtype=np.float64)
    u, iterations = _heat_step_cg_kernel(geometry.faces, cot, mass, inverse_diagonal, t, rhs,
                                          SOLVER_RTOL, SOLVER_MAX_ITERATIONS)
    if iterations >= SOLVER_MAX_ITERATIONS:
        from scipy.sparse.linalg import splu

        u = splu(_heat_matrix(geometry, mass, t)).solve(rhs)
    return u


def _checked_sigma(sigma_mm: float) -> float:
    sigma_mm = float(sigma_mm)
    if not np.isfinite(sigma_mm) or sigma_mm < 0.0:
        raise ValueError(f"sigma_mm must be a finite length >= 0 in mm, got {sigma_mm}")
    return sigma_mm


def smooth_at_scale(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                 sigma_mm: float = DEFAULT_SIGMA_MM) -> np.ndarray:
    """A per-vertex field smoothed at the physical scale ``sigma_mm`` (one implicit heat step).

    ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int, ``values``
    ``(n_vertices,)`` or ``(n_vertices, k)`` in any unit.  Solves
    ``(M + t L) u = M values`` with ``t = sigma_mm^2 / 2`` mm^2, ``L`` the
    cotangent Laplacian and ``M`` the mixed Voronoi areas.  The area-weighted
    mean ``sum M u / sum M`` equals that of ``values``; a mode of wavelength
    ``lambda`` is damped by ``1 / (1 + 2 pi^2 sigma^2 / lambda^2)``.  Returns an
    array of the shape and unit of ``values``.
    """
    sigma_mm = _checked_sigma(sigma_mm)
    geometry = _face_geometry(vertices, faces)
    _, mass = _mean_curvature_and_areas(geometry)
    values = np.asarray(values, dtype=np.float64)
    if values.shape[:1] != (geometry.n_vertices,) or values.ndim not in (1, 2):
        raise ValueError(f"values must have shape (n_vertices,) or (n_vertices, k), got {values.shape}")
    columns = values.reshape(geometry.n_vertices, -1)
    smoothed = np.empty_like(columns)
    for start in range(0, columns.shape[1], 3):  # the kernel solves three columns at once
        block = np.zeros((geometry.n_vertices, 3))
        width = min(3, columns.shape[1] - start)
        block[:, :width] = mass[:, None] * columns[:, start:start + width]
        smoothed[:, start:start + width] = _heat_step(geometry, mass, block, sigma_mm)[:, :width]
    return smoothed.reshape(values.shape)


# --------------------------------------------------------------------------
# fold size
# --------------------------------------------------------------------------


def zero_line_length(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray) -> float:
    """Length (mm) of the zero lines of a per-vertex field, linear in each face.

    ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int,
    ``values (n_vertices,)``.  A value of exactly 0 counts as positive.
    """
    geometry = _face_geometry(vertices, faces)
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.shape != (geometry.n_vertices,):
        raise ValueError(f"values must have shape ({geometry.n_vertices},), got {values.shape}")
    return float(_zero_line_length_kernel(geometry.vertices, geometry.faces, values))


@dataclass(frozen=True)
class FoldSizeMeasures:
    """Fold-size measures of one surface at the smoothing scale ``sigma_mm`` (see the module docstring).

    ``sigma_mm`` mm, ``smoothed_abs_gaussian_curvature`` 1/mm^2,
    ``smoothed_abs_mean_curvature`` 1/mm, ``integral_abs_gaussian_curvature``
    dimensionless, ``fold_wavelength`` mm (NaN without curvature variation).
    """

    sigma_mm: float
    smoothed_abs_gaussian_curvature: float
    smoothed_abs_mean_curvature: float
    integral_abs_gaussian_curvature: float
    fold_wavelength: float


def _fold_size(geometry: _FaceGeometry, angle_defects: np.ndarray, mean_h: np.ndarray,
               mixed_areas: np.ndarray, sigma_mm: float) -> FoldSizeMeasures:
    """The fold-size measures from the per-vertex curvatures a snapshot already has."""
    interior = ~_boundary_vertices(geometry.faces, geometry.n_vertices)
    rhs = np.zeros((geometry.n_vertices, 3))
    rhs[:, 0] = np.where(interior, angle_defects, 0.0)
    rhs[:, 1] = np.where(interior, mean_h * mixed_areas, 0.0)
    smoothed = _heat_step(geometry, mixed_areas, rhs, sigma_mm)
    total_mass = float(mixed_areas.sum())
    if total_mass <= 0.0:
        return FoldSizeMeasures(sigma_mm, 0.0, 0.0, 0.0, float("nan"))
    integral_abs_k = float(mixed_areas @ np.abs(smoothed[:, 0]))
    h_s = smoothed[:, 1]
    variation = h_s - float(mixed_areas @ h_s) / total_mass
    rms_variation = np.sqrt(float(mixed_areas @ variation ** 2) / total_mass)
    area = float(geometry.areas.sum())
    wavelength = float("nan")
    if rms_variation * np.sqrt(area) >= MIN_CURVATURE_VARIATION:
        length = _zero_line_length_kernel(geometry.vertices, geometry.faces, variation)
        if length > 0.0:
            wavelength = 2.0 * area / length
    return FoldSizeMeasures(
        sigma_mm=sigma_mm,
        smoothed_abs_gaussian_curvature=integral_abs_k / total_mass,
        smoothed_abs_mean_curvature=float(mixed_areas @ np.abs(h_s)) / total_mass,
        integral_abs_gaussian_curvature=integral_abs_k,
        fold_wavelength=wavelength,
    )


def measure_fold_size(vertices: np.ndarray, faces: np.ndarray,
                      sigma_mm: float = DEFAULT_SIGMA_MM) -> FoldSizeMeasures:
    """All :class:`FoldSizeMeasures` of a surface at the scale ``sigma_mm`` (mm).

    ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int, a consistently
    oriented (closed or open) triangle mesh.
    """
    sigma_mm = _checked_sigma(sigma_mm)
    geometry = _face_geometry(vertices, faces)
    mean_h, mixed_areas = _mean_curvature_and_areas(geometry)
    return _fold_size(geometry, _angle_defects(geometry), mean_h, mixed_areas, sigma_mm)


def fold_wavelength(vertices: np.ndarray, faces: np.ndarray, sigma_mm: float = DEFAULT_SIGMA_MM) -> float:
    """Fold wavelength ``2 A / L`` (mm) from the zero lines of the smoothed mean curvature.

    See the module docstring; NaN when the smoothed mean curvature is uniform.
    """
    return measure_fold_size(vertices, faces, sigma_mm).fold_wavelength
