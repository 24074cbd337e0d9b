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
from foldframe.geometry.tetrahedralize import PlateGrading
from foldframe.io.scenes.fetal22 import build_fetal22
from foldframe.io.volume_scenes import tetrahedralized_scene

NAME = "fetal22-volume"


def build_fetal22_volume(subdivisions: int = 4, voxel_size: float = 0.75, skull_gap: float = 2.0,
                         vertex_order: Literal["as-built", "rcm"] = "as-built",
                         edge_length: float | None = None, plate_edge: float | None = None,
                         plate_depth: float = 3.0) -> Scene:
    """fetal22 (same parameters, see :func:`~foldframe.io.scenes.fetal22.build_fetal22`) with a volume.

    subdivisions : of the surface, as fetal22's, but 4 by default (fetal22's 5 gives a volume of
        718,069 tets, 2 CPU minutes to mesh; 4 gives 88,498, of the order of the published meshes)
    edge_length : mm, target edge of the interior tets; None: the surface's mean edge (4.3 mm at
        subdivisions=3, 2.1 at 4, 1.07 at 5); with ``plate_edge``, the core's (None: 3 ``plate_edge``)
    plate_edge, plate_depth : mm; a graded mesh: tets of about ``plate_edge`` to ``plate_depth`` below
        the surface (the cortical plate), coarser deeper in
        (:class:`~foldframe.geometry.tetrahedralize.PlateGrading`; docs/volume_meshes.md)
    """
    for name, value, low, high in (("edge_length", edge_length, 0.1, 20.0), ("plate_edge", plate_edge, 0.1, 20.0),
                                   ("plate_depth", plate_depth, 0.1, 30.0)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not low <= value <= high):
            raise FoldframeError(f"{NAME}: {name} must be in {low:g}..{high:g} mm, got {value!r}")
    base = build_fetal22(subdivisions=subdivisions, voxel_size=voxel_size, skull_gap=skull_gap,
                         vertex_order=vertex_order)
    plate = None if plate_edge is None else PlateGrading(edge=float(plate_edge), depth=float(plate_depth))
    return tetrahedralized_scene(base, edge_length, plate=plate, name=NAME)
