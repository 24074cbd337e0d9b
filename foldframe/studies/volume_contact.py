"""The volumetric yardstick's surface contact (``../shared/VOLUME.md``, "Contact"), in numba.

Candidates: every (surface node, boundary face not containing it) pair whose closest distance is
below ``h_s``, found from a uniform grid of cells at least ``8 a`` wide holding the faces by
centroid, visiting all 27 neighbour cells of a node's cell.  The cell is widened to
``h_s + `` the largest centroid-to-corner distance when faces are that large, so that the 27 cells
always hold every face within ``h_s`` (the list is complete: the forces do not depend on the grid).
Force for a pair at distance ``r < h_c``: ``(h_c - r) / h_c * k_c a^2`` away from the closest
point, mirrored in the face's plane (or reversed) when the node is on the face's inner side (so it
pushes toward the outer side), along the face normal at ``r = 0``; ``+fn`` on the node, ``-w fn`` on the face's corners.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

MOST_CELLS_PER_FACE = 8
"""The grid is coarsened until it has at most this many cells per face (plus 1,000): its memory stays
that of the face list even when ``a`` is small against the brain."""


@njit(cache=True, inline="always")
def _dot(ux, uy, uz, wx, wy, wz):
    return ux * wx + uy * wy + uz * wz


@njit(cache=True)
def closest_weights(p, a, b, c):
    """Barycentric weights (on a, b, c) of the point of triangle (a, b, c) closest to p (3-vectors):
    the vertex, edge or face region, tested in the order a, b, ab, c, ac, bc, face."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    acx, acy, acz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    d1 = _dot(abx, aby, abz, p[0] - a[0], p[1] - a[1], p[2] - a[2])
    d2 = _dot(acx, acy, acz, p[0] - a[0], p[1] - a[1], p[2] - a[2])
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    d3 = _dot(abx, aby, abz, p[0] - b[0], p[1] - b[1], p[2] - b[2])
    d4 = _dot(acx, acy, acz, p[0] - b[0], p[1] - b[1], p[2] - b[2])
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return 1.0 - t, t, 0.0
    d5 = _dot(abx, aby, abz, p[0] - c[0], p[1] - c[1], p[2] - c[2])
    d6 = _dot(acx, acy, acz, p[0] - c[0], p[1] - c[1], p[2] - c[2])
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return 1.0 - t, 0.0, t
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - t, t
    denom = 1.0 / (va + vb + vc)
    v, w = vb * denom, vc * denom
    return 1.0 - v - w, v, w


@njit(cache=True)
def _distance_to_face(x, face, i):
    """Distance from node i to the triangle ``face`` (3 node indices) at positions x."""
    wa, wb, wc = closest_weights(x[i], x[face[0]], x[face[1]], x[face[2]])
    r2 = 0.0
    for k in range(3):
        q = wa * x[face[0], k] + wb * x[face[1], k] + wc * x[face[2], k]
        r2 += (x[i, k] - q) ** 2
    return math.sqrt(r2)


@njit(cache=True)
def _face_grid(x, faces, surface, h_s, cell):
    """Faces binned by centroid: (origin, cell width, dims, start, order); ``order[start[c]:start[c+1]]``
    are the faces of linear cell c."""
    n_faces = faces.shape[0]
    centre = np.empty((n_faces, 3))
    widest = 0.0
    for j in range(n_faces):
        for k in range(3):
            centre[j, k] = (x[faces[j, 0], k] + x[faces[j, 1], k] + x[faces[j, 2], k]) / 3.0
        for q in range(3):
            widest = max(widest, math.sqrt(np.sum((x[faces[j, q]] - centre[j]) ** 2)))
    cell = max(cell, h_s + widest)
    lo = np.empty(3)
    span = np.empty(3)
    for k in range(3):
        lo[k] = min(centre[:, k].min(), x[surface, k].min())
        span[k] = max(centre[:, k].max(), x[surface, k].max()) - lo[k]
    while (math.floor(span[0] / cell) + 1) * (math.floor(span[1] / cell) + 1) * (math.floor(span[2] / cell) + 1) \
            > MOST_CELLS_PER_FACE * n_faces + 1000:
        cell *= 1.5
    dims = np.array([int(math.floor(span[k] / cell)) + 1 for k in range(3)])
    key = np.empty(n_faces, dtype=np.int64)
    for j in range(n_faces):
        c = [min(int(math.floor((centre[j, k] - lo[k]) / cell)), dims[k] - 1) for k in range(3)]
        key[j] = (c[0] * dims[1] + c[1]) * dims[2] + c[2]
    order = np.argsort(key, kind="mergesort")
    start = np.searchsorted(key[order], np.arange(dims[0] * dims[1] * dims[2] + 1))
    return lo, cell, dims, start, order


@njit(cache=True)
def candidate_pairs(x, surface, faces, h_s, cell):
    """(surface node, face) pairs, the face not containing the node, closer than ``h_s``: (m, 2) int64."""
    lo, cell, dims, start, order = _face_grid(x, faces, surface, h_s, cell)
    found = np.empty((max(16, 4 * surface.shape[0]), 2), dtype=np.int64)
    m = 0
    for i in surface:
        home = [int(math.floor((x[i, k] - lo[k]) / cell)) for k in range(3)]
        for c0 in range(max(home[0] - 1, 0), min(home[0] + 2, dims[0])):
            for c1 in range(max(home[1] - 1, 0), min(home[1] + 2, dims[1])):
                for c2 in range(max(home[2] - 1, 0), min(home[2] + 2, dims[2])):
                    linear = (c0 * dims[1] + c1) * dims[2] + c2
                    for j in order[start[linear]:start[linear + 1]]:
                        face = faces[j]
                        if face[0] == i or face[1] == i or face[2] == i or _distance_to_face(x, face, i) >= h_s:
                            continue
                        if m == found.shape[0]:
                            found = np.concatenate((found, np.empty_like(found)))
                        found[m, 0], found[m, 1] = i, j
                        m += 1
    return found[:m].copy()


@njit(cache=True)
def moved_beyond(x, surface, built_at, limit):
    """Whether some surface node is farther than ``limit`` from its position in ``built_at`` (n_surface, 3)."""
    for k in range(surface.shape[0]):
        i = surface[k]
        if (x[i, 0] - built_at[k, 0]) ** 2 + (x[i, 1] - built_at[k, 1]) ** 2 + (x[i, 2] - built_at[k, 2]) ** 2 \
                > limit * limit:
            return True
    return False


@njit(cache=True)
def contact_forces(x, faces, pairs, h_c, scale, mirror, f):
    """The contact force of every candidate pair closer than ``h_c`` added into f; ``scale = k_c a^2``;
    ``mirror``: a push from the face's inner side is mirrored in the face's plane, else reversed."""
    for k in range(pairs.shape[0]):
        i, face = pairs[k, 0], faces[pairs[k, 1]]
        a, b, c = x[face[0]], x[face[1]], x[face[2]]
        wa, wb, wc = closest_weights(x[i], a, b, c)
        away = x[i] - (wa * a + wb * b + wc * c)
        r = math.sqrt(np.sum(away * away))
        if r >= h_c:
            continue
        normal = np.cross(b - a, c - a)
        normal /= math.sqrt(np.sum(normal * normal))
        direction = away / r if r > 0.0 else normal
        if np.sum(away * normal) < 0.0:
            direction = direction - 2.0 * np.sum(direction * normal) * normal if mirror else -direction
        fn = (h_c - r) / h_c * scale * direction
        f[i] += fn
        f[face[0]] -= wa * fn
        f[face[1]] -= wb * fn
        f[face[2]] -= wc * fn
