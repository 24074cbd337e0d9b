"""Elasticity (eq. 1-2): edge springs with plastic rest lengths, used as a spec would use it."""
from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

from foldframe.errors import InstabilityError, PluginError
from foldframe.core.registry import PluginRegistry
from foldframe.testing import check_adds_not_assigns, check_force_is_gradient, check_momentum, check_stiffness_rows
from foldframe_plugins import elasticity
from foldframe_plugins.elasticity import Elasticity, ElasticityParams
from foldframe.core.declarations import setup_plugins


def make_elasticity(state, **params) -> Elasticity:
    plugin = Elasticity(ElasticityParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def edge_lengths(state) -> np.ndarray:
    e = state.surface.edges
    return np.linalg.norm(state.position[e[:, 0]] - state.position[e[:, 1]], axis=1)


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(elasticity)
    assert registry.force("elasticity").cls is Elasticity


@pytest.mark.parametrize("form", ["length", "strain"])
def test_force_is_minus_the_energy_gradient(state, form):
    check_force_is_gradient(make_elasticity(state, Kc=1.3, form=form), state, rtol=1e-6)


@pytest.mark.parametrize("form", ["length", "strain"])
def test_forces_and_torques_sum_to_zero(state, form):
    check_momentum(make_elasticity(state, form=form), state, rtol=1e-13)


def test_adds_into_state_force(state):
    check_adds_not_assigns(make_elasticity(state), state)


def test_matches_numpy_reference(state, mechanics):
    f = mechanics.forces_of(make_elasticity(state, Kc=2.0), state)
    e, x, r = state.surface.edges, state.position, state.rest_edge_length
    delta = x[e[:, 0]] - x[e[:, 1]]
    d = np.linalg.norm(delta, axis=1)
    pull = (2.0 * (d - r) / d)[:, None] * delta
    expected = np.zeros_like(x)
    np.add.at(expected, e[:, 0], -pull)
    np.add.at(expected, e[:, 1], pull)
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_no_force_at_rest(make_state, mechanics):
    state = make_state(rest_jitter=0.0)
    assert np.abs(mechanics.forces_of(make_elasticity(state), state)).max() < 1e-14
    assert make_elasticity(state).energy(state) < 1e-28


@pytest.mark.parametrize("rest_jitter", [0.0, 0.2])
def test_stiffness_rows_bound_the_highest_frequency(make_state, rest_jitter):
    """Each row bounds half the Hessian's block row sum and 2 max(row / m) the largest eigenvalue of the
    mass-normalised Hessian, at rest and stretched/compressed (the Hessian is assembled by finite
    differences of the force), within 4 times of it (a useful bound, not only a valid one)."""
    state = make_state(rest_jitter=rest_jitter)
    check_stiffness_rows(make_elasticity(state, Kc=1.0), state, tight=4.0)


def test_plasticity_moves_rest_lengths_towards_current_lengths(state):
    plugin = make_elasticity(state, tau_ce=10.0)
    d, r0 = edge_lengths(state), state.rest_edge_length.copy()
    plugin.update(state, 0.5)
    np.testing.assert_allclose(state.rest_edge_length, d - (d - r0) * math.exp(-0.05), rtol=1e-13)


def test_euler_plasticity_is_the_forward_step_and_refuses_dt_above_tau(state):
    plugin = make_elasticity(state, tau_ce=10.0, plasticity_update="euler")
    d, r0 = edge_lengths(state), state.rest_edge_length.copy()
    plugin.update(state, 0.5)
    np.testing.assert_allclose(state.rest_edge_length, r0 + 0.05 * (d - r0), rtol=1e-13)
    with pytest.raises(InstabilityError, match="elasticity.tau_ce"):
        plugin.update(state, 20.0)


def test_infinite_tau_turns_plasticity_off(state):
    plugin = make_elasticity(state, tau_ce=math.inf)
    r0 = state.rest_edge_length.copy()
    plugin.update(state, 0.05)
    np.testing.assert_array_equal(state.rest_edge_length, r0)


def test_defaults_are_the_papers():
    p = ElasticityParams()
    assert (p.Kc, p.tau_ce, p.form, p.plasticity_update) == (1.0, 1000.0, "length", "exponential")


@pytest.mark.parametrize("bad", [{"Kc": -1.0}, {"tau_ce": 0.0}, {"form": "cubic"},
                                 {"plasticity_update": "rk4"}, {"stiffness": 1.0}])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        ElasticityParams(**bad)


def test_setup_refuses_nonpositive_rest_lengths(state):
    state.rest_edge_length[3] = 0.0
    with pytest.raises(PluginError, match=r"elasticity: rest_edge_length\[3\] = 0.0"):
        make_elasticity(state)
