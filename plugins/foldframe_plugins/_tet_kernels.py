"""numba kernels of the volumetric model (``../shared/VOLUME.md``): per-tet shapes, nodal volumes,
the neo-Hookean stress with the nodal J-bar and its inverted-element branch.

Conventions: ``x`` (n_nodes, 3) float64 positions; ``tets`` (n_tets, 4) int64, positively oriented
in the reference; a tet's *edge matrix* has the columns ``x1 - x0, x2 - x0, x3 - x0``; the grown rest
edge matrix is ``Ar = G Ar0`` with the growth tensor ``G = g_t I + (g_n - g_t) n n^T`` of a growth direction
``n`` (fixed) and two stretches, ``g_t`` across n and ``g_n`` along it, which a growth plugin keeps up to date.
The regular branch needs no ``Ar^-1``: ``B = A M A^T`` with ``M = M0 / g_t^2 + (1/g_n^2 - 1/g_t^2) m m^T`` from
per-tet constants of the reference shape (:func:`shape_constants`), so a growth update writes two numbers a
tet, not a matrix.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from foldframe.plugin import serial_and_parallel

SHAPE_DATA = 10
"""Per-tet constants of the reference shape: ``M0 = Ar0^-1 Ar0^-T`` (6), ``m = Ar0^-1 n`` (3), ``1 / det(Ar0)``."""


@njit(cache=True, inline="always")
def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


def _tet_volume_shares(x: np.ndarray, tets: np.ndarray, tangential: np.ndarray, normal: np.ndarray,
                       rest_share: np.ndarray, out: np.ndarray) -> None:
    """``out[e, 0] = det(A_e) / 24``, a quarter of each tet's signed volume, and ``out[e, 1] = g_t^2 g_n
    rest_share_e``, a quarter of its grown rest volume ``det(G Ar0) / 6`` (``rest_share = det(Ar0) / 24``,
    ``det G = g_t^2 g_n``), (n_tets, 2)."""
    for e in prange(tets.shape[0]):
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        out[e, 0] = _det3(x[c1, 0] - x[c0, 0], x[c2, 0] - x[c0, 0], x[c3, 0] - x[c0, 0],
                          x[c1, 1] - x[c0, 1], x[c2, 1] - x[c0, 1], x[c3, 1] - x[c0, 1],
                          x[c1, 2] - x[c0, 2], x[c2, 2] - x[c0, 2], x[c3, 2] - x[c0, 2]) / 24.0
        g_t = tangential[e]
        out[e, 1] = g_t * g_t * normal[e] * rest_share[e]


def _gather_volumes(ptr: np.ndarray, incidence: np.ndarray, share: np.ndarray, rest_node_volume: np.ndarray,
                    out: np.ndarray, ratio: np.ndarray) -> None:
    """``out_v`` and ``rest_node_volume_v`` = the sums of the current and grown rest shares (``share``, (n_tets, 2))
    of the tets at node v, in tet order; ``ratio_v = out_v / rest_node_volume_v``."""
    for v in prange(out.shape[0]):
        total = 0.0
        rest = 0.0
        for k in range(ptr[v], ptr[v + 1]):
            e = incidence[k] >> 2
            total += share[e, 0]
            rest += share[e, 1]
        out[v] = total
        rest_node_volume[v] = rest
        ratio[v] = total / rest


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
def _cofactor3(m) -> tuple:
    """The cofactor matrix of a 3x3 matrix (row-major 9-tuple): ``det(m) m^-T``; its columns are
    ``m2 x m3, m3 x m1, m1 x m2`` for m's columns m1, m2, m3."""
    return (m[4] * m[8] - m[5] * m[7], m[5] * m[6] - m[3] * m[8], m[3] * m[7] - m[4] * m[6],
            m[2] * m[7] - m[1] * m[8], m[0] * m[8] - m[2] * m[6], m[1] * m[6] - m[0] * m[7],
            m[1] * m[5] - m[2] * m[4], m[2] * m[3] - m[0] * m[5], m[0] * m[4] - m[1] * m[3])


