"""Logistic growth of every face's rest size (Nie et al. 2010, eq. 6), applied isometrically.

Each face's relative size ``S_f`` (``state.growth``, 1 at t = 0) follows
``dS_f/dt = m_f S_f (1 - S_f / k)`` with the face's Malthusian parameter ``m_f``
(``state.growth_rate``, set to ``m`` everywhere at setup; a regional-growth plugin
listed after this one may change it per region) and the carrying capacity ``k``.

One step of ``dt`` uses the closed-form solution from the current ``S``,
``S_new = k / (1 + (k / S - 1) exp(-m_f dt))``: exact for any ``dt`` (composing steps
reproduces ``S(t) = k / (1 + (k - 1) e^(-m t))`` up to rounding), and unconditionally
stable (for ``m_f >= 0`` and ``0 < S <= k``, ``S <= S_new <= k``), unlike the forward
update, which overshoots for ``m dt > 2`` (docs/model.md, "The equations").

Growth acts only on the rest state, isometrically (docs/model.md, "The equations"): with
``g_f = S_new / S`` per face,

* ``rest_face_area[f] *= g_f``;
* each edge's rest length and its hinge's rest distance ``*= sqrt((g_a + g_b) / 2)``,
  ``a, b`` the edge's two faces (``surface.edge_faces``);
* masses follow the rest areas: ``mass_i = density * sum of incident rest areas / 3``.

It adds no force.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, prange

from foldframe.plugin import ElementTerm, Force, Params, hookimpl, node_kernels_parallel, param, serial_and_parallel

if TYPE_CHECKING:
    from foldframe.core.state import State


@njit(cache=True)
def grow_faces(growth: np.ndarray, growth_rate: np.ndarray, capacity: float, dt: float, faces: np.ndarray,
               density: float, rest_face_area: np.ndarray, mass: np.ndarray, area_factor: np.ndarray) -> None:
    """The per-face and per-vertex part of a growth step, in place: growth, rest areas, masses.

    growth, growth_rate (1/time), rest_face_area (mm^2), area_factor (``S_new / S``, written) :
    (n_faces,) float64; faces (n_faces, 3) int64; mass (n_vertices,) float64, recomputed as
    ``density * sum of incident rest areas / 3``.
    """
    n_faces = growth.shape[0]
    for f in range(n_faces):
        size = growth[f]
        new_size = capacity / (1.0 + (capacity / size - 1.0) * math.exp(-growth_rate[f] * dt))
        area_factor[f] = new_size / size
        growth[f] = new_size
        rest_face_area[f] *= area_factor[f]
    mass[:] = 0.0
    for f in range(n_faces):
        third = density * rest_face_area[f] / 3.0
        mass[faces[f, 0]] += third
        mass[faces[f, 1]] += third
        mass[faces[f, 2]] += third


@njit(cache=True)
def is_uniform(a: np.ndarray, b: np.ndarray) -> bool:
    """True when every entry of ``a`` equals ``a[0]`` and every entry of ``b`` equals ``b[0]``."""
    for k in range(a.shape[0]):
        if a[k] != a[0] or b[k] != b[0]:
            return False
    return True


def _grow_uniformly(growth: np.ndarray, growth_rate: np.ndarray, capacity: float, dt: float,
                    rest_face_area: np.ndarray, mass: np.ndarray, area_factor: np.ndarray,
                    every_factor: bool = True) -> bool:
    """If every face has the same size and rate: one growth step of that size, in place, and True.

    The new size ``S_new`` is computed once; ``growth`` takes it, the ``rest_face_area`` and
    ``mass`` are scaled by ``g = S_new / S`` (the mass is the sum of rest areas, so scaling it is
    recomputing it), and ``area_factor`` takes ``g`` (only ``area_factor[0]`` unless
    ``every_factor``: the uniform terms read that one number).  Otherwise nothing is changed and
    it returns False.  Arrays as in :func:`grow_faces`.  Each face and vertex alone:
    :data:`grow_uniformly_parallel` gives the same bits.
    """
    size, rate = growth[0], growth_rate[0]
    differ = 0
    for f in prange(growth.shape[0]):
        if growth[f] != size or growth_rate[f] != rate:
            differ += 1
    if differ > 0:
        return False
    new_size = capacity / (1.0 + (capacity / size - 1.0) * math.exp(-rate * dt))
    g = new_size / size
    for f in prange(growth.shape[0]):
        growth[f] = new_size
        rest_face_area[f] *= g
    if every_factor:
        for f in prange(growth.shape[0]):
            area_factor[f] = g
    else:
        area_factor[0] = g
    for i in prange(mass.shape[0]):
        mass[i] *= g
    return True


grow_uniformly, grow_uniformly_parallel = serial_and_parallel(_grow_uniformly)
"""Uniform growth on one thread and over numba's threads (bitwise the same)."""


