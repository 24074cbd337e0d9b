"""The `implicit-newmark` integrator: average acceleration with one linearised (Newton) solve per step.

Newmark (docs/model.md eq. 9-10) with ``beta > 0``; the default ``beta = 1/4, gamma = 1/2`` is the
average-acceleration (trapezoidal) rule: unconditionally stable and energy-conserving for a
linear system (any ``2 beta >= gamma >= 1/2`` is unconditionally stable there).  One step of
``dt`` from ``(x, v, a)`` (``x`` satisfies the constraints):

1. forces at the current state, ``F = F(x, v)`` (``ctx.sum_forces``), and from the force
   plugins that provide them the stiffness ``K = -dF/dx`` (:meth:`Force.stiffness_blocks`)
   and damping matrix ``C = -dF/dv`` (:meth:`Force.damping_blocks`), all at ``x``;
2. the explicit predictor's increments ``dx = dt v + dt^2/2 a``, ``dv = dt a`` (Newmark's
   ``x_{n+1} - x``, ``v_{n+1} - v`` at ``a_{n+1} = a``);
3. one Newton iteration on ``M a_{n+1} = F(x_{n+1}, v_{n+1})``, linearised about the current
   state: ``A da = R`` with ``A = M + gamma dt C + beta dt^2 K`` and
   ``R = F - M a - K dx - C dv`` (``F - M a`` carries the residual the previous step left
   and the change the plugins' updates made, so errors do not accumulate);  ``A`` is
   assembled by numba kernels into 3x3 blocks in a symmetric storage (diagonal blocks and one
   block per vertex pair, pattern built once; :meth:`BlockMatrix.scipy_matrix` gives it as a
   scipy BSR matrix); ``K dx`` and ``C dv`` are applied block by block without assembly;
4. solve: conjugate gradients with a block-Jacobi (3x3) preconditioner, in numba, started
   from the previous step's ``da`` (``solver = "cg"``, default); ``"scipy-cg"`` is the same
   with ``scipy.sparse.linalg.cg``, ``"splu"`` a sparse LU factorisation;
5. ``a_new = a + da``, ``x_new = x + dx + beta dt^2 da``, ``v_new = v + dv + gamma dt da``;
6. the constraints restrict ``x -> x_new`` (``ctx.constrain``); a restricted vertex gets the
   velocity ``(x_taken - x) / dt``; the state takes ``x_new``.

Linearising about the current (valid) state rather than about the predicted one matters at
large ``dt``: the predictor ``x + dx`` can be far off (springs turned inside out), and forces
evaluated there would make the one Newton step meaningless.  For a linear system the step is
exactly Newmark's.  Why the numba CG is the default solver: docs/plugin_notes.md.

What is implicit and what is not:

* the stiffness of every force that provides :meth:`stiffness_blocks` (elasticity and
  bending springs; shell-bending, membrane and foundation as k-vertex ``elements``) and the
  damping matrix of :meth:`damping_blocks` (the damping and viscosity plugins) are in the matrix;
* forces that provide neither (growth adds none; axon tension, contact, a user's plugin)
  are **treated explicitly**: evaluated at the start of the step, in ``R``, but not in the
  matrix (their change over the step is ignored);  so are the position derivatives of the
  dashpots;
* the springs' geometric stiffness ``k (1 - r/d)`` is negative in compression and can make
  ``A`` indefinite at large ``dt``.  ``tangent = "auto"`` (default) uses the exact Hessian
  and, when CG meets non-positive curvature or does not converge, solves the step again
  with the geometric part of compressed springs clamped at 0
  (``Force.stiffness_blocks(state, psd=True)``, see
  :func:`foldframe_plugins._spring_kernels.spring_hessian_blocks`), which keeps ``K``
  positive semi-definite and ``A`` positive definite (counted in ``stats["clamped_solves"]``);
  ``"clamped"`` always clamps, ``"exact"`` never does.  The force stays exact; only the
  linearisation is approximate, which keeps the scheme consistent but folds less than the exact tangent
  (docs/plugin_notes.md);
* ``state.force`` holds ``F(x, v)`` at the start of the step after a step (the forces the
  step used); ``state.acceleration`` is the ``a_new`` of the solve.

Its stability on linear and nonlinear springs (stable far above the explicit bound with the
model's damping; not energy-stable for geometrically nonlinear springs without it) is measured
in ``tests/plugins/test_implicit_newmark.py`` and summarised in docs/plugin_notes.md.

The core's start-of-run stability bound is about the explicit step and is skipped; the
blow-up checks of :mod:`foldframe.core.health` run as for any integrator.  Large steps still
meet the other limits of docs/model.md, "Stability": the self-intersection constraint caps
every vertex's move per step, so at large ``dt`` it restricts (slows) fast motion.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit
from pydantic import field_validator

from foldframe.plugin import (InstabilityError, Integrator, MatrixBlocks, Params, StepContext, Variable, hookimpl,
                              param, stages)
from foldframe.core.newmark import take_restricted_kernel

if TYPE_CHECKING:
    from foldframe.core.plugin_api import Force
    from foldframe.core.state import State


# -- kernels ------------------------------------------------------------------------------------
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


# -- the integrator -----------------------------------------------------------------------------
class ImplicitNewmarkParams(Params):
    beta: float = param(0.25, "", "Newmark beta (1/4: average acceleration); unconditionally stable for "
                        "linear systems when 2 beta >= gamma >= 1/2", ge=0, le=0.5)
    gamma: float = param(0.5, "", "Newmark gamma (1/2: no numerical damping; > 1/2 damps high modes)",
                         ge=0, le=1)
    tangent: Literal["auto", "exact", "clamped"] = param(
        "auto", "", "stiffness in the matrix: 'exact' Hessian; 'clamped': compressed springs' geometric part "
        "set to 0 (positive semi-definite); 'auto': exact, and the step is solved again clamped when CG "
        "meets non-positive curvature or does not converge")
    solver: Literal["cg", "scipy-cg", "splu"] = param(
        "cg", "", "'cg': conjugate gradients with a block-Jacobi preconditioner in numba; 'scipy-cg': the same "
        "with scipy.sparse.linalg.cg; 'splu': scipy's sparse LU factorisation every step")
    rtol: float = param(1e-6, "", "CG: relative residual |b - A x| / |b| at which the solve stops (each step's "
                        "right-hand side carries the last step's residual, so solve errors do not accumulate)",
                        gt=0, lt=1)
    max_iterations: int = param(1000, "", "CG: iterations after which a step is refused", ge=1)
    newton_iterations: int = param(1, "", "linearised solves per step: 1 is the linearly implicit scheme; more "
                                   "iterate Newton on the step's equations (forces and matrices at each iterate)",
                                   ge=1, le=20)

    @field_validator("beta")
    @classmethod
    def _implicit(cls, beta: float) -> float:
        if beta == 0.0:
            raise ValueError("beta = 0 is the explicit scheme: use name = 'newmark', or set beta > 0 "
                             "(0.25: average acceleration; a base spec's beta = 0 is inherited when only "
                             "the name changes)")
        return beta


Terms = list[tuple[MatrixBlocks, str, float]]
"""``(blocks, "K" or "C", coefficient in A)`` per force that provides a matrix."""


class ImplicitNewmark(Integrator):
    """Implicit Newmark (average acceleration by default): one linearised sparse solve per step."""

    name = "implicit-newmark"
    Params = ImplicitNewmarkParams
    explicit: ClassVar[bool] = False
    stage_order = (stages.FORCES, (stages.FORCES,), stages.CONSTRAIN)  # Newton iterations, then the move
    provides = {"implicit_newmark_da": Variable(("vertex", "xyz"), "mm/time^2",
                                                "the last step's acceleration change da: the next solve's start")}

    def setup(self, ctx: StepContext) -> None:
        n = ctx.state.position.shape[0]
        self._x_old = np.zeros((n, 3))
        self._x_new = np.zeros((n, 3))
        self._dx = np.zeros((n, 3))
        self._dv = np.zeros((n, 3))
        self._residual = np.zeros((n, 3))
        self._da = ctx.state.extra["implicit_newmark_da"]
        self._dda = np.zeros((n, 3))
        self._scratch = [np.zeros((n, 3)) for _ in range(4)]
        self._matrix: BlockMatrix | None = None
        self._pattern_key: tuple[int, ...] = ()
        self.stats = {"steps": 0, "solver_iterations": 0, "max_solver_iterations": 0, "clamped_solves": 0}

    def stability_note(self) -> str:
        p = self.params
        note = ("implicit-newmark: the start-of-run bound is about the explicit step and does not apply "
                f"(beta = {p.beta:g}, gamma = {p.gamma:g}")
        if 2 * p.beta >= p.gamma >= 0.5:
            return note + ": unconditionally stable for the linearised system); the blow-up checks still run"
        return note + ": NOT unconditionally stable, 2 beta >= gamma >= 1/2 fails); the blow-up checks still run"

    def _terms(self, forces: list["Force"], state: "State", dt: float, psd: bool) -> Terms:
        p = self.params
        terms: Terms = []
        for force in forces:
            k = force.stiffness_blocks(state, psd=psd)
            if k is not None:
                terms.append((k, "K", p.beta * dt * dt))
            c = force.damping_blocks(state)
            if c is not None:
                terms.append((c, "C", p.gamma * dt))
        return terms

    def _rhs(self, state: "State", terms: Terms) -> np.ndarray:
        """``R = F - M a - K dx - C dv`` into the residual buffer, (n_vertices, 3)."""
        r = self._residual
        residual_kernel(state.force, state.mass, state.acceleration, r)
        for blocks, kind, _ in terms:
            vec = self._dx if kind == "K" else self._dv
            if blocks.pairs is not None:
                subtract_pair_product_kernel(blocks.pairs, blocks.blocks, vec, r)
            if blocks.diagonal is not None:
                subtract_diagonal_product_kernel(np.ascontiguousarray(blocks.diagonal, dtype=np.float64), vec, r)
            if blocks.elements is not None:
                subtract_element_product_kernel(blocks.elements, blocks.element_blocks, vec, r)
        return r

    def _assemble(self, state: "State", terms: Terms) -> BlockMatrix:
        pair_arrays = [blocks.pairs for blocks, _, _ in terms if blocks.pairs is not None]
        element_arrays = [blocks.elements for blocks, _, _ in terms if blocks.elements is not None]
        key = tuple(id(a) for a in pair_arrays) + (-1,) + tuple(id(a) for a in element_arrays)
        if self._matrix is None or key != self._pattern_key:
            unique = list({id(a): a for a in pair_arrays}.values())
            unique_elements = list({id(a): a for a in element_arrays}.values())
            self._matrix = BlockMatrix(state.position.shape[0], unique, unique_elements)
            self._pattern_key = key
            self._keep = pair_arrays + element_arrays  # keep the arrays alive: the pattern is keyed on their ids
        self._matrix.fill(state.mass, [(blocks, coef) for blocks, _, coef in terms])
        return self._matrix

    def _solve(self, matrix: BlockMatrix, rhs: np.ndarray, out: np.ndarray) -> tuple[int, float, int]:
        """Solve ``A x = rhs`` into ``out`` (its values are the start): ``(iterations, relative residual,
        status)``, status 0 converged, 1 not within max_iterations, 2 breakdown (see :func:`pcg_kernel`);
        ``out`` is left unchanged unless the solve converged."""
        p = self.params
        b = rhs.reshape(-1)
        if p.solver == "splu":
            x = spla.splu(matrix.scipy_matrix().tocsc()).solve(b)
            ok = bool(np.isfinite(x).all())
            if ok:
                out.reshape(-1)[:] = x
            return 1, 0.0 if ok else np.inf, 0 if ok else 2
        if p.solver == "cg":
            start = out.copy()
            iterations, rel, status = pcg_kernel(matrix.diag, matrix.pairs, matrix.off, matrix.inverse_diagonal, rhs,
                                                 out, p.rtol, p.max_iterations, *self._scratch)
            if status != 0:
                np.copyto(out, start)
            return int(iterations), float(rel), int(status)
        count = [0]

        def tick(_: np.ndarray) -> None:
            count[0] += 1

        x, info = spla.cg(matrix.scipy_matrix(), b, x0=out.reshape(-1).copy(), rtol=p.rtol, atol=0.0,
                          maxiter=p.max_iterations, M=matrix.preconditioner(), callback=tick)
        ok = info == 0 and bool(np.isfinite(x).all())
        if ok:
            out.reshape(-1)[:] = x
        return count[0], 0.0 if ok else np.inf, 0 if ok else 1

    def _linear_solve(self, state: "State", forces: list["Force"], dt: float, out: np.ndarray,
                      with_increments: bool) -> int:
        """Matrices at the current state, right-hand side, solve into ``out``; the tangent fallback of
        ``tangent = "auto"``.  Returns the CG iterations; raises InstabilityError when it cannot solve."""
        p = self.params
        psd = p.tangent == "clamped"
        total = 0
        while True:
            terms = self._terms(forces, state, dt, psd)
            rhs = self._rhs(state, terms if with_increments else [])
            iterations, rel, status = self._solve(self._assemble(state, terms), rhs, out)
            total += iterations
            if status == 0:
                self.stats["clamped_solves"] += int(psd and p.tangent == "auto")
                return total
            if p.tangent == "auto" and not psd:
                psd = True
                continue
            why = ("met non-positive curvature (the matrix is not positive definite: use tangent = 'clamped' "
                   "or 'auto', or lower time.dt)" if status == 2 else
                   f"did not converge in {p.max_iterations} iterations (relative residual {rel:.3g}; lower "
                   "time.dt or raise integrator.max_iterations)")
            raise InstabilityError(f"implicit-newmark at t = {state.t:g}, dt = {dt:g}: the {p.solver} solve {why}")

    def step(self, ctx: StepContext, dt: float) -> None:
        state, p = ctx.state, self.params
        forces = list(ctx.forces)
        np.copyto(self._x_old, state.position)
        ctx.sum_forces()
        predict_increments_kernel(state.velocity, state.acceleration, dt, self._dx, self._dv)
        total = self._linear_solve(state, forces, dt, self._da, with_increments=True)
        implicit_correct_kernel(self._x_old, self._dx, state.velocity, self._dv, state.acceleration, self._da, dt,
                                p.beta, p.gamma, self._x_new)
        for _ in range(p.newton_iterations - 1):  # further Newton iterations, at the unconstrained iterate
            np.copyto(state.position, self._x_new)
            ctx.sum_forces()
            self._dda.fill(0.0)
            total += self._linear_solve(state, forces, dt, self._dda, with_increments=False)
            newton_update_kernel(self._x_new, state.velocity, state.acceleration, self._da, self._dda, dt, p.beta,
                                 p.gamma)
        if p.newton_iterations > 1:
            np.copyto(state.position, self._x_old)
        ctx.constrain(self._x_old, self._x_new)
        if state.restricted.any():
            take_restricted_kernel(self._x_old, self._x_new, state.restricted, dt, state.velocity)
        np.copyto(state.position, self._x_new)
        s = self.stats
        s["steps"] += 1
        s["solver_iterations"] += total
        s["max_solver_iterations"] = max(s["max_solver_iterations"], total)


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [ImplicitNewmark]
