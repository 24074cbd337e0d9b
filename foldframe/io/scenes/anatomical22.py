"""`anatomical22`: a 22-week-sized left hemisphere made from a real brain, its medial wall marked.

fetal22 (the paper's stand-in) is built from formulas: an ellipsoid with an interhemispheric
groove.  This scene is a real brain's shape instead: pycortex's sample subject S1's left
white-matter surface (BSD 2-clause), flowed smooth by conformalized mean curvature flow, scaled
to fetal22's 65 mm fronto-occipital length and remeshed to 1 mm edges
(:mod:`foldframe.io.scenes.anatomical22_derivation` made the file; docs/your_own_surface.md,
"The anatomical scene", says how and under which licence).

The scene: about 6,000 vertices, RAS mm, centred on the origin (the hemisphere's medial side
faces +x); the region ``medial_wall`` (the vertices S1's flatmap leaves out: the cut across the
corpus callosum and brain stem); a mask with a skull 2 mm outside the surface and an inner
tissue 8 mm inside, both 1 mm from the medial wall on either side (they hold it, as
``foldframe scene from-surface --wall-gap`` does).  The continuum presets on it:
hypotheses/continuum/anatomical22.toml, where the medial wall does not grow.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from foldframe.core.scene import Scene
from foldframe.core.surface import Surface
from foldframe.geometry.surface_masks import LABEL_NAMES
from foldframe.geometry.voxel_mask import VoxelMask

NAME = "anatomical22"
DATA_FILE = Path(__file__).with_name("anatomical22.npz")
REGION_NAMES = ["medial_wall"]


def build_anatomical22() -> Scene:
    """The embedded scene (module docstring), read from :data:`DATA_FILE`; deterministic."""
    with np.load(DATA_FILE) as data:
        vertices = data["positions"].astype(np.float64) * float(data["position_step"])
        faces = data["faces"].astype(np.int64)
        wall = np.unpackbits(data["medial_wall"])[: int(data["n_vertices"])].astype(bool)
        mask = VoxelMask(data["labels"], data["affine"], label_names=dict(LABEL_NAMES), source=NAME)
    surface = Surface.from_arrays(vertices, faces, source=NAME)
    return Scene(surface=surface, mask=mask, regions={"medial_wall": wall}, name=NAME,
                 description=("A 22-week-sized left hemisphere from a real brain (foldframe built-in): pycortex's "
                              "S1 left white surface (BSD 2-clause), flowed smooth by conformalized mean curvature "
                              "flow, scaled to 65 mm long, remeshed to 1 mm edges; its medial wall marked (region "
                              "medial_wall) and held by a skull 2 mm outside and an inner tissue 8 mm inside."))
