"""The shared spring kernels, checked against plain numpy on a small perturbed mesh."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldframe.errors import InstabilityError
from foldframe_plugins._spring_kernels import (LENGTH_GUARD, add_spring_forces, add_spring_stiffness,
                                              plasticity_fraction, relax_rest_lengths, spring_energy)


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


@pytest.mark.parametrize("strain_form", [False, True])
@pytest.mark.parametrize("pairs_name", ["edges", "hinges"])
def test_forces_match_numpy_reference(state, pairs_name, strain_form):
    pairs = getattr(state.surface, pairs_name)
    rest = state.rest_edge_length
    f = np.zeros_like(state.position)
    add_spring_forces(state.position, pairs, rest, 1.7, strain_form, f)
    expected = reference_spring_forces(state.position, pairs, rest, 1.7, strain_form)
    assert np.abs(f).max() > 1e-3
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_forces_add_into_the_output(state):
    pairs, rest = state.surface.edges, state.rest_edge_length
    f = np.ones_like(state.position)
    add_spring_forces(state.position, pairs, rest, 1.0, False, f)
    np.testing.assert_allclose(f - 1.0, reference_spring_forces(state.position, pairs, rest, 1.0, False),
                               atol=1e-12)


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


def test_zero_length_spring_is_guarded():
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    pairs = np.array([[0, 1], [1, 2]], dtype=np.int64)
    rest = np.array([1.0, 0.5])
    f = np.zeros_like(x)
    add_spring_forces(x, pairs, rest, 1.0, False, f)
    # the coincident pair adds nothing; the other spring still pulls (stretched by 0.5)
    np.testing.assert_allclose(f, [[0, 0, 0], [0.5, 0, 0], [-0.5, 0, 0]], atol=1e-15)
    rows = np.zeros(3)
    add_spring_stiffness(x, pairs, rest, 1.0, False, rows)
    assert np.all(np.isfinite(rows)) and rows[0] == pytest.approx(1.0 / LENGTH_GUARD - 1.0)


def test_relaxation_closes_the_given_fraction_of_the_gap(state):
    pairs, rest = state.surface.hinges, state.rest_hinge_length.copy()
    d = np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)
    last = d.copy()
    relax_rest_lengths(state.position, pairs, rest, 0.25, last, False)
    np.testing.assert_allclose(rest, state.rest_hinge_length + 0.25 * (d - state.rest_hinge_length), rtol=1e-14)
    np.testing.assert_array_equal(last, d)


def test_the_step_average_relaxes_towards_the_mean_of_the_start_and_end_lengths(state):
    pairs, rest = state.surface.edges, state.rest_edge_length.copy()
    d = np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)
    start = 0.9 * d  # the lengths at the start of the step
    last = start.copy()
    relax_rest_lengths(state.position, pairs, rest, 0.25, last, True)
    expected = state.rest_edge_length + 0.25 * (0.5 * (start + d) - state.rest_edge_length)
    np.testing.assert_allclose(rest, expected, rtol=1e-14)
    np.testing.assert_allclose(last, d, rtol=1e-15)  # ready for the next step


def test_exponential_plasticity_is_the_exact_step_and_never_overshoots(state):
    pairs, rest = state.surface.edges, state.rest_edge_length
    d = np.linalg.norm(state.position[pairs[:, 0]] - state.position[pairs[:, 1]], axis=1)
    gap0 = d - rest
    # 100 steps of dt = 0.05 at tau = 2 are the exact solution at t = 5: gap * e^(-5/2)
    last = d.copy()
    for _ in range(100):
        relax_rest_lengths(state.position, pairs, rest, plasticity_fraction(0.05, 2.0, "exponential", "test"),
                           last, True)
    np.testing.assert_allclose(d - rest, gap0 * math.exp(-2.5), atol=1e-14)
    # a step far longer than tau lands on d, never beyond it
    relax_rest_lengths(state.position, pairs, rest, plasticity_fraction(1e4, 2.0, "exponential", "test"), d.copy(), False)
    np.testing.assert_allclose(rest, d, rtol=1e-14)


def test_plasticity_fraction():
    assert plasticity_fraction(0.05, 1000.0, "exponential", "x") == pytest.approx(1 - math.exp(-5e-5), rel=1e-14)
    assert plasticity_fraction(0.05, 1000.0, "euler", "x") == pytest.approx(5e-5, rel=1e-14)
    assert plasticity_fraction(0.05, math.inf, "exponential", "x") == 0.0
    assert plasticity_fraction(2.0, 2.0, "euler", "x") == 1.0


def test_euler_plasticity_refuses_steps_longer_than_tau():
    with pytest.raises(InstabilityError, match=r"elasticity.tau_ce: .*dt = 2.*tau = 1"):
        plasticity_fraction(2.0, 1.0, "euler", "elasticity.tau_ce")
