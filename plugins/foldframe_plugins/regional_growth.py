"""Regional growth: a different Malthusian parameter in one region (Nie et al. 2010, hypothesis 3).

At setup it changes ``state.growth_rate`` (``m_f``) on the faces of one region: to
``factor`` times the rate already there (``factor = 0.5``: the paper's halved rate), or
to the absolute rate ``m``.  It must be listed *after* ``logistic-growth`` in the spec,
which sets the base rate; it raises a :class:`PluginError` if every rate is still zero.

The region is chosen by exactly one of

* ``region``: the name of a region of the scene (``scene.regions``, a per-vertex mask);
* ``file``: a per-vertex label file: GIFTI ``.label.gii`` or FreeSurfer ``.annot``
  (with ``label`` the label's name or key; it may be left out when the file holds a single
  label besides key / index 0, the unlabelled background by convention), FreeSurfer
  ``.label`` (a list of vertices: one label, so no ``label``), or ``.npy`` (an array of
  one value per vertex: booleans, or numbers with ``label`` the value to select; without
  ``label`` every nonzero value, allowed only when there is one);
* ``sphere = {centre = [x, y, z], radius = r}``: vertices within ``r`` mm of the centre;
* ``slab = {point = [x, y, z], normal = [nx, ny, nz], half_width = w}``: vertices within
  ``w`` mm of the plane through ``point`` normal to ``normal``;

the geometric selectors use the positions at setup.  A face belongs to the region when
the majority (at least 2) of its 3 vertices do.  After setup, :attr:`RegionalGrowth.region_vertices`
(n_vertices,) and :attr:`RegionalGrowth.region_faces` (n_faces,) are the boolean masks
selected, for measures.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydantic import model_validator

from foldframe.plugin import Force, Params, PluginError, RegionName, hookimpl, param

if TYPE_CHECKING:
    from foldframe.core.state import State

Vector3 = tuple[float, float, float]
LABEL_FILE_SUFFIXES = (".label.gii", ".annot", ".label", ".npy")


class SphereSelector(Params):
    centre: Vector3 = param(..., "mm", "centre of the ball")
    radius: float = param(..., "mm", "radius of the ball", gt=0)


class SlabSelector(Params):
    point: Vector3 = param(..., "mm", "a point on the slab's mid-plane")
    normal: Vector3 = param(..., "", "normal of the mid-plane (any nonzero length)")
    half_width: float = param(..., "mm", "half the slab's thickness", gt=0)

    @model_validator(mode="after")
    def _nonzero_normal(self) -> "SlabSelector":
        if not np.linalg.norm(self.normal) > 0:
            raise ValueError(f"slab normal must be nonzero, got {list(self.normal)}")
        return self


class RegionalGrowthParams(Params):
    region: RegionName | None = param(None, "", "name of a scene region (per-vertex mask), e.g. 'central'")
    file: Path | None = param(None, "", "per-vertex label file: .label.gii, .annot, .label or .npy")
    label: str | int | None = param(None, "", "which label of `file` (name or key; value for .npy)")
    sphere: SphereSelector | None = param(None, "mm", "ball selector {centre = [x, y, z], radius}")
    slab: SlabSelector | None = param(None, "mm", "slab selector {point, normal, half_width}")
    factor: float | None = param(None, "", "multiplier of the base growth rate in the region (0.5: halved)", ge=0)
    m: float | None = param(None, "1/time", "absolute growth rate in the region", ge=0)

    @model_validator(mode="after")
    def _exactly_one_selector_and_rate(self) -> "RegionalGrowthParams":
        selectors = [name for name in ("region", "file", "sphere", "slab") if getattr(self, name) is not None]
        if len(selectors) != 1:
            raise ValueError("give exactly one of region, file, sphere, slab to choose the region; "
                             f"got {', '.join(selectors) or 'none'}")
        if self.label is not None and self.file is None:
            raise ValueError("label selects a label of `file`; it needs file")
        rates = [name for name in ("factor", "m") if getattr(self, name) is not None]
        if len(rates) != 1:
            raise ValueError(f"give exactly one of factor (relative) or m (absolute); got {', '.join(rates) or 'none'}")
        return self


def scene_region(state: State, name: str, who: str) -> np.ndarray:
    """The scene's per-vertex boolean mask called ``name``; one-line PluginError if there is none."""
    regions = state.scene.regions
    if name not in regions:
        raise PluginError(f"{who}: unknown region '{name}' in scene '{state.scene.name}'; "
                          f"known: {', '.join(sorted(regions)) or 'none'}")
    mask = np.asarray(regions[name])
    if mask.shape != (state.surface.n_vertices,):
        raise PluginError(f"{who}: region '{name}' has shape {mask.shape}, "
                          f"expected ({state.surface.n_vertices},) (one value per vertex)")
    return mask.astype(bool)


def _labels_text(labels: dict[int, str]) -> str:
    return ", ".join(f"{key}={name!r}" for key, name in labels.items()) or "none"


def _pick_label(path: Path, labels: dict[int, str], label: str | int | None) -> int:
    """The key of ``label`` among ``labels`` ({key: name}); without one, the only key besides 0."""
    if label is None:
        candidates = [key for key in labels if key != 0]
        if len(candidates) != 1:
            raise PluginError(f"regional-growth: {path} holds several labels; choose one with label = "
                              f"(known: {_labels_text(labels)})")
        return candidates[0]
    for key, name in labels.items():
        if label == name or (isinstance(label, int) and label == key):
            return key
    raise PluginError(f"regional-growth: unknown label {label!r} in {path}; known: {_labels_text(labels)}")


