"""The `semi-implicit-euler` integrator: the damped semi-implicit (symplectic) Euler step of Tallinen et al. 2016.

One step from positions ``x``, velocities ``v`` and accelerations ``a = F(x, v) / M``
(``../shared/VOLUME.md``, step 8)::

    v_new = v + dt a
    x_new = x + dt v_new
    a_new = F(x_new, v_new) / M            (the forces of the next step, at the new state)

The presets' damping ``f -= gamma V0_v v`` is the `damping` plugin with ``mode = "absolute"`` and
``c = gamma / rho`` (its force is ``-c m_v v`` and the masses are ``rho V0_v``), listed after the
other forces.  Growth updates the rest state between the move and the force sum (the forces of
``t + dt`` see the rest state of ``t + dt``), as with ``newmark``'s ``rest_update = "before-forces"``.

It is not of the explicit Newmark family, so the core's start-of-run spectral bound does not apply;
the presets' time step comes from their ``dt = c sqrt(rho a^2 / K)``, and the blow-up checks run.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from foldframe.core.newmark import take_restricted_kernel
from foldframe.plugin import ExplicitIntegrator, Params, hookimpl

if TYPE_CHECKING:
    from foldframe.core.state import State
    from foldframe.core.step_context import StepContext


@njit(cache=True)
def kick_and_drift(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, x_old: np.ndarray) -> None:
    """``x_old = x``, ``v += dt a``, ``x += dt v``, in place; (n_nodes, 3) each."""
    for i in range(x.shape[0]):
        for k in range(3):
            x_old[i, k] = x[i, k]
            v[i, k] += dt * a[i, k]
            x[i, k] += dt * v[i, k]


@njit(cache=True)
def accelerations(force: np.ndarray, mass: np.ndarray, a: np.ndarray) -> None:
    """``a = force / mass`` per node, in place."""
    for i in range(force.shape[0]):
        inverse = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = force[i, k] * inverse


class SemiImplicitEulerParams(Params):
    pass


class SemiImplicitEuler(ExplicitIntegrator):
    """Semi-implicit Euler: the velocity kicked by the forces, then the positions drift with it."""

    name = "semi-implicit-euler"
    Params = SemiImplicitEulerParams
    explicit = False  # the explicit Newmark family's bound is not this scheme's
    calls_rest_update = True

    def setup(self, ctx: StepContext) -> None:
        self._x_old = np.zeros_like(ctx.state.position)

    def propose(self, state: State, dt: float) -> tuple[np.ndarray, np.ndarray]:
        kick_and_drift(state.position, state.velocity, state.acceleration, dt, self._x_old)
        return self._x_old, state.position

    def accept(self, state: State, dt: float) -> None:
        take_restricted_kernel(self._x_old, state.position, state.restricted, dt, state.velocity)

    def finish(self, state: State, dt: float) -> None:
        accelerations(state.force, state.mass, state.acceleration)

    def stability_note(self) -> str:
        return ("integrator 'semi-implicit-euler' is not of the explicit Newmark family: the start-of-run bound does "
                "not apply (the volumetric presets set dt = c sqrt(rho a^2 / K)); the blow-up checks still run")


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [SemiImplicitEuler]
