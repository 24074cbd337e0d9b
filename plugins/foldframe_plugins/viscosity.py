"""Viscosity of the cortical sheet in physical units: damping whose force per area does not fade with h.

``damping``'s relative dashpots carry ``c m_ij``, a mass, which scales as ``h^2``: a smooth mode's
damping force per area falls by 4 at each halving of the edge length.  Here the coefficients are
viscosities, and the discrete weights are the dimensionless ones of the elastic energies, so a
smooth mode is damped at the same rate at every resolution:

* membrane viscosity ``eta_m`` (force*time/mm, a 2D shear viscosity): a dashpot on every edge
  acting on its rate of extension, ``f_i += -c_e ((v_i - v_j) . u_ij) u_ij``, ``f_j -= the same``,
  ``c_e = 2 eta_m w_e`` with ``w_e = r_e^2 / (S_A + S_B)`` (``r_e`` the rest length, ``S`` the rest
  areas of the edge's faces; ``w_e = 2 / sqrt 3`` on equilateral triangles).  A lattice of
  near-equilateral triangles of such dashpots is the viscous sheet with the in-plane stress
  ``eta_m (2 eps_dot + tr(eps_dot) I)`` (as a spring lattice of constant ``k`` is the sheet with
  Lame constants ``lambda = mu = sqrt(3) k / 4``);
* bending viscosity ``eta_b`` (force*mm*time): the Rayleigh dissipation
  ``(eta_b / 2) sum_e w_e (dtheta_e/dt)^2`` with ``shell-bending``'s weight ``w_e = r_e^2 / (S_A + S_B)``,
  i.e. ``f = -eta_b w_e (g_e . v) g_e`` per hinge (``g_e`` the gradient of its dihedral angle): the
  viscous twin of the bending energy, so a bending mode of any wavelength relaxes at the rate
  ``D / eta_b`` when overdamped (``eta_b = D tau_b`` sets a retardation time ``tau_b``).

Rigid motions feel no force (edge lengths and dihedral angles do not change); a uniform expansion
of a sphere does not change the angles (``eta_b`` ignores it) and is resisted by ``eta_m`` only as a
viscous in-plane stress of the rate of areal growth.  It has no
energy; its power is never positive.  Units: as ``shell-bending``'s (force = ``mass*mm/time^2``).

In a simulation the edge dashpots run as a term of the core's fused pass over the edges and the
hinge dashpots as one of the pass over the dihedrals, sharing each hinge's angle and gradient
with ``shell-bending`` (:class:`foldframe.plugin.ElementTerm`); called by itself, it runs those
terms in passes of its own.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.plugin import ElementTerm, Force, MatrixBlocks, Params, hookimpl, param
from foldframe_plugins._pair_kernels import dashpot_blocks
from foldframe_plugins._shell_kernels import hinge_angle_gradient, hinge_weight, oriented_hinges

if TYPE_CHECKING:
    from foldframe.core.state import State


@njit(cache=True)
def edge_dashpot_coefficients(edge_faces: np.ndarray, rest_length: np.ndarray, rest_area: np.ndarray,
                              eta_m: float, out: np.ndarray) -> None:
    """``c_e = 2 eta_m r_e^2 / (S_A + S_B)`` per edge (mass/time) into ``out`` (n_edges,)."""
    for e in range(edge_faces.shape[0]):
        out[e] = 2.0 * eta_m * hinge_weight(e, edge_faces, rest_length, rest_area)


@njit(cache=True, inline="always")
def _weight(e: int, edge_faces: np.ndarray, rest_length: np.ndarray, rest_area: np.ndarray) -> float:
    """``w_e = r_e^2 / (S_A + S_B)`` (as ``hinge_weight``; here so that the terms' module holds all they inline)."""
    return rest_length[e] * rest_length[e] / (rest_area[edge_faces[e, 0]] + rest_area[edge_faces[e, 1]])


@njit(cache=True, inline="always")
def edge_dashpot_term_force(e: int, i: int, j: int, d: float, rate: float, data: tuple) -> float:
    """Element term (pair kind, on the edges): ``-c_e rate``, ``c_e = 2 eta_m w_e``.
    ``data = (edge_faces, rest_length, rest_area, eta_m)``."""
    edge_faces, rest_length, rest_area, eta_m = data
    return -(2.0 * eta_m * _weight(e, edge_faces, rest_length, rest_area)) * rate


@njit(cache=True, inline="always")
def hinge_dashpot_term_force(e: int, q0: int, q1: int, q2: int, q3: int, theta: float, rate: float,
                             data: tuple) -> float:
    """Element term (dihedral kind): ``-eta_b w_e dtheta/dt``; ``data = (edge_faces, rest_length, rest_area, eta_b)``."""
    edge_faces, rest_length, rest_area, eta_b = data
    return -eta_b * _weight(e, edge_faces, rest_length, rest_area) * rate


@njit(cache=True)
def hinge_dashpot_blocks(x: np.ndarray, quads: np.ndarray, edge_faces: np.ndarray, rest_length: np.ndarray,
                         rest_area: np.ndarray, eta_b: float, out: np.ndarray, rows: np.ndarray) -> None:
    """``C_e = eta_b w_e g g^T`` per hinge into ``out`` (n, 4, 4, 3, 3), and each vertex's damping row sum
    ``eta_b w_e |g_a| sum_b |g_b|`` (mass/time) added into ``rows`` (n_vertices,)."""
    g = np.zeros((4, 3))
    norms = np.zeros(4)
    for e in range(quads.shape[0]):
        theta = hinge_angle_gradient(x, quads[e, 0], quads[e, 1], quads[e, 2], quads[e, 3], g)
        k = 0.0 if math.isnan(theta) else eta_b * hinge_weight(e, edge_faces, rest_length, rest_area)
        total = 0.0
        for a in range(4):
            norms[a] = math.sqrt(g[a, 0] ** 2 + g[a, 1] ** 2 + g[a, 2] ** 2)
            total += norms[a]
            for b in range(4):
                for r in range(3):
                    for c in range(3):
                        out[e, a, b, r, c] = k * g[a, r] * g[b, c]
        for a in range(4):
            rows[quads[e, a]] += k * norms[a] * total


class ViscosityParams(Params):
    eta_m: float = param(0.0, "force*time/mm", "membrane (2D shear) viscosity of the sheet", ge=0)
    eta_b: float = param(0.0, "force*mm*time", "bending viscosity (eta_b = D tau sets a bending retardation time)",
                         ge=0)


class Viscosity(Force):
    """Membrane and bending viscosity with mesh-independent coefficients; see the module docstring."""

    name = "viscosity"
    Params = ViscosityParams
    reads = ("position", "velocity", "rest_edge_length", "rest_face_area")
    writes = ("force",)

    def setup(self, state: State) -> None:
        s = state.surface
        self.quads = oriented_hinges(s.faces, s.edge_faces, s.hinges)
        self._c = np.zeros(s.n_edges)
        self._edge_blocks = np.zeros((s.n_edges, 3, 3))
        self._hinge_blocks: np.ndarray | None = None
        self._rows = np.zeros(s.n_vertices)

    def _coefficients(self, state: State) -> np.ndarray:
        edge_dashpot_coefficients(state.surface.edge_faces, state.rest_edge_length, state.rest_face_area,
                                  float(self.params.eta_m), self._c)
        return self._c

    def element_terms(self, state: State) -> list[ElementTerm]:
        """The edge dashpots as a term of the pass over the edges, the hinge dashpots as one of the
        pass over the dihedrals (sharing each hinge's angle and gradient with shell-bending's)."""
        p, edge_faces, terms = self.params, state.surface.edge_faces, []
        if p.eta_m > 0:
            eta_m = float(p.eta_m)
            terms.append(ElementTerm("edges", lambda: (edge_faces, state.rest_edge_length, state.rest_face_area,
                                                       eta_m), edge_dashpot_term_force))
        if p.eta_b > 0:
            eta_b = float(p.eta_b)
            terms.append(ElementTerm("dihedrals", lambda: (edge_faces, state.rest_edge_length,
                                                           state.rest_face_area, eta_b), hinge_dashpot_term_force))
        return terms

    def _hinge_terms(self, state: State) -> np.ndarray:
        if self._hinge_blocks is None:
            self._hinge_blocks = np.zeros((self.quads.shape[0], 4, 4, 3, 3))
        self._rows[:] = 0.0
        hinge_dashpot_blocks(state.position, self.quads, state.surface.edge_faces, state.rest_edge_length,
                             state.rest_face_area, float(self.params.eta_b), self._hinge_blocks, self._rows)
        return self._hinge_blocks

    def add_damping(self, state: State, out: np.ndarray) -> None:
        """Per-vertex damping row sums (mass/time): ``2 c_e`` per edge dashpot, the hinge rows."""
        s = state.surface
        c = self._coefficients(state)
        np.add.at(out, s.edges[:, 0], 2.0 * c)
        np.add.at(out, s.edges[:, 1], 2.0 * c)
        if self.params.eta_b > 0:
            self._hinge_terms(state)
            out += self._rows

    def damping_blocks(self, state: State) -> MatrixBlocks:
        """``C = -dF/dv`` exactly: ``c_e u u^T`` per edge and ``eta_b w_e g g^T`` per hinge (4-vertex elements)."""
        s = state.surface
        dashpot_blocks(state.position, s.edges, self._coefficients(state), self._edge_blocks)
        if self.params.eta_b > 0:
            return MatrixBlocks(pairs=s.edges, blocks=self._edge_blocks, elements=self.quads,
                                element_blocks=self._hinge_terms(state))
        return MatrixBlocks(pairs=s.edges, blocks=self._edge_blocks)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Viscosity]