@njit(cache=True)
def scale_rest_lengths(edge_faces: np.ndarray, area_factor: np.ndarray, rest_edge_length: np.ndarray,
                       rest_hinge_length: np.ndarray) -> None:
    """Each edge's rest length and its hinge's rest distance ``*= sqrt((g_a + g_b) / 2)``, in place."""
    for e in range(edge_faces.shape[0]):
        length_factor = math.sqrt(0.5 * (area_factor[edge_faces[e, 0]] + area_factor[edge_faces[e, 1]]))
        rest_edge_length[e] *= length_factor
        rest_hinge_length[e] *= length_factor


@njit(cache=True, inline="always")
def uniform_growth_term_update(e: int, i: int, j: int, d: float, data: tuple) -> None:
    """Element term (pair kind): scale one rest length by this step's uniform length factor.
    ``data``: ``(rest, factor)``."""
    rest, factor = data
    rest[e] *= factor


@njit(cache=True, inline="always")
def growth_term_update(e: int, i: int, j: int, d: float, data: tuple) -> None:
    """Element term (pair kind): scale one rest length by this step's growth, ``sqrt((g_a + g_b) / 2)``
    of the edge's two faces.  ``data``: ``(rest, edge_faces, area_factor)``.  (No branch for uniform
    growth: a branch in the element loop costs more than the two loads it saves.)"""
    rest, edge_faces, area_factor = data
    rest[e] *= math.sqrt(0.5 * (area_factor[edge_faces[e, 0]] + area_factor[edge_faces[e, 1]]))


class LogisticGrowthParams(Params):
    m: float = param(0.002, "1/time", "Malthusian parameter: initial relative growth rate of every face", ge=0)
    k: float = param(3.0, "", "carrying capacity: the largest relative size S a face may reach", gt=1)


class LogisticGrowth(Force):
    """Logistic, isometric growth of the rest state (eq. 6); no force of its own."""

    name = "logistic-growth"
    Params = LogisticGrowthParams
    reads = ("growth", "growth_rate", "rest_face_area", "rest_edge_length", "rest_hinge_length")
    writes = ("growth", "growth_rate", "rest_face_area", "rest_edge_length", "rest_hinge_length", "mass")

    def setup(self, state: State) -> None:
        state.growth_rate[:] = self.params.m

    _area_factor: np.ndarray | None = None  # scratch, (n_faces,): allocated once, not per step

    def element_terms(self, state: State) -> list[ElementTerm]:
        """The rest lengths' growth as update-only terms of the edge and hinge passes (the rest of
        the step, per face and per vertex, is :meth:`fused_update`).

        Growth that is uniform when the simulation is built (the paper's: every face the same size
        and rate) scales every rest length by one number, so its term reads that number rather than
        each edge's two faces (two gathers and a root per element, 15% of the pass, measured)."""
        surface = state.surface
        self._area_factor = np.ones(surface.n_faces)
        self._length_factor = 1.0
        self._uniform_terms = bool(is_uniform(state.growth, state.growth_rate))
        if self._uniform_terms:
            return [ElementTerm(name, lambda rest=rest: (rest, self._length_factor), update=uniform_growth_term_update)
                    for name, rest in (("edges", state.rest_edge_length), ("hinges", state.rest_hinge_length))]
        edges = (state.rest_edge_length, surface.edge_faces, self._area_factor)
        hinges = (state.rest_hinge_length, surface.edge_faces, self._area_factor)
        return [ElementTerm("edges", lambda: edges, update=growth_term_update),
                ElementTerm("hinges", lambda: hinges, update=growth_term_update)]

    def fused_update(self, state: State, dt: float) -> None:
        """Growth of the faces and masses now, the rest lengths in the next pass.  When every face has
        the same size and rate (the paper's isometric growth) that is one number per step: the
        areas and masses are scaled by it instead of recomputed.  Growth that was uniform when the
        simulation was built and no longer is (a plugin changed some rates during the run) is
        applied to the rest lengths here, before plasticity, whatever the step's update order."""
        growth, rate, capacity = state.growth, state.growth_rate, float(self.params.k)
        grow = grow_uniformly_parallel if node_kernels_parallel(state.mass.shape[0]) else grow_uniformly
        if grow(growth, rate, capacity, float(dt), state.rest_face_area, state.mass, self._area_factor,
                not self._uniform_terms):
            self._length_factor = math.sqrt(self._area_factor[0])
            return
        grow_faces(growth, rate, capacity, float(dt), state.surface.faces, float(state.density),
                   state.rest_face_area, state.mass, self._area_factor)
        if self._uniform_terms:
            self._length_factor = 1.0
            scale_rest_lengths(state.surface.edge_faces, self._area_factor, state.rest_edge_length,
                               state.rest_hinge_length)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [LogisticGrowth]
