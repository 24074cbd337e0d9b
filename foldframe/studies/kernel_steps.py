"""A model's step from the framework's own kernels, with nothing around them: the bench's references.

Where `foldframe bench` measures the framework against itself (the "own fused loop" row, the
continuum row's "own yardstick"), the reference is not the physics written again: it is the same
kernels the framework runs, called one after the other on a private simulation of the same spec.
The force plugins' element terms composed by the core's fused passes (``Simulation.fusion``), the
forces that run on their own (``add_force``), the plugins' per-step updates, and the explicit
Newmark integrator's predictor and corrector (``propose`` and ``finish``), with no stages,
observers, constraints or blow-up checks.  A row's time over its reference's is then what the
framework's Python around its kernels costs; the physics cannot drift apart, there is one copy.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from foldframe.errors import PluginError

if TYPE_CHECKING:
    from foldframe.core.simulation import Simulation


class KernelStep:
    """Steps ``simulation`` (its own: built for this reference) with its kernels called back to back.

    The simulation must have no constraints and the explicit ``newmark`` integrator with the rest
    update before the forces and the predictor as the damping velocity (the bench's rows); the
    rest-state updates alternate their order every step as the Simulation's do, so a step of this
    and one of :meth:`Simulation.step` from the same state give the same numbers.
    """

    def __init__(self, simulation: "Simulation") -> None:
        integrator = simulation.integrator
        if not (integrator.name == "newmark" and integrator.calls_rest_update and integrator.lam is None):
            raise PluginError(f"a kernel step runs the explicit 'newmark' integrator with rest_update = "
                              f"'before-forces' and damping_velocity = 'predictor', not {integrator.name!r} "
                              f"with {integrator.params}")
        if simulation.constraints:
            names = [c.name for c in simulation.constraints]
            raise PluginError(f"a kernel step runs forces only; the simulation has the constraints {names}")
        self.simulation = simulation
        fusion = simulation.fusion
        self._updates = [f.fused_update if f in fusion else f.update for f in simulation.forces]
        self._own_forces = [f.add_force for f in simulation.forces if f not in fusion]

    def step(self) -> None:
        """One step of ``dt``: move, rest-state updates, forces (fused passes, then the others), correct."""
        sim = self.simulation
        state, dt, integrator = sim.state, sim.time.dt, sim.integrator
        forward = state.extra["rest_updates"][0] % 2 == 0  # the order Simulation.step takes from it
        integrator.propose(state, dt)
        for update in self._updates if forward else self._updates[::-1]:
            update(state, dt)
        if not integrator.zeroes_force:
            state.force.fill(0.0)
        sim.fusion.run(state, True, forward, True)
        for add_force in self._own_forces:
            add_force(state)
        integrator.finish(state, dt)
        state.extra["rest_updates"][0] += 1
        state.step += 1
        state.t = state.step * dt
