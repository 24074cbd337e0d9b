"""The continuum shell's plugins on implicit-newmark: their element blocks (MatrixBlocks.elements) in
the matrix let it run far above the explicit bound, and the step converges at second order."""
from __future__ import annotations

import math

import numpy as np
import trimesh

from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.scene import Scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.stability import gershgorin_w_max
from foldframe.core.surface import Surface
from foldframe_plugins.foundation import Foundation, FoundationParams
from foldframe_plugins.implicit_newmark import ImplicitNewmark, ImplicitNewmarkParams
from foldframe_plugins.membrane import Membrane, MembraneParams
from foldframe_plugins.shell_bending import ShellBending, ShellBendingParams
from foldframe_plugins.viscosity import Viscosity, ViscosityParams


def shell_simulation(integrator, dt: float) -> Simulation:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    scene = Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces))
    shell = dict(E_c=2.0, nu=0.4, thickness=1.0)
    forces = [Membrane(MembraneParams(**shell)), ShellBending(ShellBendingParams(**shell, tau=math.inf)),
              Foundation(FoundationParams(k_f=0.05)), Viscosity(ViscosityParams(eta_m=0.2, eta_b=0.05))]
    sim = Simulation(scene, forces, integrator=integrator, time_settings=TimeSettings(t_end=1e6, dt=dt),
                     stability="off")
    sim.state.position += 0.1 * np.random.default_rng(1).normal(size=sim.state.position.shape)
    sim.sum_forces()
    sim.state.acceleration[:] = sim.state.force / sim.state.mass[:, None]
    return sim


def energy(sim) -> float:
    s = sim.state
    return 0.5 * (s.mass[:, None] * s.velocity ** 2).sum() + sum(f.energy(s) or 0.0 for f in sim.forces)


def test_the_shell_settles_at_ten_times_the_explicit_bound():
    probe = shell_simulation(NewmarkIntegrator(), 0.01)
    dt = 10 * 2.0 / gershgorin_w_max(probe.forces, probe.state)
    assert not shell_simulation(NewmarkIntegrator(), dt).check_stability().stable
    sim = shell_simulation(ImplicitNewmark(ImplicitNewmarkParams()), dt)
    e0 = energy(sim)
    energies = []
    for _ in range(200):
        sim.step()
        energies.append(energy(sim))
    assert max(energies) < e0 and energies[-1] < 1e-2 * e0
    assert np.isfinite(sim.state.position).all()


def test_the_implicit_step_converges_at_second_order():
    probe = shell_simulation(NewmarkIntegrator(), 0.01)
    t_end = 40 * 2.0 / gershgorin_w_max(probe.forces, probe.state)
    reference = shell_simulation(ImplicitNewmark(ImplicitNewmarkParams(rtol=1e-12)), t_end / 320)
    for _ in range(320):
        reference.step()
    errors = []
    for n_steps in (20, 40, 80):
        sim = shell_simulation(ImplicitNewmark(ImplicitNewmarkParams(rtol=1e-12)), t_end / n_steps)
        for _ in range(n_steps):
            sim.step()
        errors.append(np.abs(sim.state.position - reference.state.position).max())
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] > 3.0  # second order
