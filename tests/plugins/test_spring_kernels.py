"""The spring force elasticity and bending share, checked against plain numpy on a small perturbed mesh."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldframe.errors import InstabilityError
from foldframe.testing import forces_of, make_plugin
from foldframe_plugins._spring_kernels import LENGTH_GUARD, add_spring_stiffness, plasticity_fraction, spring_energy
from foldframe_plugins.bending import Bending
from foldframe_plugins.elasticity import Elasticity

SPRINGS = {"edges": (Elasticity, "Kc", "tau_ce"), "hinges": (Bending, "Kb", "tau_cb")}


def springs(state, pairs_name="edges", k=1.0, tau=1000.0, **params):
    """The spring force on ``pairs_name`` (elasticity on the edges, bending on the hinges), set up."""
    cls, constant, relaxation = SPRINGS[pairs_name]
    return make_plugin(cls, state, **{constant: k, relaxation: tau}, **params)


def reference_spring_forces(x, pairs, rest, k, strain_form):
    """f_i = -k (d - r) u (divided by r in the strain form), scattered with np.add.at."""
    delta = x[pairs[:, 0]] - x[pairs[:, 1]]
    d = np.linalg.norm(delta, axis=1)
    tension = k * (d - rest) / (rest if strain_form else 1.0)
    pull = (tension / d)[:, None] * delta
    f = np.zeros_like(x)
    np.add.at(f, pairs[:, 0], -pull)
    np.add.at(f, pairs[:, 1], pull)
    return f


def lengths(state, pairs):
    return np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)


@pytest.mark.parametrize("strain_form", [False, True])
@pytest.mark.parametrize("pairs_name", ["edges", "hinges"])
def test_forces_match_numpy_reference(state, pairs_name, strain_form):
    plugin = springs(state, pairs_name, k=1.7, form="strain" if strain_form else "length")
    pairs, rest = getattr(state.surface, pairs_name), getattr(state, plugin.rest_name)
    f = forces_of(plugin, state)
    expected = reference_spring_forces(state.position, pairs, rest, 1.7, strain_form)
    assert np.abs(f).max() > 1e-3
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_forces_add_into_the_output(state):
    state.force[:] = 1.0
    springs(state).add_force(state)
    expected = reference_spring_forces(state.position, state.surface.edges, state.rest_edge_length, 1.0, False)
    np.testing.assert_allclose(state.force - 1.0, expected, atol=1e-12)


def test_energy_matches_numpy_reference(state):
    pairs, rest = state.surface.edges, state.rest_edge_length
    d = np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)
    assert spring_energy(state.position, pairs, rest, 2.0, False) == pytest.approx(
        np.sum((d - rest) ** 2), rel=1e-12)
    assert spring_energy(state.position, pairs, rest, 2.0, True) == pytest.approx(
        np.sum((d - rest) ** 2 / rest), rel=1e-12)


@pytest.mark.parametrize("strain_form", [False, True])
def test_stiffness_rows_match_numpy_reference(state, strain_form):
    pairs, rest = state.surface.edges, state.rest_edge_length
    d = np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)
    weight = (3.0 / rest if strain_form else 3.0) * np.maximum(1.0, np.abs(1.0 - rest / d))
    expected = np.zeros(state.surface.n_vertices)
    np.add.at(expected, pairs[:, 0], weight)
    np.add.at(expected, pairs[:, 1], weight)
    rows = np.zeros(state.surface.n_vertices)
    add_spring_stiffness(state.position, pairs, rest, 3.0, strain_form, rows)
    np.testing.assert_allclose(rows, expected, rtol=1e-12)


def test_zero_length_spring_is_guarded(state):
    edges = state.surface.edges
    i, j = edges[0]
    state.position[j] = state.position[i]  # spring 0 has no length, hence no direction
    f = forces_of(springs(state), state)
    others = reference_spring_forces(state.position, edges[1:], state.rest_edge_length[1:], 1.0, False)
    np.testing.assert_allclose(f, others, rtol=0, atol=1e-12 * np.abs(others).max())  # it adds nothing
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    rows = np.zeros(3)
    add_spring_stiffness(x, np.array([[0, 1], [1, 2]], dtype=np.int64), np.array([1.0, 0.5]), 1.0, False, rows)
    assert np.all(np.isfinite(rows)) and rows[0] == pytest.approx(1.0 / LENGTH_GUARD - 1.0)


def test_relaxation_closes_the_fraction_of_the_gap_its_step_gives(state):
    plugin = springs(state, "hinges", tau=2.0, plasticity_lengths="end")
    d, rest = lengths(state, state.surface.hinges), state.rest_hinge_length.copy()
    plugin.update(state, 0.5)
    alpha = 1.0 - math.exp(-0.25)
    np.testing.assert_allclose(state.rest_hinge_length, rest + alpha * (d - rest), rtol=1e-14)
    np.testing.assert_array_equal(state.extra["bending_last_length"], d)


def test_the_step_average_relaxes_towards_the_mean_of_the_start_and_end_lengths(state):
    plugin = springs(state, tau=2.0)
    d, rest = lengths(state, state.surface.edges), state.rest_edge_length.copy()
    start = 0.9 * d  # the lengths at the start of the step
    state.extra["elasticity_last_length"][:] = start
    plugin.update(state, 0.5)
    expected = rest + (1.0 - math.exp(-0.25)) * (0.5 * (start + d) - rest)
    np.testing.assert_allclose(state.rest_edge_length, expected, rtol=1e-14)
    np.testing.assert_allclose(state.extra["elasticity_last_length"], d, rtol=1e-15)  # ready for the next step


def test_exponential_plasticity_is_the_exact_step_and_never_overshoots(state):
    plugin = springs(state, tau=2.0)
    d = lengths(state, state.surface.edges)
    gap0 = d - state.rest_edge_length
    # 100 steps of dt = 0.05 at tau = 2 are the exact solution at t = 5: gap * e^(-5/2)
    for _ in range(100):
        plugin.update(state, 0.05)
    np.testing.assert_allclose(d - state.rest_edge_length, gap0 * math.exp(-2.5), atol=1e-14)
    # a step far longer than tau lands on d, never beyond it
    plugin.update(state, 1e4)
    np.testing.assert_allclose(state.rest_edge_length, d, rtol=1e-14)


def test_plasticity_fraction():
    assert plasticity_fraction(0.05, 1000.0, "exponential", "x") == pytest.approx(1 - math.exp(-5e-5), rel=1e-14)
    assert plasticity_fraction(0.05, 1000.0, "euler", "x") == pytest.approx(5e-5, rel=1e-14)
    assert plasticity_fraction(0.05, math.inf, "exponential", "x") == 0.0
    assert plasticity_fraction(2.0, 2.0, "euler", "x") == 1.0


def test_euler_plasticity_refuses_steps_longer_than_tau():
    with pytest.raises(InstabilityError, match=r"elasticity.tau_ce: .*dt = 2.*tau = 1"):
        plasticity_fraction(2.0, 1.0, "euler", "elasticity.tau_ce")
