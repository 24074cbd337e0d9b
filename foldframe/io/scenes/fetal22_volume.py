"""`fetal22-volume`: the built-in fetal22 brain as a solid, for the volumetric model (Tallinen 2016).

The scene is :func:`~foldframe.io.scenes.fetal22.build_fetal22` (the same surface, skull and
deep-tissue mask and regions, at the same parameters) with its inside tetrahedralized by gmsh
(:mod:`foldframe.geometry.tetrahedralize`, through
:func:`~foldframe.io.volume_scenes.tetrahedralized_scene`): the surface's vertices are the volume's
first nodes, unchanged and in the same order, and its triangles the tets' boundary, so everything
defined on fetal22's surface holds here.  Interior tets have about the surface's edge length (or
``edge_length``); the mesh is made once per machine and cached (:mod:`foldframe.io.tet_cache`).

Sizes and CPU times to mesh (docs/volume_meshes.md): subdivisions 3: 10,709 tets (0.9 s); 4: 88,498
tets (11 s); 5: 718,069 tets (124 s); the smallest dihedral angle 23.6-26.1 degrees.
"""
from __future__ import annotations

from typing import Literal

from foldframe.errors import FoldframeError
from foldframe.core.scene import Scene
from foldframe.io.scenes.fetal22 import build_fetal22
from foldframe.io.volume_scenes import tetrahedralized_scene

NAME = "fetal22-volume"


def build_fetal22_volume(subdivisions: int = 4, voxel_size: float = 0.75, skull_gap: float = 2.0,
                         vertex_order: Literal["as-built", "rcm"] = "as-built",
                         edge_length: float | None = None) -> Scene:
    """fetal22 (same parameters, see :func:`~foldframe.io.scenes.fetal22.build_fetal22`) with a volume.

    subdivisions : of the surface, as fetal22's, but 4 by default (fetal22's 5 gives a volume of
        718,069 tets, 2 CPU minutes to mesh; 4 gives 88,498, of the order of the published meshes)
    edge_length : mm, target edge of the interior tets; None: the surface's mean edge (4.3 mm at
        subdivisions=3, 2.1 at 4, 1.07 at 5)
    """
    if edge_length is not None:
        if isinstance(edge_length, bool) or not isinstance(edge_length, (int, float)) or not 0.1 <= edge_length <= 20:
            raise FoldframeError(f"{NAME}: edge_length must be in 0.1..20 mm, got {edge_length!r}")
    base = build_fetal22(subdivisions=subdivisions, voxel_size=voxel_size, skull_gap=skull_gap,
                         vertex_order=vertex_order)
    return tetrahedralized_scene(base, edge_length, name=NAME)
