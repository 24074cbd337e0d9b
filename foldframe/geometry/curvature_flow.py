"""Conformalized mean curvature flow: a folded surface flowed smooth, keeping its overall shape.

Kazhdan, Solomon and Ben-Chen (2012), "Can mean-curvature flow be modified to be
non-singular?": implicit mean curvature flow whose stiffness is the cotangent Laplacian of the
*starting* mesh, only the mass matrix following the surface,

    (M_t + delta L_0) x_{t+1} = M_t x_t,

which does not pinch off the thin necks of the ordinary flow and, step by step, irons out
the small features first (folds, then lobes, and in the limit a sphere, conformally).  After
each step the surface is moved back to its centroid and scaled back to its starting area, so
``delta`` is a time in units of the area: with the area scaled to 1, ``delta`` of 1e-3 smooths
features a few percent of the surface's size.  The matrices are gpytoolbox's
(``cotangent_laplacian``, ``massmatrix``, Voronoi masses); the solve is scipy's sparse LU.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import splu


def _area(vertices: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def conformal_mean_curvature_flow(vertices: np.ndarray, faces: np.ndarray, steps: int,
                                  delta: float = 1e-3) -> np.ndarray:
    """The vertices after ``steps`` steps of the flow (module docstring), same centroid and area.

    vertices : (n_vertices, 3) float64, mm; faces : (n_faces, 3) int, a closed surface
    steps : number of implicit steps; delta : step, in units of the surface's area (scaled to 1)
    Returns (n_vertices, 3) float64, mm; the faces are unchanged.
    """
    from foldframe.geometry.remesh import gpytoolbox

    gpy = gpytoolbox()
    faces32 = np.ascontiguousarray(faces, dtype=np.int32)
    centre = vertices.mean(axis=0)
    scale = np.sqrt(_area(vertices, faces))
    x = (np.asarray(vertices, dtype=np.float64) - centre) / scale
    stiffness = gpy.cotangent_laplacian(x, faces32).tocsc()   # positive semi-definite: -Laplacian
    for _ in range(steps):
        mass = gpy.massmatrix(x, faces32, type="voronoi").tocsc()
        x = splu((mass + delta * stiffness).tocsc()).solve(np.asarray(mass @ x))
        x -= x.mean(axis=0)
        x /= np.sqrt(_area(x, faces32))
    return x * scale + centre
