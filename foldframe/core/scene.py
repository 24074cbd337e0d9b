"""`Scene`: what a simulation starts from: a surface, an optional voxel mask, named regions."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from foldframe.core.surface import Surface

if TYPE_CHECKING:
    from foldframe.core.volume import Volume
    from foldframe.geometry.voxel_mask import VoxelMask


@dataclass(eq=False)
class Scene:
    """Initial geometry and environment of one run.

    surface : the cortical surface at t = 0 (positions in mm)
    mask : voxel labels of the tissues the surface may not enter (skull, ventricles,
        basal ganglia / thalami), or None for a scene without any
    regions : named per-vertex boolean masks, ``(n_vertices,) bool`` each, e.g. the
        default scene's ``"central"`` region used by the regional-growth hypothesis
    name : short name used in output attrs and messages
    description : one paragraph on where the scene comes from
    volume : tetrahedra under the surface (a volumetric scene, :mod:`foldframe.core.volume`), or None;
        when given, ``surface`` is its boundary and the surface's vertices are its first
        ``volume.n_surface`` nodes
    """

    surface: Surface
    mask: "VoxelMask | None" = None
    regions: dict[str, np.ndarray] = field(default_factory=dict)
    name: str = "scene"
    description: str = ""
    volume: "Volume | None" = None
