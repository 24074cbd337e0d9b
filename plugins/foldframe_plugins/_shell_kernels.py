"""Numba kernels of the discrete-shell bending energy (Grinspun et al. 2003), one hinge per edge.

A hinge is an edge ``(x0, x1)`` with its two faces ``A = (x0, x1, x2)`` and ``B = (x1, x0, x3)``,
both counter-clockwise seen from outside (:func:`oriented_hinges` orders every edge so).  With
``e = x1 - x0`` and the unit outward normals ``nA``, ``nB``, the **signed** dihedral angle is

    ``theta = atan2((nA x nB) . e / |e|, nA . nB)``  (rad, in (-pi, pi])

positive where the surface is convex (a gyral crown: the tips ``x2, x3`` lie below the edge,
on the inner side) and negative where it is concave (a sulcal fundus).  Its gradient
(heights ``hA = 2 A_A / |e|``, ``hB``; ``sA = (x2 - x0) . e / |e|^2`` the foot of tip ``x2`` on the
edge, ``sB`` likewise):

    ``g2 = -nA / hA``, ``g3 = -nB / hB``, ``g0 = -(1 - sA) g2 - (1 - sB) g3``, ``g1 = -sA g2 - sB g3``

(the edge vertices' parts follow from invariance under translation and rotation).  The energy of
hinge ``e`` is ``(D / 2) w_e (theta_e - theta0_e)^2`` with ``w_e = r_e^2 / (S_A + S_B)``, ``r_e``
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


@njit(cache=True, inline="always")
def hinge_angle_and_tip_gradients(x: np.ndarray, q0: int, q1: int, q2: int, q3: int) -> tuple:
    """Signed dihedral angle of one hinge (rad, ``nan`` if degenerate) and the parts its gradient
    is made of: ``(theta, g2x, g2y, g2z, g3x, g3y, g3z, sA, sB)`` (the tips' gradients, 1/mm, and
    the feet of the tips on the edge); :func:`edge_gradients` gives ``g0``, ``g1``.

    Scalar code, inlined into each kernel, so that a hot loop keeps the hinge in registers."""
    e0 = x[q1, 0] - x[q0, 0]
    e1 = x[q1, 1] - x[q0, 1]
    e2 = x[q1, 2] - x[q0, 2]
    a0 = x[q2, 0] - x[q0, 0]
    a1 = x[q2, 1] - x[q0, 1]
    a2 = x[q2, 2] - x[q0, 2]
    b0 = x[q3, 0] - x[q0, 0]
    b1 = x[q3, 1] - x[q0, 1]
    b2 = x[q3, 2] - x[q0, 2]
    # nA = e x a, nB = b x e, |n| = twice the face area
    na0 = e1 * a2 - e2 * a1
    na1 = e2 * a0 - e0 * a2
    na2 = e0 * a1 - e1 * a0
    nb0 = b1 * e2 - b2 * e1
    nb1 = b2 * e0 - b0 * e2
    nb2 = b0 * e1 - b1 * e0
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


@njit(cache=True, inline="always")
def edge_gradients(g2x: float, g2y: float, g2z: float, g3x: float, g3y: float, g3z: float, sa: float,
                   sb: float) -> tuple:
    """The edge vertices' gradients ``(g0x, g0y, g0z, g1x, g1y, g1z)`` (1/mm) from the tips'."""
    return (-(1.0 - sa) * g2x - (1.0 - sb) * g3x, -(1.0 - sa) * g2y - (1.0 - sb) * g3y,
            -(1.0 - sa) * g2z - (1.0 - sb) * g3z, -sa * g2x - sb * g3x, -sa * g2y - sb * g3y, -sa * g2z - sb * g3z)


@njit(cache=True, inline="always")
def hinge_angle(x: np.ndarray, q0: int, q1: int, q2: int, q3: int) -> float:
    """Signed dihedral angle of one hinge (rad, ``nan`` if degenerate), without its gradient
    (the same arithmetic as :func:`hinge_angle_and_tip_gradients`, so the same number)."""
    e0 = x[q1, 0] - x[q0, 0]
    e1 = x[q1, 1] - x[q0, 1]
    e2 = x[q1, 2] - x[q0, 2]
    a0 = x[q2, 0] - x[q0, 0]
    a1 = x[q2, 1] - x[q0, 1]
    a2 = x[q2, 2] - x[q0, 2]
    b0 = x[q3, 0] - x[q0, 0]
    b1 = x[q3, 1] - x[q0, 1]
    b2 = x[q3, 2] - x[q0, 2]
    na0 = e1 * a2 - e2 * a1
    na1 = e2 * a0 - e0 * a2
    na2 = e0 * a1 - e1 * a0
    nb0 = b1 * e2 - b2 * e1
    nb1 = b2 * e0 - b0 * e2
    nb2 = b0 * e1 - b1 * e0
    le2 = e0 * e0 + e1 * e1 + e2 * e2
    la2 = na0 * na0 + na1 * na1 + na2 * na2
    lb2 = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
    if le2 == 0.0 or la2 == 0.0 or lb2 == 0.0:
        return math.nan
    return _atan2_of_normals(e0, e1, e2, math.sqrt(le2), na0, na1, na2, nb0, nb1, nb2)


@njit(cache=True, inline="always")
def _atan2_of_normals(e0: float, e1: float, e2: float, le: float, na0: float, na1: float, na2: float, nb0: float,
                      nb1: float, nb2: float) -> float:
    """``atan2((nA x nB) . e / |e|, nA . nB)`` of the unit normals, from the unnormalised ones
    (twice the faces' areas): both arguments scaled by ``|e| |NA| |NB| > 0``, which atan2 ignores,
    so no square root of the normals' lengths and no division."""
    cx = na1 * nb2 - na2 * nb1
    cy = na2 * nb0 - na0 * nb2
    cz = na0 * nb1 - na1 * nb0
    return math.atan2(cx * e0 + cy * e1 + cz * e2, le * (na0 * nb0 + na1 * nb1 + na2 * nb2))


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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def hinge_rate(v: np.ndarray, q0: int, q1: int, q2: int, q3: int, g2x: float, g2y: float, g2z: float, g3x: float,
               g3y: float, g3z: float, sa: float, sb: float) -> float:
    """``dtheta/dt = g . v`` of a hinge (rad/time), v (n_vertices, 3) mm/time."""
    g0x, g0y, g0z, g1x, g1y, g1z = edge_gradients(g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    rate = g0x * v[q0, 0] + g0y * v[q0, 1] + g0z * v[q0, 2]
    rate += g1x * v[q1, 0] + g1y * v[q1, 1] + g1z * v[q1, 2]
    rate += g2x * v[q2, 0] + g2y * v[q2, 1] + g2z * v[q2, 2]
    rate += g3x * v[q3, 0] + g3y * v[q3, 1] + g3z * v[q3, 2]
    return rate


@njit(cache=True)
def hinge_angles(x: np.ndarray, quads: np.ndarray, out: np.ndarray) -> None:
    """The signed dihedral angle of every hinge into ``out`` (n_hinges,) rad (``nan`` if degenerate)."""
    for e in range(quads.shape[0]):
        out[e] = hinge_angle(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3])


@njit(cache=True)
def add_bending_forces(x: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray, rest_length: np.ndarray,
                       rest_area: np.ndarray, theta0: np.ndarray, D: float, f: np.ndarray) -> None:
    """Add ``-dE/dx = -D w_e (theta_e - theta0_e) grad theta_e`` of every hinge into ``f`` (n_vertices, 3)."""
    for e in range(quads.shape[0]):
        q0, q1, q2, q3 = quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3]
        theta, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb = hinge_angle_and_tip_gradients(x, q0, q1, q2, q3)
        if math.isnan(theta):
            continue
        scale = -D * hinge_weight(e, edge_faces, rest_length, rest_area) * (theta - theta0[e])
        add_hinge_force(f, q0, q1, q2, q3, scale, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)


