"""The `quasi-static` integrator: growth increments, each followed by relaxation to equilibrium (FIRE).

Inertia and viscosity are dropped: per macro step of model time ``dt`` (``time.dt``, e.g. 1.0 =
20 paper steps) the state is relaxed to mechanical equilibrium ``F(x) = 0`` of the current rest
state, then the core applies the plugins' ``update(state, dt)`` (growth, plasticity, dynamic
skull) for the whole ``dt``; the next macro step relaxes again.  Growth and plasticity are
exact for any ``dt`` (closed-form logistic step, exponential plasticity), so only the
equilibrium path is sampled more coarsely.

Relaxation: FIRE, the fast inertial relaxation engine (Bitzek, Koskinen, Gähler, Moseler &
Gumbsch, Phys. Rev. Lett. 97, 170201, 2006), written here from the paper's recipe, with the
lumped masses and a semi-implicit Euler MD step:

* per iteration, with ``a = F / M`` at the current positions: power ``P = F . v`` (all vertices);
  mix ``v <- (1 - alpha) v + alpha |v| a / |a|``;
* ``P > 0`` for more than ``n_min`` iterations in a row: ``dt_f <- min(f_inc dt_f, dt_max)``,
  ``alpha <- f_alpha alpha``; ``P <= 0``: ``dt_f <- f_dec dt_f``, ``v <- 0``, ``alpha <- alpha_start``;
* MD move ``v <- v + dt_f a``, ``x_new = x + dt_f v``;
* **every move goes through the constraint manager** (``ctx.constrain(x, x_new)``: skull,
  self-intersection, ...); a restricted vertex takes the restricted position and the velocity
  ``(x_taken - x) / dt_f``, as in the core's explicit step;
* the forces are evaluated with ``state.velocity = 0`` (damping adds nothing: a static state).

The MD step is tied to the stability bound of the explicit scheme: ``dt_max`` and the start
``dt_f`` are fractions of ``2 / w_max``, ``w_max`` the Gershgorin bound of
:mod:`foldframe.core.stability` recomputed every macro step (semi-implicit Euler is stable for
``w dt_f < 2``, and the bound overestimates ``w_max``).

Convergence: the relaxation stops when ``max_i |F_i| / m_i < tol`` (mm/time^2) over the
vertices not held by a constraint (restricted in any of the last ``hold_window`` moves: a
vertex pressed on the skull keeps an unbalanced force that the constraint carries), or after
``max_iterations`` moves (``unconverged = "continue"`` goes on and counts it in
:attr:`Integrator.stats`; ``"error"`` stops the run).

It reaches the explicit scheme's gyrification but is not faster on the paper model: each
FIRE move costs about one explicit step, and relaxing after each growth increment takes tens
to hundreds of moves (docs/plugin_notes.md).

After a macro step the state is static: ``state.velocity = 0``; ``state.acceleration`` and
``state.force`` are the residual at the equilibrium reached.  The blow-up checks of
:mod:`foldframe.core.health` run as for every integrator: non-finite values and crumpled edges
are caught; their runaway-motion test sees ``v = 0`` and so never fires (a buckling
snap-through legitimately moves vertices far within one macro step; the largest move is in
``stats["max_move_in_a_step"]``).  FIRE's own moves are bounded by the stable MD step, and a
non-finite force during relaxation stops the run.  The core's start-of-run stability bound
is skipped (no explicit time step at ``dt``).
"""
from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from numba import njit

from foldframe.plugin import InstabilityError, Integrator, Params, StepContext, Variable, hookimpl, param, stages
from foldframe.core.stability import gershgorin_w_max


@njit(cache=True)
def fire_measure_kernel(force: np.ndarray, v: np.ndarray, mass: np.ndarray, held: np.ndarray) -> tuple:
    """``(P = sum F.v, |v|, |a|, max |a_i| over free vertices, max |a_i| over all)``, a = F/m.

    force, v : (n_vertices, 3); mass (n_vertices,); held (n_vertices,) int64, > 0 for held vertices.
    """
    power = 0.0
    v2 = 0.0
    a2 = 0.0
    free_max = 0.0
    all_max = 0.0
    for i in range(force.shape[0]):
        inv_m = 1.0 / mass[i]
        ai2 = 0.0
        for k in range(3):
            power += force[i, k] * v[i, k]
            v2 += v[i, k] * v[i, k]
            ak = force[i, k] * inv_m
            ai2 += ak * ak
        a2 += ai2
        if ai2 > all_max:
            all_max = ai2
        if held[i] == 0 and ai2 > free_max:
            free_max = ai2
    return power, math.sqrt(v2), math.sqrt(a2), math.sqrt(free_max), math.sqrt(all_max)


