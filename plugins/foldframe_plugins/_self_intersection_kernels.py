"""Numba kernels of the `self-intersection` constraint (plugins/foldframe_plugins/self_intersection.py):
capping moves, the near-pair list's local updates, marking violating pairs and backing off.

Arrays: positions (n_vertices, 3) float64 mm; ``quads`` (n_pairs, 4) int64 rows of a pair's
vertices (vertex-triangle pairs first, ``n_vt`` of them, then edge-edge pairs); thresholds as
squared distances, mm^2.  docs/self_intersection.md says what they guarantee together.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from foldframe.core.threads import serial_and_parallel

from foldframe.geometry.triangles import point, point_triangle_sq_distance, segment_segment_sq_distance

# Helpers called per pair with array arguments are inline="always" (a compiled call costs numba a
# reference count per array argument: 13% of the local-pairs kernel, measured).

@njit(inline="always")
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
def affine_image_kernel(x_ref, cr, a, out):
    """``out[i] = a (x_ref[i] - cr)`` (n, 3) mm: the reference's affine image without its shift ``cy``,
    with the arithmetic of :func:`_affine_offset2`, so that ``x - cy - out`` is its offset bit for bit."""
    for i in range(x_ref.shape[0]):
        r0 = x_ref[i, 0] - cr[0]
        r1 = x_ref[i, 1] - cr[1]
        r2 = x_ref[i, 2] - cr[2]
        for k in range(3):
            out[i, k] = a[k, 0] * r0 + a[k, 1] * r1 + a[k, 2] * r2


def _cap_moves(x_old, x_new, limit, image, cy, allowed2, restricted, changed, step_id):
    """Cap each move ``x_new[i] - x_old[i]`` at ``limit[i]`` mm (in place); measure the drift from the
    affine image ``cy + image`` of the reference (:func:`affine_image_kernel`; the reference itself
    right after a rebuild) against each vertex's own allowed offset.

    x_old, x_new, image : (n, 3) float64 mm; limit : (n,) float64 mm; cy : (3,) mm; allowed2 : (n,)
    mm^2, the squared offset each vertex may have (its clearance's bound); restricted : (n,) bool;
    changed : (n,) int64 stamps (``changed[i] = step_id`` marks a vertex this plugin moved).  Returns
    (number of capped vertices, the largest excess ``offset^2 - allowed2[i]`` of x_old or x_new over
    the vertices, or 0 when none exceeds).  Each vertex alone: :data:`cap_moves_parallel_kernel` gives
    the same bits.
    """
    n_capped = 0
    excess = 0.0
    c0, c1, c2 = cy[0], cy[1], cy[2]
    for i in prange(x_old.shape[0]):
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
        e0 = x_old[i, 0] - c0 - image[i, 0]
        e1 = x_old[i, 1] - c1 - image[i, 1]
        e2 = x_old[i, 2] - c2 - image[i, 2]
        f0 = x_new[i, 0] - c0 - image[i, 0]
        f1 = x_new[i, 1] - c1 - image[i, 1]
        f2 = x_new[i, 2] - c2 - image[i, 2]
        # a - b > 0 exactly when a > b in IEEE arithmetic (gradual underflow)
        excess = max(excess, max(e0 * e0 + e1 * e1 + e2 * e2, f0 * f0 + f1 * f1 + f2 * f2) - allowed2[i])
    return n_capped, excess


cap_moves_kernel, cap_moves_parallel_kernel = serial_and_parallel(_cap_moves)


@njit(cache=True)
def drifted_vertices_kernel(x_old, x_new, x_ref, cy, cr, a, allowed2, hot_fraction2, out):
    """Vertices whose x_old or x_new is more than ``sqrt(hot_fraction2 allowed2[i])`` mm from its
    reference's affine image (allowed2 (n,) mm^2: each vertex's squared allowed offset).

    Writes them to ``out`` (n,) int64; returns (their number, the largest excess ``offset^2 -
    allowed2[i]`` of any vertex, or 0 when none exceeds).
    """
    n = 0
    worst = 0.0
    for i in range(x_old.shape[0]):
        r = max(_affine_offset2(x_old, i, x_ref, cy, cr, a), _affine_offset2(x_new, i, x_ref, cy, cr, a))
        worst = max(worst, r - allowed2[i])
        if r > hot_fraction2 * allowed2[i]:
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
def lower_clearance_kernel(faces, edges, vt, vt_d, ee, ee_d, list_distance, clearance):
    """Lower ``clearance`` (n,) mm to the distance of every pair at or beyond ``list_distance`` mm
    (the pairs off the near list), on each of the pair's four vertices.

    vt (k, 2) rows ``(vertex, face)`` and ee (l, 2) rows ``(edge, edge)`` with their distances vt_d,
    ee_d (mm), as :func:`foldframe.geometry.near_pairs.near_pairs` or :func:`local_pairs_kernel` give them.
    """
    for k in range(vt.shape[0]):
        d = vt_d[k]
        if d < list_distance:
            continue
        v = vt[k, 0]
        clearance[v] = min(clearance[v], d)
        for c in range(3):
            w = faces[vt[k, 1], c]
            clearance[w] = min(clearance[w], d)
    for k in range(ee.shape[0]):
        d = ee_d[k]
        if d < list_distance:
            continue
        for side in range(2):
            for c in range(2):
                w = edges[ee[k, side], c]
                clearance[w] = min(clearance[w], d)


@njit(cache=True)
def allowed_offsets_kernel(clearance, stretch, min_distance, out):
    """``out[i] = ((stretch clearance[i] - min_distance) / 2)^2`` (n,) mm^2: the squared offset from
    the affine image up to which vertex ``i`` keeps every pair off the list at least ``min_distance``
    apart (docs/self_intersection.md, "Per-vertex clearance")."""
    for i in range(clearance.shape[0]):
        t = 0.5 * (stretch * clearance[i] - min_distance)
        out[i] = t * t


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


@njit(inline="always")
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


@njit(inline="always")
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


@njit(inline="always")
def _centroid_axis_gap(x, faces, s, t) -> float:
    """A lower bound (mm) of the distance between faces ``s`` and ``t`` at ``x``: the gap between
    their corners' projections on the line through their centroids (negative: they overlap there).
    Two vertex-disjoint neighbours on a smooth surface are about an edge apart along that line,
    while their bounding boxes (:func:`_elements_gap_sq`) often overlap."""
    u0 = (x[faces[t, 0], 0] + x[faces[t, 1], 0] + x[faces[t, 2], 0]
          - x[faces[s, 0], 0] - x[faces[s, 1], 0] - x[faces[s, 2], 0])
    u1 = (x[faces[t, 0], 1] + x[faces[t, 1], 1] + x[faces[t, 2], 1]
          - x[faces[s, 0], 1] - x[faces[s, 1], 1] - x[faces[s, 2], 1])
    u2 = (x[faces[t, 0], 2] + x[faces[t, 1], 2] + x[faces[t, 2], 2]
          - x[faces[s, 0], 2] - x[faces[s, 1], 2] - x[faces[s, 2], 2])
    norm = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if norm == 0.0:
        return -1.0
    u0 /= norm
    u1 /= norm
    u2 /= norm
    hi_s = -np.inf
    lo_t = np.inf
    for c in range(3):
        p = faces[s, c]
        hi_s = max(hi_s, x[p, 0] * u0 + x[p, 1] * u1 + x[p, 2] * u2)
        q = faces[t, c]
        lo_t = min(lo_t, x[q, 0] * u0 + x[q, 1] * u1 + x[q, 2] * u2)
    return lo_t - hi_s


AXIS_GAP_SLACK = 1e-9
"""Relative slack on :func:`_centroid_axis_gap`'s bound: a pair is skipped only when the bound clears
the list distance by this much, far above the rounding of a projection (about 1e-14 of the
coordinates), so the pairs skipped are exactly ones the distance tests would have refused."""


@njit(inline="always")
def _lower_clearance(clearance, i, d) -> None:
    if d < clearance[i]:
        clearance[i] = d


@njit(inline="always")
def _local_vertex_triangle_pairs(x, faces, s, t, is_hot, limit2, reach2, clearance, vt, vt_d, n_vt) -> int:
    """:func:`local_pairs_kernel`'s vertex-triangle pairs on triangles ``s`` and ``t``; returns the new count."""
    for side in range(2):
        u = s if side == 0 else t
        w = t if side == 0 else s
        w_hot = is_hot[faces[w, 0]] or is_hot[faces[w, 1]] or is_hot[faces[w, 2]]
        for c in range(3):
            v = faces[u, c]
            if not (w_hot or is_hot[v]):
                continue
            if _point_box_gap_sq(x, v, faces, w) >= reach2:
                continue
            d2 = point_triangle_sq_distance(point(x, v), point(x, faces[w, 0]), point(x, faces[w, 1]),
                                            point(x, faces[w, 2]))
            if d2 < limit2:
                vt[n_vt, 0] = v
                vt[n_vt, 1] = w
                vt_d[n_vt] = np.sqrt(d2)
                n_vt += 1
            elif d2 < reach2:
                d = np.sqrt(d2)
                _lower_clearance(clearance, v, d)
                for j in range(3):
                    _lower_clearance(clearance, faces[w, j], d)
    return n_vt


