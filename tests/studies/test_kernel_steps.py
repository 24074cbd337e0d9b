"""The bench's references are the framework's own kernels: a kernel step is a Simulation step."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.errors import PluginError
from foldframe.studies.kernel_steps import KernelStep
from foldframe.studies.simulations import build_continuum_row_simulation, build_paper_simulation

COMPARED = ("position", "velocity", "acceleration", "force", "mass", "rest_edge_length", "rest_hinge_length",
            "rest_face_area", "growth")


def _kicked(sim, seed: int = 1):
    """``sim`` with random velocities, so that the dashpots and the rest-length updates are at work."""
    sim.state.velocity[:] = np.random.default_rng(seed).normal(0.0, 0.05, sim.state.velocity.shape)
    return sim


@pytest.mark.parametrize("build", [lambda: build_paper_simulation(3, {}),
                                   lambda: build_continuum_row_simulation(3, constraints=False)],
                         ids=["paper-forces", "continuum-forces"])
def test_a_kernel_step_is_the_simulations_step_to_the_last_bit(build):
    sim, reference = _kicked(build()), KernelStep(_kicked(build()))
    assert sim.fusion.passes  # the fused passes are part of both
    for _ in range(4):  # both rest-update orders, twice
        sim.step()
        reference.step()
    state, other = sim.state, reference.simulation.state
    assert np.abs(state.force).max() > 0 and state.step == other.step == 4
    for name in COMPARED:
        assert np.array_equal(state.get(name), other.get(name)), name
    for name, values in state.extra.items():
        assert np.array_equal(values, other.extra[name]), name


def test_the_comparison_above_can_fail():
    """A kernel step that left out a force (the continuum's foundation) is off the Simulation's."""
    sim = _kicked(build_continuum_row_simulation(3, constraints=False))
    reference = KernelStep(_kicked(build_continuum_row_simulation(3, constraints=False)))
    reference._own_forces = []  # the foundation: the one force outside the fused passes
    sim.step()
    reference.step()
    assert not np.allclose(sim.state.force, reference.simulation.state.force)


def test_a_kernel_step_refuses_constraints_and_other_integrators():
    with pytest.raises(PluginError, match="constraints"):
        KernelStep(build_continuum_row_simulation(3))
    sim = build_paper_simulation(3, {})
    sim.integrator.calls_rest_update = False  # the paper's order: the rest state after the step
    with pytest.raises(PluginError, match="before-forces"):
        KernelStep(sim)
