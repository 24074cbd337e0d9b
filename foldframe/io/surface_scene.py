"""A scene from a user's surface file: read, units checked, oriented, remeshed, masks and the medial wall.

:func:`prepare_surface_scene` does what ``foldframe scene from-surface`` and a spec's
``[scene] surface = FILE`` with options (:class:`SurfaceOptions`) ask, in this order:

1. read the file (:func:`~foldframe.io.surface_files.read_surface_file`: GIFTI with its transform,
   FreeSurfer, PLY/OBJ/STL/OFF, VTK, ``.mesh``);
2. units: ``units``, ``voxel_size`` or ``affine`` take the coordinates to mm; without them the
   size must be a brain's in mm (:func:`~foldframe.geometry.surface_units.units_verdict`),
   else the one-line verdict names the likely unit and the option that fixes it;
3. check it is a closed, consistently oriented 2-manifold and orient it outward;
4. remesh it isotropically to ``edge_length`` mm (or about ``n_vertices``) when asked
   (:mod:`foldframe.geometry.remesh`), the Hausdorff distance to the file's surface reported;
5. regions and the medial wall (region ``medial_wall``): from label files on the file's
   vertices, carried to the remeshed vertices by the nearest vertex of the file, or by the rule
   of :mod:`foldframe.geometry.medial_wall` (``medial_wall = "auto"``);
6. the mask: the user's NIfTI (``mask``), or a skull ``skull_gap`` mm outside the surface and an
   inner tissue ``core_depth`` mm inside (:mod:`foldframe.geometry.surface_masks`); given neither,
   :data:`DEFAULT_MASK` (the continuum preset's static skull needs a mask), unless ``no_mask``.

Each step adds one line to :attr:`PreparedScene.report`.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from foldframe.errors import FoldframeError, SurfaceError
from foldframe.core.scene import Scene
from foldframe.core.surface import Surface
from foldframe.geometry.medial_wall import medial_wall_by_rule
from foldframe.geometry.mesh_checks import check_surface, signed_volume
from foldframe.geometry.remesh import edge_length_for_vertex_count, edge_lengths, remesh_isotropic
from foldframe.geometry.surface_masks import surface_mask
from foldframe.geometry.surface_units import units_verdict
from foldframe.geometry.voxel_mask import VoxelMask
from foldframe.io.scene_files import read_regions
from foldframe.io.surface_files import SurfaceFile, read_surface_file
from foldframe.io.surface_in_mm import UNIT_TO_MM

MEDIAL_WALL = "medial_wall"
"""The scene region of the medial wall (non-cortex): ``[forces.regional-growth] region = "medial_wall"``."""
MEDIAL_WALL_NAMES = re.compile(r"medial.?wall|^unknown$|^\?\?\?$|corpus.?callosum", re.IGNORECASE)
"""Label names taken as the medial wall when no ``medial_wall_label`` is given (Destrieux' Medial_wall,
Desikan-Killiany's unknown and corpuscallosum); every match joins the wall."""
CORTEX_NAME = re.compile(r"(^|[._])cortex$", re.IGNORECASE)
"""A file whose only label is named like this (FreeSurfer's ``lh.cortex.label``) marks the cortex: the medial
wall is the rest."""
UNIT_KEYS = ("units", "voxel_size", "affine")
DEFAULT_MASK = {"skull_gap": 2.0, "core_depth": 10.0}
"""mm: the mask built when none is asked for: fetal22's 2 mm skull gap, an inner tissue 10 mm inside."""


class SurfaceOptions(BaseModel):
    """How a surface file becomes a scene (the ``[scene]`` keys beside ``surface``; module docstring)."""

    model_config = ConfigDict(extra="forbid")

    units: Literal["mm", "cm", "m"] | None = Field(None, description="the file's length unit ('mm' takes it "
                                                   "as written whatever its size)")
    voxel_size: float | None = Field(None, description="mm per unit: the file is in voxel coordinates", gt=0)
    affine: str | None = Field(None, description="NIfTI image whose affine takes the file's voxel coordinates to mm")
    edge_length: float | None = Field(None, description="remesh to edges of this length, mm", gt=0)
    n_vertices: int | None = Field(None, description="remesh to about this many vertices", ge=4)
    skull_gap: float | None = Field(None, description="build a skull this far outside the surface, mm", gt=0)
    core_depth: float | None = Field(None, description="build an inner tissue this far inside the surface, mm", gt=0)
    mask_voxel_size: float = Field(0.75, description="voxel edge of a built mask, mm", gt=0)
    no_mask: bool = Field(False, description="build no mask (else, without mask, skull_gap or core_depth: a skull "
                          "2 mm outside and an inner tissue 10 mm inside)")
    wall_gap: float | None = Field(None, description="the built skull and inner tissue come this close to the "
                                   "medial wall on both sides, mm: the midline holds the wall", gt=0)
    medial_wall: str | None = Field(None, description="label file of the medial wall (GIFTI label, .annot, .label, "
                                    ".npy), or 'auto' for the closed-hemisphere rule")
    medial_wall_label: str | None = Field(None, description="the medial wall's label name in that file")

    def prepares(self) -> bool:
        """Whether an option beyond the units is set (else the surface is loaded by
        :func:`~foldframe.io.scene_files.load_scene`, which takes the units too)."""
        return any(getattr(self, name) != info.default for name, info in SurfaceOptions.model_fields.items()
                   if name not in UNIT_KEYS)

    def surface_options(self) -> "SurfaceOptions":
        """These options alone (of a model that has more fields, the spec's ``[scene]``)."""
        return SurfaceOptions(**{name: getattr(self, name) for name in SurfaceOptions.model_fields})

    def _check(self, source: str) -> None:
        given = [k for k in ("units", "voxel_size", "affine") if getattr(self, k) is not None]
        if len(given) > 1:
            raise FoldframeError(f"{source}: give one of units, voxel_size, affine; got {', '.join(given)}")
        if self.edge_length is not None and self.n_vertices is not None:
            raise FoldframeError(f"{source}: give edge_length or n_vertices to remesh, not both")


@dataclass(eq=False)
class PreparedScene:
    """The scene, the file it was made from and what was done: one line per step, for the user;
    ``hausdorff`` the remeshed surface's distance to the file's, mm (None when not remeshed)."""

    scene: Scene
    source: Path
    report: list[str] = field(default_factory=list)
    hausdorff: float | None = None


def prepare_surface_scene(surface_path: str | Path, options: SurfaceOptions, *, mask_path: str | Path | None = None,
                          regions_path: str | Path | None = None, name: str | None = None,
                          base_dir: Path | None = None) -> PreparedScene:
    """The scene of a user's surface file (module docstring); one-line errors name the file and option.

    Relative file options (``affine``, ``medial_wall``) are read from ``base_dir`` (default: cwd).
    """
    path = Path(surface_path)
    options._check(str(path))
    raw = read_surface_file(path)
    report: list[str] = []
    vertices = _to_mm(raw, options, report, base_dir)
    check_surface(vertices, raw.faces, str(path))
    faces = raw.faces if signed_volume(vertices, raw.faces) > 0 else np.ascontiguousarray(raw.faces[:, ::-1])
    report.append(f"orientation: {'outward as written' if faces is raw.faces else 'flipped to point outward'}")
    file_vertices, file_faces = vertices, faces
    hausdorff = None
    target = options.edge_length
    if options.n_vertices is not None:
        target = edge_length_for_vertex_count(vertices, faces, options.n_vertices)
    if target is not None:
        result = remesh_isotropic(vertices, faces, target, source=str(path))
        vertices, faces, hausdorff = result.vertices, result.faces, result.hausdorff
        report.append(f"remeshed: {len(file_vertices)} -> {result.summary()}")
    else:
        e = edge_lengths(vertices, faces)
        report.append(f"mesh: {len(vertices)} vertices, edges {e.mean():.3g} mm (std {100 * e.std() / e.mean():.0f}%, "
                      f"{e.min():.3g}..{e.max():.3g}); not remeshed (edge_length = MM to remesh)")
    surface = Surface.from_arrays(vertices, faces, source=str(path))
    regions = _regions(path, options, regions_path, file_vertices, surface, report, base_dir)
    mask = _mask(path, options, mask_path, surface, regions.get(MEDIAL_WALL), report)
    scene = Scene(surface=surface, mask=mask, regions=regions, name=name or _stem(path),
                  description=f"prepared from {path}: " + "; ".join(report))
    return PreparedScene(scene, path, report, hausdorff)


def _stem(path: Path) -> str:
    return re.sub(r"(\.surf)?\.(gii|ply|obj|stl|off|vtk|vtu|mesh)$", "", path.name, flags=re.IGNORECASE)


def _resolve(path: str | Path, base_dir: Path | None) -> Path:
    path = Path(path)
    return path if path.is_absolute() or base_dir is None else base_dir / path


def _to_mm(raw: SurfaceFile, options: SurfaceOptions, report: list[str], base_dir: Path | None) -> np.ndarray:
    """The file's vertices in mm, by the option given, else by the units verdict (which must be ok)."""
    v = raw.vertices
    if options.units is not None:
        report.append(f"units: {options.units} as given (x {UNIT_TO_MM[options.units]:g})")
        return v * UNIT_TO_MM[options.units]
    if options.voxel_size is not None:
        report.append(f"units: voxel coordinates, {options.voxel_size:g} mm per voxel as given")
        return v * options.voxel_size
    if options.affine is not None:
        affine = _nifti_affine(_resolve(options.affine, base_dir), raw.path)
        report.append(f"units: voxel coordinates through the affine of {options.affine}")
        return v @ affine[:3, :3].T + affine[:3, 3]
    verdict = units_verdict(v, raw.has_affine, str(raw.path))
    if not verdict.ok:
        raise SurfaceError(verdict.message)
    report.append(f"units: {verdict.message}")
    return v


def _nifti_affine(path: Path, surface: Path) -> np.ndarray:
    import nibabel as nib

    if not path.is_file():
        raise FoldframeError(f"{surface}: affine = {str(path)!r}: NIfTI image not found")
    try:
        return np.asarray(nib.load(str(path)).affine, dtype=np.float64)
    except Exception as exc:
        raise FoldframeError(f"{path}: cannot read a NIfTI affine ({type(exc).__name__}: {exc})".splitlines()[0]) from None


def _regions(path: Path, options: SurfaceOptions, regions_path: str | Path | None, file_vertices: np.ndarray,
             surface: Surface, report: list[str], base_dir: Path | None) -> dict[str, np.ndarray]:
    """Regions of the region file and the medial wall, on ``surface``'s vertices."""
    nearest = _nearest_file_vertex(file_vertices, surface.vertices)
    regions: dict[str, np.ndarray] = {}
    if regions_path is not None:
        for region, values in read_regions(regions_path, len(file_vertices), str(path)).items():
            regions[region] = values[nearest]
        report.append(f"regions: {', '.join(regions) or 'none'} from {regions_path}")
    if options.medial_wall == "auto":
        wall = medial_wall_by_rule(surface.vertices, surface.faces)
        how = "by the closed-hemisphere rule (docs/your_own_surface.md)"
    elif options.medial_wall is not None:
        wall_file = _resolve(options.medial_wall, base_dir)
        wall = _medial_wall_from_file(wall_file, options.medial_wall_label, len(file_vertices), str(path))[nearest]
        how = f"from {options.medial_wall}" + (" (the vertices its cortex label leaves out)"
                                               if CORTEX_NAME.search(_stem_of_label(wall_file)) else "")
    else:
        return regions
    if not wall.any():
        raise FoldframeError(f"{path}: medial_wall = {options.medial_wall!r} marks no vertex")
    regions[MEDIAL_WALL] = wall
    report.append(f"medial wall: {int(wall.sum())} of {len(wall)} vertices ({100 * wall.mean():.1f}%) {how}, "
                  f"scene region '{MEDIAL_WALL}'")
    return regions


def _nearest_file_vertex(file_vertices: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(n_vertices,) int64: the file's vertex nearest each vertex (the identity when they are the same)."""
    if file_vertices is vertices or (file_vertices.shape == vertices.shape and np.array_equal(file_vertices, vertices)):
        return np.arange(len(vertices))
    from scipy.spatial import cKDTree

    return cKDTree(file_vertices).query(vertices)[1]


def _stem_of_label(path: Path) -> str:
    return path.name[: -len(".label")] if path.name.endswith(".label") else path.stem


def _medial_wall_from_file(path: Path, label: str | None, n_vertices: int, surface: str) -> np.ndarray:
    """(n_vertices,) bool: the named label, else every label :data:`MEDIAL_WALL_NAMES` matches (or a file's
    only region; its complement when it is named like the cortex, :data:`CORTEX_NAME`)."""
    regions = read_regions(path, n_vertices, surface)
    if label is not None:
        if label not in regions:
            raise FoldframeError(f"{path}: no label {label!r} for the medial wall; labels: {', '.join(regions)}")
        return regions[label]
    if len(regions) == 1:
        name, region = next(iter(regions.items()))
        return ~region if CORTEX_NAME.search(name) else region
    matches = [name for name in regions if MEDIAL_WALL_NAMES.search(name)]
    if not matches:
        raise FoldframeError(f"{path}: no label named like a medial wall; choose one with medial_wall_label "
                             f"(labels: {', '.join(list(regions)[:30])})")
    return np.logical_or.reduce([regions[name] for name in matches])


def _mask(path: Path, options: SurfaceOptions, mask_path: str | Path | None, surface: Surface,
          wall: np.ndarray | None, report: list[str]) -> VoxelMask | None:
    if mask_path is not None:
        if options.skull_gap is not None or options.core_depth is not None:
            raise FoldframeError(f"{path}: give a mask file or skull_gap / core_depth to build one, not both")
        mask = VoxelMask.from_nifti(mask_path)
        mask.check_covers(surface.vertices, source=str(path))
        report.append(f"mask: {mask_path}, {mask.shape} voxels of {mask.voxel_size.tolist()} mm")
    elif options.no_mask:
        report.append("mask: none (no_mask)")
        return None
    else:
        if options.wall_gap is not None and wall is None:
            raise FoldframeError(f"{path}: wall_gap holds the medial wall: give medial_wall too")
        gaps = {"skull_gap": options.skull_gap, "core_depth": options.core_depth}
        default = all(value is None for value in gaps.values())
        gaps = DEFAULT_MASK if default else gaps
        mask = surface_mask(surface.vertices, surface.faces, **gaps, voxel_size=options.mask_voxel_size, held=wall,
                            held_gap=options.wall_gap, source=str(path))
        counts = mask.counts()
        held = "" if options.wall_gap is None else f"; both {options.wall_gap} mm from the medial wall"
        note = " (the default; --no-mask or no_mask = true for none)" if default else ""
        report.append(f"mask: {mask.shape} voxels of {options.mask_voxel_size:g} mm, skull {counts.get(1, 0)} "
                      f"voxels ({gaps['skull_gap']} mm outside), inner tissue {counts.get(4, 0)} "
                      f"({gaps['core_depth']} mm inside){held}{note}")
    touching = np.flatnonzero(mask.lookup(surface.vertices))
    if touching.size:
        raise FoldframeError(f"{path}: {touching.size} vertices lie in masked voxels at the start (vertex "
                             f"{touching[0]} at {np.round(surface.vertices[touching[0]], 2).tolist()} mm); "
                             "enlarge the gap or check the mask")
    return mask
