"""Meshes with a known continuum curvature for the shell tests: near-equilateral tubes and icospheres."""
from __future__ import annotations

import math

import numpy as np
import trimesh

from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface


def tube(radius: float, n_around: int, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """An open cylinder of ``radius`` mm: ``n_rows`` rings of ``n_around`` vertices, alternate rings
    turned by half a step and spaced ``sqrt(3)/2`` of a step, so the triangles are near-equilateral.
    Returns vertices (n, 3) mm and faces (m, 3) int64, counter-clockwise seen from outside."""
    a = 2.0 * math.pi * radius / n_around
    r = np.arange(n_rows)[:, None]
    k = np.arange(n_around)[None, :]
    phi = 2.0 * math.pi * (k + 0.5 * (r % 2)) / n_around
    z = np.broadcast_to(r * math.sqrt(3.0) / 2.0 * a, phi.shape)
    vertices = np.stack([radius * np.cos(phi), radius * np.sin(phi), z], -1).reshape(-1, 3)
    rr, kk = np.meshgrid(np.arange(n_rows - 1), np.arange(n_around), indexing="ij")
    rr, kk = rr.ravel(), kk.ravel()

    def idx(row, col):
        return row * n_around + col % n_around

    even = rr % 2 == 0
    first = np.where(even[:, None], np.stack([idx(rr, kk), idx(rr, kk + 1), idx(rr + 1, kk)], 1),
                     np.stack([idx(rr, kk), idx(rr, kk + 1), idx(rr + 1, kk + 1)], 1))
    second = np.where(even[:, None], np.stack([idx(rr, kk + 1), idx(rr + 1, kk + 1), idx(rr + 1, kk)], 1),
                      np.stack([idx(rr, kk), idx(rr + 1, kk + 1), idx(rr + 1, kk)], 1))
    faces = np.concatenate([first, second]).astype(np.int64)
    return vertices, faces


def open_hinges(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For an open mesh: the interior edges' two faces and tips (as ``Surface.edge_faces`` and
    ``Surface.hinges``) and the face areas (mm^2), from trimesh's face adjacency."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    edge_faces = np.ascontiguousarray(mesh.face_adjacency, dtype=np.int64)
    tips = np.ascontiguousarray(mesh.face_adjacency_unshared, dtype=np.int64)
    return edge_faces, tips, np.ascontiguousarray(mesh.area_faces)


def sphere_state(subdivisions: int, radius: float = 10.0) -> State:
    """A State at rest on an icosphere (10 * 4^s + 2 vertices) of ``radius`` mm."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    surface = Surface.from_arrays(mesh.vertices, mesh.faces)
    return State.initial(Scene(surface=surface, regions={}))