@njit(cache=True)
def fire_move_kernel(x: np.ndarray, v: np.ndarray, force: np.ndarray, mass: np.ndarray, keep: float,
                     mix: float, dt: float, x_new: np.ndarray) -> None:
    """FIRE mixing and one semi-implicit Euler move, in place on ``v``; writes ``x_new``.

    ``v <- keep v + mix a`` (keep = 1 - alpha, mix = alpha |v| / |a|, or both 0 to stop),
    then ``v <- v + dt a``, ``x_new = x + dt v``; a = F / m.  x, v, force, x_new (n_vertices, 3).
    """
    for i in range(x.shape[0]):
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a = force[i, k] * inv_m
            vk = keep * v[i, k] + mix * a + dt * a
            v[i, k] = vk
            x_new[i, k] = x[i, k] + dt * vk


@njit(cache=True)
def fire_take_kernel(x_old: np.ndarray, x_new: np.ndarray, restricted: np.ndarray, dt: float, v: np.ndarray,
                     held: np.ndarray, hold_window: int, x: np.ndarray) -> int:
    """Take the (restricted) move into ``x``; restricted vertices get ``v = (x_new - x_old) / dt`` and
    ``held = hold_window``, the others ``held -= 1`` (down to 0).  Returns the number held."""
    inv_dt = 1.0 / dt
    n_held = 0
    for i in range(x.shape[0]):
        if restricted[i]:
            held[i] = hold_window
            for k in range(3):
                v[i, k] = (x_new[i, k] - x_old[i, k]) * inv_dt
        elif held[i] > 0:
            held[i] -= 1
        if held[i] > 0:
            n_held += 1
        for k in range(3):
            x[i, k] = x_new[i, k]
    return n_held


@njit(cache=True)
def extrapolate_kernel(x: np.ndarray, x_previous: np.ndarray, out: np.ndarray) -> None:
    """``out = 2 x - x_previous``: the equilibrium path extrapolated one macro step. (n_vertices, 3)."""
    for i in range(x.shape[0]):
        for k in range(3):
            out[i, k] = 2.0 * x[i, k] - x_previous[i, k]


@njit(cache=True)
def static_end_kernel(x_start: np.ndarray, x: np.ndarray, force: np.ndarray, mass: np.ndarray, v: np.ndarray,
                      a: np.ndarray) -> float:
    """End of a macro step: ``v = 0``, ``a = F / m`` (the residual); returns the largest
    displacement over the macro step, mm.  (n_vertices, 3) each."""
    largest = 0.0
    for i in range(x.shape[0]):
        inv_m = 1.0 / mass[i]
        d2 = 0.0
        for k in range(3):
            d = x[i, k] - x_start[i, k]
            d2 += d * d
            v[i, k] = 0.0
            a[i, k] = force[i, k] * inv_m
        if d2 > largest:
            largest = d2
    return math.sqrt(largest)


class QuasiStaticParams(Params):
    tol: float = param(1e-4, "mm/time^2", "relaxation stops when max |F_i| / m_i over free vertices is below "
                       "this", gt=0)
    max_iterations: int = param(5000, "", "FIRE moves per macro step after which the relaxation stops", ge=1)
    unconverged: Literal["continue", "error"] = param(
        "continue", "", "at max_iterations: 'continue' (counted in the integrator's stats) or 'error' (stop)")
    dt_start: float = param(0.2, "2/w_max", "first FIRE step of a macro step, as a fraction of 2/w_max", gt=0,
                            le=1)
    dt_max: float = param(0.9, "2/w_max", "largest FIRE step, as a fraction of 2/w_max (Gershgorin w_max)",
                          gt=0, le=1)
    n_min: int = param(5, "", "FIRE: moves with P > 0 before the step may grow", ge=0)
    f_inc: float = param(1.1, "", "FIRE: step growth factor", gt=1)
    f_dec: float = param(0.5, "", "FIRE: step shrink factor when P <= 0", gt=0, lt=1)
    alpha_start: float = param(0.1, "", "FIRE: initial velocity mixing", gt=0, lt=1)
    f_alpha: float = param(0.99, "", "FIRE: mixing decay while P > 0", gt=0, le=1)
    extrapolate: bool = param(True, "", "start each relaxation from the equilibrium path extrapolated "
                              "linearly from the last two macro steps (a move the constraints restrict)")
    extrapolate_limit: float = param(0.25, "edge lengths", "no extrapolation after a macro step in which a "
                                     "vertex moved more than this (a snap-through is not a trend)", gt=0)
    hold_window: int = param(20, "moves", "a vertex restricted within this many moves is held by a constraint "
                             "and left out of the convergence test", ge=1)


