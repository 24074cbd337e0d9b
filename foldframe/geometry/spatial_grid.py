"""Broad phase: a uniform grid over axis-aligned boxes, in numba.

Boxes are the bounding boxes of mesh elements (triangles or edges), inflated by a
margin.  Each box is entered into every grid cell it overlaps and the entries are
counting-sorted by cell ("bucket"), so building costs two passes over the boxes
and no Python loop.  Buckets are the cells themselves (a dense grid) when the
grid has at most ``_DENSE_CELLS_PER_ENTRY`` cells per entry, which is the usual
case for one surface; a sparse scene (far-apart pieces, a crumpled test mesh)
hashes its cells into a power-of-two table of buckets instead, and entries keep
their cell key so that colliding cells are told apart.  The dense grid is
the faster to build (docs/speed.md, "Numbers behind design choices"): its counting sort
touches memory in cell order.

Queries:

* :func:`box_pairs`: pairs of overlapping boxes whose elements share no vertex.
  A pair overlapping in several cells is reported once, by the cell that holds
  the low corner of the two boxes' intersection.
* :func:`point_box_pairs`: (point, box) pairs with the point inside the box and
  not a vertex of the box's element; a point lies in one cell, so no duplicates.
* :func:`box_query_pairs`: (query box, grid box) pairs of overlapping boxes whose
  elements share no vertex, for a few query boxes against a grid built earlier
  (the self-intersection constraint's local near-list updates); each pair once,
  by the same low-corner rule.

The proximity query built on these (vertex-triangle and edge-edge pairs closer
than a distance) is :mod:`foldframe.geometry.near_pairs`.

Cell size: boxes are about one mean edge length ``h`` plus twice their
inflation ``m`` wide, and the grid uses cells of ``h + 2 m`` (times
``cell_factor``), so a box touches at most 8 cells and a typical cell holds a
few elements.  A mesh with a few huge triangles would enter them into very many
cells: the build doubles the cell size until the entries stay below
``_MAX_ENTRIES_PER_BOX`` per box on average.

All arrays are int64 indices / float64 mm, C-contiguous.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


__all__ = [
    "SpatialGrid",
    "build_grid",
    "box_pairs",
    "point_box_pairs",
    "box_query_pairs",
    "element_boxes",
    "grid_cell_size",
    "candidate_triangle_pairs",
    "mean_edge_length_kernel",
]

_MAX_ENTRIES_PER_BOX = 27  # average cells per box above which the cell size is doubled
_MAX_CELLS_PER_AXIS = 1 << 20  # keeps the linear cell key well inside int64
_DENSE_CELLS_PER_ENTRY = 4  # a grid with at most this many cells per entry is stored densely
_PAIRS_PER_ELEMENT = 8  # first guess of output pairs per element; a second pass runs only if it was short
_HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: odd, about 2^64 / golden ratio


@dataclass(frozen=True, eq=False)
class SpatialGrid:
    """A built uniform grid over ``n_boxes`` boxes.

    origin : (3,) float64 mm, the low corner of cell (0, 0, 0)
    cell_size : float, mm
    dims : (3,) int64, cells per axis covering every box
    dense : bucket ``b`` is cell ``b`` (linear key ``ix + nx (iy + ny iz)``); otherwise cells
        are hashed into buckets (``shift = 64 - log2(n_buckets)``) and ``entry_cell`` holds the key
    bucket_start : (n_buckets + 1,) int64, entries of bucket b are ``bucket_start[b]:bucket_start[b + 1]``
    entry_box : (n_entries,) int64, the box of each entry
    entry_cell : (n_entries,) int64 cell keys (hashed grids; empty when dense)
    low_cell : (n_boxes, 3) int64, the cell coordinates of each box's low corner
    lo, hi : (n_boxes, 3) float64, the boxes (mm)
    """

    origin: np.ndarray
    cell_size: float
    dims: np.ndarray
    dense: bool
    shift: int
    bucket_start: np.ndarray
    entry_box: np.ndarray
    entry_cell: np.ndarray
    low_cell: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def n_entries(self) -> int:
        return len(self.entry_box)


# --------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------


@njit(cache=True)
def _bucket_of(cell, dense: bool, shift: np.uint64) -> np.int64:
    if dense:
        return cell
    return np.int64((np.uint64(cell) * _HASH_MULTIPLIER) >> shift)


@njit(cache=True)
def _cell_coord(x: float, origin: float, inv_cell: float) -> np.int64:
    return np.int64(np.floor((x - origin) * inv_cell))


@njit(cache=True)
def _cell_range(lo, hi, b, origin, inv_cell):
    return (_cell_coord(lo[b, 0], origin[0], inv_cell), _cell_coord(lo[b, 1], origin[1], inv_cell),
            _cell_coord(lo[b, 2], origin[2], inv_cell), _cell_coord(hi[b, 0], origin[0], inv_cell),
            _cell_coord(hi[b, 1], origin[1], inv_cell), _cell_coord(hi[b, 2], origin[2], inv_cell))


@njit(cache=True)
def _count_entries_kernel(lo, hi, origin, inv_cell) -> np.int64:
    """Total number of (box, cell) entries."""
    total = 0
    for b in range(lo.shape[0]):
        x0, y0, z0, x1, y1, z1 = _cell_range(lo, hi, b, origin, inv_cell)
        total += (x1 - x0 + 1) * (y1 - y0 + 1) * (z1 - z0 + 1)
    return total


@njit(cache=True)
def _bounds_kernel(lo, hi):
    """``(origin, top, finite)``: the low corner of every box, the high corner, and whether all are finite.
    (One pass; numpy's ``min(axis=0)`` over an (n, 3) array took a third of a grid's build.)"""
    origin = np.full(3, np.inf)
    top = np.full(3, -np.inf)
    finite = True
    for b in range(lo.shape[0]):
        for k in range(3):
            a = lo[b, k]
            c = hi[b, k]
            if not (np.isfinite(a) and np.isfinite(c)):
                finite = False
            origin[k] = min(origin[k], a)
            top[k] = max(top[k], c)
    return origin, top, finite


@njit(cache=True)
def mean_edge_length_kernel(vertices, edges) -> float:
    """Mean length (mm) of ``edges`` (m, 2) int64 at ``vertices`` (n, 3), m > 0, without temporaries."""
    total = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        d0 = vertices[i, 0] - vertices[j, 0]
        d1 = vertices[i, 1] - vertices[j, 1]
        d2 = vertices[i, 2] - vertices[j, 2]
        total += np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return total / edges.shape[0]


@njit(cache=True)
def _fill_grid_kernel(lo, hi, origin, inv_cell, dims, dense, shift, n_buckets, n_entries):
    """Counting sort of the (box, cell) entries by bucket: count, prefix-sum, place."""
    nx, ny = dims[0], dims[1]
    bucket_start = np.zeros(n_buckets + 1, dtype=np.int64)
    low_cell = np.empty((lo.shape[0], 3), dtype=np.int64)
    for b in range(lo.shape[0]):
        x0, y0, z0, x1, y1, z1 = _cell_range(lo, hi, b, origin, inv_cell)
        low_cell[b, 0] = x0
        low_cell[b, 1] = y0
        low_cell[b, 2] = z0
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    bucket_start[_bucket_of(ix + nx * (iy + ny * iz), dense, shift) + 1] += 1
    for i in range(n_buckets):
        bucket_start[i + 1] += bucket_start[i]
    cursor = bucket_start[:-1].copy()
    entry_box = np.empty(n_entries, dtype=np.int64)
    entry_cell = np.empty(0 if dense else n_entries, dtype=np.int64)
    for b in range(lo.shape[0]):
        x0, y0, z0, x1, y1, z1 = _cell_range(lo, hi, b, origin, inv_cell)
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    cell = ix + nx * (iy + ny * iz)
                    bucket = _bucket_of(cell, dense, shift)
                    slot = cursor[bucket]
                    cursor[bucket] += 1
                    entry_box[slot] = b
                    if not dense:
                        entry_cell[slot] = cell
    return bucket_start, entry_box, entry_cell, low_cell


@njit(cache=True)
def _share_vertex(elements, a, b) -> bool:
    for i in range(elements.shape[1]):
        for j in range(elements.shape[1]):
            if elements[a, i] == elements[b, j]:
                return True
    return False


@njit(cache=True)
def _box_pairs_kernel(bucket_start, entry_box, entry_cell, dense, low_cell, lo, hi, dims, elements,
                      out) -> np.int64:
    """Overlapping box pairs (a < b) whose elements share no vertex, each once; returns the count.

    Writes at most ``len(out)`` pairs; a count above that means "call again with more room".
    """
    nx, ny = dims[0], dims[1]
    n = 0
    cap = out.shape[0]
    largest = 0
    for bucket in range(bucket_start.shape[0] - 1):
        largest = max(largest, bucket_start[bucket + 1] - bucket_start[bucket])
    # a bucket's boxes are copied next to each other first: the all-pairs loop then reads
    # contiguous memory instead of two scattered boxes per comparison
    box = np.empty((largest, 9))
    for bucket in range(bucket_start.shape[0] - 1):
        start, stop = bucket_start[bucket], bucket_start[bucket + 1]
        for i in range(start, stop):
            b = entry_box[i]
            for k in range(3):
                box[i - start, k] = lo[b, k]
                box[i - start, 3 + k] = hi[b, k]
                box[i - start, 6 + k] = low_cell[b, k]
        for i in range(start, stop):
            cell = bucket if dense else entry_cell[i]
            u = i - start
            for j in range(i + 1, stop):
                w = j - start
                if ((not dense and entry_cell[j] != cell) or box[u, 0] > box[w, 3] or box[w, 0] > box[u, 3]
                        or box[u, 1] > box[w, 4] or box[w, 1] > box[u, 4] or box[u, 2] > box[w, 5]
                        or box[w, 2] > box[u, 5]):
                    continue
                # report the pair only from the cell holding the low corner of the overlap
                # (floor is monotone: the corner's cell is the larger of the two low cells)
                cx = np.int64(max(box[u, 6], box[w, 6]))
                cy = np.int64(max(box[u, 7], box[w, 7]))
                cz = np.int64(max(box[u, 8], box[w, 8]))
                if cx + nx * (cy + ny * cz) != cell:
                    continue
                a = entry_box[i]
                b = entry_box[j]
                if _share_vertex(elements, a, b):
                    continue
                if n < cap:
                    out[n, 0] = min(a, b)
                    out[n, 1] = max(a, b)
                n += 1
    return n


@njit(cache=True)
def _point_box_pairs_kernel(points, point_ids, bucket_start, entry_box, entry_cell, dense, lo, hi, origin,
                            inv_cell, dims, shift, elements, out) -> np.int64:
    """(point id, box) pairs, point inside the box and not a vertex of its element; returns the count."""
    n = 0
    cap = out.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    for k in range(point_ids.shape[0]):
        p = point_ids[k]
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        ix = _cell_coord(px, origin[0], inv_cell)
        iy = _cell_coord(py, origin[1], inv_cell)
        iz = _cell_coord(pz, origin[2], inv_cell)
        if ix < 0 or iy < 0 or iz < 0 or ix >= nx or iy >= ny or iz >= nz:
            continue
        cell = ix + nx * (iy + ny * iz)
        bucket = _bucket_of(cell, dense, shift)
        for i in range(bucket_start[bucket], bucket_start[bucket + 1]):
            if not dense and entry_cell[i] != cell:
                continue
            b = entry_box[i]
            if (px < lo[b, 0] or px > hi[b, 0] or py < lo[b, 1] or py > hi[b, 1] or pz < lo[b, 2]
                    or pz > hi[b, 2]):
                continue
            own = False
            for c in range(elements.shape[1]):
                if elements[b, c] == p:
                    own = True
            if own:
                continue
            if n < cap:
                out[n, 0] = p
                out[n, 1] = b
            n += 1
    return n


@njit(cache=True)
def _box_query_kernel(qlo, qhi, query_ids, query_elements, bucket_start, entry_box, entry_cell, dense, low_cell,
                      lo, hi, origin, inv_cell, dims, shift, elements, out) -> np.int64:
    """(query id, box) pairs: query box ``k`` (element ``query_ids[k]``) overlapping grid box ``b``,
    the two elements sharing no vertex; each pair once (from the cell holding the low corner of
    the overlap, as in :func:`_box_pairs_kernel`).  Returns the count (may exceed ``len(out)``)."""
    n = 0
    cap = out.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    for k in range(query_ids.shape[0]):
        q = query_ids[k]
        x0 = _cell_coord(qlo[k, 0], origin[0], inv_cell)
        y0 = _cell_coord(qlo[k, 1], origin[1], inv_cell)
        z0 = _cell_coord(qlo[k, 2], origin[2], inv_cell)
        x1 = _cell_coord(qhi[k, 0], origin[0], inv_cell)
        y1 = _cell_coord(qhi[k, 1], origin[1], inv_cell)
        z1 = _cell_coord(qhi[k, 2], origin[2], inv_cell)
        if x1 < 0 or y1 < 0 or z1 < 0 or x0 >= nx or y0 >= ny or z0 >= nz:
            continue  # beyond every grid box (they lie in cells 0 .. dims - 1): the common case of few boxes
        x0, y0, z0 = max(x0, 0), max(y0, 0), max(z0, 0)
        x1, y1, z1 = min(x1, nx - 1), min(y1, ny - 1), min(z1, nz - 1)
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    cell = ix + nx * (iy + ny * iz)
                    bucket = _bucket_of(cell, dense, shift)
                    for i in range(bucket_start[bucket], bucket_start[bucket + 1]):
                        if not dense and entry_cell[i] != cell:
                            continue
                        b = entry_box[i]
                        if (qlo[k, 0] > hi[b, 0] or lo[b, 0] > qhi[k, 0] or qlo[k, 1] > hi[b, 1]
                                or lo[b, 1] > qhi[k, 1] or qlo[k, 2] > hi[b, 2] or lo[b, 2] > qhi[k, 2]):
                            continue
                        # the clamped low cell of the query is the true one wherever an overlap is
                        # possible (grid boxes lie in cells 0 .. dims - 1)
                        if (max(x0, low_cell[b, 0]) != ix or max(y0, low_cell[b, 1]) != iy
                                or max(z0, low_cell[b, 2]) != iz):
                            continue
                        shared = False
                        for u in range(query_elements.shape[1]):
                            for w in range(elements.shape[1]):
                                if query_elements[q, u] == elements[b, w]:
                                    shared = True
                        if shared:
                            continue
                        if n < cap:
                            out[n, 0] = q
                            out[n, 1] = b
                        n += 1
    return n


@njit(cache=True)
def _element_boxes_kernel(vertices, elements, margin, lo, hi) -> None:
    for e in range(elements.shape[0]):
        for k in range(3):
            a = vertices[elements[e, 0], k]
            b = a
            for c in range(1, elements.shape[1]):
                x = vertices[elements[e, c], k]
                a = min(a, x)
                b = max(b, x)
            lo[e, k] = a - margin
            hi[e, k] = b + margin


# --------------------------------------------------------------------------
# Python wrappers
# --------------------------------------------------------------------------


def element_boxes(vertices: np.ndarray, elements: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounding boxes of mesh elements inflated by ``margin`` mm on every side.

    vertices : (n_vertices, 3) float64 mm; elements : (n_elements, k) int64 (faces k = 3, edges k = 2).
    Returns ``lo, hi``, each (n_elements, 3) float64 mm.
    """
    lo = np.empty((len(elements), 3))
    hi = np.empty((len(elements), 3))
    _element_boxes_kernel(vertices, elements, float(margin), lo, hi)
    return lo, hi