def read_vertex_labels(path: Path, label: str | int | None, n_vertices: int) -> np.ndarray:
    """A (n_vertices,) bool mask from a label file (formats: module docstring).

    Raises a one-line PluginError naming the file when it is missing, unreadable, of an
    unknown kind, of the wrong length, or lacks the label asked for.
    """
    path = Path(path)
    name = path.name.lower()
    if not name.endswith(LABEL_FILE_SUFFIXES):
        raise PluginError(f"regional-growth: {path}: unknown label file kind; "
                          f"expected one of {', '.join(LABEL_FILE_SUFFIXES)}")
    if not path.is_file():
        raise PluginError(f"regional-growth: label file {path} not found")
    try:
        mask = _read_mask(path, name, label, n_vertices)
    except PluginError:
        raise
    except Exception as exc:
        raise PluginError(f"regional-growth: cannot read {path} "
                          f"({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if mask.shape != (n_vertices,):
        raise PluginError(f"regional-growth: {path} has {mask.shape[0]} values, "
                          f"expected one per vertex ({n_vertices})")
    return mask


def _read_mask(path: Path, name: str, label: str | int | None, n_vertices: int) -> np.ndarray:
    import nibabel as nib

    if name.endswith(".label.gii"):
        image = nib.load(str(path))
        keys = np.asarray(image.darrays[0].data).ravel()
        labels = {int(k): str(v) for k, v in image.labeltable.get_labels_as_dict().items()}
        return keys == _pick_label(path, labels, label)
    if name.endswith(".annot"):
        indices, _ctab, names = nib.freesurfer.read_annot(str(path))
        labels = {i: (n.decode() if isinstance(n, bytes) else str(n)) for i, n in enumerate(names)}
        return np.asarray(indices) == _pick_label(path, labels, label)
    if name.endswith(".label"):
        if label is not None:
            raise PluginError(f"regional-growth: {path} is a FreeSurfer .label file (a single label); "
                              f"drop label = {label!r}")
        vertices = np.asarray(nib.freesurfer.read_label(str(path)), dtype=np.int64)
        bad = vertices[(vertices < 0) | (vertices >= n_vertices)]
        if bad.size:
            raise PluginError(f"regional-growth: {path} names vertex {int(bad[0])}, "
                              f"expected 0..{n_vertices - 1}")
        mask = np.zeros(n_vertices, dtype=bool)
        mask[vertices] = True
        return mask
    values = np.load(path, allow_pickle=False)
    if values.ndim != 1:
        raise PluginError(f"regional-growth: {path} has shape {values.shape}, expected ({n_vertices},)")
    if values.dtype == bool:
        if label is not None:
            raise PluginError(f"regional-growth: {path} is a boolean mask; drop label = {label!r}")
        return values
    if label is None:
        present = np.unique(values[values != 0])
        if present.size != 1:
            raise PluginError(f"regional-growth: {path} holds several nonzero values; choose one with "
                              f"label = (known: {', '.join(str(v) for v in present[:20].tolist()) or 'none'})")
        return values != 0
    if isinstance(label, str) or not np.any(values == label):
        present = np.unique(values)
        raise PluginError(f"regional-growth: unknown label {label!r} in {path}; known values: "
                          f"{', '.join(str(v) for v in present[:20].tolist())}")
    return values == label


class RegionalGrowth(Force):
    """Sets the growth rate of the faces of one region (after logistic-growth); no force of its own."""

    name = "regional-growth"
    Params = RegionalGrowthParams
    reads = ("growth_rate", "position")
    writes = ("growth_rate",)
    runs_after = ("logistic-growth",)  # it changes, in its region, the growth rate logistic-growth sets

    region_vertices: np.ndarray
    """(n_vertices,) bool: the vertices the selector chose (set at setup)."""
    region_faces: np.ndarray
    """(n_faces,) bool: faces with at least 2 of their 3 vertices in the region (set at setup)."""

    def setup(self, state: State) -> None:
        vertices = self._select_vertices(state)
        faces = state.surface.faces
        self.region_vertices = vertices
        self.region_faces = vertices[faces].sum(axis=1) >= 2
        if not self.region_faces.any():
            raise PluginError(f"regional-growth: the region ({self._selector_text()}) holds no face "
                              f"({int(vertices.sum())} of {len(vertices)} vertices; a face needs 2)")
        if self.params.factor is not None:
            state.growth_rate[self.region_faces] *= self.params.factor
        else:
            state.growth_rate[self.region_faces] = self.params.m

    def _select_vertices(self, state: State) -> np.ndarray:
        p = self.params
        x = state.position
        if p.region is not None:
            return scene_region(state, p.region, self.name)
        if p.file is not None:
            return read_vertex_labels(p.file, p.label, state.surface.n_vertices)
        if p.sphere is not None:
            return np.linalg.norm(x - np.asarray(p.sphere.centre), axis=1) <= p.sphere.radius
        normal = np.asarray(p.slab.normal, dtype=np.float64)
        normal /= np.linalg.norm(normal)
        return np.abs((x - np.asarray(p.slab.point)) @ normal) <= p.slab.half_width

    def _selector_text(self) -> str:
        p = self.params
        for name in ("region", "file", "sphere", "slab"):
            value = getattr(p, name)
            if value is not None:
                return f"{name} = {value.model_dump() if isinstance(value, Params) else str(value)}"
        return ""

    def add_force(self, state: State) -> None:
        """Growth acts through the rest state only: nothing to add."""


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [RegionalGrowth]
