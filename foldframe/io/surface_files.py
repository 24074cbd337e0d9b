"""Reading and writing surfaces: GIFTI and FreeSurfer through nibabel, PLY/OBJ/STL/OFF through trimesh."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from foldframe.errors import SurfaceError
from foldframe.core.surface import Surface

TRIMESH_SUFFIXES = {".ply", ".obj", ".stl", ".off"}
FREESURFER_NAMES = {"white", "pial", "inflated", "sphere", "orig", "smoothwm", "midthickness"}


def load_surface(path: str | Path) -> Surface:
    """Load and check a closed surface from ``path``; coordinates are taken as mm.

    GIFTI (``.gii``, pointset + triangle arrays) and FreeSurfer geometry files
    (``lh.pial``, ``*.white`` ...) are read with nibabel; PLY, OBJ, STL and OFF
    with trimesh (without merging or repairing anything, so the checks see the file
    as it is).  Raises :class:`SurfaceError` with the file name on any problem.
    """
    path = Path(path)
    if not path.exists():
        raise SurfaceError(f"{path}: surface file not found")
    try:
        vertices, faces = _read_arrays(path)
    except SurfaceError:
        raise
    except Exception as exc:  # a reader library's own error: report it in one line
        raise SurfaceError(f"{path}: cannot read surface ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    return Surface.from_arrays(vertices, faces, source=str(path))


def _read_arrays(path: Path) -> tuple[np.ndarray, np.ndarray]:
    suffix = path.suffix.lower()
    if suffix == ".gii":
        import nibabel as nib

        img = nib.load(str(path))
        points = [d for d in img.darrays if d.intent == nib.nifti1.intent_codes["NIFTI_INTENT_POINTSET"]]
        triangles = [d for d in img.darrays if d.intent == nib.nifti1.intent_codes["NIFTI_INTENT_TRIANGLE"]]
        if not points or not triangles:
            raise SurfaceError(f"{path}: GIFTI file has no POINTSET and TRIANGLE data arrays "
                               "(is it a label or shape file rather than a surface?)")
        return np.asarray(points[0].data, dtype=np.float64), np.asarray(triangles[0].data, dtype=np.int64)
    if suffix in TRIMESH_SUFFIXES:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh", process=False, validate=False)
        return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    if suffix.lstrip(".") in FREESURFER_NAMES or path.name.split(".")[-1] in FREESURFER_NAMES:
        import nibabel.freesurfer as fs

        vertices, faces = fs.read_geometry(str(path))
        return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    raise SurfaceError(f"{path}: unknown surface format '{suffix}'; expected .gii, .ply, .obj, .stl, .off "
                       "or a FreeSurfer surface (lh.pial, rh.white, ...)")


def save_gifti(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
               data_arrays: dict[str, np.ndarray] | None = None) -> Path:
    """Write a surface (and optional per-vertex float arrays, e.g. curvature) as GIFTI.

    vertices : (n_vertices, 3) float64 mm; faces : (n_faces, 3) int; each data array
    (n_vertices,) is stored as a NIFTI_INTENT_SHAPE array named by its key.
    """
    import nibabel as nib

    path = Path(path)
    arrays = [
        nib.gifti.GiftiDataArray(np.asarray(vertices, dtype=np.float32), intent="NIFTI_INTENT_POINTSET",
                                 datatype="NIFTI_TYPE_FLOAT32"),
        nib.gifti.GiftiDataArray(np.asarray(faces, dtype=np.int32), intent="NIFTI_INTENT_TRIANGLE",
                                 datatype="NIFTI_TYPE_INT32"),
    ]
    for name, values in (data_arrays or {}).items():
        da = nib.gifti.GiftiDataArray(np.asarray(values, dtype=np.float32), intent="NIFTI_INTENT_SHAPE",
                                      datatype="NIFTI_TYPE_FLOAT32")
        da.meta = nib.gifti.GiftiMetaData({"Name": name})
        arrays.append(da)
    nib.save(nib.gifti.GiftiImage(darrays=arrays), str(path))
    return path
