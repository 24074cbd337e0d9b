"""Numba primitives on plain float64 arrays: triangle-triangle intersection, distances.

Every point argument is a 3-tuple of floats or a ``(3,)`` float64 array (mm).  All
functions are ``@njit`` and meant to be called from other numba kernels; they
allocate nothing.  Kernels should pass tuples, ``point(x, i)`` for row ``i`` of a
``(n_vertices, 3)`` position array: tuples stay in registers, while array views
``x[i]`` cost reference counting on every call (docs/speed.md, "Numbers behind design choices").

Intersection test
-----------------
:func:`triangles_intersect` decides whether two *closed* triangles share a
point (touching counts).  It uses only sign predicates:

1. the side of each vertex of one triangle w.r.t. the plane of the other
   (:func:`orient3d`); all on one strict side: disjoint;
2. both triangles in one plane: a 2D test (edge crossings and containment) in
   the axis plane that drops the largest normal component (dropping a
   coordinate is exact, so the 2D predicates see the true coordinates);
3. otherwise each edge that reaches the other triangle's plane is tested
   against that triangle: the line through the edge passes through the
   triangle iff the three tetrahedra (edge, triangle edge) have no two strict
   opposite orientations.  Two intersecting closed triangles always have an
   edge of one meeting the other, so these tests are complete.

Robustness limits
-----------------
The predicates are float64 determinants with Shewchuk's static-filter error
bounds (``orient3d``: ``(7 + 56 eps) eps`` times the permanent; ``orient2d``:
``(3 + 16 eps) eps`` times the sum of the products; ``eps = 2**-53``).  A
determinant whose magnitude is below its bound is reported as 0 ("touching").
Every nonzero sign is therefore the exact sign of the exact determinant of the
float64 inputs, and every test treats 0 in the direction of "intersecting".
Consequences:

* no false negatives: two triangles that truly share a point are reported as
  intersecting (as long as nothing overflows or underflows: coordinates well
  inside +-1e150 and differences above 1e-150);
* false positives only for pairs within rounding of touching (a gap of about
  ``1e-16`` times the coordinate magnitude squared over the triangle size);
* there is no exact (adaptive-precision) fallback; constraints therefore keep
  a minimum separation many orders of magnitude larger than this band.

Degenerate triangles (collinear corners) are handled as the union of their
edges in the coplanar branch; a triangle within rounding of degenerate is
treated the same way, so a segment lying strictly inside such a needle can be
missed only when it is itself within rounding of the needle's edges.

Distances
---------
:func:`point_triangle_sq_distance`, :func:`segment_segment_sq_distance` and
:func:`point_segment_sq_distance` return squared Euclidean distances (mm^2)
between closed sets; the ``*_closest`` variants also return where the closest
points are (barycentric weights, segment parameters), for contact forces.  They are evaluated at points that lie on the sets, so a
rounding error can only overestimate by a few ulps of the coordinates;
nearly-parallel segments (``sin^2`` of the angle below ``1e-12``) use their
endpoint distances, which overestimate the true distance by at most the
segment length times ``1e-6``.
"""
from __future__ import annotations

from typing import Tuple, Union

import numpy as np
from numba import njit

_EPS = 2.0 ** -53  # unit roundoff of float64 (half an ulp of 1)
_ORIENT3D_BOUND = (7.0 + 56.0 * _EPS) * _EPS
_ORIENT2D_BOUND = (3.0 + 16.0 * _EPS) * _EPS
_PARALLEL_SIN2 = 1e-12  # sin^2 of the angle under which two segments count as parallel

Point = Union[Tuple[float, float, float], np.ndarray]  # mm; a 3-tuple (fast in kernels) or a (3,) array

__all__ = [
    "point",
    "orient3d",
    "orient2d",
    "triangles_intersect",
    "segment_triangle_intersect",
    "point_segment_sq_distance",
    "point_triangle_sq_distance",
    "point_triangle_closest",
    "segment_segment_sq_distance",
    "segment_segment_closest",
]


@njit(inline="always")
def point(x: np.ndarray, i: int) -> tuple[float, float, float]:
    """Row ``i`` of an (n, 3) float64 array as a 3-tuple (mm)."""
    return (x[i, 0], x[i, 1], x[i, 2])


