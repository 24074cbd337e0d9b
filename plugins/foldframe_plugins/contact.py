"""The `contact` force: a smooth repulsion between sulcal walls that come close (Tallinen et al. 2016).

For every vertex ``v`` and triangle ``t`` of the pair list (below) at distance ``r`` below the
contact distance ``delta``, with ``c`` the closest point of ``t`` (barycentric weights
``w_a, w_b, w_c``) and ``n = (x_v - c) / r``:

    ``f_v += k (delta - r) n``,   ``f_j -= w_j k (delta - r) n`` for the corners j of t;

energy ``k (delta - r)^2 / 2`` per pair; momentum is conserved (the weights sum to 1).
Only vertex-triangle pairs are used, as in Tallinen's node-to-face contact: both
walls' vertices see the other wall's triangles, and the `self-intersection`
constraint guarantees the no-crossing part (edge-edge included), so this force only
has to keep the walls apart smoothly, before the constraint has to act.

``side = "outer"`` (the preset's direction): the outer surface meets itself from outside, so a
vertex on the inner side of a triangle has gone through it.  With ``N`` the triangle's unit
outward normal (its corners counter-clockwise seen from outside), a pair with ``n . N < 0`` has
its push turned toward the outer side, by ``reflection``:

* ``"mirror"`` (default): ``n <- n - 2 (n . N) N``, mirrored in the triangle's plane: it keeps
  its part along the triangle (away from the triangle when ``c`` is on an edge or a corner);
* ``"reverse"``: ``n <- -n``, toward the closest point and through it.

The two agree (``+N``) when ``c`` is inside the triangle, which is where a node that went through
a triangle usually is; they differ only for a node on the inner side with ``c`` on the
triangle's rim.  Pairs with ``n . N >= 0`` are as above; a node on the triangle (``r <= 1e-12
delta``, no ``n``) is pushed along ``+N``.  That force has no potential (``energy`` is None).

Pairs (``exclude``): ``"touching"`` (default) leaves out a vertex's own triangles and every
triangle that shares a corner with each triangle at the vertex (rare: the one across a hinge
from a vertex of valence 3, one over chords of a vertex's ring), as the self-intersection
constraint does; ``"own"`` leaves out only the triangles that contain the vertex (the preset's
candidate rule).

The pairs come from a Verlet list like the constraint's: every pair closer than
``delta + skin`` at reference positions, rebuilt when a vertex has drifted more
than ``skin / 2`` from them, or from their best affine image for a growing surface;
a step with no wall near another costs one pass over the vertices.

Lengths: ``delta = distance * a`` and the skin ``skin * a``, with ``a = spacing`` (mm) or, by
default, the surface's mean initial edge length.

Volumetric scenes: only the surface takes part.  Node ``i < n_s`` (``n_s =
state.surface.n_vertices``) is surface vertex ``i``; ``state.position`` and ``state.force`` may
have more rows (interior nodes), which this force neither reads nor writes.

The preset (``../shared/VOLUME.md``, "Contact": magnitude ``(h_c - r) / h_c k_c a^2`` for
``r < h_c``, candidates within ``h_s``, rebuilt after a drift of ``(h_s - h_c) / 2``) is::

    spacing = a,  distance = h_c / a,  skin = (h_s - h_c) / a,  stiffness = k_c a^2 / h_c,
    side = "outer",  exclude = "own",  reflection = "mirror" (VOLUME.md's word) or "reverse"

(Tallinen 2016 and BrainGrowth: ``a = 0.01, h_c = 0.2 a, h_s = 0.6 a, k_c = 10 K, K = 5``:
``spacing = 0.01, distance = 0.2, skin = 0.4, stiffness = 2.5``).  The same equation, rounded
differently (``k (delta - r)`` against ``(h_c - r) / h_c k_c a^2``: a few ulps).  The list may be
rebuilt later than the preset's (an affine image of the surface keeps it complete), so its
pairs come in another order; the pairs in contact are the same ones.

Stiffness (for the stability bound at the start of a run): the contact pairs present
*now* add ``2 k w_i max(1, delta / r - 1)`` to each of their vertices (the Hessian of
``k (delta - r)^2 / 2`` along ``n`` plus its transverse part; the same for a mirrored ``n``).
Contacts that form later are not in that bound: keep ``k`` at most the edge stiffness (``Kc``)
so they cannot raise ``w_max`` much, and let the run's blow-up detector catch the rest.
"""
from __future__ import annotations

import math

from typing import TYPE_CHECKING, Literal

import numpy as np
from numba import njit

from foldframe.plugin import Force, Params, hookimpl, param
from foldframe.geometry.near_pairs import affine_drift, near_list_is_complete, near_pairs, vertex_face_adjacency
from foldframe.geometry.spatial_grid import build_grid, element_boxes, grid_cell_size, point_box_pairs
from foldframe.geometry.triangles import point, point_triangle_closest, point_triangle_sq_distance

