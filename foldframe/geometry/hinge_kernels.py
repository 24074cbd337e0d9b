"""Signed dihedral angles of hinges and their gradients, as scalar numba code inlined into loops.

A hinge is an edge ``(x0, x1)`` with its two faces ``A = (x0, x1, x2)`` and ``B = (x1, x0, x3)``,
both counter-clockwise seen from outside (:func:`oriented_hinges` orders every edge so).  With
``e = x1 - x0`` and the unit outward normals ``nA``, ``nB``, the **signed** dihedral angle is

    ``theta = atan2((nA x nB) . e / |e|, nA . nB)``  (rad, in (-pi, pi])

positive where the surface is convex (the tips ``x2, x3`` below the edge) and negative where it
is concave.  Its gradient (heights ``hA = 2 A_A / |e|``, ``hB``; ``sA = (x2 - x0) . e / |e|^2`` the
foot of tip ``x2`` on the edge, ``sB`` likewise):

    ``g2 = -nA / hA``, ``g3 = -nB / hB``, ``g0 = -(1 - sA) g2 - (1 - sB) g3``, ``g1 = -sA g2 - sB g3``

(the edge vertices' parts follow from invariance under translation and rotation).  Every
function here is ``inline="always"``: a kernel's hinge loop keeps the hinge in registers and pays
no call; the shell plugins' kernels and the core's fused pass over dihedrals share them.
``x`` is (n_vertices, 3) float64 mm, ``q0..q3`` a hinge's vertices.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


def oriented_hinges(faces: np.ndarray, edge_faces: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """``(x0, x1, x2, x3)`` per edge, (n_edges, 4) int64, from the faces (n_faces, 3) int64, the two
    faces of each edge (n_edges, 2) and their tips (the vertex of each face opposite the edge,
    (n_edges, 2), as ``Surface.hinges``): ``(x0, x1, x2)`` is face ``A = edge_faces[:, 0]`` in its own
    counter-clockwise order starting after the tip ``x2``, and ``x3`` the tip of face ``B``."""
    face_a = faces[edge_faces[:, 0]]
    corner = np.argmax(face_a == tips[:, :1], axis=1)
    rows = np.arange(len(edge_faces))
    x0 = face_a[rows, (corner + 1) % 3]
    x1 = face_a[rows, (corner + 2) % 3]
    return np.ascontiguousarray(np.stack([x0, x1, tips[:, 0], tips[:, 1]], axis=1), dtype=np.int64)


@njit(inline="always")
def _hinge_vectors(x: np.ndarray, q0: int, q1: int, q2: int, q3: int) -> tuple:
    """``(e, a, b, nA, nB)`` of one hinge, 15 floats: the edge ``e = x1 - x0``, the tips' offsets
    ``a = x2 - x0``, ``b = x3 - x0`` and the faces' normals ``nA = e x a``, ``nB = b x e`` (mm, mm^2;
    ``|n|`` is twice the face area)."""
    e0 = x[q1, 0] - x[q0, 0]
    e1 = x[q1, 1] - x[q0, 1]
    e2 = x[q1, 2] - x[q0, 2]
    a0 = x[q2, 0] - x[q0, 0]
    a1 = x[q2, 1] - x[q0, 1]
    a2 = x[q2, 2] - x[q0, 2]
    b0 = x[q3, 0] - x[q0, 0]
    b1 = x[q3, 1] - x[q0, 1]
    b2 = x[q3, 2] - x[q0, 2]
    return (e0, e1, e2, a0, a1, a2, b0, b1, b2, e1 * a2 - e2 * a1, e2 * a0 - e0 * a2, e0 * a1 - e1 * a0,
            b1 * e2 - b2 * e1, b2 * e0 - b0 * e2, b0 * e1 - b1 * e0)


@njit(inline="always")
def hinge_angle_and_tip_gradients(x: np.ndarray, q0: int, q1: int, q2: int, q3: int) -> tuple:
    """Signed dihedral angle of one hinge (rad, ``nan`` if degenerate) and the parts its gradient
    is made of: ``(theta, g2x, g2y, g2z, g3x, g3y, g3z, sA, sB)`` (the tips' gradients, 1/mm, and
    the feet of the tips on the edge); :func:`edge_gradients` gives ``g0``, ``g1``.

    Scalar code, inlined into each kernel, so that a hot loop keeps the hinge in registers."""
    e0, e1, e2, a0, a1, a2, b0, b1, b2, na0, na1, na2, nb0, nb1, nb2 = _hinge_vectors(x, q0, q1, q2, q3)
    le2 = e0 * e0 + e1 * e1 + e2 * e2
    la2 = na0 * na0 + na1 * na1 + na2 * na2
    lb2 = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
    if le2 == 0.0 or la2 == 0.0 or lb2 == 0.0:
        return math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    le = math.sqrt(le2)
    theta = _atan2_of_normals(e0, e1, e2, le, na0, na1, na2, nb0, nb1, nb2)
    # g2 = -nA_hat / hA = -nA |e| / |nA|^2
    ka = -le / la2
    kb = -le / lb2
    sa = (a0 * e0 + a1 * e1 + a2 * e2) / le2
    sb = (b0 * e0 + b1 * e1 + b2 * e2) / le2
    return theta, ka * na0, ka * na1, ka * na2, kb * nb0, kb * nb1, kb * nb2, sa, sb


@njit(inline="always")
def edge_gradients(g2x: float, g2y: float, g2z: float, g3x: float, g3y: float, g3z: float, sa: float,
                   sb: float) -> tuple:
    """The edge vertices' gradients ``(g0x, g0y, g0z, g1x, g1y, g1z)`` (1/mm) from the tips'."""
    return (-(1.0 - sa) * g2x - (1.0 - sb) * g3x, -(1.0 - sa) * g2y - (1.0 - sb) * g3y,
            -(1.0 - sa) * g2z - (1.0 - sb) * g3z, -sa * g2x - sb * g3x, -sa * g2y - sb * g3y, -sa * g2z - sb * g3z)


@njit(inline="always")
def hinge_angle(x: np.ndarray, q0: int, q1: int, q2: int, q3: int) -> float:
    """Signed dihedral angle of one hinge (rad, ``nan`` if degenerate), without its gradient
    (the same arithmetic as :func:`hinge_angle_and_tip_gradients`, so the same number)."""
    e0, e1, e2, a0, a1, a2, b0, b1, b2, na0, na1, na2, nb0, nb1, nb2 = _hinge_vectors(x, q0, q1, q2, q3)
    le2 = e0 * e0 + e1 * e1 + e2 * e2
    la2 = na0 * na0 + na1 * na1 + na2 * na2
    lb2 = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
    if le2 == 0.0 or la2 == 0.0 or lb2 == 0.0:
        return math.nan
    return _atan2_of_normals(e0, e1, e2, math.sqrt(le2), na0, na1, na2, nb0, nb1, nb2)


@njit(inline="always")
def _atan2_of_normals(e0: float, e1: float, e2: float, le: float, na0: float, na1: float, na2: float, nb0: float,
                      nb1: float, nb2: float) -> float:
    """``atan2((nA x nB) . e / |e|, nA . nB)`` of the unit normals, from the unnormalised ones
    (twice the faces' areas): both arguments scaled by ``|e| |NA| |NB| > 0``, which atan2 ignores,
    so no square root of the normals' lengths and no division."""
    cx = na1 * nb2 - na2 * nb1
    cy = na2 * nb0 - na0 * nb2
    cz = na0 * nb1 - na1 * nb0
    return math.atan2(cx * e0 + cy * e1 + cz * e2, le * (na0 * nb0 + na1 * nb1 + na2 * nb2))


@njit(inline="always")
def add_hinge_force(f: np.ndarray, q0: int, q1: int, q2: int, q3: int, s: float, g2x: float, g2y: float,
                    g2z: float, g3x: float, g3y: float, g3z: float, sa: float, sb: float) -> None:
    """``f_q += s g_q`` for the four vertices of a hinge, from the tips' gradients."""
    g0x, g0y, g0z, g1x, g1y, g1z = edge_gradients(g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    f[q0, 0] += s * g0x
    f[q0, 1] += s * g0y
    f[q0, 2] += s * g0z
    f[q1, 0] += s * g1x
    f[q1, 1] += s * g1y
    f[q1, 2] += s * g1z
    f[q2, 0] += s * g2x
    f[q2, 1] += s * g2y
    f[q2, 2] += s * g2z
    f[q3, 0] += s * g3x
    f[q3, 1] += s * g3y
    f[q3, 2] += s * g3z


@njit(inline="always")
def hinge_rate(v: np.ndarray, q0: int, q1: int, q2: int, q3: int, g2x: float, g2y: float, g2z: float, g3x: float,
               g3y: float, g3z: float, sa: float, sb: float) -> float:
    """``dtheta/dt = g . v`` of a hinge (rad/time), v (n_vertices, 3) mm/time."""
    g0x, g0y, g0z, g1x, g1y, g1z = edge_gradients(g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    rate = g0x * v[q0, 0] + g0y * v[q0, 1] + g0z * v[q0, 2]
    rate += g1x * v[q1, 0] + g1y * v[q1, 1] + g1z * v[q1, 2]
    rate += g2x * v[q2, 0] + g2y * v[q2, 1] + g2z * v[q2, 2]
    rate += g3x * v[q3, 0] + g3y * v[q3, 1] + g3z * v[q3, 2]
    return rate
