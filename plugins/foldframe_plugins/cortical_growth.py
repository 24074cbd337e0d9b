"""The `cortical-growth` plugin: tangential growth of a cortical layer of thickness H(t) (Tallinen et al. 2016).

Each tet ``e`` of a volumetric scene grows by ``G_e = I + (I - n_e n_e^T) gm_e a(t)`` (``../shared/VOLUME.md``,
steps 1, 4 and 6): ``a(t)`` the growth amount of the law, ``n_e`` the tet's growth normal (the
normalised sum of the surface normals at its corners' nearest surface nodes, fixed), and its
cortical fraction ``gm_e = gr_e / (1 + exp(sharpness (d_e / H(t) - 1)))``, with ``d_e`` and ``gr_e`` the
means over its corners of the distance to the nearest surface node and of the growth mask, and the
layer thickness ``H(t) = thickness + thickness_rate t``.  The cortex grows in its plane only; the
white matter (``gm`` near 0) does not grow (`core-growth` is the white matter's own growth).

Timing, as the published implementations compute it: the step that brings the state from ``t`` to
``t + dt`` gives the forces at ``t + dt`` the growth tensor of time ``t`` (the growth lags one step)
and the shear moduli (``state.extra["cortical_fraction"]``, read by `neo-hookean`) of time ``t + dt``.
`neo-hookean` sums the grown rest volume of every node from the growth stretches (``rest_node_volume``, a
quarter of ``det(G_e Ar0_e)`` of its tets, ``det G_e = (1 + gm_e a)^2``) in its force sum; this plugin's
``add_force``, which runs after it, sets the masses ``density V0_v`` from them.

Laws of ``a(t)`` (``law``): ``"linear"``, ``a = rate t`` (the presets'); ``"logistic"``,
``a = amount (1 / (1 + exp(-rate (t - midpoint))) - 1 / (1 + exp(rate midpoint)))`` (0 at t = 0, ``amount``
at the end); ``"table"``, piecewise linear through ``times`` and ``amounts``.  Growth mask (``mask``):
``"tallinen2016"``, the presets' no-growth ellipsoid deep inside, on the reference coordinates
(VOLUME.md: ``r = |((X + 0.1) 0.714, Y, Z - 0.05)|``, ``gr = max(1 - 10 (0.6 - r), 0)`` for ``r < 0.6``,
else 1), or ``"none"`` (1 everywhere).  It adds no force.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import prange
from pydantic import model_validator

from foldframe.errors import PluginError
from foldframe.plugin import Force, Params, hookimpl, node_kernels_parallel, param, serial_and_parallel

if TYPE_CHECKING:
    from foldframe.core.state import State


DEEP_EXPONENT = 40.0
"""Where ``sharpness (d / H - 1)`` exceeds this the cortical fraction is below ``e^-40 = 4e-18``: adding it
to a modulus or to 1 changes no bit (half an ulp of 1 is 1.1e-16), so it is taken as 0 exactly."""

PLAN_MARGIN = 1.05
"""The static tets (too deep to grow) are found for a thickness this much above the current one, and again
when H passes it: a re-plan every 5% of thickening, not every step."""

PARALLEL_MIN_TETS = 4096
"""Below this many growing tets the update runs on one thread."""


def _grow_tets(active: np.ndarray, normal: np.ndarray, mean_mask: np.ndarray, mean_depth: np.ndarray,
               amount: float, core_ratio: float, thickness_now: float, sharpness: float, fraction: np.ndarray,
               tangential: np.ndarray, along: np.ndarray) -> None:
    """One growth update of the ``active`` tets (int64, increasing), in place; the others are static
    (``G = I``, fraction 0).

    ``fraction`` (n_tets,) holds the cortical fractions of the earlier time on entry (they and ``amount``
    make this update's growth tensors) and those at ``thickness_now`` on exit.  With ``s = gm a`` the
    tangential and ``c = core_ratio (1 - gm) a`` the isotropic growth, ``G = (1 + c + s) I - s n n^T``
    (eigenvalues ``1 + c + s`` twice in the plane, ``1 + c`` along n): the stretches ``g_t = 1 + c + s``
    into ``tangential`` and ``g_n = 1 + c`` into ``along`` (``1 + c + s`` where n is zero: isotropic).
    normal (n_tets, 3) unit n (or zero); mean_mask, mean_depth (n_tets,).  Each tet writes only its own
    entries: the parallel form gives the same bits."""
    for i in prange(active.shape[0]):
        e = active[i]
        gm = fraction[e]
        exponent = sharpness * (mean_depth[e] / thickness_now - 1.0)
        # below e^-40 the fraction changes no modulus or growth tensor by a bit: skip the exp
        fraction[e] = 0.0 if exponent > DEEP_EXPONENT else mean_mask[e] / (1.0 + math.exp(exponent))
        s = gm * amount
        c = core_ratio * (1.0 - gm) * amount
        g_t = 1.0 + c + s
        tangential[e] = g_t
        along[e] = 1.0 + c + s * (1.0 - (normal[e, 0] ** 2 + normal[e, 1] ** 2 + normal[e, 2] ** 2))  # 1 + c: unit n


grow_tets, grow_tets_parallel = serial_and_parallel(_grow_tets)


def growth_normals(x: np.ndarray, surface_faces: np.ndarray, n_surface: int, tets: np.ndarray,
                   nearest: np.ndarray) -> np.ndarray:
    """Each tet's growth normal, (n_tets, 3): the normalised sum, over its corners, of the unit normal at the
    corner's nearest surface node (the sum of its faces' unnormalised normals, normalised); zero where the
    sum vanishes."""
    a, b, c = (x[surface_faces[:, k]] for k in range(3))
    face_normal = np.cross(b - a, c - a)
    node_normal = np.zeros((n_surface, 3))
    for k in range(3):
        np.add.at(node_normal, surface_faces[:, k], face_normal)
    node_normal /= np.linalg.norm(node_normal, axis=1, keepdims=True)
    total = node_normal[nearest[tets]].sum(axis=1)
    length = np.linalg.norm(total, axis=1, keepdims=True)
    return np.ascontiguousarray(np.divide(total, length, out=np.zeros_like(total), where=length > 0))


def tallinen_mask(x: np.ndarray) -> np.ndarray:
    """The presets' growth mask on reference coordinates ``x`` (n_nodes, 3), normalised units: 0 in an
    ellipsoid about the basal ganglia, rising to 1 over a shell 0.1 thick."""
    r = np.linalg.norm(np.column_stack([(x[:, 0] + 0.1) * 0.714, x[:, 1], x[:, 2] - 0.05]), axis=1)
    return np.where(r < 0.6, np.maximum(1.0 - 10.0 * (0.6 - r), 0.0), 1.0)


class CorticalGrowthParams(Params):
    law: Literal["linear", "logistic", "table"] = param("linear", "", "growth law of the amount a(t)")
    rate: float = param(1.829, "1/time", "linear: a = rate t; logistic: the logistic rate", ge=0)
    amount: float = param(1.829, "", "logistic: the amount at the end", ge=0)
    midpoint: float = param(0.5, "time", "logistic: the time of fastest growth")
    times: tuple[float, ...] = param((), "time", "table: increasing times")
    amounts: tuple[float, ...] = param((), "", "table: the amount at each time")
    thickness: float = param(0.042, "length", "cortical thickness H at t = 0", gt=0)
    thickness_rate: float = param(0.01, "length/time", "dH/dt")
    sharpness: float = param(10.0, "", "steepness of the cortical fraction's sigmoid across the depth H", gt=0)
    mask: Literal["tallinen2016", "none"] = param("tallinen2016", "", "growth mask gr on the nodes")
    core_ratio: float = param(0.0, "", "isotropic growth of the white matter as a fraction of the cortex's amount a(t) "
                              "(0: the core does not grow, 1: as fast as the cortex, isotropically)", ge=0)

    @model_validator(mode="after")
    def _table(self) -> "CorticalGrowthParams":
        if self.law == "table":
            if len(self.times) < 2 or len(self.times) != len(self.amounts):
                raise ValueError("law = 'table' needs times and amounts of the same length, at least 2")
            if np.any(np.diff(self.times) <= 0):
                raise ValueError(f"times = {list(self.times)}: expected increasing times")
        return self


class CorticalGrowth(Force):
    """Tangential growth of the cortical layer's tets, with the one-step lag of the published model."""

    name = "cortical-growth"
    Params = CorticalGrowthParams
    reads = ("position", "rest_node_volume")
    writes = ("growth_direction", "growth_tangential", "growth_normal", "cortical_fraction", "mass")
    runs_after = ("neo-hookean",)

    def amount(self, t: float) -> float:
        """The growth amount ``a(t)`` of the law (dimensionless)."""
        p = self.params
        if p.law == "linear":
            return p.rate * t
        if p.law == "logistic":
            return p.amount * (1.0 / (1.0 + math.exp(-p.rate * (t - p.midpoint)))
                               - 1.0 / (1.0 + math.exp(p.rate * p.midpoint)))
        return float(np.interp(t, p.times, p.amounts))

    def thickness(self, t: float) -> float:
        """The cortical layer's thickness ``H(t)``; a run whose H reaches 0 is refused."""
        h = self.params.thickness + self.params.thickness_rate * t
        if h <= 0:
            raise PluginError(f"cortical-growth: the thickness H = thickness + thickness_rate t = {h:g} at t = {t:g}; "
                              "expected H > 0 over the run")
        return h

    def setup(self, state: State) -> None:
        from scipy.spatial import cKDTree

        volume = state.scene.volume
        if volume is None:
            raise PluginError(f"'cortical-growth' needs a volumetric scene; scene '{state.scene.name}' is a surface only")
        x, n_s = state.extra["reference_position"], state.n_surface
        depth, nearest = cKDTree(x[:n_s]).query(x)
        gr = tallinen_mask(x) if self.params.mask == "tallinen2016" else np.ones(len(x))
        tets = volume.tets
        self.tets = tets
        self.normal = growth_normals(x, state.surface.faces, n_s, tets, nearest)
        self.mean_mask = np.ascontiguousarray(gr[tets].mean(axis=1))
        self.mean_depth = np.ascontiguousarray(depth[tets].mean(axis=1))
        state.extra["growth_direction"][:] = self.normal
        self.depth_order = np.argsort(self.mean_depth, kind="stable")
        self.restored(state)
        self._grow(state, state.t, state.t)

    def restored(self, state: State) -> None:
        """Nothing of the rest state is derived: it is in the state's arrays (``cortical_fraction`` is the
        earlier time's at the start of an update).  At setup, the fractions of the start's time."""
        self._planned_for = -math.inf
        if state.step == 0:
            state.extra["cortical_fraction"][:] = self._fraction(self.thickness(state.t))

    def _fraction(self, thickness: float) -> np.ndarray:
        """The cortical fractions at ``thickness``, as :func:`grow_tets` makes them, (n_tets,)."""
        exponent = self.params.sharpness * (self.mean_depth / thickness - 1.0)
        deep = exponent > DEEP_EXPONENT
        return np.where(deep, 0.0, self.mean_mask / (1.0 + np.exp(np.where(deep, 0.0, exponent))))

    def _plan(self, state: State, thickness: float) -> None:
        """Which tets can grow while ``H <= PLAN_MARGIN thickness``: those less deep than where the sigmoid's
        exponent passes :data:`DEEP_EXPONENT` (all of them when the core grows).  The others keep
        ``G = I`` and fraction 0."""
        p = self.params
        self._planned_for = PLAN_MARGIN * thickness
        if p.core_ratio > 0:
            active = np.arange(len(self.tets))
        else:
            deep_from = self._planned_for * (1.0 + DEEP_EXPONENT / p.sharpness)
            active = np.sort(self.depth_order[:np.searchsorted(self.mean_depth[self.depth_order], deep_from,
                                                               side="right")])
        self.active = np.ascontiguousarray(active, dtype=np.int64)

    def _grow(self, state: State, then: float, now: float) -> None:
        extra = state.extra
        thickness = self.thickness(now)
        thickest = max(thickness, self.thickness(then))
        if thickest > self._planned_for:
            self._plan(state, thickest)
        grow = grow_tets_parallel if node_kernels_parallel(len(self.active), PARALLEL_MIN_TETS) else grow_tets
        grow(self.active, self.normal, self.mean_mask, self.mean_depth, self.amount(then),
             float(self.params.core_ratio), thickness, float(self.params.sharpness), extra["cortical_fraction"],
             extra["growth_tangential"], extra["growth_normal"])

    def add_force(self, state: State) -> None:
        """No force: growth acts on the rest state only.  The masses ``density V0`` follow the grown rest
        volumes, which `neo-hookean` (listed before) has just summed from this update's stretches."""
        np.multiply(state.extra["rest_node_volume"], float(state.density), out=state.mass)

    def update(self, state: State, dt: float) -> None:
        self._grow(state, state.t, state.t + dt)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [CorticalGrowth]