@njit(cache=True, inline="always")
def _edge_matrix(x: np.ndarray, c0: int, c1: int, c2: int, c3: int) -> tuple:
    """The edge matrix of the tet with corners c0..c3 (row-major 9-tuple); the corners are passed loaded, so
    that the stores into force arrays after it do not make the compiler load them again."""
    return (x[c1, 0] - x[c0, 0], x[c2, 0] - x[c0, 0], x[c3, 0] - x[c0, 0],
            x[c1, 1] - x[c0, 1], x[c2, 1] - x[c0, 1], x[c3, 1] - x[c0, 1],
            x[c1, 2] - x[c0, 2], x[c2, 2] - x[c0, 2], x[c3, 2] - x[c0, 2])


@njit(cache=True, inline="always")
def _inverse_cube_root(j: float, guess: float) -> float:
    """``j^(-1/3)`` for ``j > 0`` from ``guess``, the tet's value at the last call (J changes little between
    steps): with ``r = 1 - j guess^3``, ``j^(-1/3) = guess (1 - r)^(-1/3)``, whose binomial series
    ``1 + r/3 + 2 r^2/9 + 14 r^3/81 + ...`` leaves ``35 r^4 / 243`` out, below the double's rounding for
    ``|r| < 1e-4``.  A far guess gets the power (whose latency was a third of a tet's cost)."""
    r = 1.0 - j * guess * guess * guess
    if abs(r) < 1e-4:
        return guess + guess * r * ((1.0 / 3.0) + r * ((2.0 / 9.0) + r * (14.0 / 81.0)))
    return j ** (-1.0 / 3.0)


