"""`foldframe check`: the exact checker applied to a surface file or to every snapshot of a result."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.geometry.intersections import IntersectionReport, check_surface_positions
from foldframe.geometry.voxel_mask import SKULL, VoxelMask


@dataclass
class CheckReport:
    """Per-snapshot reports of one surface or result; ``times`` is None for a single surface."""

    source: str
    reports: list[IntersectionReport]
    times: list[float] | None = None
    mask_note: str = ""
    notes: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    """what else would stop a run of it (a surface file not in mm: its units verdict)"""

    @property
    def clean(self) -> bool:
        return all(r.ok for r in self.reports) and not self.problems

    def summary(self) -> str:
        lines = [f"{self.source}: " + ("clean" if self.clean else "VIOLATIONS FOUND") +
                 (f" ({self.mask_note})" if self.mask_note else "")]
        for k, report in enumerate(self.reports):
            label = f"t = {self.times[k]:g}" if self.times is not None else "surface"
            lines.append(f"  {label}: {report.describe()}")
        lines.extend(f"  {p}" for p in self.problems)
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def check_path(path: str | Path, mask_path: str | Path | None = None) -> CheckReport:
    """Check a surface file, or every snapshot of a result store (``*.zarr``)."""
    path = Path(path)
    if not path.exists():
        raise FoldframeError(f"{path}: no such surface file or result")
    mask = VoxelMask.from_nifti(mask_path) if mask_path is not None else None
    if path.is_dir():
        return check_result(path, mask)
    from foldframe.geometry.surface_units import units_verdict
    from foldframe.io.surface_files import load_surface
    from foldframe.io.surface_in_mm import file_has_affine

    surface = load_surface(path)
    report = check_surface_positions(surface.vertices, surface.faces, mask, surface.edges)
    units = units_verdict(surface.vertices, file_has_affine(path), str(path))
    return CheckReport(str(path), [report], mask_note=f"mask {mask_path}" if mask is not None else "no mask",
                       problems=[] if units.ok else [f"units: {units.message}"])


def check_result(path: Path, mask: VoxelMask | None = None) -> CheckReport:
    """Every snapshot of a result; without ``mask``, the run's own scene mask as its skull mode used it."""
    from foldframe.experiments.results import open_run

    ds = open_run(path, dask=False)
    faces = np.ascontiguousarray(ds.faces.values, dtype=np.int64)
    note = f"mask {mask.source}, every nonzero label" if mask is not None else "no mask"
    notes = []
    if mask is None:
        mask, note, notes = _run_mask(ds)
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
                      axis=0)
    reports = [check_surface_positions(_snapshot_positions(ds, k, path), faces, mask, edges)
               for k in range(ds.sizes["time"])]
    return CheckReport(str(path), reports, [float(t) for t in ds.time.values], note, notes)


def _snapshot_positions(ds, k: int, path: Path) -> np.ndarray:
    """Snapshot ``k``'s positions (n_vertices, 3) mm; a chunk that cannot be decoded is a one-line error."""
    try:
        return np.ascontiguousarray(ds.position.isel(time=k).values)
    except Exception as exc:
        raise FoldframeError(f"{path}: position at snapshot {k} cannot be read ({type(exc).__name__}: {exc}); "
                             "the store is damaged") from None


def _run_mask(ds) -> tuple[VoxelMask | None, str, list[str]]:
    """The mask a run was held by, rebuilt from its spec, restricted to what its skull mode blocked."""
    from pydantic import ValidationError

    from foldframe.experiments.experiment import scene_for
    from foldframe.experiments.spec import Spec

    try:
        spec = Spec.model_validate(json.loads(ds.attrs["spec"]))
        scene = scene_for(spec)
    except (KeyError, ValueError, ValidationError, FoldframeError, OSError):
        return None, "no mask (the run's scene could not be rebuilt)", []
    if scene.mask is None or "skull" not in spec.constraints:
        return None, "no mask in the run", []
    mode = _skull_mode(ds.attrs, spec)
    labels = scene.mask.labels.copy()
    notes = []
    if mode != "static":
        labels[labels == SKULL] = 0
        notes.append(f"skull mode '{mode}': skull voxels are not counted (they are absent or open over time)")
    mask = VoxelMask(labels=labels, affine=scene.mask.affine, label_names=scene.mask.label_names,
                     source=scene.mask.source)
    return mask, f"the run's mask, skull mode '{mode}'", notes


def _skull_mode(attrs: dict, spec) -> str:
    """The skull's mode as the run recorded it (``plugin_params``); for a run from before the
    record, as its spec wrote it, else the mode the skull had as its default then ("static")."""
    recorded = attrs.get("plugin_params")
    if isinstance(recorded, str):
        skull = json.loads(recorded).get("constraints", {}).get("skull", {})
        if "mode" in skull:
            return skull["mode"]
    return spec.constraints["skull"].get("mode", "static")
