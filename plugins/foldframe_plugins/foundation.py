"""The tissue under the cortex as an elastic (Winkler) foundation along the surface normal.

    ``E = (k_f / 2) sum_i a_i (N_i . (x_i - X_i) - d_i)^2``,  ``f_i = -k_f a_i (N_i . (x_i - X_i) - d_i) N_i``

``k_f`` (force/mm^3: force per mm^2 of surface per mm of normal deviation), ``a_i`` the vertex's
rest area (a third of its faces' ``state.rest_face_area``, so the foundation under a face grows
with it), ``N_i`` the unit outward normal of the initial surface at vertex ``i`` and ``X_i`` the
reference position:

* ``reference = "growth"`` (default): the initial surface scaled about its centroid ``c`` by the
  mean linear growth, ``X_i = c + s (X0_i - c)``, ``s = sqrt(sum of rest areas / their initial
  sum)``.  A uniform expansion that follows the growth costs nothing (a scaling keeps the normals);
  the foundation resists only the surface's deviation from it along the normal: folding.  With
  regional growth it still refers to the mean growth, so a region growing faster than the mean is
  held back as a whole (pushed in along its normal) as well as resisted when it folds;
* ``reference = "fixed"``: ``X_i = X0_i``: the tissue below does not grow; a growing surface is
  held at its initial place and put in compression (the classical buckling set-up).

``d_i`` (mm, ``state.extra["foundation_offset"]``, 0 at t = 0) lets the reference relax toward
the surface, ``dd_i/dt = (N_i . (x_i - X_i) - d_i) / tau`` (exact over a step; ``tau = inf`` or 0:
no relaxation), a slowly remodelling substrate: a fold held longer than ``tau`` stops being
pushed back.

Only the normal deviation is resisted (no tangential stiffness, so the surface slides freely over
the foundation) and ``N_i`` stays the initial normal, which makes the energy exactly quadratic.
The force is external: it anchors the surface to the frame (no momentum conservation).  Each
vertex is tied to its own reference point along its own initial normal, so a surface held off its
reference (outward by ``delta``) lowers the energy at second order by sliding tangentially: on a
sphere a rigid rotation by ``phi`` changes ``N . x`` by ``-R phi^2 / 2``, a negative stiffness
``-k_f a delta / R`` for tangential motion, small against the membrane's for any deformation
but not for the three rotations, which a dynamic run should see damped or pinned.  With
``shell-bending`` of rigidity ``D`` it sets the classical fold length ``2 pi (D / k_f)^(1/4)``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit

from foldframe.plugin import Force, MatrixBlocks, Params, Variable, hookimpl, param

if TYPE_CHECKING:
    from foldframe.core.state import State


@njit(cache=True)
def vertex_rest_areas(faces: np.ndarray, rest_area: np.ndarray, out: np.ndarray) -> None:
    """``out_i = sum of rest_area[f] / 3`` over the faces at vertex i (mm^2)."""
    out[:] = 0.0
    for f in range(faces.shape[0]):
        third = rest_area[f] / 3.0
        for k in range(3):
            out[faces[f, k]] += third


@njit(cache=True)
def normal_deviation(x: np.ndarray, x0: np.ndarray, normals: np.ndarray, centre: np.ndarray, scale: float,
                     offset: np.ndarray, out: np.ndarray) -> None:
    """``out_i = N_i . (x_i - c - s (x0_i - c)) - d_i`` (mm). x, x0, normals (n, 3); centre (3,)."""
    for i in range(x.shape[0]):
        acc = 0.0
        for k in range(3):
            acc += normals[i, k] * (x[i, k] - centre[k] - scale * (x0[i, k] - centre[k]))
        out[i] = acc - offset[i]


@njit(cache=True)
def add_foundation_forces(deviation: np.ndarray, area: np.ndarray, normals: np.ndarray, k_f: float,
                          f: np.ndarray) -> None:
    """``f_i += -k_f a_i delta_i N_i``; deviation, area (n,); normals, f (n, 3)."""
    for i in range(deviation.shape[0]):
        s = -k_f * area[i] * deviation[i]
        f[i, 0] += s * normals[i, 0]
        f[i, 1] += s * normals[i, 1]
        f[i, 2] += s * normals[i, 2]


class FoundationParams(Params):
    k_f: float = param(0.01, "force/mm^3", "foundation stiffness: normal force per mm^2 of surface per mm", ge=0)
    reference: Literal["growth", "fixed"] = param(
        "growth", "", "'growth': the initial surface scaled by the mean linear growth; 'fixed': the initial surface")
    tau: float = param(math.inf, "time", "relaxation time of the reference toward the surface (inf or 0: none)",
                       ge=0)


class Foundation(Force):
    """Winkler foundation along the initial normals, about a reference that follows the mean growth."""

    name = "foundation"
    Params = FoundationParams
    reads = ("position", "rest_face_area")
    writes = ("force",)
    provides = {
        "foundation_reference": Variable(("vertex", "xyz"), "mm", "initial positions X0 the reference is made from"),
        "foundation_offset": Variable(("vertex",), "mm", "relaxed normal offset d of the reference"),
        "foundation_initial_area": Variable(("one",), "mm^2", "total rest area at t = 0"),
    }

    def setup(self, state: State) -> None:
        extra = state.extra
        self.x0 = extra.setdefault("foundation_reference", state.position.copy())
        self.offset = extra.setdefault("foundation_offset", np.zeros(len(state.position)))
        self.initial_area = extra.setdefault("foundation_initial_area", np.array([state.rest_face_area.sum()]))
        self.normals = np.ascontiguousarray(state.surface.vertex_normals(self.x0))
        self.centre = np.ascontiguousarray(self.x0.mean(axis=0))
        n = len(state.position)
        self._area = np.zeros(n)
        self._deviation = np.zeros(n)
        self.elements = np.arange(n, dtype=np.int64)[:, None]

    def restored(self, state: State) -> None:
        self.setup(state)

    def scale(self, state: State) -> float:
        """``s``: the reference's linear scale (1 for a fixed reference)."""
        if self.params.reference == "fixed":
            return 1.0
        return math.sqrt(float(state.rest_face_area.sum()) / float(self.initial_area[0]))

    def _refresh(self, state: State) -> None:
        vertex_rest_areas(state.surface.faces, state.rest_face_area, self._area)
        normal_deviation(state.position, self.x0, self.normals, self.centre, self.scale(state), self.offset,
                         self._deviation)

    def deviation(self, state: State) -> np.ndarray:
        """Each vertex's normal deviation from the reference, (n_vertices,) mm (a fresh array)."""
        self._refresh(state)
        return self._deviation.copy()

    def add_force(self, state: State) -> None:
        self._refresh(state)
        add_foundation_forces(self._deviation, self._area, self.normals, float(self.params.k_f), state.force)

    def energy(self, state: State) -> float:
        self._refresh(state)
        return 0.5 * float(self.params.k_f) * float(np.dot(self._area, self._deviation ** 2))

    def update(self, state: State, dt: float) -> None:
        tau = float(self.params.tau)
        if tau == 0.0 or math.isinf(tau):
            return
        self._refresh(state)
        self.offset += -math.expm1(-dt / tau) * self._deviation  # deviation already has d subtracted

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        vertex_rest_areas(state.surface.faces, state.rest_face_area, self._area)
        out += 0.5 * float(self.params.k_f) * self._area

    def stiffness_blocks(self, state: State, psd: bool = False) -> MatrixBlocks:
        """``k_f a_i N_i N_i^T`` per vertex, as one-vertex elements (exact; positive semi-definite)."""
        vertex_rest_areas(state.surface.faces, state.rest_face_area, self._area)
        blocks = (float(self.params.k_f) * self._area)[:, None, None] * np.einsum("ia,ib->iab", self.normals,
                                                                                  self.normals)
        return MatrixBlocks(elements=self.elements, element_blocks=blocks[:, None, None])


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Foundation]
