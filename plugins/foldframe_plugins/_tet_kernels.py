"""numba kernels of the volumetric model (``../shared/VOLUME.md``): per-tet shapes, nodal volumes,
the neo-Hookean stress with the nodal J-bar and its inverted-element branch.

Conventions: ``x`` (n_nodes, 3) float64 positions; ``tets`` (n_tets, 4) int64, positively oriented
in the reference; a tet's *edge matrix* has the columns ``x1 - x0, x2 - x0, x3 - x0``; the grown rest
edge matrix is ``Ar = G Ar0`` (``G`` the growth tensor), and the elasticity reads its inverse, the
*rest shape inverse* ``Ar^-1`` (n_tets, 3, 3), which a growth plugin keeps up to date.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from foldframe.plugin import serial_and_parallel


@njit(cache=True, inline="always")
def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


@njit(cache=True)
def reference_edge_matrices(x: np.ndarray, tets: np.ndarray, out: np.ndarray) -> None:
    """Each tet's edge matrix ``Ar0`` (columns ``x1 - x0, x2 - x0, x3 - x0``) into ``out`` (n_tets, 3, 3)."""
    for e in range(tets.shape[0]):
        c0 = tets[e, 0]
        for k in range(3):
            ck = tets[e, k + 1]
            for r in range(3):
                out[e, r, k] = x[ck, r] - x[c0, r]


def _tet_volume_shares(x: np.ndarray, tets: np.ndarray, out: np.ndarray) -> None:
    """``out_e = det(A_e) / 24``, a quarter of each tet's signed volume, (n_tets,)."""
    for e in prange(tets.shape[0]):
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        out[e] = _det3(x[c1, 0] - x[c0, 0], x[c2, 0] - x[c0, 0], x[c3, 0] - x[c0, 0],
                       x[c1, 1] - x[c0, 1], x[c2, 1] - x[c0, 1], x[c3, 1] - x[c0, 1],
                       x[c1, 2] - x[c0, 2], x[c2, 2] - x[c0, 2], x[c3, 2] - x[c0, 2]) / 24.0


def _gather_volumes(ptr: np.ndarray, incidence: np.ndarray, share: np.ndarray, rest_node_volume: np.ndarray,
                    out: np.ndarray, ratio: np.ndarray) -> None:
    """``out_v`` = the sum of the shares of the tets at node v, in tet order; ``ratio_v = out_v / rest_v``."""
    for v in prange(out.shape[0]):
        total = 0.0
        for k in range(ptr[v], ptr[v + 1]):
            total += share[incidence[k] >> 2]
        out[v] = total
        ratio[v] = total / rest_node_volume[v]


def _gather_forces(ptr: np.ndarray, incidence: np.ndarray, corner_force: np.ndarray, f: np.ndarray) -> None:
    """``f_v +=`` the forces of the tet corners at node v (``corner_force`` (4 n_tets, 3), row ``4 e + k``
    corner k of tet e), summed in tet order."""
    for v in prange(f.shape[0]):
        f0 = f1 = f2 = 0.0
        for k in range(ptr[v], ptr[v + 1]):
            row = incidence[k]
            f0 += corner_force[row, 0]
            f1 += corner_force[row, 1]
            f2 += corner_force[row, 2]
        f[v, 0] += f0
        f[v, 1] += f1
        f[v, 2] += f2


tet_volume_shares, tet_volume_shares_parallel = serial_and_parallel(_tet_volume_shares)
gather_volumes, gather_volumes_parallel = serial_and_parallel(_gather_volumes)
gather_forces, gather_forces_parallel = serial_and_parallel(_gather_forces)


