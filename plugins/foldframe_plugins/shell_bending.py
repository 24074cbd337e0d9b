"""Bending rigidity of a thin cortical shell: the discrete-shell energy (Grinspun et al. 2003).

    ``E = (D / 2) sum_e w_e (theta_e - theta0_e)^2``,  ``w_e = r_e^2 / (S_A + S_B)``,
    ``D = E_c t^3 / (12 (1 - nu^2))``

over every edge ``e``: ``theta_e`` its **signed** dihedral angle (positive on a convex crown,
negative in a concave fundus; :mod:`foldframe_plugins._shell_kernels`), ``r_e`` its rest length
(``state.rest_edge_length``) and ``S_A + S_B`` the rest area of its two faces
(``state.rest_face_area``): the growth plugins rescale both, so ``D`` keeps its meaning as the
surface grows.  The rest angles ``theta0`` start at the angles of the initial surface
(``rest_angle = "initial"``: the initial shape is stress-free) or at 0 (``"flat"``: a shell
whose natural state is a plane) and relax plastically, like the paper's eq. 4,
``dtheta0/dt = (theta - theta0) / tau``, after each step (exactly over a step,
``theta0 += (1 - exp(-dt / tau)) (theta - theta0)``; ``tau = inf`` or ``0``: no plasticity).

Units (the model's): lengths mm, time model time, mass ``state.mass`` (surface density times
area), force ``mass*mm/time^2``.  ``E_c`` is a 3D Young's modulus in force/mm^2, ``t`` mm, so
``D`` is in force*mm and ``E_c t`` (force/mm) is a 2D membrane modulus of the same kind as the
edge springs' ``Kc``: a triangular network of edge springs ``Kc`` is a membrane of 2D Young's
modulus ``(2 / sqrt 3) Kc`` and Poisson ratio 1/3, so ``E_c = 2 Kc / (sqrt(3) t)`` gives a
shell whose membrane matches the paper's ``elasticity``.

Continuum limit (pinned by ``tests/plugins/test_shell_bending.py``).  On a mesh of
near-equilateral triangles sampling a smooth surface with principal curvatures ``k1, k2``
about a flat rest state, ``theta_e ~ (3 k_perp - k_par) |e| / (2 sqrt 3)`` (curvatures across
and along the edge), and the sum over the three edge directions gives the energy density

    ``(D / 2) ((k1 + k2)^2 - (8 / 3) k1 k2)``,

Koiter's ``(D / 2) ((k1 + k2)^2 - 2 (1 - nu) k1 k2)`` with an effective ``nu = -1/3`` in its
Gaussian-curvature term, whatever the ``nu`` in ``D``: a cylinder gets ``D kappa^2 / 2`` per area
(no Poisson content), a sphere ``(2/3) D / R^2`` (total ``8 pi D / 3`` at every radius, against
Koiter's ``4 pi D (1 + nu)``).  The Gaussian term integrates to a topological constant over a
closed surface (Gauss-Bonnet), so about a flat rest state the forces are those of Koiter's
energy for every ``nu``; about a curved rest state the difference is of order ``(h / R)^0``
times the rest curvature, small for folds much shorter than the radius.

The stiffness for implicit integrators is the Gauss-Newton part ``D w_e g g^T`` of each hinge
(``g = grad theta_e``), positive semi-definite, for ``psd`` True or False: the exact Hessian
adds ``D w_e (theta - theta0) d2theta``, which vanishes at the rest angles.  It is given as
4-vertex :class:`~foldframe.plugin.MatrixBlocks` elements.

In a simulation the bending force and the rest angles' plasticity run as one term of the core's
fused pass over the dihedrals (:class:`foldframe.plugin.ElementTerm`), where each hinge's angle
and gradient are computed once for every term on them (``viscosity``'s hinge dashpots); called by
itself, it runs that term in a pass of its own.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np

from foldframe.plugin import ElementTerm, Force, MatrixBlocks, Params, PluginError, Variable, hookimpl, param
from foldframe_plugins._shell_kernels import (add_bending_stiffness, bending_energy, bending_gauss_newton_blocks,
                                             bending_term_force, bending_term_update, hinge_angles, oriented_hinges)

if TYPE_CHECKING:
    from foldframe.core.state import State


def flexural_rigidity(E_c: float, thickness: float, nu: float) -> float:
    """``D = E_c t^3 / (12 (1 - nu^2))``, force*mm (E_c force/mm^2, t mm)."""
    return E_c * thickness ** 3 / (12.0 * (1.0 - nu * nu))


class ShellBendingParams(Params):
    thickness: float = param(1.5, "mm", "cortical thickness t", gt=0)
    E_c: float = param(1.0, "force/mm^2", "Young's modulus of the cortex (E_c t is a 2D modulus like Kc)", gt=0)
    nu: float = param(0.45, "", "Poisson's ratio of the cortex", gt=-1, le=0.5)
    tau: float = param(1000.0, "time", "relaxation time of the rest angles (inf or 0: no plasticity)", ge=0)
    rest_angle: Literal["initial", "flat"] = param(
        "initial", "", "rest angles at t = 0: 'initial' (the initial surface is stress-free) or 'flat' (0)")


class ShellBending(Force):
    """Discrete-shell bending with plastic rest angles; see the module docstring."""

    name = "shell-bending"
    Params = ShellBendingParams
    reads = ("position", "rest_edge_length", "rest_face_area")
    writes = ("force",)
    provides = {"shell_bending_rest_angle": Variable(("edge",), "rad", "rest dihedral angle theta0 of each edge "
                                                     "(signed, positive on convex crowns)")}

    quads: np.ndarray
    """(n_edges, 4) int64: every edge's hinge ``(x0, x1, x2, x3)`` (set at setup)."""

    @property
    def D(self) -> float:
        """Flexural rigidity, force*mm."""
        p = self.params
        return flexural_rigidity(p.E_c, p.thickness, p.nu)

    def setup(self, state: State) -> None:
        surface = state.surface
        self.quads = oriented_hinges(surface.faces, surface.edge_faces, surface.hinges)
        angles = np.empty(surface.n_edges)
        hinge_angles(state.position, self.quads, angles)
        if not np.isfinite(angles).all():
            bad = int(np.flatnonzero(~np.isfinite(angles))[0])
            raise PluginError(f"{self.name}: edge {bad} has a degenerate face (zero area) at t = 0")
        if self.params.rest_angle == "flat":
            angles[:] = 0.0
        self.theta0 = state.extra["shell_bending_rest_angle"]  # allocated by the core (provides)
        self.theta0[:] = angles
        self._energies = np.zeros(surface.n_edges)

    def restored(self, state: State) -> None:
        self.theta0 = state.extra["shell_bending_rest_angle"]

    def _args(self, state: State) -> tuple:
        return (state.position, self.quads, state.surface.edge_faces, state.rest_edge_length, state.rest_face_area,
                self.theta0, self.D)

    def energy(self, state: State) -> float:
        return float(bending_energy(*self._args(state), self._energies))

    def edge_energies(self, state: State) -> np.ndarray:
        """Each edge's energy (n_edges,) force*mm (a fresh array)."""
        bending_energy(*self._args(state), self._energies)
        return self._energies.copy()

    def _relaxation(self, dt: float) -> float | None:
        """The fraction of ``theta - theta0`` the rest angles close in ``dt``; None: no plasticity."""
        tau = float(self.params.tau)
        if tau == 0.0 or math.isinf(tau):
            return None
        return float(-math.expm1(-dt / tau))

    _alpha = 0.0  # the fused update's relaxation fraction for the coming pass

    def element_terms(self, state: State) -> list[ElementTerm]:
        """The bending force and the rest angles' plasticity as one term of the pass over the
        dihedrals (each hinge's angle and gradient computed once there, for every term on them)."""
        update = None if self._relaxation(1.0) is None else bending_term_update
        edge_faces = state.surface.edge_faces
        return [ElementTerm("dihedrals", lambda: (edge_faces, state.rest_edge_length, state.rest_face_area,
                                                  self.theta0, self.D, self._alpha),
                            bending_term_force, update)]

    def fused_update(self, state: State, dt: float) -> None:
        """This step's relaxation fraction of the rest angles, for the term's update in the coming pass."""
        alpha = self._relaxation(dt)
        self._alpha = 0.0 if alpha is None else alpha

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        add_bending_stiffness(*self._args(state), out)

    _blocks: np.ndarray | None = None  # (n_edges, 4, 4, 3, 3) buffer, allocated on first use

    def stiffness_blocks(self, state: State, psd: bool = False) -> MatrixBlocks:
        """Gauss-Newton hinge Hessians ``D w_e g g^T`` (positive semi-definite) as 4-vertex elements."""
        if self._blocks is None:
            self._blocks = np.zeros((self.quads.shape[0], 4, 4, 3, 3))
        bending_gauss_newton_blocks(state.position, self.quads, state.surface.edge_faces, state.rest_edge_length,
                                    state.rest_face_area, self.D, self._blocks)
        return MatrixBlocks(elements=self.quads, element_blocks=self._blocks)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [ShellBending]
