"""How good a tetrahedral mesh is: signed volumes, orientation, boundary, dihedral angles, radius ratios
(vectorised numpy).

Used to judge a mesher's output (:mod:`foldframe.geometry.tetrahedralize`, docs/volume_meshes.md)
and in tests.  The radius ratio ``3 r_in / r_circ`` is 1 for a regular tet and 0 for a flat one;
a sliver (four nearly coplanar corners with no short edge) has a good radius-edge ratio but a
small radius ratio and a dihedral angle near 0 or 180 degrees, so the three are reported together.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the six edges (i, j) of a tet and the two corners (k, l) off each
_EDGES = ((0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2), (2, 3, 0, 1))
_FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``det[x1-x0, x2-x0, x3-x0] / 6`` per tet, (n_tets,) float64 (units of ``nodes`` cubed)."""
    a = nodes[tets[:, 1]] - nodes[tets[:, 0]]
    b = nodes[tets[:, 2]] - nodes[tets[:, 0]]
    c = nodes[tets[:, 3]] - nodes[tets[:, 0]]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def positively_oriented(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``tets`` (n_tets, 4) int64 with the last two corners of every negative tet swapped."""
    out = np.array(tets, dtype=np.int64, copy=True)
    flip = signed_volumes(nodes, out) < 0
    out[flip, 2], out[flip, 3] = tets[flip, 3], tets[flip, 2]
    return out


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """The triangles of positively oriented ``tets`` that belong to one tet only, (n_faces, 3) int64,
    counter-clockwise seen from outside."""
    local = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # a positive tet's faces, outward
    faces = tets[:, local].reshape(-1, 3)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    return np.ascontiguousarray(faces[counts[inverse.ravel()] == 1], dtype=np.int64)


def dihedral_angles(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """The six interior dihedral angles of each tet, (n_tets, 6) float64, degrees."""
    p = nodes[tets]
    out = np.empty((len(tets), 6))
    for column, (i, j, k, l) in enumerate(_EDGES):
        edge = p[:, j] - p[:, i]
        edge /= np.linalg.norm(edge, axis=1)[:, None]
        u = p[:, k] - p[:, i]
        v = p[:, l] - p[:, i]
        u -= np.einsum("ij,ij->i", u, edge)[:, None] * edge  # the parts perpendicular to the edge
        v -= np.einsum("ij,ij->i", v, edge)[:, None] * edge
        cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        out[:, column] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return out


def radius_ratios(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``3 r_in / r_circ`` per tet, (n_tets,) float64: 1 for a regular tet, 0 for a flat one."""
    p = nodes[tets]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    area = sum(0.5 * np.linalg.norm(np.cross(p[:, j] - p[:, i], p[:, k] - p[:, i]), axis=1) for i, j, k in _FACES)
    r_in = 0.5 * np.abs(det) / area  # 3 V / area with V = |det| / 6
    # circumcentre relative to corner 0
    centre = (np.einsum("ij,ij->i", a, a)[:, None] * np.cross(b, c) + np.einsum("ij,ij->i", b, b)[:, None]
              * np.cross(c, a) + np.einsum("ij,ij->i", c, c)[:, None] * np.cross(a, b)) / (2.0 * det[:, None])
    return 3.0 * r_in / np.linalg.norm(centre, axis=1)


@dataclass(frozen=True)
class TetQuality:
    """Summary of a mesh's quality (angles in degrees; volumes in the nodes' units cubed)."""

    n_nodes: int
    n_tets: int
    min_volume: float
    total_volume: float
    min_dihedral: float
    median_dihedral: float
    max_dihedral: float
    min_radius_ratio: float
    median_radius_ratio: float

    def row(self) -> str:
        """One line for tables and messages."""
        return (f"{self.n_nodes} nodes, {self.n_tets} tets, dihedral {self.min_dihedral:.1f}/"
                f"{self.median_dihedral:.1f}/{self.max_dihedral:.1f} deg (min/median/max), radius ratio "
                f"{self.min_radius_ratio:.3f} min, {self.median_radius_ratio:.3f} median")


def tet_quality(nodes: np.ndarray, tets: np.ndarray) -> TetQuality:
    """The :class:`TetQuality` of ``tets`` (n_tets, 4) over ``nodes`` (n_nodes, 3)."""
    tets = np.asarray(tets, dtype=np.int64)
    volume = signed_volumes(nodes, tets)
    angles = dihedral_angles(nodes, tets)
    ratios = radius_ratios(nodes, tets)
    return TetQuality(n_nodes=len(nodes), n_tets=len(tets), min_volume=float(volume.min()),
                      total_volume=float(volume.sum()), min_dihedral=float(angles.min()),
                      median_dihedral=float(np.median(angles)), max_dihedral=float(angles.max()),
                      min_radius_ratio=float(ratios.min()), median_radius_ratio=float(np.median(ratios)))
