"""Proximity: vertex-triangle and edge-edge pairs closer than a distance, and when such a list
built at reference positions is still complete after the surface moved.

:func:`near_pairs` is the query the self-intersection constraint and the contact force
share (on the grid of :mod:`foldframe.geometry.spatial_grid`); :func:`affine_drift`,
:func:`affine_fit` and :func:`near_list_is_complete` decide when it must be rebuilt.
All arrays are int64 indices / float64 mm, C-contiguous.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from foldframe.geometry.spatial_grid import box_pairs, build_grid, element_boxes, grid_cell_size, point_box_pairs
from foldframe.geometry.triangles import point, point_triangle_sq_distance, segment_segment_sq_distance

__all__ = ["vertex_face_adjacency", "NearPairs", "near_pairs", "affine_drift", "affine_fit", "near_list_is_complete"]

# --------------------------------------------------------------------------
# proximity: vertex-triangle and edge-edge pairs closer than a distance
# --------------------------------------------------------------------------


def vertex_face_adjacency(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR vertex-to-face adjacency: faces at vertex ``i`` are ``idx[ptr[i]:ptr[i + 1]]``.

    Returns ``ptr`` (n_vertices + 1,) and ``idx`` (3 n_faces,) int64.
    """
    flat = faces.ravel()
    idx = (np.argsort(flat, kind="stable") // 3).astype(np.int64)
    ptr = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=n_vertices))]).astype(np.int64)
    return ptr, idx


@dataclass(frozen=True, eq=False)
class NearPairs:
    """Vertex-triangle and edge-edge pairs closer than some distance.

    vt : (k, 2) int64, rows ``(vertex, face)``; vt_distance : (k,) float64 mm
    ee : (l, 2) int64, rows ``(edge a, edge b)`` with ``a < b``; ee_distance : (l,) float64 mm
    """

    vt: np.ndarray
    vt_distance: np.ndarray
    ee: np.ndarray
    ee_distance: np.ndarray

    @property
    def n_pairs(self) -> int:
        return len(self.vt) + len(self.ee)


@njit(cache=True)
def _faces_disjoint(faces, f, g) -> bool:
    for i in range(3):
        for j in range(3):
            if faces[f, i] == faces[g, j]:
                return False
    return True


@njit(cache=True)
def _filter_vertex_triangle_kernel(vertices, faces, vf_ptr, vf_idx, cand, limit2, keep, dist) -> np.int64:
    """Keep (v, t) candidates closer than sqrt(limit2) on which some face at v shares no vertex with t."""
    n = 0
    for k in range(cand.shape[0]):
        v, t = cand[k, 0], cand[k, 1]
        d2 = point_triangle_sq_distance(point(vertices, v), point(vertices, faces[t, 0]),
                                        point(vertices, faces[t, 1]), point(vertices, faces[t, 2]))
        if d2 >= limit2:
            continue
        ok = False
        for i in range(vf_ptr[v], vf_ptr[v + 1]):
            if _faces_disjoint(faces, vf_idx[i], t):
                ok = True
                break
        if not ok:
            continue
        keep[n, 0] = v
        keep[n, 1] = t
        dist[n] = np.sqrt(d2)
        n += 1
    return n


@njit(cache=True)
def _filter_edge_edge_kernel(vertices, edges, edge_faces, faces, cand, limit2, keep, dist) -> np.int64:
    """Keep (a, b) edge candidates closer than sqrt(limit2) lying on two faces that share no vertex."""
    n = 0
    for k in range(cand.shape[0]):
        a, b = cand[k, 0], cand[k, 1]
        d2 = segment_segment_sq_distance(point(vertices, edges[a, 0]), point(vertices, edges[a, 1]),
                                         point(vertices, edges[b, 0]), point(vertices, edges[b, 1]))
        if d2 >= limit2:
            continue
        ok = False
        for i in range(2):
            for j in range(2):
                if _faces_disjoint(faces, edge_faces[a, i], edge_faces[b, j]):
                    ok = True
        if not ok:
            continue
        keep[n, 0] = a
        keep[n, 1] = b
        dist[n] = np.sqrt(d2)
        n += 1
    return n


def near_pairs(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray, edge_faces: np.ndarray,
               vf_ptr: np.ndarray, vf_idx: np.ndarray, distance: float, edge_pairs: bool = True) -> NearPairs:
    """Vertex-triangle and edge-edge pairs closer than ``distance`` mm that lie on disjoint triangles.

    A pair counts when some triangle holding its vertex (or first edge) shares no vertex
    with some triangle holding its triangle (or second edge): these are exactly the pairs
    whose distances make up the distance between two vertex-disjoint triangles, which is
    what keeps such triangles from crossing.  Pairs that lie only on triangles sharing a
    vertex (the rim of one vertex's fan, a vertex and the triangle across a hinge from its
    own) are left out, so a mesh's own sliver triangles never count as "near".

    vertices (n, 3) float64 mm; faces (m, 3), edges (e, 2), edge_faces (e, 2) int64;
    ``vf_ptr, vf_idx`` from :func:`vertex_face_adjacency`; ``edge_pairs=False`` skips the
    edge-edge search (vertex-triangle contact forces need only the first kind).
    """
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    limit2 = float(distance) ** 2
    lo, hi = element_boxes(vertices, faces, distance)
    tri_grid = build_grid(lo, hi, grid_cell_size(vertices, edges, distance))
    vt_cand = point_box_pairs(tri_grid, vertices, faces)
    vt = np.empty((len(vt_cand), 2), dtype=np.int64)
    vt_dist = np.empty(len(vt_cand))
    n_vt = int(_filter_vertex_triangle_kernel(vertices, faces, vf_ptr, vf_idx, vt_cand, limit2, vt, vt_dist))
    if not edge_pairs:
        return NearPairs(vt=vt[:n_vt], vt_distance=vt_dist[:n_vt], ee=np.zeros((0, 2), dtype=np.int64),
                         ee_distance=np.zeros(0))

    lo, hi = element_boxes(vertices, edges, 0.5 * distance)
    edge_grid = build_grid(lo, hi, grid_cell_size(vertices, edges, 0.5 * distance))
    ee_cand = box_pairs(edge_grid, edges)
    ee = np.empty((len(ee_cand), 2), dtype=np.int64)
    ee_dist = np.empty(len(ee_cand))
    n_ee = int(_filter_edge_edge_kernel(vertices, edges, edge_faces, faces, ee_cand, limit2, ee, ee_dist))
    return NearPairs(vt=vt[:n_vt], vt_distance=vt_dist[:n_vt], ee=ee[:n_ee], ee_distance=ee_dist[:n_ee])


