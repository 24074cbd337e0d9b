"""Every measure of one surface snapshot, computed sharing the per-face work (areas, angles,
cotangents): the paper's (:mod:`foldframe.geometry.measures`) and the fold-size ones
(:mod:`foldframe.geometry.fold_size`).  This is what each run records at its snapshots.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foldframe.geometry.fold_size import DEFAULT_SIGMA_MM, _fold_size
from foldframe.geometry.measures import (_angle_defects, _barycentric_areas, _divide_or_zero, _face_geometry,
                                         _mean_curvature_and_areas, convex_hull_area)


@dataclass(frozen=True, eq=False)
class SnapshotMeasures:
    """Measures of one surface snapshot.

    ``area`` mm^2, ``gyrification_index`` dimensionless,
    ``mean_abs_gaussian_curvature`` 1/mm^2, ``mean_curvature`` ``(n_vertices,)``
    1/mm (read-only array), and the fold-size measures of
    :mod:`foldframe.geometry.fold_size` at its default scale
    ``DEFAULT_SIGMA_MM``: ``smoothed_abs_gaussian_curvature`` 1/mm^2,
    ``smoothed_abs_mean_curvature`` 1/mm, ``integral_abs_gaussian_curvature``
    dimensionless, ``fold_wavelength`` mm.
    """

    area: float
    gyrification_index: float
    mean_abs_gaussian_curvature: float
    mean_curvature: np.ndarray
    smoothed_abs_gaussian_curvature: float
    smoothed_abs_mean_curvature: float
    integral_abs_gaussian_curvature: float
    fold_wavelength: float


def measure_snapshot(vertices: np.ndarray, faces: np.ndarray) -> SnapshotMeasures:
    """Compute all :class:`SnapshotMeasures` of a surface, sharing the per-face work.

    ``vertices (n_vertices, 3)`` mm, ``faces (n_faces, 3)`` int.
    """
    geometry = _face_geometry(vertices, faces)
    area = float(geometry.areas.sum())
    angle_defects = _angle_defects(geometry)
    mean_h, mixed_areas = _mean_curvature_and_areas(geometry)
    fold = _fold_size(geometry, angle_defects, mean_h, mixed_areas, DEFAULT_SIGMA_MM)
    mean_h.flags.writeable = False
    return SnapshotMeasures(
        area=area,
        gyrification_index=area / convex_hull_area(geometry.vertices),
        mean_abs_gaussian_curvature=float(np.mean(np.abs(
            _divide_or_zero(angle_defects, _barycentric_areas(geometry))))),
        mean_curvature=mean_h,
        smoothed_abs_gaussian_curvature=fold.smoothed_abs_gaussian_curvature,
        smoothed_abs_mean_curvature=fold.smoothed_abs_mean_curvature,
        integral_abs_gaussian_curvature=fold.integral_abs_gaussian_curvature,
        fold_wavelength=fold.fold_wavelength,
    )
