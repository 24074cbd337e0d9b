"""Viscous damping: against the fixed frame ("absolute") or along the springs ("relative").

* ``mode = "absolute"``: ``f_i += -c m_i v_i``, the drag of docs/model.md's eq. 8 reading.
  It also resists uniform growth, and so folds a growing surface by itself (docs/model.md,
  "What a throwaway prototype found"): a confound when testing the skull hypothesis.
* ``mode = "relative"`` (default): a dashpot on every edge ``(i, j)``, acting on the
  rate of change of its length, ``f_i += -c m_ij ((v_i - v_j) . u_ij) u_ij`` and
  ``f_j -= the same``, ``m_ij = (m_i + m_j) / 2``, ``u_ij = (x_i - x_j) / |x_i - x_j|``;
  with ``hinges = true`` (default) the hinges (``surface.hinges``, the bending springs)
  get the same dashpots.  Rigid translations and rotations feel no force.  Uniform
  growth is resisted only through the rate at which springs lengthen: a small viscous
  in-plane stress, of order ``(edge length / radius)^2`` weaker than absolute drag at the
  same ``c``.

Choice of the defaults (``c = 0.5`` per time, ``hinges = true``).  foldframe's default
integrator (``gamma = 1/2``) needs no damping below ``w_max dt < 2`` but reads damping at the
predicted velocity, which asks for ``w^2 dt^2 < 4 - 2 z dt``: too much damping (``c = 1.5``
gives a Gershgorin highest-mode rate of about 40 on the default scene) is refused there, and
``c = 0.5`` is stable.  The paper's explicit corner ``beta = gamma = 0`` (docs/model.md,
"Stability") needs every mode's damping rate
``z`` in ``w^2 dt / 2 < z < 2 / dt``.  A dashpot on a spring of constant ``K`` damps that
spring's modes at ``z = (c m / K) w^2`` (stiffness-proportional damping), so the window
has the lower end ``c > K dt / (2 m)``, the same for all modes of that spring family;
the upper end is where the fastest dashpot mode's rate reaches ``2 / dt``.
The stability window of ``c`` measured on icospheres and a whole paper run is in
docs/plugin_notes.md (damping).

The lower limit scales as ``max(Kc, Kb) dt / (2 m)``: finer meshes (smaller ``m``) or
larger ``dt`` need more ``c``; the upper one as ``1 / dt``.  ``add_damping`` reports, per
vertex, ``2 c m_ij`` summed over its dashpots, a Gershgorin bound of the highest-mode
rate (about 2.8 times the true one: docs/plugin_notes.md).
With ``gamma = 1/2`` no damping is needed for stability below ``w_max dt < 2``.

It has no energy; its power ``sum f . v`` is never positive.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit

from foldframe.plugin import ElementTerm, Force, MatrixBlocks, Params, hookimpl, param
from foldframe_plugins._pair_kernels import dashpot_blocks

if TYPE_CHECKING:
    from foldframe.core.state import State


@njit(cache=True)
def add_absolute_damping(velocity: np.ndarray, mass: np.ndarray, c: float, f: np.ndarray) -> None:
    """``f_i += -c m_i v_i``.  velocity, f (n_vertices, 3); mass (n_vertices,); c 1/time."""
    for i in range(velocity.shape[0]):
        scale = c * mass[i]
        f[i, 0] -= scale * velocity[i, 0]
        f[i, 1] -= scale * velocity[i, 1]
        f[i, 2] -= scale * velocity[i, 2]


@njit(cache=True)
def add_pair_damping_rates(mass: np.ndarray, pairs: np.ndarray, c: float, out: np.ndarray) -> None:
    """Add ``2 c m_ij`` to both ends of every pair: each vertex's alternating-mode damping, mass/time."""
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        rate = c * (mass[i] + mass[j])
        out[i] += rate
        out[j] += rate


@njit(cache=True, inline="always")
def dashpot_term_force(e: int, i: int, j: int, d: float, rate: float, data: tuple) -> float:
    """Element term (pair kind): the dashpot's ``-c m_ij rate``, ``m_ij = (m_i + m_j) / 2``;
    ``data = (mass, c)``.  The pass adds it along ``u_ij`` (coincident vertices: no force)."""
    mass, c = data
    return -c * 0.5 * (mass[i] + mass[j]) * rate


class DampingParams(Params):
    mode: Literal["relative", "absolute"] = param(
        "relative", "", "'relative': dashpots along edges (no drag on rigid motion or uniform growth); "
        "'absolute': drag -c m v against the fixed frame")
    c: float = param(0.5, "1/time", "damping rate (see the module docstring for its stable range)", ge=0)
    hinges: bool = param(True, "", "relative mode: also put dashpots across the hinges (damps bending modes)")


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

    def element_terms(self, state: State) -> list[ElementTerm]:
        """Relative mode: a dashpot term on the edges (and the hinges); absolute mode runs on its own."""
        if self.params.mode == "absolute":
            return []
        data = (state.mass, float(self.params.c))
        sets = ("edges", "hinges") if self.params.hinges else ("edges",)
        return [ElementTerm(name, lambda: data, dashpot_term_force) for name in sets]

    def add_force(self, state: State) -> None:
        """Absolute mode: the drag kernel; relative mode: the dashpot terms in a pass of their own."""
        if self.params.mode == "absolute":
            add_absolute_damping(state.velocity, state.mass, float(self.params.c), state.force)
        else:
            super().add_force(state)

    def add_damping(self, state: State, out: np.ndarray) -> None:
        """Relative mode: per-vertex dashpot coefficients (mass/time) of the highest mode."""
        if self.params.mode == "relative":
            add_pair_damping_rates(state.mass, self.dashpots, float(self.params.c), out)

    def add_absolute_damping(self, state: State, out: np.ndarray) -> None:
        """Absolute mode: the drag rate c (1/time), which damps every mode alike."""
        if self.params.mode == "absolute":
            out += float(self.params.c)

    _blocks: np.ndarray | None = None  # (n_dashpots, 3, 3) buffer, allocated on first use

    def damping_blocks(self, state: State) -> MatrixBlocks:
        """``C = -dF/dv`` for implicit integrators: ``c m_ij u u^T`` per dashpot (relative) or
        the diagonal ``c m_i`` (absolute), mass/time.  The force's dependence on positions
        (through ``u``) is left out of the stiffness: it is treated explicitly."""
        c = float(self.params.c)
        if self.params.mode == "absolute":
            return MatrixBlocks(diagonal=c * state.mass)
        if self._blocks is None or self._blocks.shape[0] != self.dashpots.shape[0]:
            self._blocks = np.zeros((self.dashpots.shape[0], 3, 3))
        mass = state.mass
        dashpot_blocks(state.position, self.dashpots, c * 0.5 * (mass[self.dashpots[:, 0]] + mass[self.dashpots[:, 1]]),
                       self._blocks)
        return MatrixBlocks(pairs=self.dashpots, blocks=self._blocks)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Damping]
