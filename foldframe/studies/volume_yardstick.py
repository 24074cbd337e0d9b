"""The volumetric yardstick: a hand-written, single-thread numba step of Tallinen et al. 2016's model.

:class:`VolumeYardstick` steps the equations of ``../shared/VOLUME.md`` (neo-Hookean tets with the
nodal J-bar and the inverted-element branch, the sigmoid cortical layer growing tangentially with a
one-step lag, surface contact, the midplane, damped semi-implicit Euler) in the optimised form that
page's last section describes: no matrix inverse per tet in the regular branch (``det G = (1+s)^2``,
``B = A (alpha M0 + beta m m^T) A^T`` from the precomputed ``M0 = Ar0^-1 Ar0^-T`` and
``m = Ar0^-1 n``, forces ``-(1/6) sigma cof(A)``); the inverted branch exact (eigen-decomposition of
``F^T F``, taken only where the smallest eigenvalue of B can be below ``eps^2``).  It is the bench's
yardstick for the volumetric model, as :mod:`foldframe.studies.yardstick` is for the surface one:
written by hand on purpose, importing no plugin, so it is what a hand-written simulator of the same
equations costs.  Contact is included (a candidate list from a uniform grid, all 27 neighbour cells,
rebuilt when a surface node has moved more than ``(h_s - h_c)/2``); with no candidate it costs one
pass over the surface nodes per step.

Its readings of VOLUME.md's ambiguities are those of the test reference
(``tests/plugins/volume_reference.py``, whose docstring lists them): step n at ``t_n = n dt``,
``G = I`` at first, the G of step n used by step n + 1, masses from this step's grown rest volumes,
contact pushes from a face's inner side mirrored in its plane (or reversed), the midplane for nodes
that started more than ``a/2`` from the plane and crossed it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from foldframe.errors import SurfaceError
from foldframe.studies.volume_contact import candidate_pairs, contact_forces, moved_beyond

BRAINGROWTH = {
    "g": 1.829, "H0": 0.042, "H1": 0.01, "mu_g": 1.0, "mu_w": 1.167, "K": 5.0, "gamma": 0.5, "eps": 0.1,
    "rho": 0.01, "a": 0.01, "h_s": 0.6 * 0.01, "h_c": 0.2 * 0.01, "k_c": 10 * 5.0, "y_m": -0.004,
    "growth_mask": True, "dt": 2.23606797749979e-05, "reflection": "mirror",
}
"""VOLUME.md's BrainGrowth preset (normalised units): ``a_t = g t``, ``H = H0 + H1 t``, moduli
``mu_g``, ``mu_w``, ``K``, drag ``gamma``, floor stretch ``eps``, density ``rho``, spacing ``a``,
contact ranges ``h_s``, ``h_c`` and stiffness ``k_c``, midplane ``y_m`` (None: none), step ``dt``;
``reflection``: a contact push from a face's inner side is "mirror"-ed in its plane or "reverse"-d."""

TALLINEN2016 = dict(BRAINGROWTH, g=1.85, H0=0.084, H1=-0.042, rho=0.0025,
                    dt=0.025 * math.sqrt(0.0025 * 0.01 ** 2 / 5.0))
"""VOLUME.md's Tallinen 2016 preset."""

SIGMOID_CUTOFF = 50.0
"""Beyond this sigmoid exponent ``10 (d/H - 1)`` (a tet deep in the white matter) the cortical
fraction, below e^-50 = 2e-22, is taken as 0 without an exp: ``1 + gm a_t`` and ``mu`` round to the
same doubles either way (for ``a_t`` and ``mu_g / mu_w`` below 1e5), so the regular branch is
unchanged to the last bit (an inverted tet's G moves by 1e-22)."""

TET_DATA = 13
"""Per-tet constants, one row each: M0 (xx, xy, xz, yy, yz, zz), m (3), det(Ar0)/24, 1/det(Ar0),
mean d and mean growth mask of the 4 vertices."""


