"""The minimal yardstick: one hand-written numba step of the simplest spring model, the bench's unit.

:func:`minimal_fused_step` is one explicit Newmark step (gamma = 1/2) of the edge and hinge
springs with exponential plasticity of both rest lengths and absolute damping, in three passes
over memory.  It does the arithmetic of the plugins elasticity + bending + damping (``mode =
"absolute"``) with the paper's parameters (:func:`foldframe.studies.simulations.minimal_params`),
so it is what a hand-written simulator of the simplest such model costs.  It is written by hand
on purpose: it is the yardstick, not the framework measured against itself
(:mod:`foldframe.studies.kernel_steps` is that).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

import numpy as np
from numba import njit

from foldframe.studies.simulations import minimal_params

if TYPE_CHECKING:
    from foldframe.core.simulation import Simulation

LENGTH_GUARD = 1e-12
"""As the spring plugins': a spring shorter than this fraction of its rest length gets no force."""


@njit(cache=True, inline="always")
def _plastic_spring(x, a, i, j, rest, last, e, stiffness, alpha):
    """Spring ``e`` between vertices ``i`` and ``j``: its rest length relaxes towards the step's
    average length (``rest``, ``last`` updated), then its force is summed into ``a``."""
    dx, dy, dz = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    r = rest[e] + alpha * (0.5 * (d + last[e]) - rest[e])
    rest[e] = r
    last[e] = d
    if d > LENGTH_GUARD * r:
        pull = stiffness * (d - r) / d
        fx, fy, fz = pull * dx, pull * dy, pull * dz
        a[i, 0], a[i, 1], a[i, 2] = a[i, 0] - fx, a[i, 1] - fy, a[i, 2] - fz
        a[j, 0], a[j, 1], a[j, 2] = a[j, 0] + fx, a[j, 1] + fy, a[j, 2] + fz


@njit(cache=True)
def minimal_fused_step(x, v, a, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e, alpha_h,
                       dt):
    """One explicit Newmark step (beta = 0, gamma = 1/2) of edge and hinge springs, in place.

    x (mm), v (mm/time), a (mm/time^2): (n_vertices, 3) float64; mass (n_vertices,);
    edges, hinges: (n_edges, 2) int64, row ``e`` of both belonging to edge ``e``
    (``surface.edges``, ``surface.hinges``); rest_e, rest_h: rest lengths (n_edges,) mm;
    last_e, last_h: the lengths at the last plasticity update (n_edges,) mm; kc, kb
    force/mm; c 1/time; alpha_e, alpha_h = 1 - exp(-dt / tau); dt time.

    The same arithmetic, operation for operation, as the plugins elasticity + bending
    (length form, exponential step-average plasticity) + damping (``mode = "absolute"``,
    ``f -= c m v`` at the predicted velocity) under the explicit ``newmark`` integrator
    with the rest update before the forces; only the order in which the springs' forces
    are summed differs.  Three passes: predict (the acceleration array is then zeroed and
    sums the forces), one loop over the edges (the edge's spring, then its hinge's), correct
    (drag, ``a = f / m``, velocities).
    """
    n = x.shape[0]
    half_dt = 0.5 * dt
    half_dt2 = 0.5 * dt * dt
    for i in range(n):
        for k in range(3):
            x[i, k] += dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] += half_dt * a[i, k]
            a[i, k] = 0.0
    for e in range(edges.shape[0]):
        _plastic_spring(x, a, edges[e, 0], edges[e, 1], rest_e, last_e, e, kc, alpha_e)
        _plastic_spring(x, a, hinges[e, 0], hinges[e, 1], rest_h, last_h, e, kb, alpha_h)
    for i in range(n):
        drag = c * mass[i]
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = (a[i, k] - drag * v[i, k]) * inv_m
            v[i, k] += half_dt * a[i, k]


def minimal_arrays(sim: "Simulation") -> list[np.ndarray]:
    """Private copies of ``sim``'s state in :func:`minimal_fused_step`'s argument order (x to last_h)."""
    s = sim.state
    surf = s.surface
    lengths = [s.extra[name].copy() if name in s.extra else _pair_lengths(s.position, pairs)
               for name, pairs in (("elasticity_last_length", surf.edges), ("bending_last_length", surf.hinges))]
    return [s.position.copy(), s.velocity.copy(), s.acceleration.copy(), s.mass.copy(), surf.edges, surf.hinges,
            s.rest_edge_length.copy(), s.rest_hinge_length.copy(), *lengths]


def _pair_lengths(x: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)


def minimal_parameters(dt: float) -> tuple[float, ...]:
    """:func:`minimal_fused_step`'s scalars (kc, kb, c, alpha_e, alpha_h, dt) for step ``dt``."""
    p = minimal_params()
    return (p["Kc"], p["Kb"], p["c"], -math.expm1(-dt / p["tau_ce"]), -math.expm1(-dt / p["tau_cb"]), dt)


def minimal_yardstick_for(sim: "Simulation") -> Callable[[], None]:
    """A closure running one :func:`minimal_fused_step` on a private copy of ``sim``'s state, at its dt."""
    args = minimal_arrays(sim)
    params = minimal_parameters(sim.time.dt)

    def step() -> None:
        minimal_fused_step(*args, *params)

    return step