@njit(cache=True)
def add_bending_and_hinge_dashpots(x: np.ndarray, v: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray,
                                   rest_length: np.ndarray, rest_area: np.ndarray, theta0: np.ndarray, D: float,
                                   eta_b: float, f: np.ndarray) -> None:
    """:func:`add_bending_forces` and the hinge dashpots ``-eta_b w_e (g_e . v) g_e`` (viscosity's)
    in one pass: each hinge's angle and gradient computed once.  v (n_vertices, 3) mm/time."""
    for e in range(quads.shape[0]):
        q0, q1, q2, q3 = quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3]
        theta, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb = hinge_angle_and_tip_gradients(x, q0, q1, q2, q3)
        if math.isnan(theta):
            continue
        rate = hinge_rate(v, q0, q1, q2, q3, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
        w = hinge_weight(e, edge_faces, rest_length, rest_area)
        scale = -D * w * (theta - theta0[e]) + -eta_b * w * rate
        add_hinge_force(f, q0, q1, q2, q3, scale, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)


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


@njit(cache=True)
def relax_rest_angles(x: np.ndarray, quads: np.ndarray, alpha: float, theta0: np.ndarray) -> None:
    """Plasticity: ``theta0 += alpha (theta - theta0)`` for every hinge, in place (rad).  The
    difference is wrapped into (-pi, pi] so a hinge never relaxes the long way round."""
    for e in range(quads.shape[0]):
        theta = hinge_angle(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3])
        if math.isnan(theta):
            continue
        theta0[e] += alpha * wrapped(theta - theta0[e])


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