@njit(cache=True)
def nodal_volumes(x, tets, data, s, V, V0):
    """``V_v`` and ``V0_v`` (n,): a quarter of each tet's current and grown rest volume, in place."""
    V[:] = 0.0
    V0[:] = 0.0
    for e in range(tets.shape[0]):
        i0, i1, i2, i3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        ax, ay, az = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
        bx, by, bz = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
        cx, cy, cz = x[i3, 0] - x[i0, 0], x[i3, 1] - x[i0, 1], x[i3, 2] - x[i0, 2]
        quarter = (ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)) / 24.0
        grown = 1.0 + s[e]
        rest = data[e, 9] * grown * grown
        for i in (i0, i1, i2, i3):
            V[i] += quarter
            V0[i] += rest


@njit(cache=True, inline="always")
def _scatter(f, i0, i1, i2, i3, f1x, f1y, f1z, f2x, f2y, f2z, f3x, f3y, f3z):
    """Nodes 1..3 get f1..f3, node 0 minus their sum."""
    f[i1, 0] += f1x
    f[i1, 1] += f1y
    f[i1, 2] += f1z
    f[i2, 0] += f2x
    f[i2, 1] += f2y
    f[i2, 2] += f2z
    f[i3, 0] += f3x
    f[i3, 1] += f3y
    f[i3, 2] += f3z
    f[i0, 0] -= f1x + f2x + f3x
    f[i0, 1] -= f1y + f2y + f3y
    f[i0, 2] -= f1z + f2z + f3z


@njit(cache=True, inline="always")
def _left_cauchy_green(d, ax, ay, az, bx, by, bz, cx, cy, cz, alpha, beta):
    """``B = A (alpha M0 + beta m m^T) A^T`` (xx, xy, xz, yy, yz, zz) for A's columns a, b, c and the
    tet's constants ``d`` (a row of the per-tet data)."""
    mx, my, mz = d[6], d[7], d[8]
    m00 = alpha * d[0] + beta * mx * mx
    m01 = alpha * d[1] + beta * mx * my
    m02 = alpha * d[2] + beta * mx * mz
    m11 = alpha * d[3] + beta * my * my
    m12 = alpha * d[4] + beta * my * mz
    m22 = alpha * d[5] + beta * mz * mz
    # rows of A M (A's rows are (ax, bx, cx), (ay, by, cy), (az, bz, cz))
    p0 = ax * m00 + bx * m01 + cx * m02
    p1 = ax * m01 + bx * m11 + cx * m12
    p2 = ax * m02 + bx * m12 + cx * m22
    q0 = ay * m00 + by * m01 + cy * m02
    q1 = ay * m01 + by * m11 + cy * m12
    q2 = ay * m02 + by * m12 + cy * m22
    r0 = az * m00 + bz * m01 + cz * m02
    r1 = az * m01 + bz * m11 + cz * m12
    r2 = az * m02 + bz * m12 + cz * m22
    return (p0 * ax + p1 * bx + p2 * cx, p0 * ay + p1 * by + p2 * cy, p0 * az + p1 * bz + p2 * cz,
            q0 * ay + q1 * by + q2 * cy, q0 * az + q1 * bz + q2 * cz, r0 * az + r1 * bz + r2 * cz)


@njit(cache=True)
def _smallest_eigenvalue(b00, b01, b02, b11, b12, b22):
    """The smallest eigenvalue of the symmetric 3x3 (xx, xy, xz, yy, yz, zz) (LAPACK, as numpy's)."""
    return np.linalg.eigvalsh(np.array([[b00, b01, b02], [b01, b11, b12], [b02, b12, b22]]))[0]


@njit(cache=True, inline="always")
def _inverse_cube_root(J, guess):
    """``J^(-1/3)`` from the tet's value of the last step: one step of the series
    ``(1 - r)^(-1/3) = 1 + r/3 + 2r^2/9 + 14r^3/81 + ...`` with ``r = 1 - J guess^3`` (its error,
    ``0.15 r^4``, is below the double's rounding when ``|r| < 1e-4``); else a pow.  A pow's (or a cube
    root's) latency was a third of the tet's cost."""
    r = 1.0 - J * guess * guess * guess
    if abs(r) < 1e-4:
        return guess * (1.0 + r * (1.0 / 3.0 + r * (2.0 / 9.0 + r * (14.0 / 81.0))))
    return J ** (-1.0 / 3.0)