def grid_cell_size(vertices: np.ndarray, edges: np.ndarray, margin: float, cell_factor: float = 1.0) -> float:
    """Cell size (mm) for boxes of elements inflated by ``margin``: ``cell_factor (h + 2 margin)``.

    ``h`` is the mean edge length at ``vertices``; edges : (n_edges, 2) int64.
    """
    if len(edges):
        h = float(mean_edge_length_kernel(np.ascontiguousarray(vertices, dtype=np.float64),
                                           np.ascontiguousarray(edges, dtype=np.int64)))
    else:
        h = 1.0
    return cell_factor * (h + 2.0 * margin)


def build_grid(lo: np.ndarray, hi: np.ndarray, cell_size: float) -> SpatialGrid:
    """Enter boxes ``lo, hi`` ((n, 3) float64 mm) into a uniform grid of ``cell_size`` mm cells.

    The cell size is doubled while boxes would occupy more than ``_MAX_ENTRIES_PER_BOX``
    cells on average (huge elements), or the grid would exceed 2^20 cells per axis.
    """
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    n_boxes = len(lo)
    empty = np.zeros(0, dtype=np.int64)
    if n_boxes == 0:
        return SpatialGrid(np.zeros(3), float(cell_size), np.ones(3, dtype=np.int64), True, 0,
                           np.zeros(2, dtype=np.int64), empty, empty, np.zeros((0, 3), dtype=np.int64), lo, hi)
    origin, top, finite = _bounds_kernel(lo, hi)
    if not finite:
        raise ValueError("build_grid: boxes must be finite")
    extent = top - origin
    cell = float(cell_size) if cell_size > 0 else float(extent.max() or 1.0)
    while True:
        # the same float operations as _cell_coord, so the largest coordinate is dims - 1
        dims = np.floor(extent * (1.0 / cell)).astype(np.int64) + 1
        if dims.max() <= _MAX_CELLS_PER_AXIS:
            total = int(_count_entries_kernel(lo, hi, origin, 1.0 / cell))
            if total <= _MAX_ENTRIES_PER_BOX * n_boxes:
                break
        cell *= 2.0
    n_cells = int(np.prod(dims.astype(np.float64)))
    dense = n_cells <= _DENSE_CELLS_PER_ENTRY * total
    if dense:
        n_buckets, shift = n_cells, 0
    else:
        bits = max(4, int(np.ceil(np.log2(2 * total))))
        n_buckets, shift = 1 << bits, 64 - bits
    bucket_start, entry_box, entry_cell, low_cell = _fill_grid_kernel(
        lo, hi, origin, 1.0 / cell, dims, dense, np.uint64(shift), n_buckets, total)
    return SpatialGrid(origin=origin, cell_size=cell, dims=dims, dense=dense, shift=shift,
                       bucket_start=bucket_start, entry_box=entry_box, entry_cell=entry_cell, low_cell=low_cell,
                       lo=lo, hi=hi)


