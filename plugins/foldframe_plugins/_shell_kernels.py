"""Numba kernels of the discrete-shell bending energy (Grinspun et al. 2003), one hinge per edge.

A hinge is an edge ``(x0, x1)`` with its two faces ``A = (x0, x1, x2)`` and ``B = (x1, x0, x3)``
(:func:`~foldframe.geometry.hinge_kernels.oriented_hinges`); its **signed** dihedral angle
``theta`` (positive on a convex crown, negative in a concave fundus) and its gradient come from
:mod:`foldframe.geometry.hinge_kernels`.  The energy of hinge ``e`` is ``(D / 2) w_e (theta_e - theta0_e)^2`` with ``w_e = r_e^2 / (S_A + S_B)``, ``r_e``
its rest length (``state.rest_edge_length``) and ``S`` the rest areas of its faces
(``state.rest_face_area``), so growth rescales the weight and ``D`` keeps its meaning.

All kernels take plain arrays: ``x`` (n_vertices, 3) float64 mm; ``quads`` (n_hinges, 4) int64
``(x0, x1, x2, x3)``; ``edge_faces`` (n_hinges, 2) int64 ``(A, B)``; ``rest_length``
(n_hinges,) mm; ``rest_area`` (n_faces,) mm^2; ``theta0`` (n_hinges,) rad; ``D`` force*mm.
A hinge with a degenerate face (zero area or zero edge) gets no force and no stiffness.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from foldframe.geometry.hinge_kernels import (edge_gradients, hinge_angle,  # noqa: F401  (oriented_hinges: for the plugins)
                                             hinge_angle_and_tip_gradients, oriented_hinges)


@njit(cache=True)
def hinge_angle_gradient(x: np.ndarray, q0: int, q1: int, q2: int, q3: int, g: np.ndarray) -> float:
    """Signed dihedral angle of one hinge (rad) and its gradient into ``g`` (4, 3), 1/mm.

    Returns ``nan`` (and leaves ``g`` zero) for a degenerate hinge."""
    theta, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb = hinge_angle_and_tip_gradients(x, q0, q1, q2, q3)
    g0x, g0y, g0z, g1x, g1y, g1z = edge_gradients(g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    if math.isnan(theta):
        g0x = g0y = g0z = g1x = g1y = g1z = 0.0
    g[0, 0], g[0, 1], g[0, 2] = g0x, g0y, g0z
    g[1, 0], g[1, 1], g[1, 2] = g1x, g1y, g1z
    g[2, 0], g[2, 1], g[2, 2] = g2x, g2y, g2z
    g[3, 0], g[3, 1], g[3, 2] = g3x, g3y, g3z
    return theta


@njit(cache=True, inline="always")
def hinge_weight(e: int, edge_faces: np.ndarray, rest_length: np.ndarray, rest_area: np.ndarray) -> float:
    """``w_e = r_e^2 / (S_A + S_B)`` (dimensionless) of hinge ``e``."""
    return rest_length[e] * rest_length[e] / (rest_area[edge_faces[e, 0]] + rest_area[edge_faces[e, 1]])


@njit(cache=True)
def hinge_angles(x: np.ndarray, quads: np.ndarray, out: np.ndarray) -> None:
    """The signed dihedral angle of every hinge into ``out`` (n_hinges,) rad (``nan`` if degenerate)."""
    for e in range(quads.shape[0]):
        out[e] = hinge_angle(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3])


@njit(cache=True)
def bending_energy(x: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray, rest_length: np.ndarray,
                   rest_area: np.ndarray, theta0: np.ndarray, D: float, out: np.ndarray) -> float:
    """Total energy ``sum (D / 2) w_e (theta_e - theta0_e)^2`` (force*mm); each hinge's into ``out``."""
    g = np.zeros((4, 3))
    total = 0.0
    for e in range(quads.shape[0]):
        theta = hinge_angle_gradient(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3], g)
        if math.isnan(theta):
            out[e] = 0.0
            continue
        d = theta - theta0[e]
        out[e] = 0.5 * D * hinge_weight(e, edge_faces, rest_length, rest_area) * d * d
        total += out[e]
    return total