if TYPE_CHECKING:
    from foldframe.core.state import State

__all__ = ["ContactParams", "Contact", "vertex_triangle_pairs"]

_TOUCH = 1e-12  # relative distance below which a pair has no direction (n): none, or +N on the outer side
ANY, MIRROR, REVERSE = 0, 1, 2  # how add_contact_forces turns a push toward a triangle's inner side


class ContactParams(Params):
    stiffness: float = param(1.0, "force/mm", "penalty stiffness k of each vertex-triangle contact pair", ge=0)
    distance: float = param(0.3, "spacings", "contact distance delta below which walls repel, in spacings a "
                            "(spacing; default the mean initial edge length)", gt=0)
    skin: float = param(0.3, "spacings", "extra distance of the pair list, in spacings a; rebuilt when a vertex "
                        "has drifted skin/2", gt=0)
    spacing: float | None = param(None, "mm", "the length a of distance and skin; None: the surface's mean "
                                  "initial edge length", gt=0)
    side: Literal["any", "outer"] = param("any", "", "push along (x - c)/r ('any'), or turned toward the "
                                          "triangle's outer side when the vertex is on its inner side ('outer')")
    reflection: Literal["mirror", "reverse"] = param("mirror", "", "with side = 'outer': the push mirrored in the "
                                                     "triangle's plane, or reversed")
    exclude: Literal["touching", "own"] = param("touching", "", "pairs left out: the triangles touching every "
                                                "triangle at the vertex ('touching'), or only its own ('own')")