@njit(inline="always")
def _local_edge_edge_pairs(x, face_edges, edges, s, t, is_hot, limit2, reach2, clearance, ee, ee_d, n_ee) -> int:
    """:func:`local_pairs_kernel`'s edge-edge pairs on triangles ``s`` and ``t``; returns the new count."""
    for i in range(3):
        for j in range(3):
            ea = face_edges[s, i]
            eb = face_edges[t, j]
            a, b = min(ea, eb), max(ea, eb)
            if not (is_hot[edges[a, 0]] or is_hot[edges[a, 1]] or is_hot[edges[b, 0]] or is_hot[edges[b, 1]]):
                continue
            if _elements_gap_sq(x, edges, a, edges, b) >= reach2:
                continue
            d2 = segment_segment_sq_distance(point(x, edges[a, 0]), point(x, edges[a, 1]),
                                             point(x, edges[b, 0]), point(x, edges[b, 1]))
            if d2 < limit2:
                ee[n_ee, 0] = a
                ee[n_ee, 1] = b
                ee_d[n_ee] = np.sqrt(d2)
                n_ee += 1
            elif d2 < reach2:
                d = np.sqrt(d2)
                for c in range(2):
                    _lower_clearance(clearance, edges[a, c], d)
                    _lower_clearance(clearance, edges[b, c], d)
    return n_ee