# --------------------------------------------------------------------------
# when a near-pair list built at x_ref is still complete
# --------------------------------------------------------------------------


@njit(cache=True)
def _affine_moments(y, x_ref):
    """Centroids of y and x_ref and the moments M = sum dy dr^T, S = sum dr dr^T (3x3)."""
    n = y.shape[0]
    cy = np.zeros(3)
    cr = np.zeros(3)
    for i in range(n):
        for k in range(3):
            cy[k] += y[i, k]
            cr[k] += x_ref[i, k]
    cy /= n
    cr /= n
    m = np.zeros((3, 3))
    sr = np.zeros((3, 3))
    for i in range(n):
        for a in range(3):
            dy = y[i, a] - cy[a]
            for b in range(3):
                r = x_ref[i, b] - cr[b]
                m[a, b] += dy * r
                sr[a, b] += (x_ref[i, a] - cr[a]) * r
    return cy, cr, m, sr


@njit(cache=True)
def _affine_residual(y, z, x_ref, cy, cr, a) -> float:
    """Largest distance (mm) of a vertex of y or z from its image ``cy + a (x_ref - cr)``."""
    worst = 0.0
    for i in range(y.shape[0]):
        r0, r1, r2 = x_ref[i, 0] - cr[0], x_ref[i, 1] - cr[1], x_ref[i, 2] - cr[2]
        for arr in (y, z):
            d2 = 0.0
            for k in range(3):
                e = arr[i, k] - cy[k] - (a[k, 0] * r0 + a[k, 1] * r1 + a[k, 2] * r2)
                d2 += e * e
            worst = max(worst, d2)
    return np.sqrt(worst)


def affine_drift(y: np.ndarray, z: np.ndarray, x_ref: np.ndarray) -> tuple[float, float]:
    """How far ``y`` and ``z`` are from an affine image of ``x_ref``: ``(stretch, R)``.

    y, z, x_ref : (n, 3) float64 mm.  The affine map ``phi(x) = mean(y) + A (x - mean(x_ref))`` is
    fitted to ``y`` by least squares; ``stretch`` is the smallest singular value of ``A`` and
    ``R`` (mm) the largest distance of a vertex of ``y`` or ``z`` from its image.  For any positions
    between ``y`` and ``z`` vertex by vertex, two vertex-disjoint parts of the surface are then at
    least ``stretch * (their distance at x_ref) - 2 R`` apart (``phi`` shrinks no distance by more
    than ``stretch``; a point of a triangle or edge is off by a convex combination of its corners'
    offsets).  Growth, even anisotropic, and rigid motion are close to affine, so a growing
    surface keeps its near-pair list far longer than a plain drift bound allows.
    """
    fit = affine_fit(y, x_ref)
    if fit is None:  # a flat or degenerate reference: no affine fit, no help
        return 0.0, np.inf
    cy, cr, a, stretch = fit
    return stretch, float(_affine_residual(y, z, x_ref, cy, cr, a))


def affine_fit(y: np.ndarray, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """The least-squares affine map ``phi(x) = cy + A (x - cr)`` taking ``x_ref`` to ``y`` ((n, 3) mm).

    Returns ``(cy, cr, A, stretch)`` (``cy, cr`` (3,) the centroids, ``A`` (3, 3), ``stretch`` its
    smallest singular value), or None when the reference is flat or degenerate.
    """
    cy, cr, m, sr = _affine_moments(y, x_ref)
    try:
        a = np.linalg.solve(sr.T, m.T).T  # A = M S^-1
    except np.linalg.LinAlgError:
        return None
    if not np.isfinite(a).all():
        return None
    stretch = float(np.linalg.svd(a, compute_uv=False).min())
    return cy, cr, np.ascontiguousarray(a), stretch


def near_list_is_complete(stretch: float, drift: float, distance: float, skin: float) -> bool:
    """A list of the pairs closer than ``distance + skin`` at x_ref still holds every pair closer than
    ``distance`` (mm) when ``stretch (distance + skin) - 2 drift >= distance`` (see :func:`affine_drift`)."""
    return stretch > 0.0 and stretch * (distance + skin) - 2.0 * drift >= distance
