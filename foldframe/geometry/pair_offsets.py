"""The offset and distance between two points, as numba kernels inline in every pair loop.

Every spring, dashpot and fibre kernel starts a pair with the same four lines; they live
here once.  ``inline="always"`` puts the body into the caller's loop, so a kernel pays no
call and computes exactly what the lines written out computed (the same operations in the
same order: results bitwise the same).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(inline="always")
def pair_offset(x: np.ndarray, i: int, j: int) -> tuple[float, float, float, float]:
    """``(dx, dy, dz, d)``: ``x[i] - x[j]`` and its length; x (n_vertices, 3) mm."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(inline="always")
def point_offset(x: np.ndarray, i: int, point: np.ndarray) -> tuple[float, float, float, float]:
    """``(dx, dy, dz, d)``: ``x[i] - point`` and its length; point (3,) mm."""
    dx = x[i, 0] - point[0]
    dy = x[i, 1] - point[1]
    dz = x[i, 2] - point[2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)
