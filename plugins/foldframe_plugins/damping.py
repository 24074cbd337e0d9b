"""Viscous damping: against the fixed frame ("absolute") or along the springs ("relative").

* ``mode = "absolute"``: ``f_i += -c m_i v_i``, the drag of MODEL.md's eq. 8 reading.
  It also resists uniform growth, and so folds a growing surface by itself (MODEL.md,
  "What a throwaway prototype found"): a confound when testing the skull hypothesis.
* ``mode = "relative"`` (default): a dashpot on every edge ``(i, j)``, acting on the
  rate of change of its length, ``f_i += -c m_ij ((v_i - v_j) . u_ij) u_ij`` and
  ``f_j -= the same``, ``m_ij = (m_i + m_j) / 2``, ``u_ij = (x_i - x_j) / |x_i - x_j|``.
  Rigid translations and rotations feel no force; with ``hinges = true`` the hinges
  (``surface.hinges``) get the same dashpots, which also damps pure bending modes.

``c`` (1/time) is a rate.  Its default, 0.5, comes from MODEL.md's stability section
for the paper's explicit corner ``beta = gamma = 0``, which needs, for every mode, a
damping rate ``z`` with ``w^2 dt / 2 < z < 2 / dt``.  A relative dashpot on a spring of
constant ``K`` damps the spring's own modes at ``z = c m / K * w^2`` (stiffness-
proportional damping), so the window becomes ``K dt / (2 m) < c < 2 K / (m w^2 dt)``,
the same for all modes of that spring family; with the paper's ``Kc = 1`` and a
10k-vertex brain-sized mesh (``m ~ 0.2``) at ``dt = 0.05`` that is about ``0.1 < c < 4``.
``add_damping`` reports each vertex's highest-mode rate (``2 c m_ij`` summed over its
dashpots) so the core can check the upper limit.  See the module tests and the report
for what was checked numerically.

It has no energy; its power ``sum f . v`` is never positive.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit

from foldframe.hookspecs import hookimpl
from foldframe.plugin_api import Force, Params, param

if TYPE_CHECKING:
    from foldframe.state import State


@njit(cache=True)
def add_absolute_damping(velocity: np.ndarray, mass: np.ndarray, c: float, f: np.ndarray) -> None:
    """``f_i += -c m_i v_i``.  velocity, f (n_vertices, 3); mass (n_vertices,); c 1/time."""
    for i in range(velocity.shape[0]):
        scale = c * mass[i]
        f[i, 0] -= scale * velocity[i, 0]
        f[i, 1] -= scale * velocity[i, 1]
        f[i, 2] -= scale * velocity[i, 2]


@njit(cache=True)
def add_pair_damping(x: np.ndarray, velocity: np.ndarray, mass: np.ndarray, pairs: np.ndarray, c: float,
                     f: np.ndarray) -> None:
    """Dashpots along vertex pairs: ``f_i += -c m_ij ((v_i - v_j) . u_ij) u_ij``, ``f_j -= the same``.

    x (mm), velocity (mm/time), f : (n_vertices, 3); mass (n_vertices,); pairs (n_pairs, 2) int64.
    A pair of coincident vertices (no direction) gets no force.
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 == 0.0:
            continue
        closing = ((velocity[i, 0] - velocity[j, 0]) * dx + (velocity[i, 1] - velocity[j, 1]) * dy
                   + (velocity[i, 2] - velocity[j, 2]) * dz)
        scale = c * 0.5 * (mass[i] + mass[j]) * closing / d2
        f[i, 0] -= scale * dx
        f[i, 1] -= scale * dy
        f[i, 2] -= scale * dz
        f[j, 0] += scale * dx
        f[j, 1] += scale * dy
        f[j, 2] += scale * dz


@njit(cache=True)
def add_pair_damping_rates(mass: np.ndarray, pairs: np.ndarray, c: float, out: np.ndarray) -> None:
    """Add ``2 c m_ij`` to both ends of every pair: each vertex's alternating-mode damping, mass/time."""
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        rate = c * (mass[i] + mass[j])
        out[i] += rate
        out[j] += rate


class DampingParams(Params):
    mode: Literal["relative", "absolute"] = param(
        "relative", "", "'relative': dashpots along edges (no drag on rigid motion or uniform growth); "
        "'absolute': drag -c m v against the fixed frame")
    c: float = param(0.5, "1/time", "damping rate", ge=0)
    hinges: bool = param(False, "", "relative mode: also put dashpots across the hinges")


class Damping(Force):
    """Viscous damping, relative (edge dashpots) or absolute (drag); see the module docstring."""

    name = "damping"
    Params = DampingParams
    reads = ("position", "velocity", "mass")
    writes = ("force",)

    dashpots: np.ndarray
    """(n_dashpots, 2) int64: the vertex pairs with dashpots in relative mode (set at setup)."""

    def setup(self, state: State) -> None:
        surface = state.surface
        if self.params.hinges:
            self.dashpots = np.ascontiguousarray(np.concatenate([surface.edges, surface.hinges]))
        else:
            self.dashpots = surface.edges

    def add_force(self, state: State) -> None:
        c = float(self.params.c)
        if self.params.mode == "absolute":
            add_absolute_damping(state.velocity, state.mass, c, state.force)
        else:
            add_pair_damping(state.position, state.velocity, state.mass, self.dashpots, c, state.force)

    def add_damping(self, state: State, out: np.ndarray) -> None:
        c = float(self.params.c)
        if self.params.mode == "absolute":
            out += c * state.mass
        else:
            add_pair_damping_rates(state.mass, self.dashpots, c, out)


@hookimpl
def foldframe_register_forces() -> list[type]:
    return [Damping]
