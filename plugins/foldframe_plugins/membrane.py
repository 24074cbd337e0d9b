"""In-plane elasticity of a thin cortical shell: constant-strain triangles, St. Venant-Kirchhoff.

Each face ``f`` with corners ``(c0, c1, c2)`` has a rest shape made from its three rest edge
lengths (``state.rest_edge_length`` through ``surface.face_edges``): ``X0 = (0, 0)``,
``X1 = (L01, 0)``, ``X2 = (px, py)``, so growth (which scales the rest lengths) and edge
plasticity (which relaxes them) act on the membrane unchanged.  With ``Dm = [X1 - X0, X2 - X0]``
(2x2), ``Ds = [x1 - x0, x2 - x0]`` (3x2), the deformation gradient ``F = Ds Dm^-1`` (3x2), the
Green strain ``E = (F^T F - I) / 2`` and plane-stress Lame constants
``lambda = E_c nu / (1 - nu^2)``, ``mu = E_c / (2 (1 + nu))``, the energy is

    ``W_f = A0_f t (lambda / 2 (tr E)^2 + mu E : E)``

(``A0_f`` the area of the rest triangle), whose second Piola-Kirchhoff stress is
``S = lambda tr(E) I + 2 mu E`` and whose nodal forces are ``f_{1,2} = -A0 t F S Dm^-T`` (columns)
and ``f0 = -(f1 + f2)``.  Under a uniform stretch ``s`` of every edge the energy is exactly
``A0 t E_c (s^2 - 1)^2 / (4 (1 - nu))`` (``E_c / (1 - nu)`` times the squared strain at small
strain: the biaxial modulus).

Why St. Venant-Kirchhoff: its energy is a polynomial of the edge lengths' squares, its small-strain
limit is the linear plane-stress sheet the buckling formulas assume, and the growth strains here
are small (a few %).  It softens under large compression (a triangle squeezed to under ~58% of
its size loses stiffness); neo-Hookean would not, but the shell buckles long before.

Parameters ``E_c``, ``nu``, ``thickness`` have the names and units of ``shell-bending``'s, so a preset
sets them once per plugin with the same values; ``E_c t`` is the 2D Young's modulus (force/mm),
comparable to the edge springs' ``(2 / sqrt 3) Kc``.  Units: lengths mm, ``E_c`` force/mm^2
(force = ``mass*mm/time^2``, mass as ``state.mass``).

A face whose rest lengths break the triangle inequality or whose rest area is zero gets no force
(it cannot happen under growth and plasticity from a valid start; setup refuses it).

In a simulation the faces' forces run as a term of the core's fused pass over the faces
(:class:`foldframe.plugin.ElementTerm`), after the edge pass has grown the rest lengths; called
by itself, it runs that term in a pass of its own.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.plugin import ElementTerm, Force, MatrixBlocks, Params, PluginError, hookimpl, param

if TYPE_CHECKING:
    from foldframe.core.state import State


def lame_constants(E_c: float, nu: float) -> tuple[float, float]:
    """Plane-stress ``(lambda, mu)``, force/mm^2."""
    return E_c * nu / (1.0 - nu * nu), E_c / (2.0 * (1.0 + nu))


@njit(cache=True)
def rest_inverse(L01: float, L12: float, L20: float, dminv: np.ndarray) -> float:
    """``Dm^-1`` (2x2, 1/mm) of the rest triangle with side lengths ``L01, L12, L20`` (mm) into
    ``dminv``; returns its area (mm^2), 0 when the lengths do not make a triangle."""
    px = (L01 * L01 + L20 * L20 - L12 * L12) / (2.0 * L01)
    py2 = L20 * L20 - px * px
    if not (py2 > 0.0):
        return 0.0
    py = math.sqrt(py2)
    dminv[0, 0] = 1.0 / L01
    dminv[0, 1] = -px / (L01 * py)
    dminv[1, 0] = 0.0
    dminv[1, 1] = 1.0 / py
    return 0.5 * L01 * py


@njit(cache=True)
def face_strain(x: np.ndarray, faces: np.ndarray, face_edges: np.ndarray, rest: np.ndarray, f: int,
                dminv: np.ndarray, F: np.ndarray, E: np.ndarray) -> float:
    """Deformation gradient ``F`` (3x2) and Green strain ``E`` (2x2) of face ``f``; returns the rest area."""
    area = rest_inverse(rest[face_edges[f, 0]], rest[face_edges[f, 1]], rest[face_edges[f, 2]], dminv)
    if area == 0.0:
        return 0.0
    c0 = faces[f, 0]
    c1 = faces[f, 1]
    c2 = faces[f, 2]
    for r in range(3):
        d1 = x[c1, r] - x[c0, r]
        d2 = x[c2, r] - x[c0, r]
        F[r, 0] = d1 * dminv[0, 0] + d2 * dminv[1, 0]
        F[r, 1] = d1 * dminv[0, 1] + d2 * dminv[1, 1]
    for a in range(2):
        for b in range(2):
            E[a, b] = 0.5 * (F[0, a] * F[0, b] + F[1, a] * F[1, b] + F[2, a] * F[2, b] - (1.0 if a == b else 0.0))
    return area


@njit(cache=True, inline="always")
def face_forces(face_edges: np.ndarray, rest: np.ndarray, lam: float, mu: float, thickness: float, face: int,
                u0: float, u1: float, u2: float, w0: float, w1: float, w2: float) -> tuple:
    """The forces ``(f1x, f1y, f1z, f2x, f2y, f2z)`` on corners 1 and 2 of ``face`` (corner 0 takes
    ``-(f1 + f2)``) from its edge vectors ``u = x1 - x0``, ``w = x2 - x0`` (mm); zeros when its rest
    lengths make no triangle.

    Scalar code (:func:`face_strain`'s arithmetic with ``Dm^-1``'s zero entry dropped), so that a
    face stays in registers: ``F = [u w] Dm^-1``, ``E``, ``S``, then ``-A0 t F S Dm^-T``."""
    L01 = rest[face_edges[face, 0]]
    L12 = rest[face_edges[face, 1]]
    L20 = rest[face_edges[face, 2]]
    px = (L01 * L01 + L20 * L20 - L12 * L12) / (2.0 * L01)
    py2 = L20 * L20 - px * px
    if not (py2 > 0.0):
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    py = math.sqrt(py2)
    m00 = 1.0 / L01
    m01 = -px / (L01 * py)
    m11 = 1.0 / py
    F00 = u0 * m00
    F10 = u1 * m00
    F20 = u2 * m00
    F01 = u0 * m01 + w0 * m11
    F11 = u1 * m01 + w1 * m11
    F21 = u2 * m01 + w2 * m11
    E00 = 0.5 * (F00 * F00 + F10 * F10 + F20 * F20 - 1.0)
    E01 = 0.5 * (F00 * F01 + F10 * F11 + F20 * F21)
    E11 = 0.5 * (F01 * F01 + F11 * F11 + F21 * F21 - 1.0)
    tr = lam * (E00 + E11)
    S00 = 2.0 * mu * E00 + tr
    S01 = 2.0 * mu * E01
    S11 = 2.0 * mu * E11 + tr
    k = 0.5 * L01 * py * thickness
    a0, b0 = _row_forces(k, F00, F01, S00, S01, S11, m00, m01, m11)
    a1, b1 = _row_forces(k, F10, F11, S00, S01, S11, m00, m01, m11)
    a2, b2 = _row_forces(k, F20, F21, S00, S01, S11, m00, m01, m11)
    return a0, a1, a2, b0, b1, b2


@njit(cache=True, inline="always")
def _row_forces(w, Fr0, Fr1, S00, S01, S11, m00, m01, m11):
    """Row ``r`` of ``f_{1,2} = -A0 t F S Dm^-T`` (``w = A0 t``)."""
    p0 = Fr0 * S00 + Fr1 * S01
    p1 = Fr0 * S01 + Fr1 * S11
    return -w * (p0 * m00 + p1 * m01), -w * (p1 * m11)


@njit(cache=True, inline="always")
def membrane_term_force(e: int, c0: int, c1: int, c2: int, u0: float, u1: float, u2: float, w0: float, w1: float,
                        w2: float, data: tuple) -> tuple:
    """Element term (face kind, :class:`foldframe.plugin.ElementTerm`): face ``e``'s forces on its edge
    vectors, :func:`face_forces`; ``data = (face_edges, rest_edge_length, lam, mu, thickness)``."""
    face_edges, rest, lam, mu, thickness = data
    return face_forces(face_edges, rest, lam, mu, thickness, e, u0, u1, u2, w0, w1, w2)


@njit(cache=True)
def membrane_energy(x: np.ndarray, faces: np.ndarray, face_edges: np.ndarray, rest: np.ndarray, lam: float,
                    mu: float, thickness: float) -> float:
    """Total energy ``sum A0 t (lam/2 tr(E)^2 + mu E:E)``, force*mm."""
    dminv = np.zeros((2, 2))
    F = np.zeros((3, 2))
    E = np.zeros((2, 2))
    total = 0.0
    for face in range(faces.shape[0]):
        area = face_strain(x, faces, face_edges, rest, face, dminv, F, E)
        tr = E[0, 0] + E[1, 1]
        ee = E[0, 0] * E[0, 0] + 2.0 * E[0, 1] * E[1, 0] + E[1, 1] * E[1, 1]
        total += area * thickness * (0.5 * lam * tr * tr + mu * ee)
    return total


@njit(cache=True)
def _element_terms(x, faces, face_edges, rest, lam, mu, face, dminv, F, E, S, G):
    """Rest area, F, E, S and the shape-function gradients ``G`` (3x2, 1/mm) of one face."""
    area = face_strain(x, faces, face_edges, rest, face, dminv, F, E)
    tr = E[0, 0] + E[1, 1]
    for a in range(2):
        for b in range(2):
            S[a, b] = 2.0 * mu * E[a, b] + (lam * tr if a == b else 0.0)
    for c in range(2):
        G[1, c] = dminv[0, c]
        G[2, c] = dminv[1, c]
        G[0, c] = -dminv[0, c] - dminv[1, c]
    return area


@njit(cache=True)
def add_membrane_stiffness(x: np.ndarray, faces: np.ndarray, face_edges: np.ndarray, rest: np.ndarray, lam: float,
                           mu: float, thickness: float, out: np.ndarray) -> None:
    """Per-vertex Gershgorin weights (force/mm, half the block row sum as for springs) into ``out``.

    ``|dP/dF| <= |S|_2 + 2 (lam + mu) |F|_2^2`` bounds the element block ``(a, b)`` by
    ``A0 t kappa |G_a| |G_b|`` (``G`` the shape-function gradients)."""
    dminv = np.zeros((2, 2))
    F = np.zeros((3, 2))
    E = np.zeros((2, 2))
    S = np.zeros((2, 2))
    G = np.zeros((3, 2))
    norms = np.zeros(3)
    for face in range(faces.shape[0]):
        area = _element_terms(x, faces, face_edges, rest, lam, mu, face, dminv, F, E, S, G)
        if area == 0.0:
            continue
        s_norm = math.sqrt(S[0, 0] ** 2 + S[0, 1] ** 2 + S[1, 0] ** 2 + S[1, 1] ** 2)
        f_norm2 = 2.0 * E[0, 0] + 2.0 * E[1, 1] + 2.0  # |F|_F^2 = tr(F^T F) bounds |F|_2^2
        kappa = s_norm + 2.0 * (abs(lam) + mu) * f_norm2
        total = 0.0
        for a in range(3):
            norms[a] = math.sqrt(G[a, 0] ** 2 + G[a, 1] ** 2)
            total += norms[a]
        for a in range(3):
            out[faces[face, a]] += 0.5 * area * thickness * kappa * norms[a] * total


@njit(cache=True)
def membrane_hessian_blocks(x: np.ndarray, faces: np.ndarray, face_edges: np.ndarray, rest: np.ndarray, lam: float,
                            mu: float, thickness: float, clamp: bool, out: np.ndarray) -> None:
    """Each face's exact Hessian into ``out`` (n_faces, 3, 3, 3, 3), force/mm:
    ``K_ab = A0 t [(G_b^T S G_a) I + lam (F G_a)(F G_b)^T + mu (G_a . G_b) F F^T + mu (F G_b)(F G_a)^T]``.
    With ``clamp`` the stress in the first (geometric) term is replaced by its positive part, which
    makes every block positive semi-definite for ``lam >= 0`` (``nu >= 0``)."""
    dminv = np.zeros((2, 2))
    F = np.zeros((3, 2))
    E = np.zeros((2, 2))
    S = np.zeros((2, 2))
    G = np.zeros((3, 2))
    FG = np.zeros((3, 3))
    for face in range(faces.shape[0]):
        area = _element_terms(x, faces, face_edges, rest, lam, mu, face, dminv, F, E, S, G)
        if area == 0.0:
            out[face] = 0.0
            continue
        if clamp:  # positive part of the symmetric 2x2 S
            half_tr = 0.5 * (S[0, 0] + S[1, 1])
            rad = math.sqrt(0.25 * (S[0, 0] - S[1, 1]) ** 2 + S[0, 1] * S[1, 0])
            l1 = half_tr + rad
            l2 = half_tr - rad
            if l2 < 0.0:
                if l1 <= 0.0:
                    S[:, :] = 0.0
                else:  # keep l1 only: S = l1 v v^T with v the l1 eigenvector
                    if abs(S[0, 1]) > 1e-300:
                        v0, v1 = S[0, 1], l1 - S[0, 0]
                    else:
                        v0, v1 = (1.0, 0.0) if S[0, 0] >= S[1, 1] else (0.0, 1.0)
                    nv = math.sqrt(v0 * v0 + v1 * v1)
                    v0 /= nv
                    v1 /= nv
                    S[0, 0] = l1 * v0 * v0
                    S[0, 1] = S[1, 0] = l1 * v0 * v1
                    S[1, 1] = l1 * v1 * v1
        w = area * thickness
        for a in range(3):
            for r in range(3):
                FG[a, r] = F[r, 0] * G[a, 0] + F[r, 1] * G[a, 1]
        for a in range(3):
            for b in range(3):
                geo = (G[b, 0] * (S[0, 0] * G[a, 0] + S[0, 1] * G[a, 1])
                       + G[b, 1] * (S[1, 0] * G[a, 0] + S[1, 1] * G[a, 1]))
                gab = G[a, 0] * G[b, 0] + G[a, 1] * G[b, 1]
                for r in range(3):
                    for c in range(3):
                        ffT = F[r, 0] * F[c, 0] + F[r, 1] * F[c, 1]
                        v = lam * FG[a, r] * FG[b, c] + mu * gab * ffT + mu * FG[b, r] * FG[a, c]
                        if r == c:
                            v += geo
                        out[face, a, b, r, c] = w * v


class MembraneParams(Params):
    thickness: float = param(1.5, "mm", "cortical thickness t (the same as shell-bending's)", gt=0)
    E_c: float = param(1.0, "force/mm^2", "Young's modulus of the cortex (E_c t is a 2D modulus like Kc)", gt=0)
    nu: float = param(0.45, "", "Poisson's ratio of the cortex", gt=-1, le=0.5)


class Membrane(Force):
    """Constant-strain St. Venant-Kirchhoff triangles whose rest shapes are the rest edge lengths."""

    name = "membrane"
    Params = MembraneParams
    reads = ("position", "rest_edge_length")
    writes = ("force",)

    def setup(self, state: State) -> None:
        s = state.surface
        r = state.rest_edge_length[s.face_edges]
        ok = (r[:, 0] + r[:, 1] > r[:, 2]) & (r[:, 1] + r[:, 2] > r[:, 0]) & (r[:, 2] + r[:, 0] > r[:, 1])
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            raise PluginError(f"{self.name}: face {bad}'s rest edge lengths {r[bad].tolist()} mm do not make a "
                              "triangle")
        self._faces = s.faces
        self._face_edges = s.face_edges

    def _args(self, state: State) -> tuple:
        lam, mu = lame_constants(self.params.E_c, self.params.nu)
        return (state.position, self._faces, self._face_edges, state.rest_edge_length, lam, mu,
                float(self.params.thickness))

    def element_terms(self, state: State) -> list[ElementTerm]:
        """The faces' forces as one term of the pass over the faces (reading the rest lengths the
        edge pass has grown)."""
        lam, mu = lame_constants(self.params.E_c, self.params.nu)
        thickness = float(self.params.thickness)
        return [ElementTerm("faces", lambda: (self._face_edges, state.rest_edge_length, lam, mu, thickness),
                            membrane_term_force)]

    def energy(self, state: State) -> float:
        return float(membrane_energy(*self._args(state)))

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        add_membrane_stiffness(*self._args(state), out)

    _blocks: np.ndarray | None = None

    def stiffness_blocks(self, state: State, psd: bool = False) -> MatrixBlocks:
        """Exact element Hessians; ``psd``: the compressive part of the stress left out of the geometric term."""
        if self._blocks is None:
            self._blocks = np.zeros((self._faces.shape[0], 3, 3, 3, 3))
        membrane_hessian_blocks(*self._args(state), psd, self._blocks)
        return MatrixBlocks(elements=self._faces, element_blocks=self._blocks)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Membrane]
