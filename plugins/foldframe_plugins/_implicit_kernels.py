"""The sparse block machinery of the `implicit-newmark` integrator: numba kernels for the Newmark
increments and residuals, the symmetric 3x3-block matrix ``A = M + gamma dt C + beta dt^2 K``
(:class:`BlockMatrix`, assembled from the forces' :class:`~foldframe.plugin.MatrixBlocks`: two-body
pairs, k-body elements and a diagonal) and its block-Jacobi preconditioned conjugate gradients.

Arrays: vectors (n_vertices, 3) float64; blocks (.., 3, 3) float64; indices int64.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from foldframe.plugin import MatrixBlocks

@njit(cache=True)
def predict_increments_kernel(v: np.ndarray, a: np.ndarray, dt: float, dx: np.ndarray, dv: np.ndarray) -> None:
    """The explicit predictor's increments: ``dx = dt v + dt^2/2 a``, ``dv = dt a``.  All (n_vertices, 3)."""
    half_dt2 = 0.5 * dt * dt
    for i in range(v.shape[0]):
        for k in range(3):
            dx[i, k] = dt * v[i, k] + half_dt2 * a[i, k]
            dv[i, k] = dt * a[i, k]


@njit(cache=True)
def residual_kernel(force: np.ndarray, mass: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
    """``out = F - M a`` (n_vertices, 3), force units."""
    for i in range(force.shape[0]):
        for k in range(3):
            out[i, k] = force[i, k] - mass[i] * a[i, k]


@njit(cache=True)
def subtract_pair_product_kernel(pairs: np.ndarray, blocks: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """``out -= B vec`` for a two-body :class:`MatrixBlocks` term, without assembling it:
    ``w = B_s (vec_i - vec_j)``, ``out_i -= w``, ``out_j += w``.  vec, out (n_vertices, 3)."""
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        d0 = vec[i, 0] - vec[j, 0]
        d1 = vec[i, 1] - vec[j, 1]
        d2 = vec[i, 2] - vec[j, 2]
        for a in range(3):
            w = blocks[s, a, 0] * d0 + blocks[s, a, 1] * d1 + blocks[s, a, 2] * d2
            out[i, a] -= w
            out[j, a] += w


@njit(cache=True)
def subtract_element_product_kernel(elements: np.ndarray, blocks: np.ndarray, vec: np.ndarray,
                                    out: np.ndarray) -> None:
    """``out -= B vec`` for a k-body :class:`MatrixBlocks` term: ``out_{el[a]} -= sum_b B_ab vec_{el[b]}``.
    elements (n_elements, k) int64; blocks (n_elements, k, k, 3, 3); vec, out (n_vertices, 3)."""
    k = elements.shape[1]
    for e in range(elements.shape[0]):
        for a in range(k):
            i = elements[e, a]
            for b in range(k):
                j = elements[e, b]
                for r in range(3):
                    out[i, r] -= (blocks[e, a, b, r, 0] * vec[j, 0] + blocks[e, a, b, r, 1] * vec[j, 1]
                                  + blocks[e, a, b, r, 2] * vec[j, 2])


@njit(cache=True)
def subtract_diagonal_product_kernel(diagonal: np.ndarray, vec: np.ndarray, out: np.ndarray) -> None:
    """``out_i -= d_i vec_i`` (a diagonal :class:`MatrixBlocks` term).  vec, out (n_vertices, 3)."""
    for i in range(vec.shape[0]):
        for k in range(3):
            out[i, k] -= diagonal[i] * vec[i, k]


@njit(cache=True)
def implicit_correct_kernel(x_old: np.ndarray, dx: np.ndarray, v: np.ndarray, dv: np.ndarray, a: np.ndarray,
                            da: np.ndarray, dt: float, beta: float, gamma: float, x_new: np.ndarray) -> None:
    """``x_new = x_old + dx + beta dt^2 da``; in place ``v += dv + gamma dt da``, ``a += da``.
    All (n_vertices, 3)."""
    wx = beta * dt * dt
    wv = gamma * dt
    for i in range(x_old.shape[0]):
        for k in range(3):
            x_new[i, k] = x_old[i, k] + dx[i, k] + wx * da[i, k]
            v[i, k] += dv[i, k] + wv * da[i, k]
            a[i, k] += da[i, k]


@njit(cache=True)
def newton_update_kernel(x_new: np.ndarray, v: np.ndarray, a: np.ndarray, da: np.ndarray, dda: np.ndarray,
                         dt: float, beta: float, gamma: float) -> None:
    """A further Newton correction ``dda``: ``x_new += beta dt^2 dda``, ``v += gamma dt dda``,
    ``a += dda``, ``da += dda``.  All (n_vertices, 3), in place."""
    wx = beta * dt * dt
    wv = gamma * dt
    for i in range(x_new.shape[0]):
        for k in range(3):
            x_new[i, k] += wx * dda[i, k]
            v[i, k] += wv * dda[i, k]
            a[i, k] += dda[i, k]
            da[i, k] += dda[i, k]


@njit(cache=True)
def add_diagonal_kernel(diag: np.ndarray, values: np.ndarray, coef: float) -> None:
    """Add ``coef values_i I_3`` to the diagonal block of every vertex i. diag (n_vertices, 3, 3)."""
    for i in range(diag.shape[0]):
        w = coef * values[i]
        diag[i, 0, 0] += w
        diag[i, 1, 1] += w
        diag[i, 2, 2] += w


@njit(cache=True)
def scatter_pair_blocks_kernel(diag: np.ndarray, off: np.ndarray, pairs: np.ndarray, slots: np.ndarray,
                               blocks: np.ndarray, coef: float) -> None:
    """Add a two-body term ``coef B_s``: ``+`` at the diagonal blocks (i, i), (j, j) and ``-`` at the
    off-diagonal block of the pair, stored once (``off[slots[s]]``, B_s symmetric).

    diag (n_vertices, 3, 3); off (n_unique_pairs, 3, 3); pairs (n_pairs, 2), slots (n_pairs,) int64;
    blocks (n_pairs, 3, 3).
    """
    for s in range(pairs.shape[0]):
        i = pairs[s, 0]
        j = pairs[s, 1]
        u = slots[s]
        for a in range(3):
            for b in range(3):
                w = coef * blocks[s, a, b]
                diag[i, a, b] += w
                diag[j, a, b] += w
                off[u, a, b] -= w


@njit(cache=True)
def scatter_element_blocks_kernel(diag: np.ndarray, off: np.ndarray, elements: np.ndarray, slots: np.ndarray,
                                  blocks: np.ndarray, coef: float) -> None:
    """Add a k-body term ``coef B``: block ``[e, a, b]`` at ``(el[a], el[b])``; of the two off-diagonal
    blocks of a pair only the one with ``el[a] < el[b]`` is stored (``off[slots[e, a, b]]``).

    diag (n_vertices, 3, 3); off (n_unique_pairs, 3, 3); elements (n_elements, k), slots
    (n_elements, k, k) int64 (-1 where not stored); blocks (n_elements, k, k, 3, 3).
    """
    k = elements.shape[1]
    for e in range(elements.shape[0]):
        for a in range(k):
            i = elements[e, a]
            for b in range(k):
                j = elements[e, b]
                if i == j:
                    for r in range(3):
                        for c in range(3):
                            diag[i, r, c] += coef * blocks[e, a, b, r, c]
                elif i < j:
                    u = slots[e, a, b]
                    for r in range(3):
                        for c in range(3):
                            off[u, r, c] += coef * blocks[e, a, b, r, c]


@njit(cache=True)
def invert_blocks_kernel(diag: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = diag[i]^-1`` for every 3x3 block (adjugate / determinant)."""
    for i in range(diag.shape[0]):
        m = diag[i]
        c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
        c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
        c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
        det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
        inv = 1.0 / det
        out[i, 0, 0] = c00 * inv
        out[i, 1, 0] = c01 * inv
        out[i, 2, 0] = c02 * inv
        out[i, 0, 1] = (m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) * inv
        out[i, 1, 1] = (m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) * inv
        out[i, 2, 1] = (m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) * inv
        out[i, 0, 2] = (m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) * inv
        out[i, 1, 2] = (m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) * inv
        out[i, 2, 2] = (m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) * inv


@njit(cache=True)
def apply_block_diagonal_kernel(inv: np.ndarray, r: np.ndarray, out: np.ndarray) -> None:
    """``out_i = inv_i r_i`` per vertex; r, out flat (3 n_vertices,); inv (n_vertices, 3, 3)."""
    for i in range(inv.shape[0]):
        r0 = r[3 * i]
        r1 = r[3 * i + 1]
        r2 = r[3 * i + 2]
        for a in range(3):
            out[3 * i + a] = inv[i, a, 0] * r0 + inv[i, a, 1] * r1 + inv[i, a, 2] * r2


@njit(cache=True)
def symmetric_matvec_kernel(diag: np.ndarray, pairs: np.ndarray, off: np.ndarray, x: np.ndarray,
                            y: np.ndarray) -> None:
    """``y = A x`` for A stored as diagonal blocks and one off-diagonal block per unordered pair
    (block (i, j) = off[u], block (j, i) = off[u]^T).  x, y (n_vertices, 3)."""
    for i in range(diag.shape[0]):
        x0 = x[i, 0]
        x1 = x[i, 1]
        x2 = x[i, 2]
        for a in range(3):
            y[i, a] = diag[i, a, 0] * x0 + diag[i, a, 1] * x1 + diag[i, a, 2] * x2
    for u in range(pairs.shape[0]):
        i = pairs[u, 0]
        j = pairs[u, 1]
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        xj0 = x[j, 0]
        xj1 = x[j, 1]
        xj2 = x[j, 2]
        for a in range(3):
            y[i, a] += off[u, a, 0] * xj0 + off[u, a, 1] * xj1 + off[u, a, 2] * xj2
            y[j, a] += off[u, 0, a] * xi0 + off[u, 1, a] * xi1 + off[u, 2, a] * xi2


@njit(cache=True)
def _apply_inverse(inv: np.ndarray, r: np.ndarray, z: np.ndarray) -> float:
    """``z_i = inv_i r_i``; returns ``r . z``."""
    rz = 0.0
    for i in range(r.shape[0]):
        r0 = r[i, 0]
        r1 = r[i, 1]
        r2 = r[i, 2]
        for a in range(3):
            z[i, a] = inv[i, a, 0] * r0 + inv[i, a, 1] * r1 + inv[i, a, 2] * r2
            rz += r[i, a] * z[i, a]
    return rz


@njit(cache=True)
def pcg_kernel(diag: np.ndarray, pairs: np.ndarray, off: np.ndarray, inv: np.ndarray, b: np.ndarray,
               x: np.ndarray, rtol: float, max_iterations: int, r: np.ndarray, z: np.ndarray, p: np.ndarray,
               q: np.ndarray) -> tuple:
    """Preconditioned conjugate gradients for ``A x = b``, A symmetric positive definite in the
    storage of :func:`symmetric_matvec_kernel`, block-Jacobi preconditioner ``inv`` (n_vertices, 3, 3);
    ``x`` holds the start and the result.

    b, x, r, z, p, q : (n_vertices, 3) float64 (r, z, p, q are scratch).  Stops when
    ``|b - A x| <= rtol |b|``.  Returns ``(iterations, |b - A x| / |b|, status)``: status 0
    converged, 1 ``max_iterations`` reached, 2 breakdown (a direction of non-positive
    curvature ``p . A p <= 0``: A is not positive definite, or values became non-finite).
    """
    n = b.shape[0]
    symmetric_matvec_kernel(diag, pairs, off, x, q)
    b2 = 0.0
    r2 = 0.0
    for i in range(n):
        for a in range(3):
            r[i, a] = b[i, a] - q[i, a]
            b2 += b[i, a] * b[i, a]
            r2 += r[i, a] * r[i, a]
    if b2 == 0.0:
        for i in range(n):
            for a in range(3):
                x[i, a] = 0.0
        return 0, 0.0, 0
    stop2 = rtol * rtol * b2
    if r2 <= stop2:
        return 0, np.sqrt(r2 / b2), 0
    rz = _apply_inverse(inv, r, z)
    for i in range(n):
        for a in range(3):
            p[i, a] = z[i, a]
    for it in range(1, max_iterations + 1):
        symmetric_matvec_kernel(diag, pairs, off, p, q)
        pq = 0.0
        for i in range(n):
            for a in range(3):
                pq += p[i, a] * q[i, a]
        if not (pq > 0.0):
            return it, np.sqrt(r2 / b2), 2
        alpha = rz / pq
        r2 = 0.0
        for i in range(n):
            for a in range(3):
                x[i, a] += alpha * p[i, a]
                r[i, a] -= alpha * q[i, a]
                r2 += r[i, a] * r[i, a]
        if not np.isfinite(r2):
            return it, np.inf, 2
        if r2 <= stop2:
            return it, np.sqrt(r2 / b2), 0
        rz_new = _apply_inverse(inv, r, z)
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            for a in range(3):
                p[i, a] = z[i, a] + beta * p[i, a]
    return max_iterations, np.sqrt(r2 / b2), 1


# -- the matrix ---------------------------------------------------------------------------------
class BlockMatrix:
    """``M + sum of coef * MatrixBlocks`` in 3x3 blocks, symmetric storage, pattern built once.

    Storage: ``diag`` (n_vertices, 3, 3), the diagonal blocks, and ``off`` (n_unique_pairs, 3, 3),
    one block per unordered vertex pair ``pairs[u] = (i, j)``, ``i < j`` (block (j, i) is its
    transpose): half the memory traffic of a full block-CSR matrix in the CG matrix-vector
    products.  ``n_vertices``: block rows; ``pair_arrays``: the ``pairs`` arrays (n, 2) int64 of
    every two-body term.  :meth:`fill` refills the numbers in place (numba kernels);
    :meth:`scipy_matrix` gives the same matrix as a scipy BSR (3x3 blocks) for scipy's solvers.
    """

    def __init__(self, n_vertices: int, pair_arrays: list[np.ndarray],
                 element_arrays: tuple[np.ndarray, ...] | list[np.ndarray] = ()) -> None:
        n = n_vertices
        keys_of = []
        for pairs in pair_arrays:
            i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
            keys_of.append(np.minimum(i, j) * n + np.maximum(i, j))
        element_keys = []
        for elements in element_arrays:  # (n_elements, k): key of every ordered corner pair (a, b)
            el = elements.astype(np.int64)
            i, j = el[:, :, None], el[:, None, :]
            element_keys.append((np.minimum(i, j) * n + np.maximum(i, j), i < j))
        stored = [k[upper] for k, upper in element_keys]
        keys = (np.unique(np.concatenate(keys_of + stored)) if keys_of or stored else np.zeros(0, dtype=np.int64))
        self.n_vertices = n
        self.pairs = np.ascontiguousarray(np.stack([keys // n, keys % n], axis=1), dtype=np.int64)
        if np.any(self.pairs[:, 0] == self.pairs[:, 1]):
            raise ValueError("a two-body matrix term joins a vertex to itself")
        self.slots = {id(pairs): np.searchsorted(keys, k).astype(np.int64) for pairs, k in zip(pair_arrays, keys_of)}
        self.element_slots = {id(el): np.where(upper, np.searchsorted(keys, k), -1).astype(np.int64)
                              for el, (k, upper) in zip(element_arrays, element_keys)}
        self.diag = np.zeros((n, 3, 3))
        self.off = np.zeros((len(keys), 3, 3))
        self.inverse_diagonal = np.zeros((n, 3, 3))

    def fill(self, mass: np.ndarray, terms: list[tuple[MatrixBlocks, float]]) -> None:
        """``A = diag(mass) + sum coef * term`` (terms: (MatrixBlocks, coef)); then the inverse
        diagonal blocks for the preconditioner."""
        self.diag.fill(0.0)
        self.off.fill(0.0)
        add_diagonal_kernel(self.diag, mass, 1.0)
        for blocks, coef in terms:
            if blocks.diagonal is not None:
                add_diagonal_kernel(self.diag, np.ascontiguousarray(blocks.diagonal, dtype=np.float64), coef)
            if blocks.pairs is not None:
                scatter_pair_blocks_kernel(self.diag, self.off, blocks.pairs, self.slots[id(blocks.pairs)],
                                           blocks.blocks, coef)
            if blocks.elements is not None:
                scatter_element_blocks_kernel(self.diag, self.off, blocks.elements,
                                              self.element_slots[id(blocks.elements)], blocks.element_blocks, coef)
        invert_blocks_kernel(self.diag, self.inverse_diagonal)

    def scipy_matrix(self) -> sp.bsr_matrix:
        """The (3n, 3n) matrix as a scipy BSR matrix with 3x3 blocks (built on each call)."""
        n = self.n_vertices
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        rows = np.concatenate([np.arange(n), i, j])
        cols = np.concatenate([np.arange(n), j, i])
        blocks = np.concatenate([self.diag, self.off, self.off.transpose(0, 2, 1)])
        order = np.lexsort((cols, rows))
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return sp.bsr_matrix((blocks[order], cols[order], indptr), shape=(3 * n, 3 * n))

    def preconditioner(self) -> spla.LinearOperator:
        """Block-Jacobi: the inverse 3x3 diagonal blocks, as a scipy LinearOperator."""
        inv = self.inverse_diagonal
        size = 3 * self.n_vertices

        def apply(r: np.ndarray) -> np.ndarray:
            out = np.empty(size)
            apply_block_diagonal_kernel(inv, np.ascontiguousarray(r, dtype=np.float64).reshape(-1), out)
            return out

        return spla.LinearOperator((size, size), matvec=apply, dtype=np.float64)