@njit(cache=True)
def local_pairs_kernel(x, faces, face_edges, edges, tri_pairs, is_hot, list_distance, reach, clearance,
                       vt, vt_d, ee, ee_d):
    """Vertex-triangle and edge-edge pairs on the vertex-disjoint triangle pairs ``tri_pairs`` that hold
    a vertex of ``is_hot`` and are closer than ``list_distance`` mm at ``x`` (duplicates possible); the
    ``clearance`` (n,) mm of the four vertices of each such pair from ``list_distance`` to ``reach``
    lowered to its distance.

    vt rows ``(vertex, face)``, ee rows ``(edge a, edge b)``, ``a < b``, with their distances; the
    distances are computed with the same arguments as :func:`foldframe.geometry.spatial_grid.near_pairs`.
    Output room: 6 vt and 9 ee rows per triangle pair.  Returns (n_vt, n_ee).
    """
    limit2 = list_distance * list_distance
    reach2 = reach * reach
    n_vt = 0
    n_ee = 0
    for k in range(tri_pairs.shape[0]):
        s = tri_pairs[k, 0]
        t = tri_pairs[k, 1]
        if _elements_gap_sq(x, faces, s, faces, t) >= reach2:
            continue  # the grid's boxes are loose (slack); the triangles' own boxes at x are apart
        gap = _centroid_axis_gap(x, faces, s, t)
        if gap > 0.0 and gap * gap >= reach2 * (1.0 + AXIS_GAP_SLACK):
            continue  # apart along the centroids' line: most pairs with overlapping boxes (measured)
        n_vt = _local_vertex_triangle_pairs(x, faces, s, t, is_hot, limit2, reach2, clearance, vt, vt_d, n_vt)
        n_ee = _local_edge_edge_pairs(x, face_edges, edges, s, t, is_hot, limit2, reach2, clearance, ee, ee_d, n_ee)
    return n_vt, n_ee


@njit(inline="always")
def _pair_sq_distance(x, quads, n_vt, k) -> float:
    """Squared distance (mm^2) of near pair ``k``: vertex-triangle for ``k < n_vt``, else edge-edge."""
    a, b, c, d = quads[k, 0], quads[k, 1], quads[k, 2], quads[k, 3]
    if k < n_vt:
        return point_triangle_sq_distance(point(x, a), point(x, b), point(x, c), point(x, d))
    return segment_segment_sq_distance(point(x, a), point(x, b), point(x, c), point(x, d))


@njit(inline="always")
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


@njit(inline="always")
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


@njit(inline="always")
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