class QuasiStatic(Integrator):
    """Growth increments, each relaxed to equilibrium with FIRE; constraints restrict every move."""

    name = "quasi-static"
    Params = QuasiStaticParams
    explicit: ClassVar[bool] = False
    # an extrapolated start (optional), then FIRE moves, each constrained, until equilibrium
    stage_order = ((stages.CONSTRAIN,), stages.FORCES, (stages.CONSTRAIN, stages.FORCES))
    provides = {
        "quasi_static_previous": Variable(("vertex", "xyz"), "mm", "the equilibrium one macro step before "
                                          "(NaN until there is one): the extrapolation's base", fill=float("nan")),
        "quasi_static_last_move": Variable(("one",), "mm", "the largest vertex move of the last macro step"),
    }

    def setup(self, ctx: StepContext) -> None:
        n = ctx.state.position.shape[0]
        self._x_start = np.zeros((n, 3))
        extra = ctx.state.extra
        self._x_previous = extra["quasi_static_previous"]
        self._last_move = extra["quasi_static_last_move"]
        self._mean_edge = float(ctx.state.surface.mean_edge_length(ctx.state.position))
        self._x_old = np.zeros((n, 3))
        self._x_new = np.zeros((n, 3))
        self._v = np.zeros((n, 3))
        self._held = np.zeros(n, dtype=np.int64)
        self.stats = {"macro_steps": 0, "iterations": 0, "max_iterations_in_a_step": 0, "unconverged_steps": 0,
                      "last_residual": float("nan"), "last_held": 0, "max_move_in_a_step": 0.0}

    def stability_note(self) -> str:
        return ("quasi-static: no explicit step at time.dt, the start-of-run bound does not apply (FIRE's inner "
                "step is a fraction of 2 / w_max, recomputed every macro step); the blow-up checks still run")

    def relax(self, ctx: StepContext) -> tuple[int, float, bool]:
        """Relax ``ctx.state`` to equilibrium in place; returns (moves, residual, converged)."""
        state, p = ctx.state, self.params
        state.velocity.fill(0.0)
        ctx.sum_forces()
        stable = 2.0 / max(gershgorin_w_max(ctx.forces, state), 1e-300)
        dt_f, dt_max = p.dt_start * stable, p.dt_max * stable
        alpha, positive = p.alpha_start, 0
        v, held = self._v, self._held
        v.fill(0.0)
        held.fill(0)
        residual = math.inf
        for it in range(p.max_iterations + 1):
            power, v_norm, a_norm, residual, _ = fire_measure_kernel(state.force, v, state.mass, held)
            if residual < p.tol:
                return it, residual, True
            if not math.isfinite(residual):
                raise InstabilityError(f"quasi-static: forces became non-finite during relaxation at t = {state.t:g}")
            if it == p.max_iterations:
                break
            if power > 0.0:
                positive += 1
                if positive > p.n_min:
                    dt_f = min(dt_f * p.f_inc, dt_max)
                    alpha *= p.f_alpha
                keep, mix = 1.0 - alpha, (alpha * v_norm / a_norm if a_norm > 0.0 else 0.0)
            else:
                positive = 0
                dt_f *= p.f_dec
                alpha = p.alpha_start
                keep, mix = 0.0, 0.0
            np.copyto(self._x_old, state.position)
            fire_move_kernel(state.position, v, state.force, state.mass, keep, mix, dt_f, self._x_new)
            ctx.constrain(self._x_old, self._x_new)
            self.stats["last_held"] = fire_take_kernel(self._x_old, self._x_new, state.restricted, dt_f, v, held,
                                                       p.hold_window, state.position)
            ctx.sum_forces()
        return p.max_iterations, residual, False

    def _extrapolate(self, ctx: StepContext) -> None:
        """Propose ``x + (x - x_previous)`` (the last macro step's move once more), constrained, and take it."""
        state = ctx.state
        extrapolate_kernel(self._x_start, self._x_previous, self._x_new)
        ctx.constrain(self._x_start, self._x_new)
        np.copyto(state.position, self._x_new)

    def step(self, ctx: StepContext, dt: float) -> None:
        state, p = ctx.state, self.params
        np.copyto(self._x_start, state.position)
        have_previous = not np.isnan(self._x_previous[0, 0])
        if p.extrapolate and have_previous and self._last_move[0] <= p.extrapolate_limit * self._mean_edge:
            self._extrapolate(ctx)
        moves, residual, converged = self.relax(ctx)
        np.copyto(self._x_previous, self._x_start)
        if not converged and p.unconverged == "error":
            raise InstabilityError(f"quasi-static: relaxation at t = {state.t:g} did not reach tol = {p.tol:g} "
                                   f"mm/time^2 in {p.max_iterations} moves (residual {residual:.3g}); raise "
                                   "integrator.max_iterations or tol, or lower time.dt")
        moved = static_end_kernel(self._x_start, state.position, state.force, state.mass, state.velocity,
                                  state.acceleration)
        s = self.stats
        s["max_move_in_a_step"] = max(s["max_move_in_a_step"], moved)
        self._last_move[0] = moved
        s["macro_steps"] += 1
        s["iterations"] += moves
        s["max_iterations_in_a_step"] = max(s["max_iterations_in_a_step"], moves)
        s["unconverged_steps"] += 0 if converged else 1
        s["last_residual"] = residual


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [QuasiStatic]
