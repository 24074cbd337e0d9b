"""The `contact` force: a smooth repulsion between sulcal walls that come close (Tallinen et al. 2016).

For every vertex ``v`` and triangle ``t`` on vertex-disjoint triangles (the pairs of
:func:`foldframe.geometry.spatial_grid.near_pairs`) at distance ``r`` below the contact distance
``delta``, with ``c`` the closest point of ``t`` (barycentric weights ``w_a, w_b, w_c``)
and ``n = (x_v - c) / r``:

    ``f_v += k (delta - r) n``,   ``f_j -= w_j k (delta - r) n`` for the corners j of t;

energy ``k (delta - r)^2 / 2`` per pair; momentum is conserved (the weights sum to 1).
Only vertex-triangle pairs are used, as in Tallinen's node-to-face contact: both
walls' vertices see the other wall's triangles, and the `self-intersection`
constraint guarantees the no-crossing part (edge-edge included), so this force only
has to keep the walls apart smoothly, before the constraint has to act.

The pairs come from a Verlet list like the constraint's: every pair closer than
``delta + skin`` at reference positions, rebuilt when a vertex has drifted more
than ``skin / 2`` from them, or from their best affine image for a growing surface;
a step with no wall near another costs one pass over the vertices.

Stiffness (for the stability bound at the start of a run): the contact pairs present
*now* add ``2 k w_i max(1, delta / r - 1)`` to each of their vertices (the Hessian of
``k (delta - r)^2 / 2`` along ``n`` plus its transverse part).  Contacts that form later
are not in that bound: keep ``k`` at most the edge stiffness (``Kc``) so they cannot
raise ``w_max`` much, and let the run's blow-up detector catch the rest.
"""
from __future__ import annotations

import math

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.plugin import Force, Params, hookimpl, param
from foldframe.geometry.near_pairs import affine_drift, near_list_is_complete, near_pairs, vertex_face_adjacency
from foldframe.geometry.triangles import point, point_triangle_closest

if TYPE_CHECKING:
    from foldframe.core.state import State

__all__ = ["ContactParams", "Contact"]

_TOUCH = 1e-12  # relative distance below which a pair has no defined direction and gets no force


class ContactParams(Params):
    stiffness: float = param(1.0, "force/mm", "penalty stiffness k of each vertex-triangle contact pair", ge=0)
    distance: float = param(0.3, "edge lengths", "contact distance delta below which walls repel, in mean "
                            "initial edge lengths", gt=0)
    skin: float = param(0.3, "edge lengths", "extra distance of the pair list; rebuilt when a vertex has "
                        "drifted skin/2", gt=0)