def shape_constants(x: np.ndarray, tets: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Each tet's constants of the reference shape, (n_tets, SHAPE_DATA) float64: ``M0 = Ar0^-1 Ar0^-T``
    (xx, xy, xz, yy, yz, zz), ``m = Ar0^-1 n`` (3) for the growth direction ``n`` (n_tets, 3), and
    ``1 / det(Ar0)``; x (n_nodes, 3) the reference positions."""
    ar0 = np.stack([x[tets[:, k]] - x[tets[:, 0]] for k in (1, 2, 3)], axis=2)
    inverse = np.linalg.inv(ar0)
    metric = inverse @ np.transpose(inverse, (0, 2, 1))
    data = np.empty((len(tets), SHAPE_DATA))
    data[:, :6] = metric[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    data[:, 6:9] = np.einsum("eij,ej->ei", inverse, direction)
    data[:, 9] = 1.0 / np.linalg.det(ar0)
    return np.ascontiguousarray(data)


def rest_shape_inverses(x: np.ndarray, tets: np.ndarray, direction: np.ndarray, tangential: np.ndarray,
                        normal: np.ndarray) -> np.ndarray:
    """``Ar^-1 = (G Ar0)^-1`` of every tet, (n_tets, 3, 3), with ``G = g_t I + (g_n - g_t) n n^T``; x (n_nodes, 3)
    the reference positions, direction (n_tets, 3), tangential and normal (n_tets,) the stretches."""
    ar0 = np.stack([x[tets[:, k]] - x[tets[:, 0]] for k in (1, 2, 3)], axis=2)
    g = (tangential[:, None, None] * np.eye(3)
         + (normal - tangential)[:, None, None] * direction[:, :, None] * direction[:, None, :])
    return np.linalg.inv(g @ ar0)


@njit(cache=True, inline="always")
def _grown_cauchy_green(a: tuple, d: np.ndarray, alpha: float, beta: float) -> tuple:
    """``B = F F^T = A M A^T`` (xx, xy, xz, yy, yz, zz) with the grown rest metric
    ``M = Ar^-1 Ar^-T = alpha M0 + beta m m^T`` (``alpha = 1 / g_t^2``, ``beta = 1 / g_n^2 - 1 / g_t^2``);
    a the edge matrix (row-major 9-tuple), d the tet's row of :func:`shape_constants`."""
    mx, my, mz = d[6], d[7], d[8]
    m00 = alpha * d[0] + beta * mx * mx
    m01 = alpha * d[1] + beta * mx * my
    m02 = alpha * d[2] + beta * mx * mz
    m11 = alpha * d[3] + beta * my * my
    m12 = alpha * d[4] + beta * my * mz
    m22 = alpha * d[5] + beta * mz * mz
    p0 = a[0] * m00 + a[1] * m01 + a[2] * m02  # rows of A M
    p1 = a[0] * m01 + a[1] * m11 + a[2] * m12
    p2 = a[0] * m02 + a[1] * m12 + a[2] * m22
    q0 = a[3] * m00 + a[4] * m01 + a[5] * m02
    q1 = a[3] * m01 + a[4] * m11 + a[5] * m12
    q2 = a[3] * m02 + a[4] * m12 + a[5] * m22
    r0 = a[6] * m00 + a[7] * m01 + a[8] * m02
    r1 = a[6] * m01 + a[7] * m11 + a[8] * m12
    r2 = a[6] * m02 + a[7] * m12 + a[8] * m22
    return (p0 * a[0] + p1 * a[1] + p2 * a[2], p0 * a[3] + p1 * a[4] + p2 * a[5], p0 * a[6] + p1 * a[7] + p2 * a[8],
            q0 * a[3] + q1 * a[4] + q2 * a[5], q0 * a[6] + q1 * a[7] + q2 * a[8], r0 * a[6] + r1 * a[7] + r2 * a[8])


@njit(cache=True, inline="always")
def _regular_shape(a: tuple, d: np.ndarray, g_t: float, g_n: float, floor: float) -> tuple:
    """``(ok, J, B, cof(A))`` of a tet with edge matrix ``a`` (row-major 9-tuple), its row ``d`` of
    :func:`shape_constants` and its growth stretches: ``B = A M A^T`` (xx, xy, xz, yy, yz, zz), ``J = det F``.
    ``ok`` is False where Gershgorin's bound cannot place the smallest eigenvalue of B at least ``floor``
    or J is not positive: the exact pass decides those."""
    across, along = 1.0 / g_t, 1.0 / g_n
    alpha = across * across
    b = _grown_cauchy_green(a, d, alpha, along * along - alpha)  # xx, xy, xz, yy, yz, zz
    ca = _cofactor3(a)
    j = (a[0] * ca[0] + a[1] * ca[1] + a[2] * ca[2]) * d[9] * alpha * along
    ok = j > 0.0 and min(b[0] - abs(b[1]) - abs(b[2]), min(b[3] - abs(b[1]) - abs(b[4]),
                                                          b[5] - abs(b[2]) - abs(b[4]))) >= floor
    return ok, j, b, ca


@njit(cache=True, inline="always")
def _regular_forces(j: float, b: tuple, ca: tuple, jbar: float, mu: float, bulk: float, guess: float) -> tuple:
    """A regular tet's ``(J^(-1/3), g1, g2, g3)``: the forces ``-(1/6) sigma cof(A)`` on corners 1..3
    (3-tuples), ``sigma = mu J^(-5/3) dev(B) + K (Jbar - 1) I``, from :func:`_regular_shape`'s J, B and
    cof(A); ``guess`` the tet's last ``J^(-1/3)``."""
    y = _inverse_cube_root(j, guess)
    y2 = y * y
    s = mu * y2 * y2 * y  # mu J^(-5/3)
    p = bulk * (jbar - 1.0) - s * (b[0] + b[3] + b[5]) * (1.0 / 3.0)
    s00, s11, s22 = s * b[0] + p, s * b[3] + p, s * b[5] + p
    s01, s02, s12 = s * b[1], s * b[2], s * b[4]
    k = -1.0 / 6.0
    g1 = (k * (s00 * ca[0] + s01 * ca[3] + s02 * ca[6]), k * (s01 * ca[0] + s11 * ca[3] + s12 * ca[6]),
          k * (s02 * ca[0] + s12 * ca[3] + s22 * ca[6]))
    g2 = (k * (s00 * ca[1] + s01 * ca[4] + s02 * ca[7]), k * (s01 * ca[1] + s11 * ca[4] + s12 * ca[7]),
          k * (s02 * ca[1] + s12 * ca[4] + s22 * ca[7]))
    g3 = (k * (s00 * ca[2] + s01 * ca[5] + s02 * ca[8]), k * (s01 * ca[2] + s11 * ca[5] + s12 * ca[8]),
          k * (s02 * ca[2] + s12 * ca[5] + s22 * ca[8]))
    return y, g1, g2, g3


@njit(cache=True)
def _exact_corner_forces(x: np.ndarray, reference: np.ndarray, tets: np.ndarray, e: int, direction: np.ndarray,
                         tangential: np.ndarray, normal: np.ndarray, fraction: np.ndarray, ratio: np.ndarray,
                         mu_g: float, mu_w: float, bulk: float, eps: float) -> tuple:
    """Tet e with its branch decided by the exact smallest eigenvalue of B: ``(inverted, g1, g2, g3)``, the
    forces on corners 1..3, ``-P cof(Ar) / 6`` with ``Ar = G Ar0`` from the reference positions (n_nodes, 3)."""
    ar0 = np.empty((3, 3))
    for k in range(3):
        for r in range(3):
            ar0[r, k] = reference[tets[e, k + 1], r] - reference[tets[e, 0], r]
    n = direction[e]
    grow = tangential[e] * np.eye(3) + (normal[e] - tangential[e]) * np.outer(n, n)
    ar = grow @ ar0
    a = _edge_matrix(x, tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3])
    fmat = np.array(a).reshape(3, 3) @ np.linalg.inv(ar)
    j = np.linalg.det(fmat)
    jbar = 0.25 * (ratio[tets[e, 0]] + ratio[tets[e, 1]] + ratio[tets[e, 2]] + ratio[tets[e, 3]])
    mu = mu_w * (1.0 - fraction[e]) + mu_g * fraction[e]
    inverted = not (j > 0.0 and np.linalg.eigvalsh(fmat @ fmat.T)[0] >= eps * eps)
    if inverted:
        piola = _inverted_piola(fmat, mu, bulk, jbar, eps)
    else:
        b = fmat @ fmat.T
        sigma = mu * j ** (-5.0 / 3.0) * (b - np.trace(b) / 3.0 * np.eye(3)) + bulk * (jbar - 1.0) * np.eye(3)
        piola = j * sigma @ np.linalg.inv(fmat).T
    cr = _cofactor3(ar.ravel())
    g = np.empty((3, 3))
    for col in range(3):  # corner col + 1 gets -P (column col of cof(Ar)) / 6
        n0, n1, n2 = cr[col], cr[3 + col], cr[6 + col]
        for r in range(3):
            g[col, r] = -(piola[r, 0] * n0 + piola[r, 1] * n1 + piola[r, 2] * n2) / 6.0
    return inverted, (g[0, 0], g[0, 1], g[0, 2]), (g[1, 0], g[1, 1], g[1, 2]), (g[2, 0], g[2, 1], g[2, 2])


