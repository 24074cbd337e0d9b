"""Error of a run against a reference run: shape after rigid alignment, and the measures.

A run's error at a model time is the RMS distance between its vertices and the
reference's after the best rigid alignment (Kabsch: rotation and translation,
no scaling), relative to the reference's size (the RMS distance of its vertices
from their centroid), together with the errors of the gyrification index and
of the mean |Gaussian curvature|.  Both runs must share the mesh (same vertex
count and order), e.g. the same spec at another dt; for a finer mesh, compare
the measures only (:func:`measure_errors`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rigid_align(moving: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``moving`` (n, 3) rotated and translated onto ``target`` (n, 3), least squares (Kabsch)."""
    mc, tc = moving.mean(axis=0), target.mean(axis=0)
    h = (moving - mc).T @ (target - tc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return (moving - mc) @ rotation.T + tc


def relative_shape_error(positions: np.ndarray, reference: np.ndarray) -> float:
    """RMS vertex distance after rigid alignment over the reference's RMS radius (dimensionless)."""
    aligned = rigid_align(positions, reference)
    rms = np.sqrt(np.mean(np.sum((aligned - reference) ** 2, axis=1)))
    size = np.sqrt(np.mean(np.sum((reference - reference.mean(axis=0)) ** 2, axis=1)))
    return float(rms / size)


@dataclass(frozen=True)
class RunError:
    """Errors of a run against a reference at one model time.

    shape : relative RMS vertex distance after rigid alignment (None when the meshes differ)
    gyrification_index, mean_abs_gaussian_curvature : absolute differences (1 and 1/mm^2)
    """

    time: float
    shape: float | None
    gyrification_index: float
    mean_abs_gaussian_curvature: float


def measure_errors(run, reference, time: float) -> RunError:
    """Errors of Dataset ``run`` against Dataset ``reference`` at the snapshot nearest ``time``."""
    a = run.sel(time=time, method="nearest")
    b = reference.sel(time=time, method="nearest")
    shape = None
    if a.sizes["vertex"] == b.sizes["vertex"]:
        shape = relative_shape_error(np.asarray(a.position.values), np.asarray(b.position.values))
    return RunError(time=float(b.time), shape=shape,
                    gyrification_index=abs(float(a.gyrification_index) - float(b.gyrification_index)),
                    mean_abs_gaussian_curvature=abs(float(a.mean_abs_gaussian_curvature)
                                                    - float(b.mean_abs_gaussian_curvature)))