@njit(cache=True)
def add_bending_stiffness(x: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray, rest_length: np.ndarray,
                          rest_area: np.ndarray, theta0: np.ndarray, D: float, out: np.ndarray) -> None:
    """Per-vertex Gershgorin weights (force/mm) into ``out`` (n_vertices,), in the core's convention
    (half the block row sum, like a spring's weight).

    The hinge Hessian is ``k (g g^T + (theta - theta0) d2theta)``, ``k = D w_e``; the block
    ``(a, b)`` of ``g g^T`` has norm ``|g_a| |g_b|``; ``d2theta``'s blocks are of the same order
    ``1 / h^2`` and are bounded here by ``2 |g_a| |g_b|`` (checked against the exact Hessian in the
    tests), which gives the row weight ``k (1 + 2 |theta - theta0|) |g_a| sum_b |g_b| / 2``.
    """
    g = np.zeros((4, 3))
    norms = np.zeros(4)
    for e in range(quads.shape[0]):
        theta = hinge_angle_gradient(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3], g)
        if math.isnan(theta):
            continue
        k = D * hinge_weight(e, edge_faces, rest_length, rest_area) * (1.0 + 2.0 * abs(theta - theta0[e]))
        total = 0.0
        for r in range(4):
            norms[r] = math.sqrt(g[r, 0] * g[r, 0] + g[r, 1] * g[r, 1] + g[r, 2] * g[r, 2])
            total += norms[r]
        for r in range(4):
            out[quads[e, r]] += 0.5 * k * norms[r] * total


@njit(cache=True)
def bending_gauss_newton_blocks(x: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray, rest_length: np.ndarray,
                                rest_area: np.ndarray, D: float, out: np.ndarray) -> None:
    """Each hinge's Gauss-Newton Hessian ``D w_e g g^T`` into ``out`` (n_hinges, 4, 4, 3, 3), force/mm:
    positive semi-definite; the exact Hessian adds ``D w_e (theta - theta0) d2theta``, which
    vanishes at the rest angles.  A degenerate hinge gets a zero block."""
    g = np.zeros((4, 3))
    for e in range(quads.shape[0]):
        theta = hinge_angle_gradient(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3], g)
        k = 0.0 if math.isnan(theta) else D * hinge_weight(e, edge_faces, rest_length, rest_area)
        for a in range(4):
            for b in range(4):
                for r in range(3):
                    for c in range(3):
                        out[e, a, b, r, c] = k * g[a, r] * g[b, c]


@njit(cache=True, inline="always")
def wrapped(d: float) -> float:
    """``d`` (rad) moved into (-pi, pi] by a multiple of ``2 pi``: a branch, not ``atan2(sin d, cos d)``
    (three transcendental calls per hinge) when ``|d| < 3 pi``, as for an angle and a rest angle
    that has followed it."""
    if -math.pi < d <= math.pi:
        return d
    if -3.0 * math.pi < d < 3.0 * math.pi:
        return d - 2.0 * math.pi if d > 0.0 else d + 2.0 * math.pi
    return math.atan2(math.sin(d), math.cos(d))


@njit(cache=True, inline="always")
def bending_term_force(e: int, q0: int, q1: int, q2: int, q3: int, theta: float, rate: float, data: tuple) -> float:
    """Element term (dihedral kind, :class:`foldframe.plugin.ElementTerm`): ``-D w_e (theta - theta0_e)``.
    ``data = (edge_faces, rest_length, rest_area, theta0, D, alpha)``."""
    edge_faces, rest_length, rest_area, theta0, D, alpha = data
    return -D * hinge_weight(e, edge_faces, rest_length, rest_area) * (theta - theta0[e])


@njit(cache=True, inline="always")
def bending_term_update(e: int, q0: int, q1: int, q2: int, q3: int, theta: float, data: tuple) -> None:
    """Element term: plasticity of one rest angle, ``theta0 += alpha (theta - theta0)`` (rad), the
    difference wrapped into (-pi, pi] so a hinge never relaxes the long way round."""
    edge_faces, rest_length, rest_area, theta0, D, alpha = data
    theta0[e] += alpha * wrapped(theta - theta0[e])