@njit(cache=True, inline="always")
def _put(g: np.ndarray, e: int, g1: tuple, g2: tuple, g3: tuple) -> None:
    """Rows ``4 e + 1..3`` of the corner buffer get g1..g3; row ``4 e`` minus their sum (in that order)."""
    for c in range(3):
        g[4 * e + 1, c] = g1[c]
        g[4 * e + 2, c] = g2[c]
        g[4 * e + 3, c] = g3[c]
        g[4 * e, c] = ((0.0 - g1[c]) - g2[c]) - g3[c]


CORNER_CHUNK = 1024
"""Tets per call of :func:`_regular_corner_forces` in :func:`_tet_corner_forces`'s parallel loop."""


@njit(cache=True)
def _regular_corner_forces(start: int, stop: int, x: np.ndarray, tets: np.ndarray, data: np.ndarray,
                           tangential: np.ndarray, normal: np.ndarray, fraction: np.ndarray, ratio: np.ndarray,
                           mu_g: float, mu_w: float, bulk: float, floor: float, g: np.ndarray, unsure: np.ndarray,
                           cube_root: np.ndarray) -> None:
    """:func:`_tet_corner_forces` for the tets ``start..stop - 1``: a serial function of its own, so that the
    parallel loop only hands out chunks (numba's parallel analysis fails on the tuples of the inlined helpers,
    and a call per tet costs a quarter of the tet)."""
    for e in range(start, stop):
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        ok, j, b, ca = _regular_shape(_edge_matrix(x, c0, c1, c2, c3), data[e], tangential[e], normal[e], floor)
        unsure[e] = not ok
        if ok:
            gm = fraction[e]
            y, g1, g2, g3 = _regular_forces(j, b, ca, 0.25 * (ratio[c0] + ratio[c1] + ratio[c2] + ratio[c3]),
                                            mu_w * (1.0 - gm) + mu_g * gm, bulk, cube_root[e])
            cube_root[e] = y
            _put(g, e, g1, g2, g3)