@njit(cache=True, inline="always")
def _is_regular(b00, b01, b02, b11, b12, b22, J, eps):
    """Smallest eigenvalue of B at least eps^2 and J > 0.  Since ``lambda_min >= det B / I2(B)`` and
    ``det B = J^2``, most tets are decided without an eigenvalue; the others get one."""
    if J <= 0.0:
        return False
    i2 = (b00 * b11 - b01 * b01) + (b00 * b22 - b02 * b02) + (b11 * b22 - b12 * b12)
    if J * J >= eps * eps * i2:
        return True
    return _smallest_eigenvalue(b00, b01, b02, b11, b12, b22) >= eps * eps


@njit(cache=True)
def elastic_forces(x, tets, data, s, root, ratio, f, a_t, H, mu_w, mu_g, K, eps, X, normals):
    """Elasticity of every tet added into f (n, 3); ``s`` (n_tets,), the growth amount ``gm a_t`` the
    step uses, is replaced by the next step's; ``root`` (n_tets,) holds each regular tet's last
    ``J^(-1/3)``.  ``ratio`` (n,) is ``V_v / V0_v``."""
    for e in range(tets.shape[0]):
        d = data[e]
        i0, i1, i2, i3 = tets[e, 0], tets[e, 1], tets[e, 2], tets[e, 3]
        ax, ay, az = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
        bx, by, bz = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
        cx, cy, cz = x[i3, 0] - x[i0, 0], x[i3, 1] - x[i0, 1], x[i3, 2] - x[i0, 2]
        grown = 1.0 + s[e]
        alpha = 1.0 / (grown * grown)
        b00, b01, b02, b11, b12, b22 = _left_cauchy_green(d, ax, ay, az, bx, by, bz, cx, cy, cz, alpha, 1.0 - alpha)
        # cofactor columns of A: b x c, c x a, a x b
        k1x, k1y, k1z = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
        k2x, k2y, k2z = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
        k3x, k3y, k3z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        J = (ax * k1x + ay * k1y + az * k1z) * alpha * d[10]
        exponent = 10.0 * (d[11] / H - 1.0)
        gm = d[12] / (1.0 + math.exp(exponent)) if exponent < SIGMOID_CUTOFF else 0.0
        mu = mu_w * (1.0 - gm) + mu_g * gm
        pressure = K * (0.25 * (ratio[i0] + ratio[i1] + ratio[i2] + ratio[i3]) - 1.0)
        if _is_regular(b00, b01, b02, b11, b12, b22, J, eps):
            y = _inverse_cube_root(J, root[e])
            root[e] = y
            y2 = y * y
            shear = mu * (y2 * y2 * y)  # mu J^(-5/3)
            third = (b00 + b11 + b22) / 3.0
            s00 = shear * (b00 - third) + pressure
            s11 = shear * (b11 - third) + pressure
            s22 = shear * (b22 - third) + pressure
            s01, s02, s12 = shear * b01, shear * b02, shear * b12
            w = -1.0 / 6.0
            _scatter(f, i0, i1, i2, i3,
                     w * (s00 * k1x + s01 * k1y + s02 * k1z), w * (s01 * k1x + s11 * k1y + s12 * k1z),
                     w * (s02 * k1x + s12 * k1y + s22 * k1z),
                     w * (s00 * k2x + s01 * k2y + s02 * k2z), w * (s01 * k2x + s11 * k2y + s12 * k2z),
                     w * (s02 * k2x + s12 * k2y + s22 * k2z),
                     w * (s00 * k3x + s01 * k3y + s02 * k3z), w * (s01 * k3x + s11 * k3y + s12 * k3z),
                     w * (s02 * k3x + s12 * k3y + s22 * k3z))
        else:
            inverted_forces(e, x, X, tets, normals, s[e], mu, pressure, eps, f)
        s[e] = gm * a_t


