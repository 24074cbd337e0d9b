"""Volumetric scenes: a :class:`~foldframe.core.volume.Volume` and its boundary surface, from a
``.mesh`` file (:func:`load_volume_scene`), from a surface scene by tetrahedralizing its inside
(:func:`tetrahedralized_scene`), or from a volume built in memory (:func:`volume_scene`).

The scene's surface is the volume's boundary: its vertices are the volume's first ``n_surface``
nodes, so every surface plugin, measure and the results page see the outer surface.
"""
from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from foldframe.core.scene import Scene
from foldframe.core.surface import Surface
from foldframe.core.volume import Volume
from foldframe.geometry.tetrahedralize import PlateGrading
from foldframe.geometry.voxel_mask import VoxelMask
from foldframe.io.tet_cache import cached_tetrahedralization
from foldframe.io.tet_mesh_files import read_mesh


def volume_scene(volume: Volume, *, name: str, description: str = "", mask: VoxelMask | None = None,
                 regions: dict[str, np.ndarray] | None = None) -> Scene:
    """The scene of ``volume``: its boundary as the surface (checked), with ``mask`` and ``regions``
    ((n_surface,) bool each, over the surface's vertices)."""
    surface = Surface.from_arrays(volume.nodes[:volume.n_surface], volume.boundary_faces, source=volume.source)
    return Scene(surface=surface, mask=mask, regions=dict(regions or {}), name=name, description=description,
                 volume=volume)


def tetrahedralized_scene(scene: Scene, edge_length: float | None = None, *, plate: PlateGrading | None = None,
                          name: str | None = None) -> Scene:
    """``scene`` with its inside tetrahedralized (gmsh, cached: :mod:`foldframe.io.tet_cache`).

    The surface stays as it is, vertex for vertex (the volume's first nodes, in its order) and
    triangle for triangle, so the mask and regions apply unchanged.  edge_length : the interior
    tets' target edge, mm (None: the surface's mean edge; with ``plate``, the core's edge, None: 3
    ``plate.edge``).  plate : fine tets through a layer under the surface
    (:class:`~foldframe.geometry.tetrahedralize.PlateGrading`).  Raises a one-line SurfaceError when the
    surface cannot be filled.
    """
    if scene.volume is not None:
        return scene
    surface = scene.surface
    nodes, tets = cached_tetrahedralization(surface.vertices, surface.faces, edge_length, plate=plate,
                                            source=surface.source)
    volume = Volume.from_arrays(nodes, tets, surface.faces, source=surface.source)
    # the mesher kept the surface (it checks): the volume's boundary is the surface itself
    return Scene(surface=surface, mask=scene.mask, regions=scene.regions, name=name or scene.name, volume=volume,
                 description=f"{scene.description} Its inside tetrahedralized by gmsh: {volume.n_nodes} nodes "
                             f"({volume.n_surface} on the surface), {volume.n_tets} tets.")


def normalisation(nodes: np.ndarray) -> tuple[np.ndarray, float]:
    """The presets' normalisation of ``nodes`` (n, 3): the centre (the mean node, (3,)) and the scale (the
    largest distance from it to the bounding box along any axis); normalised = (nodes - centre) / scale."""
    centre = nodes.mean(axis=0)
    scale = float(max((nodes.max(axis=0) - centre).max(), (centre - nodes.min(axis=0)).max()))
    return centre, scale


