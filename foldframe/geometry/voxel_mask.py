"""`VoxelMask`: the labelled voxel volume of tissues the cortical surface may not enter.

The paper (Nie et al. 2010, section 2.2.3) groups the skull, the ventricular zone
and the basal ganglia / thalami of a segmented fetal MRI into one mask image; a
vertex may never move into a masked voxel.  Here the mask is a ``(nx, ny, nz)``
uint8 label volume with a NIfTI-style affine mapping voxel indices to world mm.

Label convention: **any nonzero label is a constraint voxel**; 0 is free space.
The standard labels below name the paper's tissues; a user mask may use other
nonzero values (they constrain all the same) and name them in ``label_names``.

Points are assigned to the voxel whose centre is nearest (index rounding, the
NIfTI convention that voxel ``(i, j, k)`` is centred at ``affine @ (i, j, k, 1)``);
points outside the grid get label 0.  :func:`lookup_labels` is the numba kernel
that does this; constraint plugins call it directly in their hot loops.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from foldframe.errors import MaskError

FREE = 0
SKULL = 1
VENTRICLES = 2
BASAL_GANGLIA_THALAMI = 3
STANDARD_LABEL_NAMES: dict[int, str] = {
    FREE: "free",
    SKULL: "skull",
    VENTRICLES: "ventricles",
    BASAL_GANGLIA_THALAMI: "basal_ganglia_thalami",
}

_LABEL_NAMES_KEY = "foldframe_label_names"  # JSON key of the NIfTI comment extension written by to_nifti


@njit(cache=True)
def lookup_labels(points: np.ndarray, inv_affine: np.ndarray, labels: np.ndarray, out: np.ndarray) -> None:
    """Write into ``out[k]`` the label of the voxel whose centre is nearest ``points[k]``.

    points : (k, 3) float64, world mm; inv_affine : (4, 4) float64, world mm -> voxel index;
    labels : (nx, ny, nz) uint8; out : (k,) uint8, filled in place.  Points outside the
    grid (and non-finite points) get 0.
    """
    nx, ny, nz = labels.shape
    a = inv_affine
    for k in range(points.shape[0]):
        x, y, z = points[k, 0], points[k, 1], points[k, 2]
        fi = a[0, 0] * x + a[0, 1] * y + a[0, 2] * z + a[0, 3]
        fj = a[1, 0] * x + a[1, 1] * y + a[1, 2] * z + a[1, 3]
        fk = a[2, 0] * x + a[2, 1] * y + a[2, 2] * z + a[2, 3]
        # written so that NaN fails every comparison and lands outside
        if -0.5 <= fi < nx - 0.5 and -0.5 <= fj < ny - 0.5 and -0.5 <= fk < nz - 0.5:
            out[k] = labels[int(np.floor(fi + 0.5)), int(np.floor(fj + 0.5)), int(np.floor(fk + 0.5))]
        else:
            out[k] = 0


@dataclass(frozen=True, eq=False)
class VoxelMask:
    """A labelled voxel volume in world mm.

    labels : (nx, ny, nz) uint8, C-contiguous; 0 free, any nonzero value a constraint
        voxel (see :data:`STANDARD_LABEL_NAMES`)
    affine : (4, 4) float64, voxel index ``(i, j, k, 1)`` -> world mm (RAS), as in NIfTI
    label_names : label value -> name, for messages and output files
    source : where the mask came from (file name or a built-in scene's name), for messages

    The fields are frozen (the inverse affine is derived once); the label array's
    contents may change in place (e.g. a dynamic skull freeing voxels).
    """

    labels: np.ndarray = field(repr=False)
    affine: np.ndarray
    label_names: dict[int, str] = field(default_factory=lambda: dict(STANDARD_LABEL_NAMES))
    source: str = "arrays"

    def __post_init__(self) -> None:
        affine = np.ascontiguousarray(self.affine, dtype=np.float64)
        if affine.shape != (4, 4) or not np.isfinite(affine).all():
            raise MaskError(f"{self.source}: affine must be a finite (4, 4) matrix, got shape {affine.shape}")
        if abs(np.linalg.det(affine[:3, :3])) < 1e-12:
            raise MaskError(f"{self.source}: affine is singular (its 3x3 part has zero determinant: "
                            f"{affine[:3, :3].tolist()}); the voxel-to-mm mapping must be invertible")
        object.__setattr__(self, "labels", _as_label_volume(self.labels, self.source))
        object.__setattr__(self, "affine", affine)
        object.__setattr__(self, "_inverse_affine", np.ascontiguousarray(np.linalg.inv(affine)))

    # --- files -----------------------------------------------------------------------------------
    @classmethod
    def from_nifti(cls, path: str | Path, label_names: dict[int, str] | None = None) -> "VoxelMask":
        """Read an integer-valued 3D NIfTI label image (``.nii`` or ``.nii.gz``).

        Trailing singleton dimensions (``(nx, ny, nz, 1)``) are dropped.  Label names are
        taken from ``label_names``, else from the file's foldframe extension (written by
        :meth:`to_nifti`), else the standard names.  Raises :class:`MaskError` naming the
        file when it is missing, unreadable, not 3D, not integer, out of 0..255, or its
        affine is singular.
        """
        import nibabel as nib

        path = Path(path)
        if not path.exists():
            raise MaskError(f"{path}: mask file not found")
        try:
            img = nib.load(str(path))
            data = np.asanyarray(img.dataobj)
        except Exception as exc:  # nibabel's own error, reported in one line
            raise MaskError(f"{path}: cannot read mask ({type(exc).__name__}: {exc})".splitlines()[0]) from None
        while data.ndim > 3 and data.shape[-1] == 1:
            data = data[..., 0]
        if data.ndim != 3:
            raise MaskError(f"{path}: mask must be a 3D label volume, got shape {data.shape}")
        if not np.issubdtype(data.dtype, np.integer) and data.dtype != np.bool_:
            raise MaskError(f"{path}: mask must hold integer labels, got {data.dtype} data (a probability or "
                            "intensity image? threshold it and save as uint8)")
        names = label_names if label_names is not None else _read_label_names(img) or dict(STANDARD_LABEL_NAMES)
        return cls(labels=data, affine=img.affine, label_names=names, source=str(path))

    def to_nifti(self, path: str | Path) -> Path:
        """Write the mask as a NIfTI-1 image: uint8 labels, sform and qform set to the affine.

        The intent is NIFTI_INTENT_LABEL; the label names go into a JSON comment
        extension that :meth:`from_nifti` reads back (other tools ignore it).
        """
        import nibabel as nib

        path = Path(path)
        img = nib.Nifti1Image(self.labels, self.affine)
        img.header.set_data_dtype(np.uint8)
        img.header.set_intent("label")
        img.header.set_xyzt_units("mm")
        img.set_sform(self.affine, code="aligned")
        img.set_qform(self.affine, code="aligned")
        names = {str(k): v for k, v in sorted(self.label_names.items())}
        img.header.extensions.append(
            nib.nifti1.Nifti1Extension("comment", json.dumps({_LABEL_NAMES_KEY: names}).encode()))
        nib.save(img, str(path))
        return path

    # --- geometry --------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        return self.labels.shape

    @property
    def inverse_affine(self) -> np.ndarray:
        """(4, 4) float64: world mm -> voxel index."""
        return self._inverse_affine

    @property
    def voxel_size(self) -> np.ndarray:
        """(3,) float64, mm per voxel step along each array axis."""
        return np.linalg.norm(self.affine[:3, :3], axis=0)

    def bounds_mm(self) -> np.ndarray:
        """World bounding box of the grid, (2, 3) float64 mm: ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``.

        The box holds the grid's outer voxel faces (index -0.5 .. n - 0.5 on each axis),
        i.e. every point that :meth:`lookup` maps to a voxel.
        """
        n = np.asarray(self.shape, dtype=np.float64)
        corners = np.array(np.meshgrid(*[[-0.5, m - 0.5] for m in n], indexing="ij")).reshape(3, -1).T
        world = corners @ self.affine[:3, :3].T + self.affine[:3, 3]
        return np.stack([world.min(axis=0), world.max(axis=0)])

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Label at each world point, (k,) uint8; points: (k, 3) float64 mm; outside the grid -> 0."""
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(len(points), dtype=np.uint8)
        lookup_labels(points, self._inverse_affine, self.labels, out)
        return out

    def check_covers(self, points: np.ndarray, source: str, what: str = "surface") -> None:
        """Raise a one-line :class:`MaskError` unless every point (k, 3) mm lies inside the grid.

        ``source`` names the points' origin (e.g. the surface file) in the message, which
        also gives both world extents and the likely cause.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        index = points @ self._inverse_affine[:3, :3].T + self._inverse_affine[:3, 3]
        inside = ((index >= -0.5) & (index < np.asarray(self.shape) - 0.5)).all(axis=1)
        if inside.all():
            return
        grid, cloud = self.bounds_mm(), np.stack([points.min(axis=0), points.max(axis=0)])
        raise MaskError(f"{self.source}: mask grid does not cover the {what} {source}: "
                        f"{int((~inside).sum())} of {len(points)} points lie outside; "
                        f"mask extent {_format_box(grid)}, {what} extent {_format_box(cloud)}; "
                        f"{_likely_cause(grid, cloud)}")

    def counts(self) -> dict[int, int]:
        """Voxels per label value present in the mask, ``{label: count}``."""
        per_value = np.bincount(self.labels.ravel(), minlength=256)
        return {int(v): int(per_value[v]) for v in np.flatnonzero(per_value)}


def _as_label_volume(labels: np.ndarray, source: str) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.ndim != 3:
        raise MaskError(f"{source}: mask labels must be a 3D array, got shape {labels.shape}")
    if labels.dtype != np.uint8:
        if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == np.bool_):
            raise MaskError(f"{source}: mask labels must be integers, got {labels.dtype}")
        if labels.size and (labels.min() < 0 or labels.max() > 255):
            raise MaskError(f"{source}: mask labels must lie in 0..255, "
                            f"found {int(labels.min())}..{int(labels.max())}")
    return np.ascontiguousarray(labels, dtype=np.uint8)


def _read_label_names(img) -> dict[int, str] | None:
    """Label names from the JSON comment extension written by :meth:`VoxelMask.to_nifti`, if any."""
    for ext in getattr(img.header, "extensions", []):
        if ext.get_code() != 6:  # NIFTI_ECODE_COMMENT
            continue
        try:
            names = json.loads(ext.get_content().decode().rstrip("\x00"))[_LABEL_NAMES_KEY]
            return {int(k): str(v) for k, v in names.items()}
        except (ValueError, KeyError, TypeError, AttributeError):
            continue
    return None


def _format_box(box: np.ndarray) -> str:
    return " ".join(f"{axis} [{lo:.1f}, {hi:.1f}]" for axis, lo, hi in zip("xyz", box[0], box[1])) + " mm"


def _likely_cause(grid: np.ndarray, cloud: np.ndarray) -> str:
    """A guess at why a point cloud misses the mask grid, from the two boxes' sizes."""
    space = "is the mask's affine in another space (voxel, scanner or template coordinates) than the surface?"
    cloud_size = float(np.max(cloud[1] - cloud[0]))
    if cloud_size <= 0:
        return f"{space} Or are they in different units (mm, not m or cm)?"
    ratio = float(np.max(grid[1] - grid[0])) / cloud_size
    if ratio > 5 or ratio < 0.2:
        return f"the sizes differ {ratio:.3g}-fold: are the surface and the mask in the same units (mm, not m or cm)?"
    return f"the sizes agree but the boxes do not overlap enough: {space}"
