"""The `self-intersection` constraint: the surface never crosses itself, and keeps a gap.

Guarantee
---------
Call two triangles *disjoint* when they share no vertex.  If at ``x_old``

(I1) no two disjoint triangles intersect, and
(I2) every vertex-triangle and edge-edge pair lying on two disjoint triangles is at
     least its threshold apart (``min_separation`` d, or less for pairs that were
     already closer at setup, see below),

then after :meth:`SelfIntersection.restrict` the same holds at ``x_new``.

Why nothing can pass through anything in one step
-------------------------------------------------
Every vertex moves by less than half its pairs' threshold: the move is capped at
``max_move * d`` (``max_move < 1/2``).  Backing off (below) only shortens moves
along themselves.  A point of a triangle moves by a convex combination of its
corners' moves, so by less than ``d/2`` too, and the distance between two disjoint
triangles, a 1-Lipschitz function of each point's position, changes along the
straight-line motion from ``x_old`` to ``x_new`` by less than ``d``.  By (I2) it starts
at ``>= d`` (for non-intersecting triangles the distance is the smallest of their
vertex-triangle and edge-edge distances), so it stays positive all along: no
crossing can start, and (I1) holds at ``x_new`` whatever the back-off does.

Keeping the gap (I2)
--------------------
After the cap, the near pairs (below) are measured at ``x_new``.  The four vertices of
every pair closer than its threshold have their move cut: at least halved, and cut to
the secant estimate of where the pair's distance crosses its threshold (between its
``x_old`` and current distances, less 5%) when that is smaller, so a vertex pressing on
a wall it already touches is withdrawn in one round instead of ``halvings``.  After
``halvings`` cuts a vertex is withdrawn (stays at ``x_old``).  Repeat until no pair
violates; only pairs with a vertex moved in the previous round are measured again.
Every round cuts at least one vertex that has not withdrawn yet (a pair whose four
vertices all withdrew is at its ``x_old`` distance, which satisfies I2), so the loop
ends after at most ``(halvings + 1) n`` rounds; in practice a few.  After
``max_rounds`` the whole step is withdrawn (``x_new = x_old``), valid by assumption.
Distances are compared in float64: pairs pressed together settle at their threshold
from above, and the gap holds to within rounding (about 1e-15 relative); the one-step
argument has a 10% margin for that.

Working only where the surface is near itself
---------------------------------------------
The near pairs are a Verlet list.  Invariant (L): the list holds exactly the pairs (on
disjoint triangles) closer than ``D = d + skin`` at *reference* positions ``x_ref``, one
per vertex (:func:`foldframe.geometry.spatial_grid.near_pairs` would give the same list at ``x_ref``).
``x_ref`` need not be a configuration the surface ever had: each vertex's reference is
reset on its own (below).  With an affine map ``phi(x) = cy + A (x - cr)`` whose smallest
singular value is ``stretch`` and every vertex within ``rho`` of ``phi(x_ref)`` at ``x_old`` and
at the capped ``x_new`` (hence at every position between, a ball being convex), a pair off
the list is at least ``stretch D - 2 rho`` apart (``phi`` shrinks no distance by more than
``stretch``; a point of a triangle or edge is off by a convex combination of its corners'
offsets).  So while ``rho <= (stretch D - d) / 2`` every pair closer than d, at any
position the back-off tries, is on the list.  The cap kernel measures each step's
largest offset from the cached ``phi`` (the identity after a rebuild: then the bound is the
plain ``skin/2`` drift); only beyond the bound is ``phi`` fitted again by least squares to
``x_old`` (:func:`foldframe.geometry.spatial_grid.affine_fit`): a growing surface drifts a lot but
mostly by (anisotropic) scaling, which brings nothing closer than its smallest stretch
says.  A step with nothing near costs one pass over the vertices (cap and drift) and no
narrow-phase pair.  Python cost per step does not depend on the mesh size.

Local updates
-------------
When the refitted ``phi`` still leaves some vertices beyond the bound ``t = (stretch D - d)/2``
(a sulcus deepening, a pole drifting: non-affine and local), only those vertices and the
ones beyond ``hot_fraction t`` (which would cross a few steps later) are *re-referenced*:
``x_ref[i] = phi^-1(x_old[i])``, which puts them at offset 0 at ``x_old`` and at most the step
cap at ``x_new``.  A pair's distance at ``x_ref`` changed only if it holds a re-referenced
vertex, so (L) is restored by dropping the listed pairs holding one and adding those
closer than D at the new ``x_ref``: every such pair lies on two vertex-disjoint triangles
closer than D, one of which holds a re-referenced vertex; those triangles' boxes (at
``x_ref``, inflated by D/2) are queried against a grid of all triangles' boxes built at
``x_grid`` (a past ``x_ref``) inflated by ``D/2 + grid_slack D``, which contains the
``x_ref`` box inflated by D/2 as long as no reference has moved more than ``grid_slack D``
from ``x_grid`` (tracked; beyond it the grid, not the list, is built again at ``x_ref``);
the vertex-triangle and edge-edge pairs on the found triangle pairs that hold a
re-referenced vertex are measured at ``x_ref``, exactly as a rebuild measures them.  After
the update every vertex is within ``t`` of ``phi(x_ref)`` (the others were within
``hot_fraction t``, the re-referenced ones within the cap, which is required to be below
``t``, and measured), so the list is complete for the step by the bound above.  The
whole list is rebuilt at ``x_old`` (``x_ref = x_old``, ``phi`` the identity) instead when more
than ``full_rebuild_fraction`` of the vertices drifted, or when the fit is degenerate or
its stretch so small that ``t`` would not exceed the cap (``skin >= 2 max_move d``
makes the capped step fit after a rebuild).  A local update costs the re-referenced
vertices' triangles' grid queries and pair measurements plus a few numpy passes over
the list; the fraction 0.15 is where its measured cost (in the paper run about 34 ms for
1,000 re-referenced vertices of 10,242, about 7x a rebuild's 5 us per vertex) reaches a
rebuild's (docs/speed.md).

Pairs already closer than d at setup
------------------------------------
A start may hold pairs of disjoint triangles closer than d (short edges: a vertex is
within one short edge of the triangles at its neighbour; touching sulcal walls in an
imported surface).  Refusing such a start would refuse good meshes, and forcing them
apart would move the start.  Instead each such pair keeps ``close_start_fraction``
of its setup distance ``s`` as its own threshold, and the vertices of every triangle
holding it move by at most ``max_move`` times that threshold per step, so the
one-step argument above holds for it too.  Those vertices move slowly (a pair at
``s = 0.01 h`` lets its vertices move ``0.00225 h`` per step at the defaults); a start
whose triangles intersect (or touch) is refused with a :class:`ConstraintError`
naming the first pair.

Defaults
--------
* ``min_separation = 0.1`` mean initial edge lengths h.  On a regular mesh the nearest
  pair on vertex-disjoint triangles is about 0.87 h apart (0.5-0.8 h on an icosphere),
  so a smooth start has no close pairs; the step cap it implies, 0.045 h, is tens of
  times the per-step motion of the paper's regime (area x1.28 over 4,000 steps moves
  a vertex about 0.001 h per step); it is 10^13 times the float64 rounding band of the
  checker; and walls 0.1 h apart look closed at mesh resolution.  A larger value keeps
  sulci visibly open and slows fast motion; a smaller one tightens the cap.
* ``skin = 0.3`` h: the list distance, 0.4 h, stays below the gaps of a smooth mesh
  (the list is empty on icospheres of 10k-160k vertices), and walls approaching at the
  cap speed re-reference them only every third step.
* ``max_move = 0.45``: the one-step argument needs < 1/2; the rest is margin.
* ``halvings = 4``, ``close_start_fraction = 0.5``, ``max_rounds = 200``: the loop's
  safety nets; measured rounds per step are 1 with nothing near and 4-6 with a whole
  groove pressing shut at the cap speed.

Costs
-----
Nothing near: one pass over the vertices, about 7-10 ns per vertex per step.  A list
rebuild costs about 5-6 us per vertex (two grids, vertex-triangle and edge-edge
queries, exact distances); a local update costs in proportion to the re-referenced
vertices, plus a rebuild of the triangle grid alone now and then (grid_slack).  Walls pressing: the first round measures every listed
pair (about 50 ns each), later rounds only the pairs of moved vertices.

Interplay with other constraints
--------------------------------
The guarantee needs ``x_old`` to satisfy (I1)-(I2).  A constraint that runs after this
one and only shortens moves along themselves (the skull's back-off) keeps (I1) but
may bring a pair closer than d; list this constraint last.  The back-off moves
vertices towards ``x_old`` without looking at the mask; ``x_old`` is free and most
positions between are, but a thin mask feature between them is not checked.

Non-finite proposals are passed through untouched so the run's blow-up detector
reports them.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from pydantic import model_validator

from foldframe.plugin import Constraint, ConstraintError, Params, hookimpl, param
from foldframe.geometry.intersections import find_self_intersections
from foldframe.geometry.near_pairs import NearPairs, affine_fit, near_pairs, vertex_face_adjacency
from foldframe.geometry.spatial_grid import box_query_pairs, build_grid, element_boxes, grid_cell_size
from foldframe.geometry.triangles import point, point_triangle_sq_distance, segment_segment_sq_distance

if TYPE_CHECKING:
    from foldframe.core.state import State

__all__ = ["SelfIntersectionParams", "SelfIntersection"]


class SelfIntersectionParams(Params):
    min_separation: float = param(
        0.1, "edge lengths",
        "smallest gap kept between vertex-disjoint parts of the surface, in mean initial edge lengths; "
        "vertices move at most max_move times this per step", gt=0, le=1)
    skin: float = param(
        0.3, "edge lengths",
        "extra distance of the near-pair list; it is rebuilt when a vertex has drifted skin/2 since the last "
        "build (at least 2 max_move min_separation)", gt=0)
    max_move: float = param(
        0.45, "min separations",
        "largest move of a vertex in one step, as a fraction of min_separation; below 1/2 nothing can pass "
        "through anything within one step", gt=0, lt=0.5)
    halvings: int = param(4, "", "times a violating vertex's move is cut (by half or more) before it stays "
                          "where it was", ge=0, le=30)
    close_start_fraction: float = param(
        0.5, "", "a pair already closer than min_separation at setup keeps this fraction of its setup distance",
        gt=0, lt=1)
    max_rounds: int = param(200, "", "back-off rounds in one step after which the whole step is withdrawn", ge=1)

    @model_validator(mode="after")
    def _skin_covers_one_step(self) -> "SelfIntersectionParams":
        if self.skin < 2.0 * self.max_move * self.min_separation:
            raise ValueError(f"skin = {self.skin} edge lengths is below 2 max_move min_separation = "
                             f"{2.0 * self.max_move * self.min_separation:g}: one capped step would not fit")
        return self


# --------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------


@njit(cache=True)
def _affine_offset2(x, i, x_ref, cy, cr, a) -> float:
    """Squared distance (mm^2) of ``x[i]`` from its reference's affine image ``cy + a (x_ref[i] - cr)``."""
    r0 = x_ref[i, 0] - cr[0]
    r1 = x_ref[i, 1] - cr[1]
    r2 = x_ref[i, 2] - cr[2]
    out = 0.0
    for k in range(3):
        e = x[i, k] - cy[k] - (a[k, 0] * r0 + a[k, 1] * r1 + a[k, 2] * r2)
        out += e * e
    return out