def _tet_corner_forces(x: np.ndarray, tets: np.ndarray, data: np.ndarray, tangential: np.ndarray,
                       normal: np.ndarray, fraction: np.ndarray, ratio: np.ndarray, mu_g: float, mu_w: float,
                       bulk: float, eps: float, g: np.ndarray, unsure: np.ndarray, cube_root: np.ndarray) -> None:
    """Every regular tet's elastic corner forces into ``g`` (4 n_tets, 3), row ``4 e + k`` corner k of tet e;
    the others marked in ``unsure`` (n_tets,) bool for :func:`add_unsure_forces`, so that this loop is
    arithmetic only.  data (n_tets, SHAPE_DATA) of :func:`shape_constants`; tangential, normal (n_tets,)
    the growth stretches; fraction (n_tets,) the cortical fraction ``gm`` (shear modulus
    ``mu_w (1 - gm) + mu_g gm``); ratio (n_nodes,) each node's current over grown rest volume (averaged
    over a tet's corners: its J-bar); bulk K; eps the floor stretch; ``cube_root`` (n_tets,) each tet's
    ``J^(-1/3)`` of the last call, from which :func:`_inverse_cube_root` finds this call's."""
    n = tets.shape[0]
    for chunk in prange((n + CORNER_CHUNK - 1) // CORNER_CHUNK):
        start = chunk * CORNER_CHUNK
        _regular_corner_forces(start, min(n, start + CORNER_CHUNK), x, tets, data, tangential, normal, fraction,
                               ratio, mu_g, mu_w, bulk, eps * eps, g, unsure, cube_root)


tet_corner_forces, tet_corner_forces_parallel = serial_and_parallel(_tet_corner_forces)


@njit(cache=True)
def add_unsure_forces(x: np.ndarray, reference: np.ndarray, tets: np.ndarray, direction: np.ndarray,
                      tangential: np.ndarray, normal: np.ndarray, fraction: np.ndarray, ratio: np.ndarray,
                      mu_g: float, mu_w: float, bulk: float, eps: float, g: np.ndarray, unsure: np.ndarray) -> int:
    """The corner forces (into ``g``, as :func:`tet_corner_forces`) of the tets listed in ``unsure``
    (:func:`_exact_corner_forces`); returns how many took the inverted branch."""
    inverted = 0
    for e in unsure:
        flipped, g1, g2, g3 = _exact_corner_forces(x, reference, tets, e, direction, tangential, normal, fraction,
                                                   ratio, mu_g, mu_w, bulk, eps)
        inverted += flipped
        _put(g, e, g1, g2, g3)
    return inverted


@njit(cache=True, inline="always")
def _scatter(f: np.ndarray, c0: int, c1: int, c2: int, c3: int, g1: tuple, g2: tuple, g3: tuple) -> None:
    """Corners c1..c3 of a tet get g1..g3 and corner c0 minus their sum, computed as :func:`_put` does."""
    for c in range(3):
        f[c0, c] += ((0.0 - g1[c]) - g2[c]) - g3[c]
        f[c1, c] += g1[c]
        f[c2, c] += g2[c]
        f[c3, c] += g3[c]


@njit(cache=True)
def scatter_corner_forces(x: np.ndarray, reference: np.ndarray, tets: np.ndarray, data: np.ndarray,
                          direction: np.ndarray, tangential: np.ndarray, normal: np.ndarray, fraction: np.ndarray,
                          ratio: np.ndarray, mu_g: float, mu_w: float, bulk: float, eps: float,
                          cube_root: np.ndarray, scratch: np.ndarray, f: np.ndarray) -> int:
    """The one-thread form of :func:`tet_corner_forces`, :func:`add_unsure_forces` and :func:`gather_forces`:
    each tet's corner forces added straight into ``scratch`` (n_nodes, 3), zeroed first, in tet order, the
    exact pass inline; then ``f += scratch``.  A node's sum is the gather's to the bit (the same terms in the
    same order), so one thread and several agree exactly; it saves the corner buffer's traffic.  Returns the
    number of inverted tets."""
    floor = eps * eps
    inverted = 0
    scratch[:] = 0.0
    for e in range(tets.shape[0]):
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        ok, j, b, ca = _regular_shape(_edge_matrix(x, c0, c1, c2, c3), data[e], tangential[e], normal[e], floor)
        if ok:
            gm = fraction[e]
            y, g1, g2, g3 = _regular_forces(j, b, ca, 0.25 * (ratio[c0] + ratio[c1] + ratio[c2] + ratio[c3]),
                                            mu_w * (1.0 - gm) + mu_g * gm, bulk, cube_root[e])
            cube_root[e] = y
        else:
            flipped, g1, g2, g3 = _exact_corner_forces(x, reference, tets, e, direction, tangential, normal,
                                                       fraction, ratio, mu_g, mu_w, bulk, eps)
            inverted += flipped
        _scatter(scratch, c0, c1, c2, c3, g1, g2, g3)
    for v in range(f.shape[0]):
        for c in range(3):
            f[v, c] += scratch[v, c]
    return inverted


@njit(cache=True)
def scatter_volumes(x: np.ndarray, tets: np.ndarray, tangential: np.ndarray, normal: np.ndarray,
                    rest_share: np.ndarray, sums: np.ndarray, rest_node_volume: np.ndarray, out: np.ndarray,
                    ratio: np.ndarray) -> None:
    """The one-thread form of :func:`tet_volume_shares` and :func:`gather_volumes`, to the bit: a quarter of
    each tet's current and grown rest volume added into ``sums`` (n_nodes, 2), zeroed first, in tet order
    (the two sums of a node side by side: one cache line); then copied into ``out`` and ``rest_node_volume``
    (n_nodes,), and ``ratio = out / rest_node_volume``."""
    sums[:] = 0.0
    for e in range(tets.shape[0]):
        c0, c1, c2, c3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        share = _det3(x[c1, 0] - x[c0, 0], x[c2, 0] - x[c0, 0], x[c3, 0] - x[c0, 0],
                      x[c1, 1] - x[c0, 1], x[c2, 1] - x[c0, 1], x[c3, 1] - x[c0, 1],
                      x[c1, 2] - x[c0, 2], x[c2, 2] - x[c0, 2], x[c3, 2] - x[c0, 2]) / 24.0
        g_t = tangential[e]
        rest = g_t * g_t * normal[e] * rest_share[e]
        for c in (c0, c1, c2, c3):
            sums[c, 0] += share
            sums[c, 1] += rest
    for v in range(out.shape[0]):
        out[v] = sums[v, 0]
        rest_node_volume[v] = sums[v, 1]
        ratio[v] = sums[v, 0] / sums[v, 1]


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