# --------------------------------------------------------------------------
# orientation predicates
# --------------------------------------------------------------------------


@njit(cache=True)
def orient3d(a: Point, b: Point, c: Point, d: Point) -> int:
    """Side of ``d`` w.r.t. the plane through ``a, b, c``: +1, -1, or 0 (on it, or within rounding).

    +1 when ``d`` lies on the side ``(b - a) x (c - a)`` points to.  The sign is exact
    whenever it is nonzero (static error filter, see the module docstring).
    """
    adx = a[0] - d[0]
    ady = a[1] - d[1]
    adz = a[2] - d[2]
    bdx = b[0] - d[0]
    bdy = b[1] - d[1]
    bdz = b[2] - d[2]
    cdx = c[0] - d[0]
    cdy = c[1] - d[1]
    cdz = c[2] - d[2]
    bc = bdx * cdy
    cb = bdy * cdx
    ca = cdx * ady
    ac = cdy * adx
    ab = adx * bdy
    ba = ady * bdx
    det = adz * (bc - cb) + bdz * (ca - ac) + cdz * (ab - ba)
    permanent = ((abs(bc) + abs(cb)) * abs(adz) + (abs(ca) + abs(ac)) * abs(bdz)
                 + (abs(ab) + abs(ba)) * abs(cdz))
    bound = _ORIENT3D_BOUND * permanent
    # det is Shewchuk's determinant |a-d; b-d; c-d|, the opposite sign of ((b-a)x(c-a)).(d-a)
    if det > bound:
        return -1
    if -det > bound:
        return 1
    return 0


@njit(cache=True)
def orient2d(a: Point, b: Point, c: Point, i: int, j: int) -> int:
    """Orientation of ``a, b, c`` projected on coordinates ``(i, j)``: +1 counter-clockwise, -1, 0.

    The sign is exact whenever it is nonzero (static error filter).
    """
    left = (a[i] - c[i]) * (b[j] - c[j])
    right = (a[j] - c[j]) * (b[i] - c[i])
    det = left - right
    bound = _ORIENT2D_BOUND * (abs(left) + abs(right))
    if det > bound:
        return 1
    if -det > bound:
        return -1
    return 0


# --------------------------------------------------------------------------
# 2D tests in an axis plane (coordinates i, j)
# --------------------------------------------------------------------------


@njit(cache=True)
def _strictly_same_side(s: int, t: int) -> bool:
    return s * t > 0


@njit(cache=True)
def _segments_intersect_2d(a, b, c, d, i, j) -> bool:
    """Closed segments ab and cd share a point (projected on i, j)."""
    d1 = orient2d(c, d, a, i, j)
    d2 = orient2d(c, d, b, i, j)
    d3 = orient2d(a, b, c, i, j)
    d4 = orient2d(a, b, d, i, j)
    if _strictly_same_side(d1, d2) or _strictly_same_side(d3, d4):
        return False
    if d1 == 0 and d2 == 0 and d3 == 0 and d4 == 0:
        # collinear: the segments meet iff their bounding boxes overlap
        for k in (i, j):
            if max(a[k], b[k]) < min(c[k], d[k]) or max(c[k], d[k]) < min(a[k], b[k]):
                return False
    return True


@njit(cache=True)
def _point_in_triangle_2d(x, p, q, r, i, j) -> bool:
    """``x`` lies in the closed triangle pqr (projected); False for a degenerate triangle."""
    area = orient2d(p, q, r, i, j)
    if area == 0:
        return False
    o1 = orient2d(p, q, x, i, j)
    o2 = orient2d(q, r, x, i, j)
    o3 = orient2d(r, p, x, i, j)
    return not ((o1 == -area) or (o2 == -area) or (o3 == -area))


@njit(cache=True)
def _segment_triangle_2d(a, b, p, q, r, i, j) -> bool:
    if _point_in_triangle_2d(a, p, q, r, i, j) or _point_in_triangle_2d(b, p, q, r, i, j):
        return True
    return (_segments_intersect_2d(a, b, p, q, i, j) or _segments_intersect_2d(a, b, q, r, i, j)
            or _segments_intersect_2d(a, b, r, p, i, j))