def _grow_until_it_fits(run, capacity: int) -> np.ndarray:
    """Call ``run(out)`` with an (capacity, 2) buffer; rerun once with the exact size if it overflowed."""
    out = np.empty((max(capacity, 16), 2), dtype=np.int64)
    n = int(run(out))
    if n > len(out):
        out = np.empty((n, 2), dtype=np.int64)
        n = int(run(out))
    return out[:n]


def box_pairs(grid: SpatialGrid, elements: np.ndarray) -> np.ndarray:
    """Pairs ``(a, b)``, ``a < b``, of overlapping boxes whose elements share no vertex, each once.

    elements : (n_boxes, k) int64 vertex indices of each box's element.  Returns (n_pairs, 2)
    int64 in grid order (not sorted).
    """
    elements = np.ascontiguousarray(elements, dtype=np.int64)

    def run(out):
        return _box_pairs_kernel(grid.bucket_start, grid.entry_box, grid.entry_cell, grid.dense, grid.low_cell,
                                 grid.lo, grid.hi, grid.dims, elements, out)

    return _grow_until_it_fits(run, _PAIRS_PER_ELEMENT * len(grid.lo))


def point_box_pairs(grid: SpatialGrid, points: np.ndarray, elements: np.ndarray,
                    point_ids: np.ndarray | None = None) -> np.ndarray:
    """Pairs ``(p, b)``: point ``points[p]`` inside box ``b`` and not a vertex of element ``b``.

    points : (n_points, 3) float64 mm (vertex positions, so a point index is a vertex index);
    point_ids : (k,) int64, the points to query (default all).  Returns (n_pairs, 2) int64.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    elements = np.ascontiguousarray(elements, dtype=np.int64)
    ids = np.arange(len(points), dtype=np.int64) if point_ids is None else np.ascontiguousarray(point_ids,
                                                                                                 dtype=np.int64)
    inv = 1.0 / grid.cell_size

    def run(out):
        return _point_box_pairs_kernel(points, ids, grid.bucket_start, grid.entry_box, grid.entry_cell, grid.dense,
                                       grid.lo, grid.hi, grid.origin, inv, grid.dims, np.uint64(grid.shift),
                                       elements, out)

    return _grow_until_it_fits(run, _PAIRS_PER_ELEMENT * len(ids))


def box_query_pairs(grid: SpatialGrid, qlo: np.ndarray, qhi: np.ndarray, query_ids: np.ndarray,
                    query_elements: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Pairs ``(query_ids[k], b)``: query box ``qlo[k], qhi[k]`` ((k, 3) float64 mm) overlapping box ``b``
    of ``grid``, element ``query_elements[query_ids[k]]`` sharing no vertex with ``elements[b]``.

    Each pair once; query boxes may reach outside the grid.  Costs the query boxes' cells, not
    the grid's size.  Returns (n_pairs, 2) int64.
    """
    qlo = np.ascontiguousarray(qlo, dtype=np.float64)
    qhi = np.ascontiguousarray(qhi, dtype=np.float64)
    ids = np.ascontiguousarray(query_ids, dtype=np.int64)
    query_elements = np.ascontiguousarray(query_elements, dtype=np.int64)
    elements = np.ascontiguousarray(elements, dtype=np.int64)
    inv = 1.0 / grid.cell_size

    def run(out):
        return _box_query_kernel(qlo, qhi, ids, query_elements, grid.bucket_start, grid.entry_box, grid.entry_cell,
                                 grid.dense, grid.low_cell, grid.lo, grid.hi, grid.origin, inv, grid.dims,
                                 np.uint64(grid.shift), elements, out)

    return _grow_until_it_fits(run, 4 * _PAIRS_PER_ELEMENT * len(ids))


def candidate_triangle_pairs(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray, margin: float = 0.0,
                             cell_factor: float = 1.0) -> np.ndarray:
    """Triangle pairs sharing no vertex whose bounding boxes, inflated by ``margin / 2`` mm, overlap.

    Every pair of triangles closer than ``margin`` is among them.  vertices (n, 3) float64 mm;
    faces (m, 3), edges (e, 2) int64.  Returns (k, 2) int64 with ``k[:, 0] < k[:, 1]``.
    """
    lo, hi = element_boxes(vertices, faces, 0.5 * margin)
    grid = build_grid(lo, hi, grid_cell_size(vertices, edges, 0.5 * margin, cell_factor))
    return box_pairs(grid, faces)