@njit(cache=True)
def cap_moves_kernel(x_old, x_new, limit, x_ref, cy, cr, a, restricted, changed, step_id):
    """Cap each move ``x_new[i] - x_old[i]`` at ``limit[i]`` mm (in place); measure the drift from the
    affine image ``cy + a (x_ref - cr)`` of the reference (the identity right after a rebuild).

    x_old, x_new, x_ref : (n, 3) float64 mm; limit : (n,) float64 mm; cy, cr : (3,) mm, a : (3, 3);
    restricted : (n,) bool; changed : (n,) int64 stamps (``changed[i] = step_id`` marks a vertex this
    plugin moved).  Returns (number of capped vertices, largest squared distance of x_old or x_new
    from the image).
    """
    n_capped = 0
    drift2 = 0.0
    for i in range(x_old.shape[0]):
        d0 = x_new[i, 0] - x_old[i, 0]
        d1 = x_new[i, 1] - x_old[i, 1]
        d2 = x_new[i, 2] - x_old[i, 2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        lim = limit[i]
        if dd > lim * lim:
            s = lim / np.sqrt(dd)
            x_new[i, 0] = x_old[i, 0] + s * d0
            x_new[i, 1] = x_old[i, 1] + s * d1
            x_new[i, 2] = x_old[i, 2] + s * d2
            restricted[i] = True
            changed[i] = step_id
            n_capped += 1
        drift2 = max(drift2, _affine_offset2(x_old, i, x_ref, cy, cr, a), _affine_offset2(x_new, i, x_ref, cy, cr, a))
    return n_capped, drift2


@njit(cache=True)
def drifted_vertices_kernel(x_old, x_new, x_ref, cy, cr, a, hot2, out):
    """Vertices whose x_old or x_new is more than ``sqrt(hot2)`` mm from its reference's affine image.

    Writes them to ``out`` (n,) int64; returns (their number, largest squared offset of any vertex).
    """
    n = 0
    worst = 0.0
    for i in range(x_old.shape[0]):
        r = max(_affine_offset2(x_old, i, x_ref, cy, cr, a), _affine_offset2(x_new, i, x_ref, cy, cr, a))
        worst = max(worst, r)
        if r > hot2:
            out[n] = i
            n += 1
    return n, worst


@njit(cache=True)
def rereference_kernel(x_old, x_new, x_ref, x_grid, hot, cy, cr, a, a_inv, is_hot):
    """Move the reference of vertices ``hot`` to the preimage of x_old: ``x_ref = cr + a_inv (x_old - cy)``.

    Marks them in ``is_hot`` (n,) bool.  Returns (largest squared offset of their x_old or x_new from
    the new image, largest squared distance of their new reference from ``x_grid``).
    """
    worst = 0.0
    shift = 0.0
    for m in range(hot.shape[0]):
        i = hot[m]
        is_hot[i] = True
        e0 = x_old[i, 0] - cy[0]
        e1 = x_old[i, 1] - cy[1]
        e2 = x_old[i, 2] - cy[2]
        for k in range(3):
            x_ref[i, k] = cr[k] + a_inv[k, 0] * e0 + a_inv[k, 1] * e1 + a_inv[k, 2] * e2
        worst = max(worst, _affine_offset2(x_old, i, x_ref, cy, cr, a), _affine_offset2(x_new, i, x_ref, cy, cr, a))
        g = 0.0
        for k in range(3):
            g += (x_ref[i, k] - x_grid[i, k]) ** 2
        shift = max(shift, g)
    return worst, shift


@njit(cache=True)
def faces_at_vertices_kernel(vf_ptr, vf_idx, vertices, face_stamp, stamp_id, out) -> np.int64:
    """The faces holding any of ``vertices``, each once (``face_stamp`` (m,) int64 with ``stamp_id``)."""
    n = 0
    for m in range(vertices.shape[0]):
        v = vertices[m]
        for j in range(vf_ptr[v], vf_ptr[v + 1]):
            f = vf_idx[j]
            if face_stamp[f] != stamp_id:
                face_stamp[f] = stamp_id
                out[n] = f
                n += 1
    return n


@njit(cache=True)
def _elements_gap_sq(x, elems_a, a, elems_b, b) -> float:
    """Squared gap (mm^2) between the bounding boxes of element ``a`` and element ``b`` at ``x``."""
    gap2 = 0.0
    for axis in range(3):
        lo1 = hi1 = x[elems_a[a, 0], axis]
        for c in range(1, elems_a.shape[1]):
            lo1 = min(lo1, x[elems_a[a, c], axis])
            hi1 = max(hi1, x[elems_a[a, c], axis])
        lo2 = hi2 = x[elems_b[b, 0], axis]
        for c in range(1, elems_b.shape[1]):
            lo2 = min(lo2, x[elems_b[b, c], axis])
            hi2 = max(hi2, x[elems_b[b, c], axis])
        g = max(lo2 - hi1, lo1 - hi2)
        if g > 0.0:
            gap2 += g * g
    return gap2


@njit(cache=True)
def _point_box_gap_sq(x, v, faces, t) -> float:
    """Squared gap (mm^2) between vertex ``v`` and the bounding box of face ``t`` at ``x``."""
    gap2 = 0.0
    for axis in range(3):
        lo = min(x[faces[t, 0], axis], x[faces[t, 1], axis], x[faces[t, 2], axis])
        hi = max(x[faces[t, 0], axis], x[faces[t, 1], axis], x[faces[t, 2], axis])
        g = max(lo - x[v, axis], x[v, axis] - hi)
        if g > 0.0:
            gap2 += g * g
    return gap2


@njit(cache=True)
def local_pairs_kernel(x, faces, face_edges, edges, tri_pairs, is_hot, limit2, vt, vt_d, ee, ee_d):
    """Vertex-triangle and edge-edge pairs on the vertex-disjoint triangle pairs ``tri_pairs`` that hold
    a vertex of ``is_hot`` and are closer than ``sqrt(limit2)`` mm at ``x`` (duplicates possible).

    vt rows ``(vertex, face)``, ee rows ``(edge a, edge b)``, ``a < b``, with their distances; the
    distances are computed with the same arguments as :func:`foldframe.geometry.spatial_grid.near_pairs`.
    Output room: 6 vt and 9 ee rows per triangle pair.  Returns (n_vt, n_ee).
    """
    n_vt = 0
    n_ee = 0
    for k in range(tri_pairs.shape[0]):
        if _elements_gap_sq(x, faces, tri_pairs[k, 0], faces, tri_pairs[k, 1]) >= limit2:
            continue  # the grid's boxes are loose (slack); the triangles' own boxes at x are apart
        for side in range(2):
            s = tri_pairs[k, side]
            t = tri_pairs[k, 1 - side]
            t_hot = is_hot[faces[t, 0]] or is_hot[faces[t, 1]] or is_hot[faces[t, 2]]
            for c in range(3):
                v = faces[s, c]
                if not (t_hot or is_hot[v]):
                    continue
                if _point_box_gap_sq(x, v, faces, t) >= limit2:
                    continue
                d2 = point_triangle_sq_distance(point(x, v), point(x, faces[t, 0]), point(x, faces[t, 1]),
                                                point(x, faces[t, 2]))
                if d2 < limit2:
                    vt[n_vt, 0] = v
                    vt[n_vt, 1] = t
                    vt_d[n_vt] = np.sqrt(d2)
                    n_vt += 1
        s = tri_pairs[k, 0]
        t = tri_pairs[k, 1]
        for i in range(3):
            for j in range(3):
                ea = face_edges[s, i]
                eb = face_edges[t, j]
                a, b = min(ea, eb), max(ea, eb)
                if not (is_hot[edges[a, 0]] or is_hot[edges[a, 1]] or is_hot[edges[b, 0]] or is_hot[edges[b, 1]]):
                    continue
                if _elements_gap_sq(x, edges, a, edges, b) >= limit2:
                    continue
                d2 = segment_segment_sq_distance(point(x, edges[a, 0]), point(x, edges[a, 1]),
                                                 point(x, edges[b, 0]), point(x, edges[b, 1]))
                if d2 < limit2:
                    ee[n_ee, 0] = a
                    ee[n_ee, 1] = b
                    ee_d[n_ee] = np.sqrt(d2)
                    n_ee += 1
    return n_vt, n_ee


@njit(cache=True)
def _pair_sq_distance(x, quads, n_vt, k) -> float:
    """Squared distance (mm^2) of near pair ``k``: vertex-triangle for ``k < n_vt``, else edge-edge."""
    a, b, c, d = quads[k, 0], quads[k, 1], quads[k, 2], quads[k, 3]
    if k < n_vt:
        return point_triangle_sq_distance(point(x, a), point(x, b), point(x, c), point(x, d))
    return segment_segment_sq_distance(point(x, a), point(x, b), point(x, c), point(x, d))


@njit(cache=True)
def _box_gap_sq(x, quads, n_vt, k) -> float:
    """Squared gap (mm^2) between the bounding boxes of pair ``k``'s two parts: a cheap lower bound."""
    a, b, c, d = quads[k, 0], quads[k, 1], quads[k, 2], quads[k, 3]
    gap2 = 0.0
    for axis in range(3):
        if k < n_vt:
            lo1 = hi1 = x[a, axis]
            lo2 = min(x[b, axis], x[c, axis], x[d, axis])
            hi2 = max(x[b, axis], x[c, axis], x[d, axis])
        else:
            lo1, hi1 = min(x[a, axis], x[b, axis]), max(x[a, axis], x[b, axis])
            lo2, hi2 = min(x[c, axis], x[d, axis]), max(x[c, axis], x[d, axis])
        g = max(lo2 - hi1, lo1 - hi2)
        if g > 0.0:
            gap2 += g * g
    return gap2


@njit(cache=True)
def _violation_sq_distance(x, quads, n_vt, min2, k) -> float:
    """Squared distance of pair ``k`` if it is below its threshold, else ``min2[k]`` (cheap box test first)."""
    if _box_gap_sq(x, quads, n_vt, k) >= min2[k]:
        return min2[k]
    return _pair_sq_distance(x, quads, n_vt, k)


@njit(cache=True)
def _secant_factor(d_now2: float, d_old2: float, min2: float) -> float:
    """Fraction of the pair's current moves at which its distance reaches the threshold, if linear.

    ``x_old`` (fraction 0) is at ``sqrt(d_old2)`` >= threshold, the current positions (fraction 1)
    at ``sqrt(d_now2)`` < threshold; a pair already at its threshold at x_old gets 0 (withdraw).
    Shrunk by 5% so the estimate errs towards safety.
    """
    d_old = np.sqrt(d_old2)
    gap = d_old - np.sqrt(min2)
    if gap <= 0.0:
        return 0.0
    return 0.95 * gap / (d_old - np.sqrt(d_now2))


@njit(cache=True)
def _mark_pair(x, x_old, quads, n_vt, min2, k, d2, factor, stamp, stamp_id, marked, n) -> int:
    """Mark the four vertices of violating pair ``k`` (once per round) and lower their back-off factors."""
    lam = _secant_factor(d2, _pair_sq_distance(x_old, quads, n_vt, k), min2[k])
    for c in range(4):
        i = quads[k, c]
        if stamp[i] != stamp_id:
            stamp[i] = stamp_id
            factor[i] = 0.5
            marked[n] = i
            n += 1
        if lam < factor[i]:
            factor[i] = lam
    return n


@njit(cache=True)
def mark_violations_kernel(x, x_old, quads, n_vt, min2, factor, stamp, stamp_id, marked):
    """Measure every near pair at ``x``; mark the vertices of those closer than their thresholds.

    quads : (k, 4) int64 near pairs, rows ``(v, a, b, c)`` (vertex, triangle corners) for the
    first ``n_vt`` and ``(p, q, r, s)`` (edge pq, edge rs) after; min2 : (k,) squared thresholds
    mm^2.  Each marked vertex appears once in ``marked`` (``stamp`` (n,) with ``stamp_id``) and
    gets ``factor[i]``: 1/2, or less where a violating pair's secant estimate says so.
    Returns the number of marked vertices.
    """
    n = 0
    for k in range(quads.shape[0]):
        d2 = _violation_sq_distance(x, quads, n_vt, min2, k)
        if d2 < min2[k]:
            n = _mark_pair(x, x_old, quads, n_vt, min2, k, d2, factor, stamp, stamp_id, marked, n)
    return n


@njit(cache=True)
def mark_violations_near_kernel(x, x_old, quads, n_vt, min2, pair_ptr, pair_idx, moved, n_moved, pair_stamp,
                                factor, stamp, stamp_id, marked):
    """As :func:`mark_violations_kernel`, measuring only the pairs of the vertices ``moved[:n_moved]``.

    pair_ptr, pair_idx : CSR vertex -> near pairs; pair_stamp (k,) int64 measures each pair once
    (with ``stamp_id``).  Pairs without a moved vertex kept their distances, which were fine.
    Returns (number of marked vertices, number of pairs measured).
    """
    n = 0
    n_measured = 0
    for m in range(n_moved):
        v = moved[m]
        for j in range(pair_ptr[v], pair_ptr[v + 1]):
            k = pair_idx[j]
            if pair_stamp[k] == stamp_id:
                continue
            pair_stamp[k] = stamp_id
            n_measured += 1
            d2 = _violation_sq_distance(x, quads, n_vt, min2, k)
            if d2 < min2[k]:
                n = _mark_pair(x, x_old, quads, n_vt, min2, k, d2, factor, stamp, stamp_id, marked, n)
    return n, n_measured


@njit(cache=True)
def back_off_kernel(x_old, x_new, move, scale, level, marked, n_marked, factor, halvings, touched, n_touched,
                    restricted, changed, step_id, moved):
    """Scale the move of each marked vertex by its ``factor`` (<= 1/2), in place; withdraw it after
    ``halvings`` such cuts.

    move (n, 3): the capped move, saved on a vertex's first back-off in this step; scale (n,) the
    fraction of it taken, level (n,) int64 cuts so far (both reset by the caller for
    ``touched[:n_touched]``).  Vertices whose position changed are listed in ``moved``.
    Returns (n_touched, number moved, number newly changed in this step).
    """
    newly = 0
    n_moved = 0
    for k in range(n_marked):
        i = marked[k]
        if level[i] == 0:
            for c in range(3):
                move[i, c] = x_new[i, c] - x_old[i, c]
            touched[n_touched] = i
            n_touched += 1
        level[i] += 1
        if scale[i] == 0.0 or (move[i, 0] == 0.0 and move[i, 1] == 0.0 and move[i, 2] == 0.0):
            continue  # already withdrawn, or never moved
        scale[i] = scale[i] * factor[i] if level[i] <= halvings else 0.0
        for c in range(3):
            x_new[i, c] = x_old[i, c] + scale[i] * move[i, c]
        moved[n_moved] = i
        n_moved += 1
        restricted[i] = True
        if changed[i] != step_id:
            changed[i] = step_id
            newly += 1
    return n_touched, n_moved, newly


@njit(cache=True)
def _withdraw_all_kernel(x_old, x_new, restricted, changed, step_id):
    """Set every moved vertex back to ``x_old`` (the last resort); returns how many were newly changed."""
    newly = 0
    for i in range(x_old.shape[0]):
        if x_new[i, 0] != x_old[i, 0] or x_new[i, 1] != x_old[i, 1] or x_new[i, 2] != x_old[i, 2]:
            x_new[i, 0] = x_old[i, 0]
            x_new[i, 1] = x_old[i, 1]
            x_new[i, 2] = x_old[i, 2]
            restricted[i] = True
            if changed[i] != step_id:
                changed[i] = step_id
                newly += 1
    return newly


@njit(cache=True)
def _lower_face_limits(faces, f, value, limit):
    for c in range(3):
        if limit[faces[f, c]] > value:
            limit[faces[f, c]] = value


@njit(cache=True)
def close_start_limits_kernel(faces, edge_faces, vf_ptr, vf_idx, vt, vt_cap, ee, ee_cap, limit):
    """Lower ``limit`` (n,) mm to ``*_cap`` on the vertices of every triangle holding a close pair."""
    for k in range(vt.shape[0]):
        v = vt[k, 0]
        for i in range(vf_ptr[v], vf_ptr[v + 1]):
            _lower_face_limits(faces, vf_idx[i], vt_cap[k], limit)
        _lower_face_limits(faces, vt[k, 1], vt_cap[k], limit)
    for k in range(ee.shape[0]):
        for side in range(2):
            for j in range(2):
                _lower_face_limits(faces, edge_faces[ee[k, side], j], ee_cap[k], limit)


# --------------------------------------------------------------------------
# the plugin
# --------------------------------------------------------------------------


def _vertex_pairs(quads: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR vertex -> near pairs holding it: pairs of vertex ``i`` are ``idx[ptr[i]:ptr[i + 1]]``."""
    flat = quads.ravel()
    idx = (np.argsort(flat, kind="stable") // 4).astype(np.int64)
    ptr = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=n_vertices))]).astype(np.int64)
    return ptr, idx


def _pair_keys(pairs: np.ndarray, stride: int) -> np.ndarray:
    return pairs[:, 0] * np.int64(stride) + pairs[:, 1]


def _thresholds(keys: np.ndarray, close_keys: np.ndarray, close_min: np.ndarray, default: float) -> np.ndarray:
    """Per-pair thresholds (mm): ``default``, or the pair's own one if it was close at setup."""
    out = np.full(len(keys), default)
    if len(close_keys) and len(keys):
        idx = np.minimum(np.searchsorted(close_keys, keys), len(close_keys) - 1)
        hit = close_keys[idx] == keys
        out[hit] = close_min[idx[hit]]
    return out


_IDENTITY = np.eye(3)
_ORIGIN = np.zeros(3)


class SelfIntersection(Constraint):
    """No move may make the surface cross itself; vertex-disjoint parts keep ``min_separation`` apart.

    See the module docstring for the guarantee and the argument.  Counters for tests and
    reports: ``n_near_pairs`` (current list), ``n_rebuilds`` (whole-list rebuilds, the one at
    setup included), ``n_local_updates``, ``n_pair_tests`` (narrow-phase pair evaluations,
    cumulative), ``n_rounds`` (back-off rounds, cumulative), ``n_withdrawn_steps``; ``stats``
    holds these and the finer ones (``affine_fits``, ``local_vertices`` re-referenced in local
    updates, ``grid_builds`` of the local-update grid, and why full rebuilds happened).
    """

    name = "self-intersection"
    Params = SelfIntersectionParams
    reads = ("position",)
    writes = ("position", "restricted")

    full_rebuild_fraction: float = 0.15
    """A drift past the bound on more than this fraction of the vertices rebuilds the whole list
    (module docstring, "Local updates")."""
    hot_fraction: float = 0.5
    """Vertices whose offset from the affine image exceeds this fraction of the allowed offset are
    re-referenced with the ones past it (hysteresis: they would cross it a few steps later)."""
    grid_slack: float = 0.25
    """How far (in list distances d + skin) a vertex's reference may move from where the local
    grid was built before the grid is built again."""

    # -- setup ---------------------------------------------------------------------------
    def setup(self, state: "State") -> None:
        p: SelfIntersectionParams = self.params
        surface = state.surface
        x = np.ascontiguousarray(state.position, dtype=np.float64)
        problem = self.check(state, x)
        if problem:
            raise ConstraintError(f"the start violates constraint '{self.name}': {problem}")
        n = surface.n_vertices
        self.edge_length = surface.mean_edge_length(x)
        self.min_distance = p.min_separation * self.edge_length
        self.skin_distance = p.skin * self.edge_length
        self.list_distance = self.min_distance + self.skin_distance
        self._faces, self._edges, self._edge_faces = surface.faces, surface.edges, surface.edge_faces
        self._face_edges = np.ascontiguousarray(surface.face_edges, dtype=np.int64)
        self._vf_ptr, self._vf_idx = vertex_face_adjacency(surface.faces, n)
        self._limit = np.full(n, p.max_move * self.min_distance)
        self._setup_close_pairs(x)
        self._max_limit = float(self._limit.max())
        self._x_ref = x.copy()
        self._move = np.zeros((n, 3))
        self._level = np.zeros(n, dtype=np.int64)
        self._scale = np.ones(n)
        self._factor = np.full(n, 0.5)
        self._touched = np.empty(n, dtype=np.int64)
        self._marked = np.empty(n, dtype=np.int64)
        self._mark_stamp = np.zeros(n, dtype=np.int64)
        self._moved = np.empty(n, dtype=np.int64)
        self._changed = np.zeros(n, dtype=np.int64)
        self._hot = np.empty(n, dtype=np.int64)
        self._is_hot = np.zeros(n, dtype=bool)
        self._face_stamp = np.zeros(len(self._faces), dtype=np.int64)
        self._face_buf = np.empty(len(self._faces), dtype=np.int64)
        self._face_stamp_id = 0
        self._grid = None
        self._x_grid = np.empty((0, 3))
        self._grid_shift = np.inf
        self._mark_id = 0
        self._step_id = 0
        self.n_rebuilds = 0
        self.n_local_updates = 0
        self.n_pair_tests = 0
        self.n_rounds = 0
        self.n_withdrawn_steps = 0
        self.stats = {"full_rebuilds": 0, "local_updates": 0, "local_vertices": 0, "affine_fits": 0,
                      "grid_builds": 0, "full_for_fraction": 0, "full_for_stretch": 0}
        self._rebuild(x)

    def _near(self, x: np.ndarray, distance: float) -> NearPairs:
        return near_pairs(x, self._faces, self._edges, self._edge_faces, self._vf_ptr, self._vf_idx, distance)

    def _setup_close_pairs(self, x: np.ndarray) -> None:
        """Pairs closer than min_separation at setup: their own thresholds and slower vertices."""
        p: SelfIntersectionParams = self.params
        close = self._near(x, self.min_distance)
        n_faces, n_edges = len(self._faces), len(self._edges)
        vt_keys, ee_keys = _pair_keys(close.vt, n_faces), _pair_keys(close.ee, n_edges)
        vt_order, ee_order = np.argsort(vt_keys), np.argsort(ee_keys)
        self._close_vt_keys = vt_keys[vt_order]
        self._close_vt_min = p.close_start_fraction * close.vt_distance[vt_order]
        self._close_ee_keys = ee_keys[ee_order]
        self._close_ee_min = p.close_start_fraction * close.ee_distance[ee_order]
        self.n_close_start_pairs = close.n_pairs
        if close.n_pairs:
            cap = p.max_move * p.close_start_fraction
            close_start_limits_kernel(self._faces, self._edge_faces, self._vf_ptr, self._vf_idx, close.vt,
                                      cap * close.vt_distance, close.ee, cap * close.ee_distance, self._limit)

    # -- the near list -------------------------------------------------------------------
    def _allowed_offset(self, stretch: float) -> float:
        """Largest offset (mm) of a vertex from its reference's image that keeps the list complete."""
        return 0.5 * (stretch * self.list_distance - self.min_distance)

    def _set_affine(self, cy: np.ndarray, cr: np.ndarray, a: np.ndarray, stretch: float) -> None:
        self._cy, self._cr, self._a = cy, cr, a
        self._allowed = self._allowed_offset(stretch)

    def _set_list(self, vt: np.ndarray, ee: np.ndarray) -> None:
        """Install near pairs ``vt`` (k, 2) (vertex, face) and ``ee`` (l, 2) (edge, edge) as the list."""
        self._vt, self._ee = vt, ee
        vt_min = _thresholds(_pair_keys(vt, len(self._faces)), self._close_vt_keys, self._close_vt_min,
                             self.min_distance)
        ee_min = _thresholds(_pair_keys(ee, len(self._edges)), self._close_ee_keys, self._close_ee_min,
                             self.min_distance)
        self._quads = np.ascontiguousarray(np.concatenate([
            np.column_stack([vt[:, :1], self._faces[vt[:, 1]]]), self._edges[ee].reshape(-1, 4)]), dtype=np.int64)
        self._n_vt = len(vt)
        self._min2 = np.concatenate([vt_min, ee_min]) ** 2
        self._pair_ptr, self._pair_idx = _vertex_pairs(self._quads, len(self._x_ref))
        self._pair_stamp = np.zeros(len(self._quads), dtype=np.int64)

    def _rebuild(self, x_ref: np.ndarray) -> None:
        """The whole list from scratch at ``x_ref`` (which becomes the reference; the map the identity)."""
        near = self._near(x_ref, self.list_distance)
        self._x_ref[:] = x_ref
        self._set_affine(_ORIGIN, _ORIGIN, _IDENTITY, 1.0)
        self._set_list(np.ascontiguousarray(near.vt, dtype=np.int64), np.ascontiguousarray(near.ee, dtype=np.int64))
        self._grid = None  # built again at the first local update, at the new reference
        self.n_rebuilds += 1
        self.stats["full_rebuilds"] = self.n_rebuilds

    def _build_local_grid(self) -> None:
        """Triangle boxes at the reference, inflated so that references moving up to ``grid_slack``
        list distances still fall inside (module docstring, "Local updates")."""
        self._x_grid = self._x_ref.copy()
        margin = 0.5 * self.list_distance + self.grid_slack * self.list_distance
        lo, hi = element_boxes(self._x_grid, self._faces, margin)
        self._grid = build_grid(lo, hi, grid_cell_size(self._x_grid, self._edges, margin))
        self._grid_shift = 0.0
        self.stats["grid_builds"] += 1

    def _refresh(self, x_old: np.ndarray, x_new: np.ndarray) -> None:
        """The list may be incomplete under the cached map: refit the map; re-reference the drifted
        vertices and update their pairs, or rebuild the whole list (module docstring)."""
        fit = affine_fit(x_old, self._x_ref)
        if fit is None or self._allowed_offset(fit[3]) <= 1.01 * self._max_limit:
            self.stats["full_for_stretch"] += 1
            self._rebuild(x_old)
            return
        cy, cr, a, stretch = fit
        self.stats["affine_fits"] += 1
        allowed = self._allowed_offset(stretch)
        n_hot, worst2 = drifted_vertices_kernel(x_old, x_new, self._x_ref, cy, cr, a,
                                                (self.hot_fraction * allowed) ** 2, self._hot)
        if worst2 <= allowed ** 2:
            self._set_affine(cy, cr, a, stretch)
            return
        if n_hot > self.full_rebuild_fraction * len(x_old):
            self.stats["full_for_fraction"] += 1
            self._rebuild(x_old)
            return
        self._local_update(x_old, x_new, self._hot[:n_hot].copy(), cy, cr, a, stretch)

    def _local_update(self, x_old: np.ndarray, x_new: np.ndarray, hot: np.ndarray, cy: np.ndarray,
                      cr: np.ndarray, a: np.ndarray, stretch: float) -> None:
        """Re-reference ``hot`` vertices at x_old (through the map's inverse) and replace the list's pairs
        holding them by those closer than the list distance at the new reference."""
        if self._grid is None:
            self._build_local_grid()
        x_ref_before = self._x_ref[hot].copy()
        worst2, shift2 = rereference_kernel(x_old, x_new, self._x_ref, self._x_grid, hot, cy, cr, a,
                                            np.ascontiguousarray(np.linalg.inv(a)), self._is_hot)
        allowed = self._allowed_offset(stretch)
        if not worst2 <= allowed ** 2:  # rounding in the inverse map: never expected; stay safe
            self._is_hot[hot] = False
            self._x_ref[hot] = x_ref_before
            self._rebuild(x_old)
            return
        self._grid_shift = max(self._grid_shift, float(np.sqrt(shift2)))
        if self._grid_shift > self.grid_slack * self.list_distance:
            self._build_local_grid()
        D = self.list_distance
        self._face_stamp_id += 1
        n_f = faces_at_vertices_kernel(self._vf_ptr, self._vf_idx, hot, self._face_stamp, self._face_stamp_id,
                                       self._face_buf)
        hot_faces = self._face_buf[:n_f].copy()
        lo, hi = element_boxes(self._x_ref, self._faces[hot_faces], 0.5 * D)
        tri_pairs = box_query_pairs(self._grid, lo, hi, np.arange(n_f, dtype=np.int64), self._faces[hot_faces],
                                    self._faces)
        tri_pairs[:, 0] = hot_faces[tri_pairs[:, 0]]
        m = len(tri_pairs)
        vt = np.empty((6 * m, 2), dtype=np.int64)
        vt_d = np.empty(6 * m)
        ee = np.empty((9 * m, 2), dtype=np.int64)
        ee_d = np.empty(9 * m)
        n_vt, n_ee = local_pairs_kernel(self._x_ref, self._faces, self._face_edges, self._edges, tri_pairs,
                                        self._is_hot, D * D, vt, vt_d, ee, ee_d)
        n_faces, n_edges = len(self._faces), len(self._edges)
        vt_keys = np.unique(_pair_keys(vt[:n_vt], n_faces))
        ee_keys = np.unique(_pair_keys(ee[:n_ee], n_edges))
        keep_vt = ~self._is_hot[self._quads[:self._n_vt]].any(axis=1)
        keep_ee = ~self._is_hot[self._quads[self._n_vt:]].any(axis=1)
        new_vt = np.column_stack([vt_keys // n_faces, vt_keys % n_faces])
        new_ee = np.column_stack([ee_keys // n_edges, ee_keys % n_edges])
        self._set_list(np.ascontiguousarray(np.concatenate([self._vt[keep_vt], new_vt]), dtype=np.int64),
                       np.ascontiguousarray(np.concatenate([self._ee[keep_ee], new_ee]), dtype=np.int64))
        self._is_hot[hot] = False
        self._set_affine(cy, cr, a, stretch)
        self.n_local_updates += 1
        self.stats["local_updates"] = self.n_local_updates
        self.stats["local_vertices"] += len(hot)

    def reference_near_pairs(self) -> NearPairs:
        """What a whole rebuild at the current reference positions would list (for tests)."""
        return self._near(self._x_ref, self.list_distance)

    @property
    def n_near_pairs(self) -> int:
        """Vertex-triangle plus edge-edge pairs on the current near list."""
        return len(self._quads)

    # -- the contract --------------------------------------------------------------------
    def check(self, state: "State", positions: np.ndarray) -> str | None:
        """One line naming the first intersecting pair of vertex-disjoint triangles, or None."""
        faces = state.surface.faces
        pairs = find_self_intersections(positions, faces, state.surface.edges)
        if len(pairs) == 0:
            return None
        a, b = (int(i) for i in pairs[0])
        return (f"triangles {a} {faces[a].tolist()} and {b} {faces[b].tolist()} intersect "
                f"({len(pairs)} intersecting triangle pairs at these positions)")

    def restrict(self, state: "State", x_old: np.ndarray, x_new: np.ndarray) -> int:
        """Cap, then back off the moves of vertices that come too close (module docstring); in place."""
        p: SelfIntersectionParams = self.params
        self._step_id += 1
        step = self._step_id
        n_changed, drift2 = cap_moves_kernel(x_old, x_new, self._limit, self._x_ref, self._cy, self._cr, self._a,
                                             state.restricted, self._changed, step)
        if not drift2 <= self._allowed ** 2:
            self._refresh(x_old, x_new)
        if self.n_near_pairs == 0:
            return int(n_changed)
        n_touched = 0
        for round_ in range(p.max_rounds):
            self._mark_id += 1
            if round_ == 0:
                n_marked = mark_violations_kernel(x_new, x_old, self._quads, self._n_vt, self._min2, self._factor,
                                                  self._mark_stamp, self._mark_id, self._marked)
                n_measured = self.n_near_pairs
            else:
                n_marked, n_measured = mark_violations_near_kernel(
                    x_new, x_old, self._quads, self._n_vt, self._min2, self._pair_ptr, self._pair_idx,
                    self._moved, n_moved, self._pair_stamp, self._factor, self._mark_stamp, self._mark_id,
                    self._marked)
            self.n_pair_tests += n_measured
            if n_marked == 0:
                break
            self.n_rounds += 1
            n_touched, n_moved, newly = back_off_kernel(
                x_old, x_new, self._move, self._scale, self._level, self._marked, n_marked, self._factor,
                p.halvings, self._touched, n_touched, state.restricted, self._changed, step, self._moved)
            n_changed += newly
        else:
            n_changed += _withdraw_all_kernel(x_old, x_new, state.restricted, self._changed, step)
            self.n_withdrawn_steps += 1
        touched = self._touched[:n_touched]
        self._level[touched] = 0
        self._scale[touched] = 1.0
        return int(n_changed)

    def report(self, state: "State") -> dict[str, float]:
        """Near-list size and rebuild count, for snapshots."""
        return {"self_intersection_near_pairs": float(self.n_near_pairs),
                "self_intersection_rebuilds": float(self.n_rebuilds),
                "self_intersection_local_updates": float(self.n_local_updates)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [SelfIntersection]
