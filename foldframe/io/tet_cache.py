"""Tetrahedralizations kept on disk: a surface is meshed once per machine (gmsh takes 0.9 CPU s on
fetal22 at subdivisions=3, 11 s at 4 and 124 s at 5), then read back in milliseconds.

The files live in ``<cache>/tetmeshes`` (``<cache>``: :func:`foldframe.core.fusion.generated_module.cache_dir`,
that is ``FOLDFRAME_CACHE_DIR`` when set), named by a hash of the surface's arrays, the edge
length, :data:`~foldframe.geometry.tetrahedralize.MESHER_VERSION` and gmsh's version; written
atomically, so sweep workers meshing the same surface at once do not read half a file.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from foldframe.core.fusion.generated_module import cache_dir
from foldframe.io.atomic_npz import write_npz_atomically
from foldframe.geometry.tetrahedralize import MESHER_VERSION, PlateGrading, tetrahedralize


def cached_tetrahedralization(vertices: np.ndarray, faces: np.ndarray, edge_length: float | None = None, *,
                              plate: PlateGrading | None = None,
                              source: str = "surface") -> tuple[np.ndarray, np.ndarray]:
    """:func:`~foldframe.geometry.tetrahedralize.tetrahedralize` of the surface (graded by ``plate`` when
    given), from the cache when it has it: ``nodes`` (n_nodes, 3) float64 (``nodes[:n]`` is ``vertices``),
    ``tets`` (n_tets, 4) int64."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    path = cache_path(vertices, faces, edge_length, plate)
    cached = _read(path, vertices)
    if cached is not None:
        return cached
    nodes, tets = tetrahedralize(vertices, faces, edge_length, plate=plate, source=source)
    write_npz_atomically(path, nodes=nodes, tets=tets)
    return nodes, tets


def cache_path(vertices: np.ndarray, faces: np.ndarray, edge_length: float | None,
               plate: PlateGrading | None = None) -> Path:
    """Where the tetrahedralization of this surface at this edge length (and plate grading) is kept."""
    import gmsh

    digest = hashlib.sha256()
    grading = () if plate is None else (repr((plate.edge, plate.depth, plate.ramp)).encode(),)
    for part in (vertices.tobytes(), faces.tobytes(), repr(edge_length).encode(), *grading,
                 f"mesher {MESHER_VERSION} gmsh {gmsh.__version__}".encode()):
        digest.update(part)
    return cache_dir() / "tetmeshes" / f"tets_{digest.hexdigest()[:24]}.npz"


def _read(path: Path, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The cached mesh, or None when there is none or it is unreadable or not of this surface."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            nodes, tets = data["nodes"], data["tets"]
    except (OSError, ValueError, KeyError):
        return None
    if nodes.ndim != 2 or len(nodes) < len(vertices) or not np.array_equal(nodes[:len(vertices)], vertices):
        return None
    return np.ascontiguousarray(nodes, dtype=np.float64), np.ascontiguousarray(tets, dtype=np.int64)