@njit(cache=True)
def _triangles_intersect_2d(p1, q1, r1, p2, q2, r2, i, j) -> bool:
    if (_segment_triangle_2d(p1, q1, p2, q2, r2, i, j) or _segment_triangle_2d(q1, r1, p2, q2, r2, i, j)
            or _segment_triangle_2d(r1, p1, p2, q2, r2, i, j)):
        return True
    # no edge of triangle 1 meets triangle 2: they meet only if 2 lies inside 1
    return _point_in_triangle_2d(p2, p1, q1, r1, i, j)


# --------------------------------------------------------------------------
# projection axis for coplanar configurations
# --------------------------------------------------------------------------


@njit(cache=True)
def _cross_norm2(u0, u1, u2, v0, v1, v2):
    n0 = u1 * v2 - u2 * v1
    n1 = u2 * v0 - u0 * v2
    n2 = u0 * v1 - u1 * v0
    return n0, n1, n2, n0 * n0 + n1 * n1 + n2 * n2


@njit(cache=True)
def _projection_axes(p1, q1, r1, p2, q2, r2):
    """Two coordinates (i, j) on which the projection of a common plane (or line) is one-to-one.

    Uses the largest of the two triangle normals; if both triangles are degenerate, the
    normal of the plane through both supporting segments; if all six points are
    collinear, drops the axis along which the line varies least.
    """
    best0 = 0.0
    best1 = 0.0
    best2 = 0.0
    best = 0.0
    for tri in range(2):
        a = p1 if tri == 0 else p2
        b = q1 if tri == 0 else q2
        c = r1 if tri == 0 else r2
        n0, n1, n2, nn = _cross_norm2(b[0] - a[0], b[1] - a[1], b[2] - a[2], c[0] - a[0], c[1] - a[1], c[2] - a[2])
        if nn > best:
            best0, best1, best2, best = n0, n1, n2, nn
    if best == 0.0:
        # degenerate triangles: span of the direction of 1 and the offset / direction of 2
        u0, u1, u2 = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
        if u0 * u0 + u1 * u1 + u2 * u2 == 0.0:
            u0, u1, u2 = r1[0] - p1[0], r1[1] - p1[1], r1[2] - p1[2]
        for k in range(3):
            w = q2 if k == 0 else (r2 if k == 1 else p2)
            o = p2 if k != 2 else p1
            n0, n1, n2, nn = _cross_norm2(u0, u1, u2, w[0] - o[0], w[1] - o[1], w[2] - o[2])
            if nn > best:
                best0, best1, best2, best = n0, n1, n2, nn
        if best == 0.0:
            # all collinear: keep the two axes along which the line varies most
            a0, a1, a2 = abs(u0), abs(u1), abs(u2)
            if a0 <= a1 and a0 <= a2:
                return 1, 2
            if a1 <= a2:
                return 0, 2
            return 0, 1
    a0, a1, a2 = abs(best0), abs(best1), abs(best2)
    if a0 >= a1 and a0 >= a2:
        return 1, 2
    if a1 >= a2:
        return 0, 2
    return 0, 1


# --------------------------------------------------------------------------
# 3D intersection tests
# --------------------------------------------------------------------------


@njit(cache=True)
def _segment_meets_triangle(a, b, sa: int, sb: int, p, q, r) -> bool:
    """Closed segment ab meets closed triangle pqr, given ``sa, sb`` = sides of a, b w.r.t. its plane."""
    if _strictly_same_side(sa, sb):
        return False
    if sa == 0 and sb == 0:
        i, j = _projection_axes(p, q, r, a, b, b)
        return _segment_triangle_2d(a, b, p, q, r, i, j)
    s1 = orient3d(a, b, p, q)
    s2 = orient3d(a, b, q, r)
    s3 = orient3d(a, b, r, p)
    positive = s1 > 0 or s2 > 0 or s3 > 0
    negative = s1 < 0 or s2 < 0 or s3 < 0
    return not (positive and negative)