@njit(cache=True)
def max_drift_sq(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Largest squared distance (mm^2) of a vertex from its reference position (rows of ``x_ref``)."""
    m = 0.0
    for i in range(x_ref.shape[0]):
        d0, d1, d2 = x[i, 0] - x_ref[i, 0], x[i, 1] - x_ref[i, 1], x[i, 2] - x_ref[i, 2]
        m = max(m, d0 * d0 + d1 * d1 + d2 * d2)
    return m


@njit(cache=True)
def _within_kernel(x, faces, cand, limit2, keep) -> np.int64:
    """Keep the (vertex, face) candidates closer than sqrt(limit2); returns how many."""
    n = 0
    for k in range(cand.shape[0]):
        v, t = cand[k, 0], cand[k, 1]
        d2 = point_triangle_sq_distance(point(x, v), point(x, faces[t, 0]), point(x, faces[t, 1]),
                                        point(x, faces[t, 2]))
        if d2 < limit2:
            keep[n, 0] = v
            keep[n, 1] = t
            n += 1
    return n


def vertex_triangle_pairs(x: np.ndarray, faces: np.ndarray, edges: np.ndarray, distance: float) -> np.ndarray:
    """Every (vertex, face) pair closer than ``distance`` mm whose face does not contain the vertex.

    x : (n_s, 3) float64 mm, the surface's vertices; faces (m, 3), edges (e, 2) int64.  A triangle
    closer than ``distance`` to a point has its bounding box, inflated by ``distance``, around the
    point, so the grid query misses none.  Returns (k, 2) int64 rows ``(vertex, face)``.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    lo, hi = element_boxes(x, faces, distance)
    candidates = point_box_pairs(build_grid(lo, hi, grid_cell_size(x, edges, distance)), x, faces)
    keep = np.empty_like(candidates)
    return keep[:int(_within_kernel(x, faces, candidates, float(distance) ** 2, keep))]


@njit(cache=True, inline="always")
def _outer_side(x, a, b, c, n0, n1, n2, turn):
    """``n`` turned toward the outer side of triangle ``abc`` if it points to its inner side: mirrored
    in its plane (``turn = MIRROR``) or reversed (``REVERSE``); ``n = 0`` (a node on it): the unit
    outward normal."""
    u0, u1, u2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    w0, w1, w2 = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
    m0, m1, m2 = u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0  # outward: abc counter-clockwise
    mm = m0 * m0 + m1 * m1 + m2 * m2
    if mm == 0.0:
        return n0, n1, n2
    if n0 == 0.0 and n1 == 0.0 and n2 == 0.0:
        s = 1.0 / math.sqrt(mm)
        return s * m0, s * m1, s * m2
    along = n0 * m0 + n1 * m1 + n2 * m2
    if along >= 0.0:
        return n0, n1, n2
    if turn == REVERSE:
        return -n0, -n1, -n2
    s = 2.0 * along / mm
    return n0 - s * m0, n1 - s * m1, n2 - s * m2


@njit(cache=True)
def _contact(x, faces, vt, delta, pair, touching=False):
    """(r, weights, unit normal) of pair ``pair`` if in contact, else r = -1; a pair closer than
    ``_TOUCH delta`` counts (with a zero normal) only if ``touching``."""
    v, t = vt[pair, 0], vt[pair, 1]
    a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
    d2, wa, wb, wc = point_triangle_closest(point(x, v), point(x, a), point(x, b), point(x, c))
    r = math.sqrt(d2)
    if r >= delta or (r <= _TOUCH * delta and not touching):
        return -1.0, wa, wb, wc, 0.0, 0.0, 0.0
    if r <= _TOUCH * delta:
        return r, wa, wb, wc, 0.0, 0.0, 0.0
    n0 = (x[v, 0] - wa * x[a, 0] - wb * x[b, 0] - wc * x[c, 0]) / r
    n1 = (x[v, 1] - wa * x[a, 1] - wb * x[b, 1] - wc * x[c, 1]) / r
    n2 = (x[v, 2] - wa * x[a, 2] - wb * x[b, 2] - wc * x[c, 2]) / r
    return r, wa, wb, wc, n0, n1, n2


@njit(cache=True)
def add_contact_forces(x, faces, vt, k, delta, f, turn=ANY) -> int:
    """Add the contact forces of the pairs ``vt`` ((m, 2) vertex, face) into ``f`` (n, 3); returns #contacts.

    x, f : (n, 3) float64 (mm, force), n at least the largest index in ``vt`` and ``faces``;
    ``turn``: ``ANY`` (push along ``n``), ``MIRROR`` or ``REVERSE`` (``side = "outer"`` with that
    ``reflection``, the module's docstring).
    """
    n_contacts = 0
    for pair in range(vt.shape[0]):
        r, wa, wb, wc, n0, n1, n2 = _contact(x, faces, vt, delta, pair, turn != ANY)
        if r < 0.0:
            continue
        n_contacts += 1
        mag = k * (delta - r)
        v, t = vt[pair, 0], vt[pair, 1]
        if turn != ANY:
            n0, n1, n2 = _outer_side(x, faces[t, 0], faces[t, 1], faces[t, 2], n0, n1, n2, turn)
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
        self._n_surface = surface.n_vertices
        x = self._surface_positions(state)
        a = surface.mean_edge_length(x) if p.spacing is None else p.spacing
        self.contact_distance = p.distance * a
        self.skin_distance = p.skin * a
        self._faces, self._edges, self._edge_faces = surface.faces, surface.edges, surface.edge_faces
        self._vf_ptr, self._vf_idx = vertex_face_adjacency(surface.faces, surface.n_vertices)
        self._x_ref = np.array(x, dtype=np.float64)
        self._turn = ANY if p.side == "any" else MIRROR if p.reflection == "mirror" else REVERSE
        self.n_rebuilds = 0
        self.n_contacts = 0
        self._rebuild(x)

    def _surface_positions(self, state: "State") -> np.ndarray:
        """The surface's rows of ``state.position``, (n_s, 3) float64 mm: a view, all of it in a surface scene."""
        return state.position[:self._n_surface]

    def _rebuild(self, x: np.ndarray) -> None:
        limit = self.contact_distance + self.skin_distance
        if self.params.exclude == "own":
            self._vt = vertex_triangle_pairs(x, self._faces, self._edges, limit)
        else:
            self._vt = near_pairs(x, self._faces, self._edges, self._edge_faces, self._vf_ptr, self._vf_idx,
                                  limit, edge_pairs=False).vt
        self._x_ref[:] = x
        self.n_rebuilds += 1

    def _pairs(self, state: "State") -> np.ndarray:
        x = self._surface_positions(state)
        if max_drift_sq(x, self._x_ref) > (0.5 * self.skin_distance) ** 2 and not near_list_is_complete(
                *affine_drift(x, x, self._x_ref), self.contact_distance, self.skin_distance):
            self._rebuild(x)
        return self._vt

    @property
    def n_near_pairs(self) -> int:
        return len(self._vt)

    def add_force(self, state: "State") -> None:
        vt = self._pairs(state)
        if len(vt):
            self.n_contacts = add_contact_forces(state.position, self._faces, vt, self.params.stiffness,
                                                 self.contact_distance, state.force, self._turn)
        else:
            self.n_contacts = 0

    def add_stiffness(self, state: "State", out: np.ndarray) -> None:
        vt = self._pairs(state)
        if len(vt):
            add_contact_stiffness(state.position, self._faces, vt, self.params.stiffness, self.contact_distance,
                                  out)

    def energy(self, state: "State") -> float | None:
        """``sum k (delta - r)^2 / 2`` (force*mm); None with ``side = "outer"``, whose turned push has no potential."""
        if self.params.side == "outer":
            return None
        vt = self._pairs(state)
        return float(contact_energy(state.position, self._faces, vt, self.params.stiffness,
                                    self.contact_distance)) if len(vt) else 0.0

    def report(self, state: "State") -> dict[str, float]:
        return {"contact_pairs": float(self.n_contacts)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Contact]