@njit(cache=True)
def _principal_piola(l1, l2, l3, mu, pressure, eps):
    """VOLUME.md's P11, P22, P33: the energy extended linearly below the floor stretch in l1."""
    q = (eps * l2 * l3) ** (2.0 / 3.0)
    p11 = mu / 3 * (2 * eps - l2 ** 2 / eps - l3 ** 2 / eps) / q + pressure * l2 * l3
    p22 = (mu / 3 * (-eps ** 2 / l2 + 2 * l2 - l3 ** 2 / l2) / q
           + mu / 9 * (-4 * eps / l2 - 4 * l2 / eps + 2 * l3 ** 2 / (eps * l2)) / q * (l1 - eps) + pressure * l1 * l3)
    p33 = (mu / 3 * (-eps ** 2 / l3 - l2 ** 2 / l3 + 2 * l3) / q
           + mu / 9 * (-4 * eps / l3 + 2 * l2 ** 2 / (eps * l3) - 4 * l3 / eps) / q * (l1 - eps) + pressure * l1 * l2)
    return p11, p22, p33


@njit(cache=True)
def inverted_forces(e, x, X, tets, normals, s, mu, pressure, eps, f):
    """Tet e's forces in the inverted branch, exactly: ``F = A Ar^-1``, ``F^T F = V diag(l^2) V^T``,
    ``l1`` (the smallest) negative when ``det F < 0``, ``P = F V diag(P_k / l_k) V^T`` (which is
    ``U diag(P_k) V^T``), forces ``-P cof(Ar) / 6`` on nodes 1..3."""
    t = tets[e]
    A = np.empty((3, 3))
    Ar0 = np.empty((3, 3))
    for k in range(3):
        for r in range(3):
            A[r, k] = x[t[k + 1], r] - x[t[0], r]
            Ar0[r, k] = X[t[k + 1], r] - X[t[0], r]
    n = normals[e]
    G = (1.0 + s) * np.eye(3) - s * np.outer(n, n)
    Ar = G @ Ar0
    F = A @ np.linalg.inv(Ar)
    w, V = np.linalg.eigh(F.T @ F)
    l = np.sqrt(w)
    if np.linalg.det(F) < 0.0:
        l[0] = -l[0]
    p = _principal_piola(l[0], l[1], l[2], mu, pressure, eps)
    scaled = V.copy()
    for k in range(3):
        scaled[:, k] *= p[k] / l[k]
    P = F @ scaled @ V.T
    cof = np.empty((3, 3))
    cof[:, 0] = np.cross(Ar[:, 1], Ar[:, 2])
    cof[:, 1] = np.cross(Ar[:, 2], Ar[:, 0])
    cof[:, 2] = np.cross(Ar[:, 0], Ar[:, 1])
    forces = -(P @ cof) / 6.0
    _scatter(f, t[0], t[1], t[2], t[3], forces[0, 0], forces[1, 0], forces[2, 0],
             forces[0, 1], forces[1, 1], forces[2, 1], forces[0, 2], forces[1, 2], forces[2, 2])


@njit(cache=True)
def advance(x, v, f, V0, surface, side, y_m, push, gamma, rho, dt):
    """The midplane's force on the surface nodes that crossed ``y = y_m`` (``side`` +1 / -1: their
    reference lay more than a/2 above / below it, 0: never), ``push = a^2 K / h_c``; then the damped
    semi-implicit Euler step with mass ``rho V0``; f is zeroed for the next step."""
    for k in range(surface.shape[0]):
        i = surface[k]
        y = x[i, 1]
        if (side[k] < 0 and y > y_m) or (side[k] > 0 and y < y_m):
            f[i, 1] += (y_m - y) * push
    for i in range(x.shape[0]):
        drag = gamma * V0[i]
        inv_mass = 1.0 / (rho * V0[i])
        for c in range(3):
            v[i, c] += (f[i, c] - drag * v[i, c]) * inv_mass * dt
            x[i, c] += v[i, c] * dt
            f[i, c] = 0.0