def node_incidence(tets: np.ndarray, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ptr, incidence)``: node v's tet corners are ``incidence[ptr[v]:ptr[v + 1]]``, each ``4 e + k``
    (corner k of tet e), in increasing tet order; (n_nodes + 1,) and (4 n_tets,) int64."""
    incidence = np.argsort(tets.ravel(), kind="stable").astype(np.int64)
    ptr = np.zeros(n_nodes + 1, dtype=np.int64)
    np.cumsum(np.bincount(tets.ravel(), minlength=n_nodes), out=ptr[1:])
    return ptr, incidence


@njit(cache=True)
def inverse_edge_matrices(ar0: np.ndarray, out: np.ndarray) -> None:
    """``out[e] = ar0[e]^-1`` for every tet, (n_tets, 3, 3)."""
    for e in range(ar0.shape[0]):
        out[e] = np.linalg.inv(ar0[e])


@njit(cache=True, inline="always")
def _inverted_piola(f: np.ndarray, mu: float, bulk: float, jbar: float, eps: float) -> np.ndarray:
    """The first Piola stress of the energy extended linearly below the floor stretch ``eps`` on the
    principal stretches (VOLUME.md, the "else" branch), (3, 3)."""
    c = f.T @ f
    l2s, v = np.linalg.eigh(c)  # ascending: l1 is the smallest stretch
    l1 = math.sqrt(max(l2s[0], 0.0))
    l2 = math.sqrt(max(l2s[1], 0.0))
    l3 = math.sqrt(max(l2s[2], 0.0))
    u = f @ v
    for r in range(3):
        u[r, 0] /= l1 if l1 > 0.0 else 1.0
        u[r, 1] /= l2
        u[r, 2] /= l3
    if np.linalg.det(f) < 0.0:
        l1 = -l1
        for r in range(3):
            u[r, 0] = -u[r, 0]
    q = (eps * l2 * l3) ** (2.0 / 3.0)
    kj = bulk * (jbar - 1.0)
    p11 = mu / 3.0 * (2.0 * eps - l2 * l2 / eps - l3 * l3 / eps) / q + kj * l2 * l3
    p22 = (mu / 3.0 * (-eps * eps / l2 + 2.0 * l2 - l3 * l3 / l2) / q
           + mu / 9.0 * (-4.0 * eps / l2 - 4.0 * l2 / eps + 2.0 * l3 * l3 / (eps * l2)) / q * (l1 - eps)
           + kj * l1 * l3)
    p33 = (mu / 3.0 * (-eps * eps / l3 - l2 * l2 / l3 + 2.0 * l3) / q
           + mu / 9.0 * (-4.0 * eps / l3 + 2.0 * l2 * l2 / (eps * l3) - 4.0 * l3 / eps) / q * (l1 - eps)
           + kj * l1 * l2)
    diag = np.zeros((3, 3))
    diag[0, 0], diag[1, 1], diag[2, 2] = p11, p22, p33
    return u @ diag @ v.T


@njit(cache=True, inline="always")
def _load3(m: np.ndarray, e: int) -> tuple:
    return (m[e, 0, 0], m[e, 0, 1], m[e, 0, 2], m[e, 1, 0], m[e, 1, 1], m[e, 1, 2], m[e, 2, 0], m[e, 2, 1],
            m[e, 2, 2])


@njit(cache=True, inline="always")
def _mul3(a, b) -> tuple:
    """The product of two 3x3 matrices given row-major as 9-tuples."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6], a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@njit(cache=True, inline="always")
def _cofactor3(m) -> tuple:
    """The cofactor matrix of a 3x3 matrix (row-major 9-tuple): ``det(m) m^-T``; its columns are
    ``m2 x m3, m3 x m1, m1 x m2`` for m's columns m1, m2, m3."""
    return (m[4] * m[8] - m[5] * m[7], m[5] * m[6] - m[3] * m[8], m[3] * m[7] - m[4] * m[6],
            m[2] * m[7] - m[1] * m[8], m[0] * m[8] - m[2] * m[6], m[1] * m[6] - m[0] * m[7],
            m[1] * m[5] - m[2] * m[4], m[2] * m[3] - m[0] * m[5], m[0] * m[4] - m[1] * m[3])


@njit(cache=True, inline="always")
def _edge_matrix(x: np.ndarray, tets: np.ndarray, e: int) -> tuple:
    c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
    return (x[c1, 0] - x[c0, 0], x[c2, 0] - x[c0, 0], x[c3, 0] - x[c0, 0],
            x[c1, 1] - x[c0, 1], x[c2, 1] - x[c0, 1], x[c3, 1] - x[c0, 1],
            x[c1, 2] - x[c0, 2], x[c2, 2] - x[c0, 2], x[c3, 2] - x[c0, 2])


