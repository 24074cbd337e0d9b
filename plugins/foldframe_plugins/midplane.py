"""The `midplane` force: a half brain kept on its side of the plane between the hemispheres.

Tallinen et al. 2016 (``../shared/VOLUME.md``, step 7).  A surface node ``i`` whose reference
coordinate ``Y_i`` along ``axis`` (its position at setup, the start of the run) lay more than
``a / 2`` from the plane ``y = y_m``, and whose coordinate ``y_i`` is now strictly on the other side
of it, gets the restoring force

    ``f_i[axis] += k (y_m - y_i)``,   energy ``k (y_i - y_m)^2 / 2``,

and nothing otherwise: a one-sided spring that holds the node at the plane, zero at the plane
itself (so the energy is continuous and the force is minus its gradient).  Nodes whose reference
lies within ``a / 2`` of the plane (the cut face of a half brain lies on it) are free to cross.
The force is external: it anchors the surface to the frame.

The preset's ``f_y += (y_m - y) / h_c a^2 K`` is ``stiffness = a^2 K / h_c`` (force/mm: a modulus
times an area over a length), ``spacing = a``, ``plane = y_m``, ``axis = "y"``; Tallinen 2016 and
BrainGrowth: ``a = 0.01, h_c = 0.2 a, K = 5, y_m = -0.004``, so ``stiffness = 0.25``,
``spacing = 0.01``, ``plane = -0.004`` (one published version has the sign reversed: it pushes a
crossed node further and diverges).

Volumetric scenes: only the surface nodes take part (node ``i < n_s = state.surface.n_vertices`` is
surface vertex ``i``); ``state.position`` and ``state.force`` may have more rows, left alone.

Stiffness (stability bound): ``k / 2`` (a one-ended spring, :mod:`foldframe.testing`'s convention)
for every node that may cross, crossed or not yet, so the bound computed at the start of a run
holds for the whole of it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit

from foldframe.plugin import Force, MatrixBlocks, Params, Variable, hookimpl, param

if TYPE_CHECKING:
    from foldframe.core.state import State

__all__ = ["MidplaneParams", "Midplane", "reference_sides", "add_midplane_forces", "midplane_energy"]

AXES = {"x": 0, "y": 1, "z": 2}


class MidplaneParams(Params):
    plane: float = param(0.0, "mm", "position y_m of the plane along axis")
    axis: Literal["x", "y", "z"] = param("y", "", "the axis normal to the plane")
    spacing: float | None = param(None, "mm", "a: nodes whose reference lies within a/2 of the plane may cross "
                                  "it; None: the surface's mean initial edge length", ge=0)
    stiffness: float = param(1.0, "force/mm", "k of the restoring force k (y_m - y) on a crossed node "
                             "(the preset's a^2 K / h_c)", ge=0)


def reference_sides(reference: np.ndarray, axis: int, plane: float, spacing: float) -> np.ndarray:
    """Each node's side of the plane at ``reference`` ((n_s, 3) float64 mm): +1 above, -1 below,
    0 within ``spacing / 2`` of it (free); (n_s,) float64."""
    offset = reference[:, axis] - plane
    return np.where(np.abs(offset) > 0.5 * spacing, np.sign(offset), 0.0)


@njit(cache=True)
def add_midplane_forces(x: np.ndarray, sides: np.ndarray, axis: int, plane: float, k: float,
                        f: np.ndarray) -> int:
    """Add ``k (plane - x[i, axis])`` to ``f[i, axis]`` for each node ``i < len(sides)`` now on the
    other side than ``sides[i]`` (x, f (n, 3) with n >= len(sides)); returns how many."""
    n_crossed = 0
    for i in range(sides.shape[0]):
        if sides[i] * (x[i, axis] - plane) < 0.0:
            f[i, axis] += k * (plane - x[i, axis])
            n_crossed += 1
    return n_crossed


@njit(cache=True)
def midplane_energy(x: np.ndarray, sides: np.ndarray, axis: int, plane: float, k: float) -> float:
    """``sum of k (x[i, axis] - plane)^2 / 2`` over the crossed nodes (force*mm)."""
    total = 0.0
    for i in range(sides.shape[0]):
        d = x[i, axis] - plane
        if sides[i] * d < 0.0:
            total += 0.5 * k * d * d
    return total


class Midplane(Force):
    """A one-sided spring pulling a surface node that crossed the midplane back to it."""

    name = "midplane"
    Params = MidplaneParams
    reads = ("position",)
    writes = ("force",)
    reports = {"midplane_crossed": Variable(("time",), "", "surface nodes on the far side of the midplane")}

    def setup(self, state: "State") -> None:
        p: MidplaneParams = self.params
        surface = state.surface
        reference = state.position[:surface.n_vertices]
        spacing = surface.mean_edge_length(reference) if p.spacing is None else p.spacing
        self._axis = AXES[p.axis]
        self.sides = reference_sides(reference, self._axis, p.plane, spacing)
        """(n_s,) float64: +1 / -1 the side each surface node started on, 0 for the free ones."""
        self._may_cross = np.flatnonzero(self.sides)
        self._elements = self._may_cross.reshape(-1, 1)
        self.n_crossed = 0

    def add_force(self, state: "State") -> None:
        p: MidplaneParams = self.params
        self.n_crossed = add_midplane_forces(state.position, self.sides, self._axis, p.plane, p.stiffness,
                                             state.force)

    def energy(self, state: "State") -> float:
        p: MidplaneParams = self.params
        return float(midplane_energy(state.position, self.sides, self._axis, p.plane, p.stiffness))

    def add_stiffness(self, state: "State", out: np.ndarray) -> None:
        out[self._may_cross] += 0.5 * self.params.stiffness

    def stiffness_blocks(self, state: "State", psd: bool = False) -> MatrixBlocks:
        """``k e e^T`` (``e`` the axis) on each crossed node's own block; exact, and positive semi-definite."""
        p: MidplaneParams = self.params
        offset = state.position[self._may_cross, self._axis] - p.plane
        blocks = np.zeros((len(self._may_cross), 1, 1, 3, 3))
        blocks[:, 0, 0, self._axis, self._axis] = np.where(self.sides[self._may_cross] * offset < 0.0,
                                                           p.stiffness, 0.0)
        return MatrixBlocks(elements=self._elements, element_blocks=blocks)

    def report(self, state: "State") -> dict[str, float]:
        return {"midplane_crossed": float(self.n_crossed)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Midplane]
