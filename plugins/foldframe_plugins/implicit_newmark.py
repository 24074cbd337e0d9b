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
import scipy.sparse.linalg as spla
from pydantic import field_validator

from foldframe.plugin import (InstabilityError, Integrator, MatrixBlocks, Params, StepContext, Variable, hookimpl,
                              param, stages)
from foldframe.core.newmark import take_restricted_kernel

if TYPE_CHECKING:
    from foldframe.core.plugin_api import Force
    from foldframe.core.state import State
from foldframe_plugins._implicit_kernels import (
    predict_increments_kernel,
    residual_kernel,
    subtract_pair_product_kernel,
    subtract_element_product_kernel,
    subtract_diagonal_product_kernel,
    implicit_correct_kernel,
    newton_update_kernel,
    pcg_kernel,
    BlockMatrix,
)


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
