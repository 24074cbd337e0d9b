"""Vertex orders with locality: neighbours on the surface close together in memory.

A step's loops gather and scatter the rows of the vertex arrays (positions, velocities,
forces) along the mesh's edges.  An icosphere numbers its vertices level by level, so an
edge's two ends can lie megabytes apart; on two threads the vertex slabs of the fused passes
(:mod:`foldframe.core.fusion.vertex_blocks`) then share cache lines of the force array.  A bandwidth-
reducing order puts each vertex's neighbours near it (measured on the default scene at 41k and
164k vertices: docs/speed.md, "A vertex order with locality", has what it gains).
The order comes from scipy's reverse Cuthill-McKee (``scipy.sparse.csgraph``), not written here.
Plain arrays in and out; the scenes build their :class:`~foldframe.core.surface.Surface` from them.
"""
from __future__ import annotations

import numpy as np

VERTEX_ORDERS = ("as-built", "rcm")
"""Names a scene may ask for: the order the mesh was built in, or reverse Cuthill-McKee."""


def locality_order(edges: np.ndarray, n_vertices: int) -> np.ndarray:
    """(n_vertices,) int64 permutation, new vertex ``k`` = old vertex ``perm[k]``: reverse
    Cuthill-McKee on the graph of ``edges`` (n_edges, 2) int64."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    return reverse_cuthill_mckee((graph + graph.T).tocsr(), symmetric_mode=True).astype(np.int64)


def bandwidth(edges: np.ndarray) -> int:
    """The largest index distance between an edge's two vertices."""
    return int(np.abs(edges[:, 0] - edges[:, 1]).max())


def renumbered(vertices: np.ndarray, faces: np.ndarray, perm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` with the vertices in the order ``perm`` (:func:`locality_order`) and
    the faces renumbered, each keeping its corners' order (so its orientation), and sorted by
    their smallest vertex, so that edges and hinges derived from them follow the vertex order.
    vertices (n, 3) float64 mm, faces (n_faces, 3) int64."""
    perm = np.asarray(perm, dtype=np.int64)
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(len(perm), dtype=np.int64)
    new_faces = inverse[faces]
    new_faces = new_faces[np.argsort(new_faces.min(axis=1), kind="stable")]
    return np.ascontiguousarray(vertices[perm]), np.ascontiguousarray(new_faces)
