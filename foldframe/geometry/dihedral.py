"""Dihedral angles of a triangle mesh: the per-hinge bend that shows whether folds are resolved.

A fold resolved by the mesh bends each hinge by about ``h / (fold radius)``, so the mean |dihedral
angle| falls in proportion to the edge length ``h`` under refinement; folds a few edges wide keep
it constant.  trimesh's face-adjacency angles (the angle between the normals of the two faces of
each interior edge) are used as they are.
"""
from __future__ import annotations

import numpy as np
import trimesh


def dihedral_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """|angle| between the normals of the two faces at each interior edge, rad: (n_interior_edges,).

    ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int.
    """
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces), process=False)
    return np.asarray(mesh.face_adjacency_angles, dtype=np.float64)


def mean_abs_dihedral_angle(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean |dihedral angle| over the interior edges, rad (0 for a plane)."""
    return float(dihedral_angles(vertices, faces).mean())
