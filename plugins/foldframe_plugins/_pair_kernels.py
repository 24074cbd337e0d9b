"""Per-pair pieces the pair forces share: a pull along a vector, and a dashpot's damping block.

``x`` is (n_vertices, 3) float64 mm, ``pairs`` (n_pairs, 2) int64 vertex indices ``(i, j)``.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def pull(f: np.ndarray, i: int, s: float, dx: float, dy: float, dz: float) -> None:
    """``f_i -= s (dx, dy, dz)``: vertex ``i`` pulled along ``-(dx, dy, dz)`` (``s`` force/mm for an
    offset in mm).  A central pair force is ``pull(f, i, s, d)`` and ``pull(f, j, -s, d)``."""
    f[i, 0] -= s * dx
    f[i, 1] -= s * dy
    f[i, 2] -= s * dz


@njit(cache=True)
def dashpot_blocks(x: np.ndarray, pairs: np.ndarray, coefficients: np.ndarray, out: np.ndarray) -> None:
    """Each dashpot's block of the damping matrix ``C = -dF/dv``, ``c_s u_s u_s^T`` (mass/time), into
    ``out`` (n_pairs, 3, 3); ``coefficients`` (n_pairs,) the ``c_s``, ``u_s`` the pair's unit vector.
    Coincident vertices (no direction) get a zero block, as they get no force."""
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        d2 = dx * dx + dy * dy + dz * dz
        scale = 0.0 if d2 == 0.0 else coefficients[s] / d2
        out[s, 0, 0] = scale * dx * dx
        out[s, 1, 1] = scale * dy * dy
        out[s, 2, 2] = scale * dz * dz
        out[s, 0, 1] = out[s, 1, 0] = scale * dx * dy
        out[s, 0, 2] = out[s, 2, 0] = scale * dx * dz
        out[s, 1, 2] = out[s, 2, 1] = scale * dy * dz