@njit(cache=True, inline="always")
def _inverse_cube_root(j: float, guess: float) -> float:
    """``j^(-1/3)`` for ``j > 0`` by Newton's iteration ``y <- y (4 - j y^3) / 3`` from ``guess`` (the tet's
    value at the last call: J changes little between steps, so two iterations reach rounding; in the
    hand-written step a power's latency was a third of a tet's cost).  When they have not (a far guess), the
    power decides."""
    y = guess
    y = y * (4.0 - j * y * y * y) * (1.0 / 3.0)
    y = y * (4.0 - j * y * y * y) * (1.0 / 3.0)
    if abs(j * y * y * y - 1.0) > 4e-16:
        y = j ** (-1.0 / 3.0)
    return y


@njit(cache=True, inline="always")
def _put(g: np.ndarray, e: int, col: int, g0: float, g1: float, g2: float) -> None:
    """Corner ``col + 1`` of tet ``e`` gets ``g``; corner 0 gathers minus the sum of the others."""
    row = 4 * e + col + 1
    g[row, 0] = g0
    g[row, 1] = g1
    g[row, 2] = g2
    g[4 * e, 0] -= g0
    g[4 * e, 1] -= g1
    g[4 * e, 2] -= g2


def _tet_corner_forces(x: np.ndarray, tets: np.ndarray, rest_inverse: np.ndarray, fraction: np.ndarray,
                       ratio: np.ndarray, mu_g: float, mu_w: float, bulk: float, eps: float, g: np.ndarray,
                       unsure: np.ndarray, cube_root: np.ndarray) -> None:
    """Every tet's elastic corner forces into ``g`` (4 n_tets, 3), row ``4 e + k`` corner k of tet e.

    rest_inverse (n_tets, 3, 3) ``Ar^-1``; fraction (n_tets,) the cortical fraction ``gm`` (shear modulus
    ``mu_w (1 - gm) + mu_g gm``); ratio (n_nodes,) each node's current over grown rest volume (averaged
    over a tet's corners: its J-bar); bulk K; eps the floor stretch.  Regular branch (``J > 0`` and the
    smallest eigenvalue of ``B`` at least ``eps^2``): ``sigma = mu J^(-5/3) dev(B) + K (Jbar - 1) I`` and the
    corner forces ``-(1/6) sigma cof(A)``.  A tet Gershgorin's bound cannot place in it is marked in
    ``unsure`` (n_tets,) bool for :func:`add_unsure_forces`, so that this loop is arithmetic only.
    ``cube_root`` (n_tets,) holds each tet's ``J^(-1/3)`` of the last call, from which
    :func:`_inverse_cube_root` finds this call's.
    """
    floor = eps * eps
    for e in prange(tets.shape[0]):
        a = _edge_matrix(x, tets, e)
        ri = _load3(rest_inverse, e)
        fm = _mul3(a, ri)
        ca = _cofactor3(a)
        j = (a[0] * ca[0] + a[1] * ca[1] + a[2] * ca[2]) * (ri[0] * (ri[4] * ri[8] - ri[5] * ri[7])
                                                           - ri[1] * (ri[3] * ri[8] - ri[5] * ri[6])
                                                           + ri[2] * (ri[3] * ri[7] - ri[4] * ri[6]))
        b00 = fm[0] * fm[0] + fm[1] * fm[1] + fm[2] * fm[2]
        b11 = fm[3] * fm[3] + fm[4] * fm[4] + fm[5] * fm[5]
        b22 = fm[6] * fm[6] + fm[7] * fm[7] + fm[8] * fm[8]
        b01 = fm[0] * fm[3] + fm[1] * fm[4] + fm[2] * fm[5]
        b02 = fm[0] * fm[6] + fm[1] * fm[7] + fm[2] * fm[8]
        b12 = fm[3] * fm[6] + fm[4] * fm[7] + fm[5] * fm[8]
        unsure[e] = not (j > 0.0 and min(b00 - abs(b01) - abs(b02),
                                         min(b11 - abs(b01) - abs(b12), b22 - abs(b02) - abs(b12))) >= floor)
        if unsure[e]:
            continue
        jbar = 0.25 * (ratio[tets[e, 0]] + ratio[tets[e, 1]] + ratio[tets[e, 2]] + ratio[tets[e, 3]])
        mu = mu_w * (1.0 - fraction[e]) + mu_g * fraction[e]
        y = _inverse_cube_root(j, cube_root[e])
        cube_root[e] = y
        s = mu * y * y / j  # mu J^(-5/3)
        p = bulk * (jbar - 1.0) - s * (b00 + b11 + b22) / 3.0
        s00, s11, s22 = s * b00 + p, s * b11 + p, s * b22 + p
        s01, s02, s12 = s * b01, s * b02, s * b12
        k = -1.0 / 6.0
        g[4 * e, 0] = g[4 * e, 1] = g[4 * e, 2] = 0.0
        for col in range(3):  # corner col + 1 gets -(1/6) sigma (column col of cof(A))
            n0, n1, n2 = ca[col], ca[3 + col], ca[6 + col]
            _put(g, e, col, k * (s00 * n0 + s01 * n1 + s02 * n2), k * (s01 * n0 + s11 * n1 + s12 * n2),
                 k * (s02 * n0 + s12 * n1 + s22 * n2))


