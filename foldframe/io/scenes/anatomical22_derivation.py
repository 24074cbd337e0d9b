"""How the embedded ``anatomical22`` scene's file was made from a real brain (run once; not at load).

The source is pycortex's sample subject S1, shipped in the pycortex source distribution on the
package index (``pycortex-1.4.0.tar.gz``: ``filestore/db/S1/surfaces/wm_lh.gii`` and
``flat_lh.gii``), under pycortex's BSD 2-clause licence (its ``LICENSE``: "Copyright (c) 2013,
Regents of the University of California"; docs/your_own_surface.md, "The anatomical scene").
Its left white-matter surface (152,893 vertices, 158 mm long) becomes a smooth hemisphere of a
22-week brain's size:

1. the medial wall: the vertices that no face of S1's flatmap (``flat_lh.gii``, the cortex cut
   open along the medial wall) uses;
2. decimated to a tenth of its faces (gpytoolbox's ``decimate``: quadric edge collapses, which
   keep the shape), the wall carried by each kept vertex's source;
3. flowed smooth by :data:`FLOW_STEPS` steps of conformalized mean curvature flow of
   :data:`FLOW_DELTA` (:mod:`foldframe.geometry.curvature_flow`): the gyri and sulci are gone, the
   lobes and the temporal lobe's notch stay;
4. centred and scaled to :data:`LENGTH_MM` fronto-occipital length (a 22-week brain's, as fetal22);
5. remeshed to :data:`EDGE_MM` edges (:mod:`foldframe.geometry.remesh`), the wall carried by the
   nearest vertex and kept as its largest connected piece; checked closed and free of
   self-intersections;
6. the mask: a skull :data:`SKULL_GAP` mm outside, an inner tissue :data:`CORE_DEPTH` mm inside,
   both :data:`WALL_GAP` mm from the medial wall, which they hold (:mod:`foldframe.geometry.surface_masks`).

``python -m foldframe.io.scenes.anatomical22_derivation PYCORTEX_DIR`` (the unpacked source
distribution) writes :data:`~foldframe.io.scenes.anatomical22.DATA_FILE`.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from foldframe.geometry.curvature_flow import conformal_mean_curvature_flow
from foldframe.geometry.intersections import has_self_intersections
from foldframe.geometry.medial_wall import largest_piece
from foldframe.geometry.mesh_checks import check_surface, signed_volume
from foldframe.geometry.remesh import gpytoolbox, remesh_isotropic
from foldframe.geometry.surface_masks import surface_mask

SOURCE = "filestore/db/S1/surfaces"
DECIMATE_RATIO = 0.1
FLOW_STEPS = 5
FLOW_DELTA = 1e-3
LENGTH_MM = 65.0
EDGE_MM = 1.0
SKULL_GAP = 2.0
CORE_DEPTH = 8.0
WALL_GAP = 1.0
VOXEL_SIZE = 0.75
POSITION_STEP = 0.002
"""mm: the stored positions are int16 multiples of this (within +-65 mm)."""


def read_s1(pycortex_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S1's left white surface, (n, 3) float64 mm and (m, 3) int64, and its medial wall, (n,) bool."""
    import nibabel as nib

    folder = Path(pycortex_dir) / SOURCE
    white = nib.load(str(folder / "wm_lh.gii"))
    vertices = np.asarray(white.darrays[0].data, dtype=np.float64)
    faces = np.asarray(white.darrays[1].data, dtype=np.int64)
    cortex = np.zeros(len(vertices), dtype=bool)
    cortex[np.asarray(nib.load(str(folder / "flat_lh.gii")).darrays[1].data).ravel()] = True
    return vertices, faces, ~cortex


def derive(pycortex_dir: Path) -> dict[str, np.ndarray]:
    """The scene's arrays (module docstring): ``vertices`` (n, 3) float64 mm, ``faces`` (m, 3) int64,
    ``medial_wall`` (n,) bool, ``labels`` the mask's voxel labels and ``affine`` its (4, 4) voxel-to-mm."""
    vertices, faces, wall = read_s1(pycortex_dir)
    kept_v, kept_f, _, source = gpytoolbox().decimate(vertices, faces.astype(np.int32), face_ratio=DECIMATE_RATIO)
    kept_f = np.asarray(kept_f, dtype=np.int64)
    flowed = conformal_mean_curvature_flow(np.asarray(kept_v, dtype=np.float64), kept_f, FLOW_STEPS, FLOW_DELTA)
    flowed = (flowed - flowed.mean(axis=0)) * (LENGTH_MM / np.ptp(flowed[:, 1]))
    if signed_volume(flowed, kept_f) < 0:
        kept_f = np.ascontiguousarray(kept_f[:, ::-1])
    result = remesh_isotropic(flowed, kept_f, EDGE_MM, source="S1 flowed")
    from scipy.spatial import cKDTree

    nearest = cKDTree(flowed).query(result.vertices)[1]
    new_wall = largest_piece(wall[np.asarray(source)][nearest], result.faces)
    check_surface(result.vertices, result.faces, "anatomical22")
    if has_self_intersections(result.vertices, result.faces):
        raise RuntimeError("anatomical22: the derived surface intersects itself")
    mask = surface_mask(result.vertices, result.faces, skull_gap=SKULL_GAP, core_depth=CORE_DEPTH,
                        voxel_size=VOXEL_SIZE, held=new_wall, held_gap=WALL_GAP, source="anatomical22")
    return {"vertices": result.vertices, "faces": result.faces, "medial_wall": new_wall,
            "labels": mask.labels, "affine": mask.affine}


def write(arrays: dict[str, np.ndarray], path: Path) -> None:
    """The arrays, small: positions as int16 steps of :data:`POSITION_STEP`, bits packed, compressed."""
    positions = np.round(arrays["vertices"] / POSITION_STEP)
    if np.abs(positions).max() >= 2**15:
        raise ValueError("anatomical22: positions beyond the int16 range")
    np.savez_compressed(path, positions=positions.astype(np.int16), faces=arrays["faces"].astype(np.int16),
                        medial_wall=np.packbits(arrays["medial_wall"]), n_vertices=len(arrays["vertices"]),
                        labels=arrays["labels"].astype(np.uint8), affine=arrays["affine"],
                        position_step=POSITION_STEP)


if __name__ == "__main__":  # pragma: no cover - run once, by hand
    from foldframe.io.scenes.anatomical22 import DATA_FILE

    write(derive(Path(sys.argv[1])), DATA_FILE)
    print(f"wrote {DATA_FILE} ({DATA_FILE.stat().st_size / 1024:.0f} KB)")