@njit(cache=True)
def segment_triangle_intersect(a: Point, b: Point, p: Point, q: Point,
                               r: Point) -> bool:
    """Closed segment ``ab`` and closed triangle ``pqr`` share a point (robust as in the module docs)."""
    return _segment_meets_triangle(a, b, orient3d(p, q, r, a), orient3d(p, q, r, b), p, q, r)


@njit(cache=True)
def triangles_intersect(p1: Point, q1: Point, r1: Point,
                        p2: Point, q2: Point, r2: Point) -> bool:
    """Closed triangles ``p1 q1 r1`` and ``p2 q2 r2`` share a point (touching counts).

    Callers normally pass triangles that share no vertex; triangles sharing a vertex
    always "intersect" there.  No false negatives; false positives only within float64
    rounding of touching (module docstring).
    """
    sp1 = orient3d(p2, q2, r2, p1)
    sq1 = orient3d(p2, q2, r2, q1)
    sr1 = orient3d(p2, q2, r2, r1)
    if _strictly_same_side(sp1, sq1) and _strictly_same_side(sq1, sr1):
        return False
    sp2 = orient3d(p1, q1, r1, p2)
    sq2 = orient3d(p1, q1, r1, q2)
    sr2 = orient3d(p1, q1, r1, r2)
    if _strictly_same_side(sp2, sq2) and _strictly_same_side(sq2, sr2):
        return False
    if sp1 == 0 and sq1 == 0 and sr1 == 0 and sp2 == 0 and sq2 == 0 and sr2 == 0:
        i, j = _projection_axes(p1, q1, r1, p2, q2, r2)
        return _triangles_intersect_2d(p1, q1, r1, p2, q2, r2, i, j)
    return (_segment_meets_triangle(p1, q1, sp1, sq1, p2, q2, r2)
            or _segment_meets_triangle(q1, r1, sq1, sr1, p2, q2, r2)
            or _segment_meets_triangle(r1, p1, sr1, sp1, p2, q2, r2)
            or _segment_meets_triangle(p2, q2, sp2, sq2, p1, q1, r1)
            or _segment_meets_triangle(q2, r2, sq2, sr2, p1, q1, r1)
            or _segment_meets_triangle(r2, p2, sr2, sp2, p1, q1, r1))


# --------------------------------------------------------------------------
# squared distances
# --------------------------------------------------------------------------


@njit(cache=True)
def _point_segment_closest(p0, p1, p2, a0, a1, a2, b0, b1, b2):
    """(squared distance, parameter t of the closest point a + t (b - a)) from p to segment ab."""
    e0, e1, e2 = b0 - a0, b1 - a1, b2 - a2
    w0, w1, w2 = p0 - a0, p1 - a1, p2 - a2
    ee = e0 * e0 + e1 * e1 + e2 * e2
    t = 0.0
    if ee > 0.0:
        t = (w0 * e0 + w1 * e1 + w2 * e2) / ee
        t = min(max(t, 0.0), 1.0)
    d0, d1, d2 = w0 - t * e0, w1 - t * e1, w2 - t * e2
    return d0 * d0 + d1 * d1 + d2 * d2, t


@njit(cache=True)
def point_segment_sq_distance(p: Point, a: Point, b: Point) -> float:
    """Squared distance (mm^2) from point ``p`` to the closed segment ``ab``."""
    return _point_segment_closest(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2])[0]