def normalised_scene(scene: Scene) -> Scene:
    """``scene`` in the presets' normalised units (:func:`normalisation` of its volume's nodes): the
    volume, its surface and its mask's affine moved and scaled alike (regions are per vertex: kept).
    Raises a one-line :class:`~foldframe.errors.FoldframeError` for a scene without a volume."""
    import dataclasses

    from foldframe.errors import FoldframeError

    volume = scene.volume
    if volume is None:
        raise FoldframeError(f"scene.normalise = true: scene '{scene.name}' has no volume (normalisation is the "
                             "volumetric presets' units; give mesh = FILE.mesh or a volumetric built-in scene)")
    centre, scale = normalisation(volume.nodes)
    nodes = (volume.nodes - centre) / scale
    mask = scene.mask
    if mask is not None:
        to_normalised = np.diag([1 / scale, 1 / scale, 1 / scale, 1.0])
        to_normalised[:3, 3] = -centre / scale
        mask = VoxelMask(labels=mask.labels.copy(), affine=to_normalised @ mask.affine, label_names=mask.label_names,
                         source=mask.source)
    return dataclasses.replace(scene, surface=scene.surface.with_vertices(nodes[:volume.n_surface]), mask=mask,
                               volume=dataclasses.replace(volume, nodes=np.ascontiguousarray(nodes)),
                               description=f"{scene.description} Normalised: centre {np.round(centre, 6).tolist()}, "
                                           f"scale {scale:.6g}.")


def load_volume_scene(path: str | Path, normalise: bool = False, name: str | None = None) -> Scene:
    """A volumetric scene from a ``.mesh`` file (:func:`~foldframe.io.tet_mesh_files.read_mesh`).

    normalise : False (default): the coordinates as written (mm, or units already normalised);
        True: the presets' normalisation (:func:`normalisation`), no axis swapped or mirrored
    name : the scene's name (default: the file's stem)

    The tets are checked and oriented by :meth:`~foldframe.core.volume.Volume.from_arrays`, and the
    boundary is the triangles of one tet only: in the file's face order (each oriented outward) when
    the file's faces are exactly those, else as found, and the description says so.  Raises a one-line
    :class:`~foldframe.errors.SurfaceError` (a :class:`~foldframe.errors.MeshFileError` for the
    format) naming the file: a bad record, a degenerate or sliver tet, a
    boundary that is not a closed 2-manifold.
    """
    path = Path(path)
    mesh = read_mesh(path)
    nodes = mesh.nodes
    notes = [f"{len(mesh.nodes)} nodes, {len(mesh.tets)} tets"]
    if normalise:
        centre, scale = normalisation(nodes)
        nodes = (nodes - centre) / scale
        notes.append(f"normalised: centre {np.round(centre, 6).tolist()}, scale {scale:.6g}")
    volume = Volume.from_arrays(nodes, mesh.tets, None, labels=mesh.tet_labels, source=str(path))
    volume, note = _with_file_faces(volume, mesh.faces)
    if note:
        notes.append(note)
    return volume_scene(volume, name=name or re.sub(r"\.mesh$", "", path.name, flags=re.IGNORECASE),
                        description=f"tetrahedral mesh loaded from {path} ({'; '.join(notes)})")


def _with_file_faces(volume: Volume, faces: np.ndarray) -> tuple[Volume, str]:
    """``volume`` (its boundary found from the tets) with its boundary triangles in the file's face order
    when the file's faces (0-based, file node numbers) are exactly them; else as found, with a note."""
    if not len(faces):
        return volume, "boundary faces found from the tets (the file has none)"
    new_index = np.empty(volume.n_nodes, dtype=np.int64)
    new_index[volume.file_order] = np.arange(volume.n_nodes)
    found = volume.boundary_faces
    key_found = np.sort(found, axis=1)
    key_file = np.sort(new_index[faces], axis=1) if 0 <= faces.min() and faces.max() < volume.n_nodes else None
    if key_file is not None and len(key_file) == len(found):
        order_found = np.lexsort(key_found.T[::-1])
        order_file = np.lexsort(key_file.T[::-1])
        if np.array_equal(key_found[order_found], key_file[order_file]):
            in_file_order = np.empty_like(found)
            in_file_order[order_file] = found[order_found]  # each face oriented outward, in the file's order
            return replace(volume, boundary_faces=in_file_order), ""
    return volume, (f"boundary faces found from the tets: the file's {len(faces)} faces are not the tets' "
                    f"{len(found)} boundary triangles")
