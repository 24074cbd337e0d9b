"""The tissue under the cortex as an elastic (Winkler) foundation along the surface normal.

    ``E = (k_f / 2) sum_i a_i phi_i^2``,  ``phi_i = N_i . d_i + (H_i / 2 r) |P_i d_i|^2 - o_i``,  ``d_i = x_i - X_i``

``k_f`` (force/mm^3: force per mm^2 of surface per mm of normal deviation), ``a_i`` the vertex's
rest area (a third of its faces' ``state.rest_face_area``, so the foundation under a face grows
with it), ``N_i`` the unit outward normal of the initial surface at vertex ``i``, ``P_i = I - N_i N_i^T``,
``H_i`` the initial surface's mean curvature there (:func:`foldframe.geometry.measures.mean_curvature`)
and ``X_i`` the reference position:

* ``reference = "growth"`` (default): the initial surface scaled about its centroid ``c`` by the
  mean linear growth, ``X_i = c + s (X0_i - c)``, ``s = sqrt(sum of rest areas / their initial
  sum)``.  A uniform expansion that follows the growth costs nothing (a scaling keeps the normals);
  the foundation resists only the surface's deviation from it along the normal: folding.  With
  regional growth it still refers to the mean growth, so a region growing faster than the mean is
  held back as a whole (pushed in along its normal) as well as resisted when it folds;
* ``reference = "fixed"``: ``X_i = X0_i``: the tissue below does not grow; a growing surface is
  held at its initial place and put in compression (the classical buckling set-up);
* ``reference = f``, a number in [0, 1]: differential growth, a core whose linear growth is the
  fraction ``f`` of the cortex's: ``X_i = c + r (X0_i - c)``, ``r = 1 + f (s - 1)``.  ``"fixed"`` and
  ``"growth"`` are its two ends, ``f = 0`` and ``f = 1``, to the bit.  The core has no growth law of
  its own: ``f`` rides on whatever law grows the cortex (logistic, regional, ...).

``phi_i`` is the distance from ``x_i`` to the reference surface approximated at ``X_i`` by the
paraboloid of its mean curvature ``H_i / r``: a vertex sliding tangentially over a curved reference
keeps its distance (with the plain ``N . d`` a sphere held off its reference by ``delta`` would
gain a negative tangential stiffness ``-k_f a delta / R`` and turn in the foundation); only normal
deviations are resisted, the surface slides over the foundation (to second order in the slide;
exactly so where the reference is umbilic, e.g. a sphere).

``o_i`` (mm, ``state.extra["foundation_offset"]``, 0 at t = 0) lets the reference relax toward
the surface, ``do_i/dt = phi_i / tau`` (exact over a step at fixed positions; ``tau = inf`` or 0:
no relaxation), a slowly remodelling substrate: a fold held longer than ``tau`` stops being
pushed back.  The force is external: it anchors the surface to the frame (no momentum
conservation).  With ``shell-bending`` of rigidity ``D`` it sets the classical fold length
``2 pi (D / k_f)^(1/4)``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from numba import njit
from pydantic import Field, field_validator

from foldframe.geometry.measures import mean_curvature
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


@njit(cache=True, inline="always")
def _vertex_terms(x: np.ndarray, x0: np.ndarray, normals: np.ndarray, curvature: np.ndarray, centre: np.ndarray,
                  scale: float, offset: np.ndarray, i: int) -> tuple:
    """``(phi_i, grad phi_i)`` of vertex ``i`` as four scalars (mm, then the gradient's three components)."""
    d0 = x[i, 0] - centre[0] - scale * (x0[i, 0] - centre[0])
    d1 = x[i, 1] - centre[1] - scale * (x0[i, 1] - centre[1])
    d2 = x[i, 2] - centre[2] - scale * (x0[i, 2] - centre[2])
    dn = normals[i, 0] * d0 + normals[i, 1] * d1 + normals[i, 2] * d2
    t0 = d0 - dn * normals[i, 0]
    t1 = d1 - dn * normals[i, 1]
    t2 = d2 - dn * normals[i, 2]
    h = curvature[i] / scale
    phi = dn + 0.5 * h * (t0 * t0 + t1 * t1 + t2 * t2) - offset[i]
    return phi, normals[i, 0] + h * t0, normals[i, 1] + h * t1, normals[i, 2] + h * t2


@njit(cache=True)
def foundation_terms(x: np.ndarray, x0: np.ndarray, normals: np.ndarray, curvature: np.ndarray, centre: np.ndarray,
                     scale: float, offset: np.ndarray, phi: np.ndarray, grad: np.ndarray) -> None:
    """``phi_i`` (mm) into ``phi`` (n,) and ``grad phi_i = N_i + (H_i / r) P_i d_i`` into ``grad`` (n, 3).
    x, x0, normals (n, 3) mm; curvature (n,) 1/mm (of the initial surface); centre (3,); scale r, the
    reference's linear scale (:meth:`Foundation.scale`)."""
    for i in range(x.shape[0]):
        phi[i], grad[i, 0], grad[i, 1], grad[i, 2] = _vertex_terms(x, x0, normals, curvature, centre, scale,
                                                                   offset, i)


@njit(cache=True)
def add_foundation_forces_at(x: np.ndarray, x0: np.ndarray, normals: np.ndarray, curvature: np.ndarray,
                             centre: np.ndarray, scale: float, offset: np.ndarray, area: np.ndarray, k_f: float,
                             f: np.ndarray) -> None:
    """``f_i += -k_f a_i phi_i grad phi_i`` (:func:`foundation_terms`' numbers, in the same pass, stored
    nowhere); area (n,) mm^2, k_f force/mm^3, f (n, 3)."""
    for i in range(x.shape[0]):
        phi, g0, g1, g2 = _vertex_terms(x, x0, normals, curvature, centre, scale, offset, i)
        s = -k_f * area[i] * phi
        f[i, 0] += s * g0
        f[i, 1] += s * g1
        f[i, 2] += s * g2


@njit(cache=True)
def foundation_blocks(phi: np.ndarray, grad: np.ndarray, normals: np.ndarray, curvature: np.ndarray, scale: float,
                      area: np.ndarray, k_f: float, clamp: bool, out: np.ndarray, rows: np.ndarray) -> None:
    """Each vertex's Hessian ``k_f a_i (g g^T + phi_i (H_i / r) P_i)`` into ``out`` (n, 1, 1, 3, 3), force/mm
    (``clamp``: the second term dropped where negative: positive semi-definite), and its norm bound
    ``k_f a_i (|g|^2 + |phi_i H_i / r|)``, halved in the core's convention, added into ``rows`` (n,)."""
    for i in range(phi.shape[0]):
        k = k_f * area[i]
        c = phi[i] * curvature[i] / scale
        if clamp and c < 0.0:
            c = 0.0
        g2 = 0.0
        for a in range(3):
            g2 += grad[i, a] * grad[i, a]
            for b in range(3):
                p = (1.0 if a == b else 0.0) - normals[i, a] * normals[i, b]
                out[i, 0, 0, a, b] = k * (grad[i, a] * grad[i, b] + c * p)
        rows[i] += 0.5 * k * (g2 + abs(phi[i] * curvature[i] / scale))


class FoundationParams(Params):
    k_f: float = param(0.01, "force/mm^3", "foundation stiffness: normal force per mm^2 of surface per mm", ge=0)
    reference: Literal["growth", "fixed"] | Annotated[float, Field(ge=0, le=1)] = param(
        "growth", "", "'growth': the initial surface scaled by the mean linear growth s; 'fixed': the initial "
        "surface; a number f in [0, 1]: scaled by 1 + f (s - 1), a core growing f times as much as the cortex "
        "('fixed' is f = 0, 'growth' f = 1)")
    tau: float = param(math.inf, "time", "relaxation time of the reference toward the surface (inf or 0: none)",
                       ge=0)

    @field_validator("reference", mode="before")
    @classmethod
    def _an_end_or_a_ratio(cls, value: Any) -> Any:
        """One message for every wrong value (a union's would name only its first arm), and no second
        spelling of a number (the string "0.5", the boolean true)."""
        if isinstance(value, str) and value in ("growth", "fixed"):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value <= 1:
            return float(value)
        raise ValueError("expected 'growth', 'fixed' or a number from 0 to 1 (the core's linear growth as a "
                         "fraction of the cortex's)")

    @property
    def core_ratio(self) -> float:
        """``f``: the reference's linear growth as a fraction of the cortex's (0 fixed, 1 growth)."""
        if isinstance(self.reference, str):
            return 1.0 if self.reference == "growth" else 0.0
        return self.reference


class Foundation(Force):
    """Winkler foundation along the initial normals, about a reference growing by a fraction of the cortex's growth."""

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
        extra = state.extra  # the core allocated these (provides); a resumed run restores them afterwards
        extra["foundation_reference"][:] = state.position
        extra["foundation_offset"][:] = 0.0
        extra["foundation_initial_area"][0] = state.rest_face_area.sum()
        self.restored(state)

    def restored(self, state: State) -> None:
        """Everything derived from the reference, from the state's arrays (at setup, or after they
        were replaced: a resumed checkpoint, a rejected sub-step)."""
        extra = state.extra
        self.x0 = extra["foundation_reference"]
        self.offset = extra["foundation_offset"]
        self.initial_area = extra["foundation_initial_area"]
        self.normals = np.ascontiguousarray(state.surface.vertex_normals(self.x0))
        self.curvature = np.ascontiguousarray(mean_curvature(self.x0, state.surface.faces))
        self.centre = np.ascontiguousarray(self.x0.mean(axis=0))
        n = len(state.position)
        self._area = np.zeros(n)
        self._phi = np.zeros(n)
        self._grad = np.zeros((n, 3))
        self._blocks = np.zeros((n, 1, 1, 3, 3))
        self.elements = np.arange(n, dtype=np.int64)[:, None]

    def scale(self, state: State) -> float:
        """``r = 1 + f (s - 1)``: the reference's linear scale, ``s`` the cortex's mean linear growth
        (1 at ``f = 0``; written ``f s + (1 - f)``, which is ``s`` to the bit at ``f = 1``)."""
        f = self.params.core_ratio
        if f == 0.0:
            return 1.0
        s = math.sqrt(float(state.rest_face_area.sum()) / float(self.initial_area[0]))
        return f * s + (1.0 - f)

    def _refresh(self, state: State) -> None:
        vertex_rest_areas(state.surface.faces, state.rest_face_area, self._area)
        foundation_terms(state.position, self.x0, self.normals, self.curvature, self.centre, self.scale(state),
                         self.offset, self._phi, self._grad)

    def deviation(self, state: State) -> np.ndarray:
        """Each vertex's distance ``phi`` from the reference surface, (n_vertices,) mm (a fresh array)."""
        self._refresh(state)
        return self._phi.copy()

    def add_force(self, state: State) -> None:
        vertex_rest_areas(state.surface.faces, state.rest_face_area, self._area)
        add_foundation_forces_at(state.position, self.x0, self.normals, self.curvature, self.centre,
                                 self.scale(state), self.offset, self._area, float(self.params.k_f), state.force)

    def energy(self, state: State) -> float:
        self._refresh(state)
        return 0.5 * float(self.params.k_f) * float(np.dot(self._area, self._phi ** 2))

    def update(self, state: State, dt: float) -> None:
        tau = float(self.params.tau)
        if tau == 0.0 or math.isinf(tau):
            return
        self._refresh(state)
        self.offset += -math.expm1(-dt / tau) * self._phi  # phi already has the offset subtracted

    def _matrix(self, state: State, clamp: bool) -> np.ndarray:
        self._refresh(state)
        self._rows = np.zeros(len(self._phi))
        foundation_blocks(self._phi, self._grad, self.normals, self.curvature, self.scale(state), self._area,
                          float(self.params.k_f), clamp, self._blocks, self._rows)
        return self._blocks

    def add_stiffness(self, state: State, out: np.ndarray) -> None:
        self._matrix(state, False)
        out += self._rows

    def stiffness_blocks(self, state: State, psd: bool = False) -> MatrixBlocks:
        """Each vertex's exact 3x3 Hessian as a one-vertex element (``psd``: its negative curvature
        term dropped)."""
        return MatrixBlocks(elements=self.elements, element_blocks=self._matrix(state, psd))


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Foundation]