@njit(cache=True)
def point_triangle_closest(p: Point, a: Point, b: Point, c: Point) -> tuple[float, float, float, float]:
    """Squared distance (mm^2) from ``p`` to the closed triangle ``abc`` and the barycentric
    weights ``(wa, wb, wc)`` (>= 0, sum 1) of the closest point.

    If ``p`` projects inside the triangle the distance is the plane distance, else the
    nearest of the three edges (degenerate triangles: edges only).
    """
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    n0, n1, n2, nn = _cross_norm2(ab0, ab1, ab2, ac0, ac1, ac2)
    if nn > 0.0:
        # (v - u) x (p - u) . n / |n|^2 is the barycentric weight of the corner opposite edge uv
        m0, m1, m2, _ = _cross_norm2(ab0, ab1, ab2, p[0] - a[0], p[1] - a[1], p[2] - a[2])
        wc = (m0 * n0 + m1 * n1 + m2 * n2) / nn
        if wc >= 0.0:
            m0, m1, m2, _ = _cross_norm2(c[0] - b[0], c[1] - b[1], c[2] - b[2], p[0] - b[0], p[1] - b[1],
                                         p[2] - b[2])
            wa = (m0 * n0 + m1 * n1 + m2 * n2) / nn
            if wa >= 0.0:
                wb = 1.0 - wa - wc
                if wb >= 0.0:
                    h = (p[0] - a[0]) * n0 + (p[1] - a[1]) * n1 + (p[2] - a[2]) * n2
                    return h * h / nn, wa, wb, wc
    d, t = _point_segment_closest(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2])
    best, wa, wb, wc = d, 1.0 - t, t, 0.0
    d, t = _point_segment_closest(p[0], p[1], p[2], b[0], b[1], b[2], c[0], c[1], c[2])
    if d < best:
        best, wa, wb, wc = d, 0.0, 1.0 - t, t
    d, t = _point_segment_closest(p[0], p[1], p[2], c[0], c[1], c[2], a[0], a[1], a[2])
    if d < best:
        best, wa, wb, wc = d, t, 0.0, 1.0 - t
    return best, wa, wb, wc


@njit(cache=True)
def point_triangle_sq_distance(p: Point, a: Point, b: Point, c: Point) -> float:
    """Squared distance (mm^2) from point ``p`` to the closed triangle ``abc``."""
    return point_triangle_closest(p, a, b, c)[0]


@njit(cache=True)
def segment_segment_closest(p1: Point, q1: Point, p2: Point, q2: Point) -> tuple[float, float, float]:
    """Squared distance (mm^2) between the closed segments ``p1 q1`` and ``p2 q2`` and the parameters
    ``(s, t)`` of the closest points ``p1 + s (q1 - p1)``, ``p2 + t (q2 - p2)``.

    The squared distance is convex in ``(s, t)``: if its unconstrained minimum (non-parallel
    segments, the 2x2 normal equations) lies in the unit square it is the answer, otherwise
    the minimum lies on the square's boundary, i.e. it is one of the four endpoint-to-segment
    distances.
    """
    u0, u1, u2 = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    v0, v1, v2 = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    w0, w1, w2 = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    uu = u0 * u0 + u1 * u1 + u2 * u2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    uv = u0 * v0 + u1 * v1 + u2 * v2
    uw = u0 * w0 + u1 * w1 + u2 * w2
    vw = v0 * w0 + v1 * w1 + v2 * w2
    denom = uu * vv - uv * uv
    if denom > _PARALLEL_SIN2 * uu * vv:
        s = (uv * vw - vv * uw) / denom
        t = (uu * vw - uv * uw) / denom
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            r0 = w0 + s * u0 - t * v0
            r1 = w1 + s * u1 - t * v1
            r2 = w2 + s * u2 - t * v2
            return r0 * r0 + r1 * r1 + r2 * r2, s, t
    best, t = _point_segment_closest(p1[0], p1[1], p1[2], p2[0], p2[1], p2[2], q2[0], q2[1], q2[2])
    s = 0.0
    d, tt = _point_segment_closest(q1[0], q1[1], q1[2], p2[0], p2[1], p2[2], q2[0], q2[1], q2[2])
    if d < best:
        best, s, t = d, 1.0, tt
    d, ss = _point_segment_closest(p2[0], p2[1], p2[2], p1[0], p1[1], p1[2], q1[0], q1[1], q1[2])
    if d < best:
        best, s, t = d, ss, 0.0
    d, ss = _point_segment_closest(q2[0], q2[1], q2[2], p1[0], p1[1], p1[2], q1[0], q1[1], q1[2])
    if d < best:
        best, s, t = d, ss, 1.0
    return best, s, t


@njit(cache=True)
def segment_segment_sq_distance(p1: Point, q1: Point, p2: Point, q2: Point) -> float:
    """Squared distance (mm^2) between the closed segments ``p1 q1`` and ``p2 q2``."""
    return segment_segment_closest(p1, q1, p2, q2)[0]