@njit(cache=True)
def volume_step(x, v, f, V, V0, ratio, tets, data, s, root, X, normals, surface, side, faces, pairs, built_at,
                a_t, H, mu_w, mu_g, K, eps, h_s, h_c, contact_scale, mirror, cell, y_m, push, gamma, rho, dt):
    """One step of the model, in place (VOLUME.md's order); returns the contact candidate pairs,
    rebuilt (and ``built_at`` updated) when a surface node has moved more than ``(h_s - h_c)/2``."""
    nodal_volumes(x, tets, data, s, V, V0)
    if moved_beyond(x, surface, built_at, 0.5 * (h_s - h_c)):
        pairs = candidate_pairs(x, surface, faces, h_s, cell)
        for k in range(surface.shape[0]):
            built_at[k] = x[surface[k]]
    contact_forces(x, faces, pairs, h_c, contact_scale, mirror, f)
    for i in range(x.shape[0]):
        ratio[i] = V[i] / V0[i]
    elastic_forces(x, tets, data, s, root, ratio, f, a_t, H, mu_w, mu_g, K, eps, X, normals)
    advance(x, v, f, V0, surface, side, y_m, push, gamma, rho, dt)
    return pairs


def oriented(nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tets with a positive reference volume (the last two corners of the others swapped) and the
    boundary faces turned outward (their normal away from the fourth corner of their tet)."""
    tets = np.array(tets, dtype=np.int64)
    faces = np.array(faces, dtype=np.int64)
    a, b, c = (nodes[tets[:, k]] - nodes[tets[:, 0]] for k in (1, 2, 3))
    negative = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0.0
    tets[negative, 2], tets[negative, 3] = tets[negative, 3], tets[negative, 2].copy()
    n = len(nodes)
    local = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    corners = np.sort(tets[:, local], axis=2).reshape(-1, 3)
    keys = (corners[:, 0] * n + corners[:, 1]) * n + corners[:, 2]
    opposite = tets.reshape(-1)
    order = np.argsort(keys)
    wanted = np.sort(faces, axis=1)
    wanted = (wanted[:, 0] * n + wanted[:, 1]) * n + wanted[:, 2]
    at = np.minimum(np.searchsorted(keys[order], wanted), len(keys) - 1)
    if not np.array_equal(keys[order][at], wanted):
        bad = int(np.flatnonzero(keys[order][at] != wanted)[0])
        raise SurfaceError(f"boundary face {bad} {faces[bad].tolist()} is not a face of any tet")
    p0, p1, p2 = (nodes[faces[:, k]] for k in range(3))
    inward = np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), nodes[opposite[order][at]] - p0) > 0.0
    faces[inward, 1], faces[inward, 2] = faces[inward, 2], faces[inward, 1].copy()
    return tets, faces


def nearest_surface_nodes(nodes: np.ndarray, surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each node's distance to the nearest surface node, and that node (a tie of two: the lower index)."""
    distance, k = cKDTree(nodes[surface]).query(nodes, k=2)
    nearest = surface[k]
    tie = distance[:, 0] == distance[:, 1]
    nearest[tie, 0] = nearest[tie].min(axis=1)
    return distance[:, 0], nearest[:, 0]


def growth_normals(nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray, nearest: np.ndarray) -> np.ndarray:
    """``n_e`` (n_tets, 3): the normalised sum of the surface normals ``N_s[s(v)]`` of the tet's vertices."""
    p0, p1, p2 = (nodes[faces[:, k]] for k in range(3))
    face_normal = np.cross(p1 - p0, p2 - p0)
    normals = np.zeros_like(nodes)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normal)
    on_surface = np.unique(faces)
    normals[on_surface] /= np.linalg.norm(normals[on_surface], axis=1)[:, None]
    n_e = normals[nearest[tets]].sum(axis=1)
    return n_e / np.linalg.norm(n_e, axis=1)[:, None]


