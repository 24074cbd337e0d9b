"""Geometric measures of a closed triangulated surface (cortex snapshot).

Everything here works on a closed, consistently oriented triangle mesh:

* ``vertices``: ``(n_vertices, 3)`` float64, millimetres;
* ``faces``: ``(n_faces, 3)`` int64, corners counter-clockwise seen from
  outside, so face normals point outwards.

Measures (units in brackets):

* surface, face and vertex areas [mm^2];
* Gaussian curvature K by the angle defect over the barycentric vertex area
  [1/mm^2], and its mean absolute value over vertices (Nie et al. 2010, Fig. 4b);
* signed mean curvature H from the cotangent Laplacian over the mixed Voronoi
  area of Meyer et al. 2003 [1/mm], positive on a convex sphere (gyral crowns
  positive, sulcal fundi negative);
* convex hull area [mm^2] and the 3D gyrification index (surface area over
  hull area, dimensionless);
* region means and curvature-map differences over boolean vertex masks;

Per-element loops are numba kernels over plain contiguous arrays; the public
functions are thin wrappers.  :mod:`foldframe.geometry.snapshot_measures` computes every
per-snapshot measure, these and the fold-size ones, sharing the per-face work.

Degenerate triangles: a face whose doubled area is below
``_DEGENERATE_RELATIVE_AREA`` times its longest squared edge gets zero
cotangent weights (it is ignored by the Laplacian); corner angles are computed
with ``atan2`` and are always finite; a vertex whose area is zero gets
curvature 0.  So no function returns NaN or inf on a sliver.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import ConvexHull

__all__ = [
    "face_areas",
    "total_area",
    "vertex_areas",
    "gaussian_curvature",
    "mean_abs_gaussian_curvature",
    "mean_curvature",
    "convex_hull_area",
    "gyrification_index",
    "region_mean",
    "curvature_map_difference",
]

# A face is treated as degenerate (zero cotangent weights) when
# |e1 x e2| <= _DEGENERATE_RELATIVE_AREA * (longest edge)^2, i.e. when its
# smallest angle is below about 1e-12 rad; cotangents are then bounded by ~1e12.
_DEGENERATE_RELATIVE_AREA = 1e-12


# --------------------------------------------------------------------------
# numba kernels (plain contiguous arrays in, arrays out)
# --------------------------------------------------------------------------


@njit(cache=True)
def _difference(vertices, i, j):
    """``x_j - x_i`` as a tuple (mm)."""
    return (vertices[j, 0] - vertices[i, 0],
            vertices[j, 1] - vertices[i, 1],
            vertices[j, 2] - vertices[i, 2])


@njit(cache=True)
def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True)
def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0])


@njit(cache=True)
def _face_geometry_kernel(vertices, faces):
    """Per-face area, corner angles, corner cotangents and area vector.

    Returns ``areas (n_f,)`` mm^2, ``angles (n_f, 3)`` rad, ``cotangents
    (n_f, 3)`` (zero on degenerate faces), ``area_vectors (n_f, 3)`` mm^2
    (cross product of two edges: twice the area along the outward normal).
    Corner ``c`` of face ``f`` is vertex ``faces[f, c]``.
    """
    n_faces = faces.shape[0]
    areas = np.empty(n_faces)
    angles = np.empty((n_faces, 3))
    cotangents = np.zeros((n_faces, 3))
    area_vectors = np.empty((n_faces, 3))
    for f in range(n_faces):
        i, j, k = faces[f, 0], faces[f, 1], faces[f, 2]
        e_ij = _difference(vertices, i, j)
        e_jk = _difference(vertices, j, k)
        e_ki = _difference(vertices, k, i)
        cross = _cross(e_ij, _difference(vertices, i, k))
        double_area = np.sqrt(_dot(cross, cross))
        areas[f] = 0.5 * double_area
        for d in range(3):
            area_vectors[f, d] = cross[d]
        # dot of the two edges leaving each corner (edge vectors point i->j->k->i)
        corner_dots = (-_dot(e_ki, e_ij), -_dot(e_ij, e_jk), -_dot(e_jk, e_ki))
        longest_sq = max(_dot(e_ij, e_ij), _dot(e_jk, e_jk), _dot(e_ki, e_ki))
        degenerate = double_area <= _DEGENERATE_RELATIVE_AREA * longest_sq
        for c in range(3):
            # |u x v| is the same doubled area at every corner; atan2 is finite
            # even for coincident points.
            angles[f, c] = np.arctan2(double_area, corner_dots[c])
            if not degenerate:
                cotangents[f, c] = corner_dots[c] / double_area
    return areas, angles, cotangents, area_vectors


@njit(cache=True)
def _scatter_corners_kernel(faces, corner_values, n_vertices):
    """Sum per-corner values ``(n_f, 3)`` onto their vertices -> ``(n_v,)``."""
    totals = np.zeros(n_vertices)
    for f in range(faces.shape[0]):
        for c in range(3):
            totals[faces[f, c]] += corner_values[f, c]
    return totals


@njit(cache=True)
def _scatter_face_thirds_kernel(faces, face_values, n_vertices):
    """Give a third of each face value to each of its corners -> ``(n_v,)``."""
    totals = np.zeros(n_vertices)
    for f in range(faces.shape[0]):
        third = face_values[f] / 3.0
        for c in range(3):
            totals[faces[f, c]] += third
    return totals


@njit(cache=True)
def _scatter_face_vectors_kernel(faces, face_vectors, n_vertices):
    """Sum each face vector ``(n_f, 3)`` onto its three vertices -> ``(n_v, 3)``."""
    totals = np.zeros((n_vertices, 3))
    for f in range(faces.shape[0]):
        for c in range(3):
            for d in range(3):
                totals[faces[f, c], d] += face_vectors[f, d]
    return totals


@njit(cache=True)
def _mixed_voronoi_areas_kernel(vertices, faces, areas, cotangents):
    """Mixed Voronoi vertex areas (Meyer et al. 2003, Fig. 4) -> ``(n_v,)`` mm^2.

    Non-obtuse face: each corner P gets its Voronoi part
    ``(|PQ|^2 cot R + |PR|^2 cot Q) / 8``.  Obtuse face: the obtuse corner gets
    half the face area, the two others a quarter each.
    """
    mixed = np.zeros(vertices.shape[0])
    for f in range(faces.shape[0]):
        obtuse_corner = -1
        for c in range(3):
            if cotangents[f, c] < 0.0:
                obtuse_corner = c
        for c in range(3):
            p = faces[f, c]
            if obtuse_corner == -1:
                q = faces[f, (c + 1) % 3]
                r = faces[f, (c + 2) % 3]
                e_pq = _difference(vertices, p, q)
                e_pr = _difference(vertices, p, r)
                # edge pq is opposite corner c+2 (r), edge pr opposite corner c+1 (q)
                mixed[p] += (_dot(e_pq, e_pq) * cotangents[f, (c + 2) % 3]
                             + _dot(e_pr, e_pr) * cotangents[f, (c + 1) % 3]) / 8.0
            elif c == obtuse_corner:
                mixed[p] += areas[f] / 2.0
            else:
                mixed[p] += areas[f] / 4.0
    return mixed


@njit(cache=True)
def _cotangent_laplacian_kernel(vertices, faces, cotangents):
    """``sum_j (cot a_ij + cot b_ij) (x_i - x_j) / 2`` per vertex -> ``(n_v, 3)`` mm.

    Each face adds, for its edge ``ij`` opposite corner ``k``,
    ``cot(k) / 2 * (x_i - x_j)`` to ``i`` and the opposite to ``j``.
    """
    result = np.zeros((vertices.shape[0], 3))
    for f in range(faces.shape[0]):
        for c in range(3):
            i = faces[f, (c + 1) % 3]
            j = faces[f, (c + 2) % 3]
            half_weight = 0.5 * cotangents[f, c]
            for d in range(3):
                term = half_weight * (vertices[i, d] - vertices[j, d])
                result[i, d] += term
                result[j, d] -= term
    return result


# --------------------------------------------------------------------------
# shared per-face work
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _FaceGeometry:
    """Per-face quantities computed once and shared by the measures."""

    vertices: np.ndarray      # (n_v, 3) float64, mm, contiguous
    faces: np.ndarray         # (n_f, 3) int64, contiguous
    areas: np.ndarray         # (n_f,) mm^2
    angles: np.ndarray        # (n_f, 3) rad
    cotangents: np.ndarray    # (n_f, 3), zero on degenerate faces
    area_vectors: np.ndarray  # (n_f, 3) mm^2, twice the area along the normal

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[0]


def _as_mesh_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous float64 vertices and int64 faces, with their shapes checked."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n_vertices, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (n_faces, 3), got {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= vertices.shape[0]):
        raise ValueError(f"faces index vertices outside 0..{vertices.shape[0] - 1}")
    return vertices, faces


def _face_geometry(vertices: np.ndarray, faces: np.ndarray) -> _FaceGeometry:
    vertices, faces = _as_mesh_arrays(vertices, faces)
    areas, angles, cotangents, area_vectors = _face_geometry_kernel(vertices, faces)
    return _FaceGeometry(vertices, faces, areas, angles, cotangents, area_vectors)


def _divide_or_zero(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """``numerator / denominator`` where the denominator is positive, 0 elsewhere."""
    result = np.zeros_like(numerator)
    positive = denominator > 0.0
    np.divide(numerator, denominator, out=result, where=positive)
    return result


def _barycentric_areas(geometry: _FaceGeometry) -> np.ndarray:
    return _scatter_face_thirds_kernel(geometry.faces, geometry.areas, geometry.n_vertices)


def _angle_defects(geometry: _FaceGeometry) -> np.ndarray:
    """``2 pi - sum of the corner angles`` per vertex ``(n_v,)``, rad: the integral of K over its area."""
    return 2.0 * np.pi - _scatter_corners_kernel(geometry.faces, geometry.angles, geometry.n_vertices)


def _gaussian_curvature(geometry: _FaceGeometry) -> np.ndarray:
    return _divide_or_zero(_angle_defects(geometry), _barycentric_areas(geometry))


def _mean_curvature_and_areas(geometry: _FaceGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Signed H ``(n_v,)`` 1/mm and the mixed Voronoi areas ``(n_v,)`` mm^2 it is taken over."""
    mixed_areas = _mixed_voronoi_areas_kernel(
        geometry.vertices, geometry.faces, geometry.areas, geometry.cotangents)
    laplacian = _cotangent_laplacian_kernel(geometry.vertices, geometry.faces, geometry.cotangents)
    # Meyer et al.: K(x_i) = laplacian_i / A_mixed = 2 H n; so |K| / 2 = |H|.
    magnitude = _divide_or_zero(np.linalg.norm(laplacian, axis=1), mixed_areas) / 2.0
    normals = _scatter_face_vectors_kernel(geometry.faces, geometry.area_vectors, geometry.n_vertices)
    sign = np.sign(np.einsum("ij,ij->i", laplacian, normals))
    return sign * magnitude, mixed_areas