tet_corner_forces, tet_corner_forces_parallel = serial_and_parallel(_tet_corner_forces)


@njit(cache=True)
def add_unsure_forces(x: np.ndarray, tets: np.ndarray, rest_inverse: np.ndarray, fraction: np.ndarray,
                      ratio: np.ndarray, mu_g: float, mu_w: float, bulk: float, eps: float, g: np.ndarray,
                      unsure: np.ndarray) -> int:
    """The corner forces (into ``g``, as :func:`tet_corner_forces`) of the tets listed in ``unsure``, whose
    branch the exact smallest eigenvalue of ``B`` decides; returns how many took the inverted branch (its
    corner forces ``-P cof(Ar) / 6``)."""
    inverted = 0
    for e in unsure:
        fmat = np.array(_mul3(_edge_matrix(x, tets, e), _load3(rest_inverse, e))).reshape(3, 3)
        j = np.linalg.det(fmat)
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        jbar = 0.25 * (ratio[c0] + ratio[c1] + ratio[c2] + ratio[c3])
        mu = mu_w * (1.0 - fraction[e]) + mu_g * fraction[e]
        if j > 0.0 and np.linalg.eigvalsh(fmat @ fmat.T)[0] >= eps * eps:
            b = fmat @ fmat.T
            sigma = mu * j ** (-5.0 / 3.0) * (b - np.trace(b) / 3.0 * np.eye(3)) + bulk * (jbar - 1.0) * np.eye(3)
            piola = j * sigma @ np.linalg.inv(fmat).T
        else:
            inverted += 1
            piola = _inverted_piola(fmat, mu, bulk, jbar, eps)
        cr = _cofactor3(np.linalg.inv(rest_inverse[e]).ravel())
        g[4 * e, 0] = g[4 * e, 1] = g[4 * e, 2] = 0.0
        for col in range(3):  # corner col + 1 gets -P (column col of cof(Ar)) / 6
            n0, n1, n2 = cr[col], cr[3 + col], cr[6 + col]
            _put(g, e, col, -(piola[0, 0] * n0 + piola[0, 1] * n1 + piola[0, 2] * n2) / 6.0,
                 -(piola[1, 0] * n0 + piola[1, 1] * n1 + piola[1, 2] * n2) / 6.0,
                 -(piola[2, 0] * n0 + piola[2, 1] * n1 + piola[2, 2] * n2) / 6.0)
    return inverted


@njit(cache=True)
def neo_hookean_energy(x: np.ndarray, tets: np.ndarray, rest_inverse: np.ndarray, fraction: np.ndarray,
                       node_volume: np.ndarray, rest_node_volume: np.ndarray, mu_g: float, mu_w: float,
                       bulk: float) -> float:
    """``sum_e V0_e mu_e / 2 (tr(B_e) J_e^(-2/3) - 3) + sum_v V0_v K / 2 (V_v / V0_v - 1)^2`` (regular
    branch: every tet positive and not compressed below the floor stretch)."""
    total = 0.0
    a = np.empty((3, 3))
    for e in range(tets.shape[0]):
        for r in range(3):
            for k in range(3):
                a[r, k] = x[tets[e, k + 1], r] - x[tets[e, 0], r]
        fm = a @ rest_inverse[e]
        mu = mu_w * (1.0 - fraction[e]) + mu_g * fraction[e]
        tr_b = np.sum(fm * fm)
        total += mu / 2.0 * (tr_b * np.linalg.det(fm) ** (-2.0 / 3.0) - 3.0) / (6.0 * np.linalg.det(rest_inverse[e]))
    for v in range(node_volume.shape[0]):
        total += rest_node_volume[v] * bulk / 2.0 * (node_volume[v] / rest_node_volume[v] - 1.0) ** 2
    return total
