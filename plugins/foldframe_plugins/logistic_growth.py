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
from numba import njit

from foldframe.plugin import Force, Params, hookimpl, param

if TYPE_CHECKING:
    from foldframe.core.state import State


@njit(cache=True)
def logistic_growth_step(growth: np.ndarray, growth_rate: np.ndarray, capacity: float, dt: float,
                         faces: np.ndarray, edge_faces: np.ndarray, density: float,
                         rest_face_area: np.ndarray, rest_edge_length: np.ndarray,
                         rest_hinge_length: np.ndarray, mass: np.ndarray, area_factor: np.ndarray) -> None:
    """Advance every face's growth by ``dt`` and scale the rest state with it, in place.

    growth, growth_rate (1/time), rest_face_area (mm^2) : (n_faces,) float64;
    faces (n_faces, 3), edge_faces (n_edges, 2) : int64;
    rest_edge_length, rest_hinge_length (mm) : (n_edges,) float64;
    mass (n_vertices,) float64, recomputed as ``density * sum of incident rest areas / 3``;
    area_factor : (n_faces,) float64 scratch buffer (allocated once by the plugin).
    """
    n_faces = growth.shape[0]
    for f in range(n_faces):
        size = growth[f]
        new_size = capacity / (1.0 + (capacity / size - 1.0) * math.exp(-growth_rate[f] * dt))
        area_factor[f] = new_size / size
        growth[f] = new_size
        rest_face_area[f] *= area_factor[f]
    for e in range(edge_faces.shape[0]):
        length_factor = math.sqrt(0.5 * (area_factor[edge_faces[e, 0]] + area_factor[edge_faces[e, 1]]))
        rest_edge_length[e] *= length_factor
        rest_hinge_length[e] *= length_factor
    mass[:] = 0.0
    for f in range(n_faces):
        third = density * rest_face_area[f] / 3.0
        mass[faces[f, 0]] += third
        mass[faces[f, 1]] += third
        mass[faces[f, 2]] += third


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

    def add_force(self, state: State) -> None:
        """Growth acts through the rest state only: nothing to add."""

    _area_factor: np.ndarray | None = None  # scratch, (n_faces,): allocated once, not per step

    def update(self, state: State, dt: float) -> None:
        surface = state.surface
        if self._area_factor is None or len(self._area_factor) != surface.n_faces:
            self._area_factor = np.empty(surface.n_faces)
        logistic_growth_step(state.growth, state.growth_rate, float(self.params.k), float(dt),
                             surface.faces, surface.edge_faces, float(state.density),
                             state.rest_face_area, state.rest_edge_length, state.rest_hinge_length,
                             state.mass, self._area_factor)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [LogisticGrowth]
