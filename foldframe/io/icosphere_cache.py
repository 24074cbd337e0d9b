"""Icospheres kept on disk: trimesh builds one once per machine, later runs read it back.

A run of the built-in fetal22 scene needs nothing else of trimesh, whose import costs a new process
0.4-0.8 s of CPU (networkx, scipy.spatial; measured on the project's cores), more than the whole
build of a small scene; sweeps, resumes and the tests start many such processes.  The arrays read back
are trimesh's, bit for bit (``np.savez`` stores them as they are).

The files live in ``<cache>/icospheres`` (``<cache>``: :func:`foldframe.core.fusion.generated_module.cache_dir`,
``FOLDFRAME_CACHE_DIR`` when set), named by the subdivision count and trimesh's version; written
atomically (:mod:`foldframe.io.atomic_npz`), as the tetrahedralizations are.
"""
from __future__ import annotations

from importlib.metadata import version

import numpy as np

from foldframe.core.fusion.generated_module import cache_dir
from foldframe.io.atomic_npz import write_npz_atomically


def cached_icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's ``icosphere(subdivisions)``: vertices (n, 3) float64 on the unit sphere (as trimesh makes
    them, not renormalised) and faces (m, 3) int64, from the cache when it has them."""
    path = cache_dir() / "icospheres" / f"icosphere_{int(subdivisions)}_trimesh_{version('trimesh')}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            return np.array(data["vertices"], dtype=np.float64), np.array(data["faces"], dtype=np.int64)
    except (OSError, ValueError, KeyError):
        pass
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=int(subdivisions))
    vertices = np.array(sphere.vertices, dtype=np.float64)
    faces = np.array(sphere.faces, dtype=np.int64)
    write_npz_atomically(path, vertices=vertices, faces=faces)
    return vertices, faces

