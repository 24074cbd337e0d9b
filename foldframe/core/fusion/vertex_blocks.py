"""Blocks of elements with disjoint vertices: what lets a fused pass scatter from several threads.

The vertices are cut into ``n_parts`` slabs of equal count along the axis of largest extent (at
the positions given: any cut is correct, a planar one keeps few elements across it).  An element
whose vertices all lie in one slab belongs to that slab's block; the others (those the cuts
cross, a few percent) form one last block, run serially after the parallel ones.  No two
elements of different parallel blocks share a vertex, so their scatters never race; the order
within each block is the element order, so the sums are the same on every run.
"""
from __future__ import annotations

import numpy as np


def vertex_parts(positions: np.ndarray, n_parts: int) -> np.ndarray:
    """Each vertex's slab, (n_vertices,) int64 in ``0..n_parts-1``; positions (n_vertices, 3) mm."""
    axis = int(np.argmax(np.ptp(positions, axis=0)))
    rank = np.empty(positions.shape[0], dtype=np.int64)
    rank[np.argsort(positions[:, axis], kind="stable")] = np.arange(positions.shape[0])
    return rank * n_parts // positions.shape[0]


def element_blocks(positions: np.ndarray, elements: np.ndarray, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """``(block_start, order)`` for ``elements`` (n_elements, k) int64 over ``n_parts`` slabs.

    ``order`` (n_elements,) int64 lists the elements block by block (each block in element order);
    block ``b`` is ``order[block_start[b]:block_start[b + 1]]``, ``b = 0..n_parts`` (the last one
    the elements between slabs); ``block_start`` is (n_parts + 2,) int64.
    """
    parts = vertex_parts(positions, n_parts)[elements]
    inside = np.all(parts == parts[:, :1], axis=1)
    block = np.where(inside, parts[:, 0], n_parts)
    order = np.argsort(block, kind="stable").astype(np.int64)
    counts = np.bincount(block, minlength=n_parts + 1)
    block_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return block_start, np.ascontiguousarray(order)