def tet_constants(nodes: np.ndarray, tets: np.ndarray, n_e: np.ndarray, distance: np.ndarray,
                  mask: np.ndarray) -> np.ndarray:
    """The per-tet rows of :data:`TET_DATA` (n_tets, 13) float64, from the reference shape Ar0."""
    Ar0 = np.stack([nodes[tets[:, k]] - nodes[tets[:, 0]] for k in (1, 2, 3)], axis=2)
    inverse = np.linalg.inv(Ar0)
    M0 = inverse @ np.transpose(inverse, (0, 2, 1))
    det0 = np.linalg.det(Ar0)
    data = np.empty((len(tets), TET_DATA))
    data[:, :6] = M0[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    data[:, 6:9] = np.einsum("eij,ej->ei", inverse, n_e)
    data[:, 9] = det0 / 24.0
    data[:, 10] = 1.0 / det0
    data[:, 11] = distance[tets].mean(axis=1)
    data[:, 12] = mask[tets].mean(axis=1)
    return data


def growth_mask(X: np.ndarray) -> np.ndarray:
    """VOLUME.md's mask gr (n,) on the reference coordinates (the presets' no-growth ellipsoid)."""
    r = np.sqrt(((X[:, 0] + 0.1) * 0.714) ** 2 + X[:, 1] ** 2 + (X[:, 2] - 0.05) ** 2)
    return np.where(r < 0.6, np.maximum(1.0 - 10.0 * (0.6 - r), 0.0), 1.0)


class VolumeYardstick:
    """The volumetric model stepped by :func:`volume_step` on private arrays.

    nodes (n, 3) float64 reference positions (normalised units); tets (n_tets, 4), faces (n_faces, 3)
    0-based as in a ``.mesh`` file, any orientation; preset: a dict like :data:`BRAINGROWTH`.
    ``positions`` (n, 3) and ``velocities`` are in the input's node order; ``s`` (n_tets,) is the
    growth amount ``gm_e a_t`` of each tet's next growth tensor ``G = I + s (I - n n^T)``;
    ``V0``, ``V`` (n,) the last step's nodal rest and current volumes.
    """

    def __init__(self, nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray, preset: dict):
        p = self.preset = dict(preset)
        self.X = np.ascontiguousarray(nodes, dtype=np.float64)
        self.tets, self.faces = oriented(self.X, tets, faces)
        self.surface = np.unique(self.faces)
        distance, nearest = nearest_surface_nodes(self.X, self.surface)
        self.normals = growth_normals(self.X, self.tets, self.faces, nearest)
        mask = growth_mask(self.X) if p["growth_mask"] else np.ones(len(self.X))
        self.data = tet_constants(self.X, self.tets, self.normals, distance, mask)
        self.s = np.zeros(len(self.tets))
        self.root = np.ones(len(self.tets))
        n = len(self.X)
        self.positions = self.X.copy()
        self.velocities = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.V, self.V0, self.ratio = np.zeros(n), np.zeros(n), np.zeros(n)
        Y = self.X[self.surface, 1]
        y_m = 0.0 if p["y_m"] is None else p["y_m"]
        side = np.where(Y > y_m + p["a"] / 2, 1, np.where(Y < y_m - p["a"] / 2, -1, 0))
        self.side = side if p["y_m"] is not None else np.zeros_like(side)
        self.pairs = np.zeros((0, 2), dtype=np.int64)
        self.built_at = np.full((len(self.surface), 3), np.inf)
        self.n = 0

    def step(self) -> None:
        """One step at ``t_n = n dt``."""
        p = self.preset
        t = self.n * p["dt"]
        y_m = 0.0 if p["y_m"] is None else p["y_m"]
        self.pairs = volume_step(
            self.positions, self.velocities, self.force, self.V, self.V0, self.ratio, self.tets, self.data, self.s,
            self.root, self.X, self.normals, self.surface, self.side, self.faces, self.pairs, self.built_at,
            p["g"] * t, p["H0"] + p["H1"] * t, p["mu_w"], p["mu_g"], p["K"], p["eps"], p["h_s"], p["h_c"],
            p["k_c"] * p["a"] ** 2, p["reflection"] == "mirror", 8.0 * p["a"], y_m, p["a"] ** 2 * p["K"] / p["h_c"],
            p["gamma"], p["rho"], p["dt"])
        self.n += 1

    def run(self, n_steps: int) -> np.ndarray:
        """``n_steps`` steps; returns a copy of the positions (n, 3)."""
        for _ in range(n_steps):
            self.step()
        return self.positions.copy()