def _mean_curvature(geometry: _FaceGeometry) -> np.ndarray:
    return _mean_curvature_and_areas(geometry)[0]


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of each triangle.

    Parameters: ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int.
    Returns ``(n_faces,)`` float64, mm^2.
    """
    return _face_geometry(vertices, faces).areas


def total_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Surface area of the mesh, mm^2 (sum of the face areas)."""
    return float(face_areas(vertices, faces).sum())


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Barycentric vertex areas: a third of the area of each incident face.

    Returns ``(n_vertices,)`` float64, mm^2; they sum to :func:`total_area`.
    """
    return _barycentric_areas(_face_geometry(vertices, faces))


def gaussian_curvature(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Gaussian curvature per vertex by the angle defect, 1/mm^2.

    ``K_i = (2 pi - sum of the corner angles at i) / A_i`` with ``A_i`` the
    barycentric vertex area (:func:`vertex_areas`).  On a closed mesh
    ``sum_i K_i A_i = 2 pi chi`` exactly (discrete Gauss-Bonnet).
    A vertex of zero area gets 0.  Returns ``(n_vertices,)`` float64.
    """
    return _gaussian_curvature(_face_geometry(vertices, faces))


def mean_abs_gaussian_curvature(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Unweighted average over vertices of ``|K_i|`` (Nie et al. 2010, Fig. 4b), 1/mm^2."""
    return float(np.mean(np.abs(gaussian_curvature(vertices, faces))))


def mean_curvature(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed mean curvature ``H = (kappa1 + kappa2) / 2`` per vertex, 1/mm.

    Discretisation (Meyer et al. 2003): the cotangent Laplacian
    ``L_i = sum_j (cot a_ij + cot b_ij) (x_i - x_j) / 2`` divided by the mixed
    Voronoi area ``A_mixed,i`` is the mean-curvature normal ``2 H n``, so
    ``|H| = |L_i| / (2 A_mixed,i)``.  The sign is that of ``L_i . n_i`` with
    ``n_i`` the area-weighted vertex normal: positive on a convex sphere
    (radius R gives +1/R), i.e. gyral crowns positive, sulcal fundi negative.

    Obtuse triangles use Meyer's mixed area; degenerate (zero-area) faces get
    zero cotangent weights and a vertex of zero area gets 0, so the result is
    always finite.  Returns ``(n_vertices,)`` float64.
    """
    return _mean_curvature(_face_geometry(vertices, faces))


def convex_hull_area(vertices: np.ndarray) -> float:
    """Surface area of the convex hull of the vertices, mm^2.

    Computed by ``scipy.spatial.ConvexHull(vertices).area`` (Qhull).
    ``vertices``: ``(n_vertices, 3)`` mm, not all coplanar.
    """
    return float(ConvexHull(np.asarray(vertices, dtype=np.float64)).area)


def gyrification_index(vertices: np.ndarray, faces: np.ndarray) -> float:
    """3D gyrification index: surface area / convex hull area (dimensionless).

    Above 1 for a folded sphere-like cortex, but not bounded below by 1 in
    general: a thin torus, or two plates joined by a stalk, has less area than
    its hull.
    """
    return total_area(vertices, faces) / convex_hull_area(vertices)


def _checked_mask(region_mask: np.ndarray, n_vertices: int) -> np.ndarray:
    mask = np.asarray(region_mask)
    if mask.dtype != np.bool_:
        raise ValueError(f"region mask must be boolean, got dtype {mask.dtype}")
    if mask.shape != (n_vertices,):
        raise ValueError(f"region mask has shape {mask.shape}, expected ({n_vertices},)")
    return mask


def region_mean(values: np.ndarray, region_mask: np.ndarray) -> float:
    """Mean of a per-vertex array over a boolean vertex mask.

    ``values (n_vertices,)``, ``region_mask (n_vertices,)`` bool; the result has
    the units of ``values``.  Raises ValueError if the mask is not boolean, does
    not match ``values`` in shape, or selects no vertex.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise ValueError(f"values must have shape (n_vertices,), got {values.shape}")
    mask = _checked_mask(region_mask, values.shape[0])
    if not mask.any():
        raise ValueError("region mask selects no vertex")
    return float(values[mask].mean())


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2)))


def curvature_map_difference(
    h: np.ndarray,
    h_baseline: np.ndarray,
    region_mask: np.ndarray | None = None,
) -> dict[str, float]:
    """RMS difference between two per-vertex curvature maps on the same mesh.

    ``h``, ``h_baseline``: ``(n_vertices,)`` (e.g. mean curvature, 1/mm).
    Returns ``{"rms_all": ...}`` when ``region_mask`` is None, otherwise
    ``{"rms_inside": ..., "rms_outside": ...}``: RMS of ``h - h_baseline`` over
    the vertices inside / outside the boolean ``(n_vertices,)`` mask, in the
    units of ``h``.  Raises ValueError on shape mismatch or when the mask, or
    its complement, is empty.
    """
    h = np.asarray(h, dtype=np.float64)
    h_baseline = np.asarray(h_baseline, dtype=np.float64)
    if h.ndim != 1 or h.shape != h_baseline.shape:
        raise ValueError(
            f"h and h_baseline must both have shape (n_vertices,), got {h.shape} and {h_baseline.shape}")
    difference = h - h_baseline
    if region_mask is None:
        return {"rms_all": _rms(difference)}
    mask = _checked_mask(region_mask, h.shape[0])
    if not mask.any():
        raise ValueError("region mask selects no vertex")
    if mask.all():
        raise ValueError("region mask selects every vertex, so there is no outside")
    return {"rms_inside": _rms(difference[mask]), "rms_outside": _rms(difference[~mask])}
