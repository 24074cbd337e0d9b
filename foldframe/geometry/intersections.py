"""The exact self-intersection checker, and vertices inside constraint voxels.

:func:`find_self_intersections` returns every pair of triangles that share no
vertex and intersect (closed triangles: touching counts).  It is the judge the
tests apply to every constraint: a broad phase on triangle bounding boxes
(:mod:`foldframe.geometry.spatial_grid`, cells of one mean edge length) followed by the
orientation-predicate test of :func:`foldframe.geometry.triangles.triangles_intersect`.
Its robustness limits are those of that test: no false negatives; false
positives only for pairs within float64 rounding of touching.

Triangles that share a vertex or an edge are never tested (they always touch
there).  The IPC toolkit's ``has_intersections`` (the oracle in the tests) tests
edge-triangle pairs instead, so it also reports an edge piercing a triangle that
shares a vertex with the edge's triangles but not with the edge; such a crossing
within one vertex's fan is not reported here.  (The self-intersection constraint
still prevents it whenever the piercing edge's other triangle shares no vertex
with the pierced one, which fails only in tetrahedron-like pockets of four
mutually adjacent vertices; its tests check their states with ipctk too.)

:func:`vertices_in_mask` looks vertices up in a voxel mask (nearest voxel
centre, outside the grid = free), with the mask module's numba kernel.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.geometry.spatial_grid import candidate_triangle_pairs
from foldframe.geometry.triangles import point, triangles_intersect

if TYPE_CHECKING:
    from foldframe.geometry.voxel_mask import VoxelMask

__all__ = [
    "find_self_intersections",
    "has_self_intersections",
    "intersecting_pairs_among",
    "vertices_in_mask",
    "IntersectionReport",
    "check_surface_positions",
]

_CELL_FACTOR = 1.0  # checker grid cells of one mean edge length (boxes are not inflated)


@njit(cache=True)
def _intersecting_pairs_kernel(vertices, faces, candidates, first_only, keep) -> np.int64:
    """Rows of ``candidates`` (triangle pairs) that intersect, into ``keep``; returns how many."""
    n = 0
    for k in range(candidates.shape[0]):
        a, b = candidates[k, 0], candidates[k, 1]
        if triangles_intersect(point(vertices, faces[a, 0]), point(vertices, faces[a, 1]),
                               point(vertices, faces[a, 2]), point(vertices, faces[b, 0]),
                               point(vertices, faces[b, 1]), point(vertices, faces[b, 2])):
            keep[n, 0] = a
            keep[n, 1] = b
            n += 1
            if first_only:
                break
    return n


def _edges_of(faces: np.ndarray) -> np.ndarray:
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(half, axis=1), axis=0)


def _as_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"expected vertices (n, 3) and faces (m, 3), got {vertices.shape} and {faces.shape}")
    if not np.isfinite(vertices).all():
        raise ValueError("vertices must be finite")
    return vertices, faces


def intersecting_pairs_among(vertices: np.ndarray, faces: np.ndarray, candidates: np.ndarray,
                             first_only: bool = False) -> np.ndarray:
    """The rows of ``candidates`` ((k, 2) int64 triangle pairs) whose triangles intersect, (j, 2) int64."""
    candidates = np.ascontiguousarray(candidates, dtype=np.int64).reshape(-1, 2)
    keep = np.empty_like(candidates)
    n = int(_intersecting_pairs_kernel(vertices, faces, candidates, first_only, keep))
    return keep[:n]


def _sorted_pairs(pairs: np.ndarray) -> np.ndarray:
    pairs = np.sort(pairs, axis=1)
    return np.ascontiguousarray(pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))])


def find_self_intersections(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """Every pair of triangles that share no vertex and intersect (touching counts).

    vertices : (n_vertices, 3) float64 mm; faces : (n_faces, 3) int64; edges : (n_edges, 2)
    int64, optional (derived from the faces when not given; used for the grid's cell size).
    The mesh need not be closed.  Returns (k, 2) int64 face index pairs ``(a, b)`` with
    ``a < b``, sorted lexicographically, each pair once.
    """
    vertices, faces = _as_arrays(vertices, faces)
    if len(faces) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    edges = _edges_of(faces) if edges is None else np.ascontiguousarray(edges, dtype=np.int64)
    candidates = candidate_triangle_pairs(vertices, faces, edges, 0.0, _CELL_FACTOR)
    return _sorted_pairs(intersecting_pairs_among(vertices, faces, candidates))


def has_self_intersections(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray | None = None) -> bool:
    """True when two triangles that share no vertex intersect (see :func:`find_self_intersections`)."""
    vertices, faces = _as_arrays(vertices, faces)
    if len(faces) < 2:
        return False
    edges = _edges_of(faces) if edges is None else np.ascontiguousarray(edges, dtype=np.int64)
    candidates = candidate_triangle_pairs(vertices, faces, edges, 0.0, _CELL_FACTOR)
    return len(intersecting_pairs_among(vertices, faces, candidates, first_only=True)) > 0


def vertices_in_mask(vertices: np.ndarray, mask: "VoxelMask") -> np.ndarray:
    """Indices of vertices whose nearest voxel has a nonzero (constraint) label, (k,) int64 ascending.

    vertices : (n_vertices, 3) float64 mm; ``mask`` has ``labels`` (nx, ny, nz) uint8 and
    ``inverse_affine`` (4, 4) (world mm -> voxel index).  Points outside the grid are free.
    """
    from foldframe.geometry.voxel_mask import lookup_labels

    points = np.ascontiguousarray(vertices, dtype=np.float64)
    labels = np.ascontiguousarray(mask.labels, dtype=np.uint8)
    out = np.empty(len(points), dtype=np.uint8)
    lookup_labels(points, np.ascontiguousarray(mask.inverse_affine, dtype=np.float64), labels, out)
    return np.flatnonzero(out).astype(np.int64)


@dataclass(frozen=True)
class IntersectionReport:
    """What :func:`check_surface_positions` found.

    n_pairs : number of intersecting triangle pairs; pairs : (n_pairs, 2) int64 face pairs
    n_mask_vertices : vertices inside constraint voxels; mask_vertices : (n_mask_vertices,) int64
    """

    n_pairs: int
    pairs: np.ndarray = field(repr=False)
    n_mask_vertices: int = 0
    mask_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64), repr=False)

    @property
    def ok(self) -> bool:
        """No intersection and no vertex inside the mask."""
        return self.n_pairs == 0 and self.n_mask_vertices == 0

    def describe(self) -> str:
        """One line: "no violations", or the counts and the first offending pair / vertex."""
        if self.ok:
            return "no self-intersections and no vertex inside the mask"
        parts = []
        if self.n_pairs:
            a, b = self.pairs[0]
            parts.append(f"{self.n_pairs} intersecting triangle pairs (first: faces {a} and {b})")
        if self.n_mask_vertices:
            parts.append(f"{self.n_mask_vertices} vertices inside the mask (first: vertex {self.mask_vertices[0]})")
        return "; ".join(parts)


def check_surface_positions(vertices: np.ndarray, faces: np.ndarray, mask: "VoxelMask | None" = None,
                            edges: np.ndarray | None = None) -> IntersectionReport:
    """Self-intersections of a surface at ``vertices`` and, with a mask, vertices inside constraint voxels.

    vertices (n, 3) float64 mm; faces (m, 3) int64; mask : a VoxelMask or None.
    """
    pairs = find_self_intersections(vertices, faces, edges)
    inside = vertices_in_mask(vertices, mask) if mask is not None else np.zeros(0, dtype=np.int64)
    return IntersectionReport(n_pairs=len(pairs), pairs=pairs, n_mask_vertices=len(inside), mask_vertices=inside)
