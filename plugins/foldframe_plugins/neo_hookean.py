"""The `neo-hookean` force: the brain as a compressible neo-Hookean solid of tetrahedra (Tallinen et al. 2016).

Energy (``../shared/VOLUME.md``, step 5), over the tets ``e`` and the nodes ``v`` of a volumetric scene::

    E = sum_e V0_e mu_e / 2 (tr(B_e) J_e^(-2/3) - 3)  +  sum_v V0_v K / 2 (V_v / V0_v - 1)^2

with ``F = A Ar^-1`` (``A`` the tet's current edge matrix, ``Ar = G Ar0`` its grown rest one), ``B = F F^T``,
``J = det F``,
``V0_e = det(Ar) / 6``; ``V_v`` and ``V0_v`` a quarter of the current and grown rest volumes of the
node's tets.  The volume term is a sum over nodes: its stress ``K (Jbar - 1) I`` uses the tet's
J-bar, the mean of ``V_v / V0_v`` over its corners, which couples neighbouring tets and avoids the
volumetric locking of linear tets.  ``mu_e = mu_w (1 - gm_e) + mu_g gm_e`` with the tet's cortical
fraction ``gm_e`` (``state.extra["cortical_fraction"]``, 0 without a growth plugin).

Growth tensors are transversely isotropic, ``G = g_t I + (g_n - g_t) n n^T``: a unit direction ``n`` per tet
(``growth_direction``, set once by a growth plugin's setup; zero for isotropic growth) and two stretches,
``g_t`` across it and ``g_n`` along it (``growth_tangential``, ``growth_normal``, 1 without growth), which a
growth plugin such as `cortical-growth` keeps up to date.  The nodes' grown rest volumes
(``rest_node_volume``, a quarter of ``det(G_e Ar0_e) / 6 = g_t^2 g_n det(Ar0_e) / 6`` of each of their tets) follow
from them: this plugin sums them at every force sum, in the same pass as the current volumes (a growth plugin
sets the masses ``density V0`` from them after it, in its own ``add_force``).  The form covers the cortex's tangential growth, a core's isotropic growth and a
layer's growth along one axis; it lets the regular branch use constants of the reference shape and two
numbers a tet (``B = A M A^T``, ``_tet_kernels``), so that a growth update writes two numbers, not a matrix.

Tets compressed below the floor stretch ``eps`` on a principal axis, or inverted, take the energy
extended linearly below ``eps`` (VOLUME.md's "else" branch), so an inverted tet is pushed back
instead of stopping the run; :meth:`NeoHookean.report` counts them at snapshots (``inverted_tets``).

Written with its own kernels, not as element terms of the fused pass: the J-bar needs every
node's volume before any tet's stress, a sweep over all tets before the force sweep, which the
fused pass's one sweep (an element's update, then its force) cannot express.  Each sweep writes
per-tet results (volume shares, current and rest, and corner forces: 112 bytes a tet) that a per-node gather then sums in
tet order, so no two threads add into one node; on one thread each tet adds straight into the nodes, in
tet order, the same terms in the same order: a run is bitwise the same on any number of threads.

Units: lengths and moduli as the scene's (the presets' normalised units, or mm and kPa).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from foldframe.errors import PluginError
from foldframe.plugin import Force, Params, Variable, hookimpl, param
from foldframe.plugin import node_kernels_parallel
from foldframe_plugins import _tet_kernels as kernels
from foldframe_plugins._tet_kernels import (add_unsure_forces, neo_hookean_energy, node_incidence,
                                            rest_shape_inverses, scatter_corner_forces, scatter_volumes,
                                            shape_constants)

PARALLEL_MIN_TETS = 4096
"""Below this many tets the kernels run on one thread (starting the threads costs more)."""

if TYPE_CHECKING:
    from foldframe.core.state import State


class NeoHookeanParams(Params):
    mu_g: float = param(1.0, "stress", "shear modulus of the cortex (grey matter), where the cortical fraction is 1",
                        gt=0)
    mu_w: float = param(1.167, "stress", "shear modulus of the white matter, where the cortical fraction is 0", gt=0)
    bulk: float = param(5.0, "stress", "bulk modulus K of the nodal volume term", ge=0)
    eps: float = param(0.1, "", "floor stretch: below it the energy is extended linearly (inverted tets)",
                       gt=0, lt=1)


class NeoHookean(Force):
    """Neo-Hookean tetrahedra with the nodal J-bar and the inverted-element extension."""

    name = "neo-hookean"
    Params = NeoHookeanParams
    reads = ("position",)
    writes = ("force",)
    provides = {
        "growth_direction": Variable(("tet", "xyz"), "", "unit direction n of each tet's growth tensor "
                                     "G = g_t I + (g_n - g_t) n n^T (zero: isotropic); set once, at setup",
                                     shared=True),
        "growth_tangential": Variable(("tet",), "", "g_t: each tet's growth stretch across its growth direction",
                                      shared=True),
        "growth_normal": Variable(("tet",), "", "g_n: each tet's growth stretch along its growth direction",
                                  shared=True),
        "cortical_fraction": Variable(("tet",), "", "cortical fraction gm of each tet (its shear modulus "
                                      "mu_w (1 - gm) + mu_g gm)"),
        "rest_node_volume": Variable(("node",), "volume", "grown rest volume V0 of each node: a quarter of the "
                                     "grown rest volumes of its tets, summed at each force sum from the growth "
                                     "stretches"),
        "node_volume": Variable(("node",), "volume", "current volume V of each node, at the last force sum"),
        "node_volume_ratio": Variable(("node",), "", "V / V0 of each node, at the last force sum"),
        "reference_position": Variable(("node", "xyz"), "length", "the start positions: the tets' reference shapes"),
        "cube_root": Variable(("tet",), "", "J^(-1/3) of each tet at the last force sum: the next sum's starting "
                              "guess, kept in checkpoints so that a resumed run takes the same steps to the bit"),
    }
    reports = {"inverted_tets": Variable(("time",), "", "tets in the inverted-element branch at the last force sum")}

    def setup(self, state: State) -> None:
        volume = state.scene.volume
        if volume is None:
            raise PluginError(f"force 'neo-hookean' needs a volumetric scene; scene '{state.scene.name}' is a surface "
                              "only: give [scene] mesh = \"FILE.mesh\" (or a scene with tetrahedra)")
        extra = state.extra
        extra["reference_position"][:] = state.position
        extra["growth_tangential"][:] = 1.0
        extra["growth_normal"][:] = 1.0
        extra["cube_root"][:] = 1.0
        extra["rest_node_volume"][:] = volume.nodal_volumes(state.position)
        self.restored(state)

    def restored(self, state: State) -> None:
        """Buffers and the node-to-corner incidence, from the scene's tets."""
        volume = state.scene.volume
        self.tets = volume.tets
        self.ptr, self.incidence = node_incidence(volume.tets, volume.n_nodes)
        self.rest_share = np.ascontiguousarray(volume.tet_volumes(state.extra["reference_position"]) / 4.0)
        """(n_tets,) ``det(Ar0) / 24``: a quarter of each tet's reference volume."""
        self.shares = np.zeros((volume.n_tets, 2))
        self.corner_forces = np.zeros((4 * volume.n_tets, 3))
        self.unsure = np.zeros(volume.n_tets, dtype=np.bool_)
        self.cube_root = state.extra["cube_root"]  # each tet's J^(-1/3) at the last force sum: the series' start
        self.scratch = np.zeros((volume.n_nodes, 3))
        self.volume_sums = np.zeros((volume.n_nodes, 2))
        self.inverted = 0
        self._shape = None  # the reference shape's constants, at the first force sum (after the growth's setup)

    def _shape_constants(self, state: State) -> np.ndarray:
        if self._shape is None:
            self._shape = shape_constants(state.extra["reference_position"], self.tets, state.extra["growth_direction"])
        return self._shape

    def _parallel(self) -> bool:
        return node_kernels_parallel(len(self.tets), PARALLEL_MIN_TETS)

    def _volumes(self, state: State) -> None:
        """The nodes' current and grown rest volumes and their ratio (``node_volume``, ``rest_node_volume``,
        ``node_volume_ratio``), from the positions and the growth stretches."""
        extra = state.extra
        growth = (extra["growth_tangential"], extra["growth_normal"], self.rest_share)
        if not self._parallel():
            scatter_volumes(state.position, self.tets, *growth, self.volume_sums, extra["rest_node_volume"],
                            extra["node_volume"], extra["node_volume_ratio"])
            return
        kernels.tet_volume_shares_parallel(state.position, self.tets, *growth, self.shares)
        kernels.gather_volumes_parallel(self.ptr, self.incidence, self.shares, extra["rest_node_volume"],
                                        extra["node_volume"], extra["node_volume_ratio"])

    def add_force(self, state: State) -> None:
        self._volumes(state)
        extra, p = state.extra, self.params
        data = self._shape_constants(state)
        growth = (extra["growth_direction"], extra["growth_tangential"], extra["growth_normal"])
        moduli = (extra["cortical_fraction"], extra["node_volume_ratio"], float(p.mu_g), float(p.mu_w),
                  float(p.bulk), float(p.eps))
        x, reference = state.position, extra["reference_position"]
        if not self._parallel():
            self.inverted = scatter_corner_forces(x, reference, self.tets, data, *growth, *moduli, self.cube_root,
                                                  self.scratch, state.force)
            return
        kernels.tet_corner_forces_parallel(x, self.tets, data, *growth[1:], *moduli, self.corner_forces, self.unsure,
                                           self.cube_root)
        self.inverted = add_unsure_forces(x, reference, self.tets, *growth, *moduli, self.corner_forces,
                                          np.flatnonzero(self.unsure))
        kernels.gather_forces_parallel(self.ptr, self.incidence, self.corner_forces, state.force)

    def rest_shape_inverse(self, state: State) -> np.ndarray:
        """``Ar^-1 = (G Ar0)^-1`` of every tet, (n_tets, 3, 3), from the growth variables (for checks and the
        energy; the force sum does not form it)."""
        extra = state.extra
        return rest_shape_inverses(extra["reference_position"], self.tets, extra["growth_direction"],
                                   extra["growth_tangential"], extra["growth_normal"])

    def energy(self, state: State) -> float:
        self._volumes(state)
        extra, p = state.extra, self.params
        return float(neo_hookean_energy(state.position, self.tets, self.rest_shape_inverse(state),
                                        extra["cortical_fraction"], extra["node_volume"], extra["rest_node_volume"],
                                        float(p.mu_g), float(p.mu_w), float(p.bulk)))

    def report(self, state: State) -> dict[str, float]:
        return {"inverted_tets": float(self.inverted)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [NeoHookean]
