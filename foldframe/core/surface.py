"""`Surface`: a closed, oriented triangulated surface and its derived topology.

The surface is the outer surface of the cortical plate.  Coordinates are in mm.
Topology (edges, hinges, adjacency) is derived once at construction; positions
change during a run but the topology never does.

On construction the surface is checked (:func:`foldframe.geometry.mesh_checks.check_surface`):
a surface that is not closed, not 2-manifold, inconsistently oriented, has
degenerate or duplicate faces or non-finite coordinates is refused with a
one-line :class:`~foldframe.errors.SurfaceError`; a surface whose orientation is
merely flipped (normals pointing inwards everywhere) is silently re-oriented.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from foldframe.errors import SurfaceError

INDEX = np.int64  # every index array in foldframe is int64, so numba compiles one signature


@dataclass(frozen=True, eq=False)
class Surface:
    """A closed triangulated 2-manifold surface.

    Attributes
    ----------
    vertices : (n_vertices, 3) float64, mm
    faces : (n_faces, 3) int64, counter-clockwise seen from outside
    edges : (n_edges, 2) int64, unique undirected edges with ``edges[:, 0] < edges[:, 1]``
    hinges : (n_edges, 2) int64, the two vertices opposite edge ``e`` in its two faces
        (the "p, q" of the paper's bending term, eq. 3)
    edge_faces : (n_edges, 2) int64, the two faces sharing each edge
    face_edges : (n_faces, 3) int64, edge ``face_edges[f, k]`` joins corners ``k`` and
        ``(k + 1) % 3`` of face ``f``
    vertex_edge_ptr, vertex_edge_idx : CSR vertex-to-edge adjacency, (n_vertices + 1,) and
        (2 n_edges,) int64: the edges at vertex ``i`` are
        ``vertex_edge_idx[vertex_edge_ptr[i]:vertex_edge_ptr[i + 1]]``
    source : where the surface came from (file name or "arrays"), used in messages
    """

    vertices: np.ndarray
    faces: np.ndarray
    edges: np.ndarray = field(repr=False)
    hinges: np.ndarray = field(repr=False)
    edge_faces: np.ndarray = field(repr=False)
    face_edges: np.ndarray = field(repr=False)
    vertex_edge_ptr: np.ndarray = field(repr=False)
    vertex_edge_idx: np.ndarray = field(repr=False)
    source: str = "arrays"

    @classmethod
    def from_arrays(cls, vertices: np.ndarray, faces: np.ndarray, *, source: str = "arrays",
                    check: bool = True) -> "Surface":
        """Build a surface from a vertex array (mm) and a face array.

        Raises :class:`SurfaceError` naming ``source`` when the surface is not a
        closed, consistently oriented 2-manifold (see the module docstring).
        """
        from foldframe.geometry.mesh_checks import check_surface, orient_outward

        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        faces = np.asarray(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise SurfaceError(f"{source}: vertices must have shape (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise SurfaceError(f"{source}: faces must have shape (n, 3), got {faces.shape}")
        if faces.size and not np.issubdtype(faces.dtype, np.integer):
            raise SurfaceError(f"{source}: faces must be integer vertex indices, got {faces.dtype}")
        faces = np.ascontiguousarray(faces, dtype=INDEX)
        if check:
            check_surface(vertices, faces, source)
            faces = orient_outward(vertices, faces, source)
        topo = build_topology(faces, len(vertices))
        return cls(vertices=vertices, faces=faces, source=source, **topo)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def mean_edge_length(self, positions: np.ndarray | None = None) -> float:
        """Mean edge length in mm, at ``positions`` (default: the surface's own vertices)."""
        x = self.vertices if positions is None else positions
        return float(np.linalg.norm(x[self.edges[:, 0]] - x[self.edges[:, 1]], axis=1).mean())

    def face_areas(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Face areas, (n_faces,) float64 mm^2, at ``positions`` (default: own vertices)."""
        x = self.vertices if positions is None else positions
        a, b, c = x[self.faces[:, 0]], x[self.faces[:, 1]], x[self.faces[:, 2]]
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)

    def vertex_normals(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Area-weighted unit vertex normals, (n_vertices, 3) float64, pointing outwards."""
        x = self.vertices if positions is None else positions
        a, b, c = x[self.faces[:, 0]], x[self.faces[:, 1]], x[self.faces[:, 2]]
        face_normals = np.cross(b - a, c - a)  # length = twice the area: area weighting for free
        normals = np.zeros_like(x)
        for corner in range(3):  # three vectorised passes, not a loop over faces
            np.add.at(normals, self.faces[:, corner], face_normals)
        return normals / np.linalg.norm(normals, axis=1, keepdims=True)

    def lumped_masses(self, face_areas: np.ndarray, density: float = 1.0) -> np.ndarray:
        """Per-vertex lumped masses ``m_i = sum_f density * A_f / 3``, (n_vertices,) float64."""
        return np.bincount(self.faces.ravel(), weights=np.repeat(density * face_areas / 3.0, 3),
                           minlength=self.n_vertices)

    def with_vertices(self, vertices: np.ndarray) -> "Surface":
        """The same topology at other positions (no checks are repeated)."""
        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        if vertices.shape != self.vertices.shape:
            raise SurfaceError(f"{self.source}: new vertices have shape {vertices.shape}, "
                               f"expected {self.vertices.shape}")
        return Surface(vertices=vertices, faces=self.faces, edges=self.edges, hinges=self.hinges,
                       edge_faces=self.edge_faces, face_edges=self.face_edges,
                       vertex_edge_ptr=self.vertex_edge_ptr, vertex_edge_idx=self.vertex_edge_idx,
                       source=self.source)


def build_topology(faces: np.ndarray, n_vertices: int) -> dict[str, np.ndarray]:
    """Edges, hinges and adjacency of a closed manifold triangle mesh (vectorised numpy).

    Assumes the mesh passed :func:`foldframe.geometry.mesh_checks.check_surface`: every
    undirected edge has exactly two faces.  Edges are sorted by (i, j) so that
    springs stream through memory in vertex order.
    """
    n_faces = len(faces)
    half = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)  # (3F, 2)
    key_sorted = np.sort(half, axis=1)
    edges, inverse = np.unique(key_sorted, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    face_edges = inverse.reshape(n_faces, 3).astype(INDEX)
    order = np.argsort(inverse, kind="stable")
    face_of_half = np.repeat(np.arange(n_faces, dtype=INDEX), 3)
    corner_of_half = np.tile(np.arange(3), n_faces)
    opposite = faces[face_of_half, (corner_of_half + 2) % 3]
    edge_faces = face_of_half[order].reshape(-1, 2)
    hinges = opposite[order].reshape(-1, 2)
    vertex_edge_idx = np.argsort(edges.ravel(), kind="stable") // 2
    counts = np.bincount(edges.ravel(), minlength=n_vertices)
    vertex_edge_ptr = np.concatenate([[0], np.cumsum(counts)])
    return dict(
        edges=np.ascontiguousarray(edges, dtype=INDEX),
        hinges=np.ascontiguousarray(hinges, dtype=INDEX),
        edge_faces=np.ascontiguousarray(edge_faces, dtype=INDEX),
        face_edges=np.ascontiguousarray(face_edges, dtype=INDEX),
        vertex_edge_ptr=vertex_edge_ptr.astype(INDEX),
        vertex_edge_idx=np.ascontiguousarray(vertex_edge_idx, dtype=INDEX),
    )