@njit(cache=True)
def max_drift_sq(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest squared distance (mm^2) of a vertex from its reference position."""
    m = 0.0
    for i in range(x.shape[0]):
        d0, d1, d2 = x[i, 0] - x_ref[i, 0], x[i, 1] - x_ref[i, 1], x[i, 2] - x_ref[i, 2]
        m = max(m, d0 * d0 + d1 * d1 + d2 * d2)
    return m


@njit(cache=True)
def _contact(x, faces, vt, delta, pair):
    """(r, weights, unit normal) of pair ``pair`` if in contact, else r = -1."""
    v, t = vt[pair, 0], vt[pair, 1]
    a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
    d2, wa, wb, wc = point_triangle_closest(point(x, v), point(x, a), point(x, b), point(x, c))
    r = math.sqrt(d2)
    if r >= delta or r <= _TOUCH * delta:
        return -1.0, wa, wb, wc, 0.0, 0.0, 0.0
    n0 = (x[v, 0] - wa * x[a, 0] - wb * x[b, 0] - wc * x[c, 0]) / r
    n1 = (x[v, 1] - wa * x[a, 1] - wb * x[b, 1] - wc * x[c, 1]) / r
    n2 = (x[v, 2] - wa * x[a, 2] - wb * x[b, 2] - wc * x[c, 2]) / r
    return r, wa, wb, wc, n0, n1, n2


@njit(cache=True)
def add_contact_forces(x, faces, vt, k, delta, f) -> int:
    """Add the contact forces of the pairs ``vt`` ((m, 2) vertex, face) into ``f`` (n, 3); returns #contacts."""
    n_contacts = 0
    for pair in range(vt.shape[0]):
        r, wa, wb, wc, n0, n1, n2 = _contact(x, faces, vt, delta, pair)
        if r < 0.0:
            continue
        n_contacts += 1
        mag = k * (delta - r)
        v, t = vt[pair, 0], vt[pair, 1]
        f[v, 0] += mag * n0
        f[v, 1] += mag * n1
        f[v, 2] += mag * n2
        for j, w in ((faces[t, 0], wa), (faces[t, 1], wb), (faces[t, 2], wc)):
            f[j, 0] -= w * mag * n0
            f[j, 1] -= w * mag * n1
            f[j, 2] -= w * mag * n2
    return n_contacts


@njit(cache=True)
def add_contact_stiffness(x, faces, vt, k, delta, out) -> None:
    """Add ``2 k |w_i| max(1, delta / r - 1)`` per contact pair to each of its vertices (force/mm)."""
    for pair in range(vt.shape[0]):
        r, wa, wb, wc, n0, n1, n2 = _contact(x, faces, vt, delta, pair)
        if r < 0.0:
            continue
        weight = 2.0 * k * max(1.0, delta / r - 1.0)
        t = vt[pair, 1]
        out[vt[pair, 0]] += weight
        out[faces[t, 0]] += weight * wa
        out[faces[t, 1]] += weight * wb
        out[faces[t, 2]] += weight * wc


@njit(cache=True)
def contact_energy(x, faces, vt, k, delta) -> float:
    """Penalty energy (force*mm): sum of ``k (delta - r)^2 / 2`` over pairs in contact."""
    total = 0.0
    for pair in range(vt.shape[0]):
        r = _contact(x, faces, vt, delta, pair)[0]
        if r >= 0.0:
            total += 0.5 * k * (delta - r) ** 2
    return total


class Contact(Force):
    """Repulsion between vertex-disjoint parts of the surface closer than the contact distance."""

    name = "contact"
    Params = ContactParams
    reads = ("position",)
    writes = ("force",)

    def setup(self, state: "State") -> None:
        p: ContactParams = self.params
        surface = state.surface
        h = surface.mean_edge_length(state.position)
        self.contact_distance = p.distance * h
        self.skin_distance = p.skin * h
        self._faces, self._edges, self._edge_faces = surface.faces, surface.edges, surface.edge_faces
        self._vf_ptr, self._vf_idx = vertex_face_adjacency(surface.faces, surface.n_vertices)
        self._x_ref = np.array(state.position, dtype=np.float64)
        self.n_rebuilds = 0
        self.n_contacts = 0
        self._rebuild(state.position)

    def _rebuild(self, x: np.ndarray) -> None:
        near = near_pairs(x, self._faces, self._edges, self._edge_faces, self._vf_ptr, self._vf_idx,
                          self.contact_distance + self.skin_distance, edge_pairs=False)
        self._vt = near.vt
        self._x_ref[:] = x
        self.n_rebuilds += 1

    def _pairs(self, x: np.ndarray) -> np.ndarray:
        if max_drift_sq(x, self._x_ref) > (0.5 * self.skin_distance) ** 2 and not near_list_is_complete(
                *affine_drift(x, x, self._x_ref), self.contact_distance, self.skin_distance):
            self._rebuild(x)
        return self._vt

    @property
    def n_near_pairs(self) -> int:
        return len(self._vt)

    def add_force(self, state: "State") -> None:
        vt = self._pairs(state.position)
        if len(vt):
            self.n_contacts = add_contact_forces(state.position, self._faces, vt, self.params.stiffness,
                                                 self.contact_distance, state.force)
        else:
            self.n_contacts = 0

    def add_stiffness(self, state: "State", out: np.ndarray) -> None:
        vt = self._pairs(state.position)
        if len(vt):
            add_contact_stiffness(state.position, self._faces, vt, self.params.stiffness, self.contact_distance,
                                  out)

    def energy(self, state: "State") -> float:
        vt = self._pairs(state.position)
        return float(contact_energy(state.position, self._faces, vt, self.params.stiffness,
                                    self.contact_distance)) if len(vt) else 0.0

    def report(self, state: "State") -> dict[str, float]:
        return {"contact_pairs": float(self.n_contacts)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Contact]
