"""Bending (eq. 3-4): springs across hinges, the vertices opposite each edge."""
from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe.testing import check_force_is_gradient, check_momentum, check_stiffness_rows
from foldframe_plugins import bending
from foldframe_plugins.bending import Bending, BendingParams
from foldframe.core.declarations import setup_plugins


def make_bending(state, **params) -> Bending:
    plugin = Bending(BendingParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(bending)
    assert registry.force("bending").cls is Bending


def test_springs_join_the_hinge_vertices(state):
    """A hinge's vertices are the corners opposite its edge in the edge's two faces."""
    s = state.surface
    for e in (0, 17, s.n_edges - 1):
        for face, opposite in zip(s.edge_faces[e], s.hinges[e]):
            assert set(s.faces[face]) == set(s.edges[e]) | {opposite}


@pytest.mark.parametrize("form", ["length", "strain"])
def test_force_is_minus_the_energy_gradient(state, form):
    check_force_is_gradient(make_bending(state, form=form), state, rtol=1e-6)


def test_forces_and_torques_sum_to_zero(state):
    check_momentum(make_bending(state), state, rtol=1e-13)


def test_matches_numpy_reference(state, mechanics):
    f = mechanics.forces_of(make_bending(state, Kb=5.0), state)
    h, x, r = state.surface.hinges, state.position, state.rest_hinge_length
    delta = x[h[:, 0]] - x[h[:, 1]]
    d = np.linalg.norm(delta, axis=1)
    pull = (5.0 * (d - r) / d)[:, None] * delta
    expected = np.zeros_like(x)
    np.add.at(expected, h[:, 0], -pull)
    np.add.at(expected, h[:, 1], pull)
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_folding_a_hinge_is_resisted(make_state, mechanics):
    """Pushing one vertex inwards shortens the hinges across its edges: they push back out."""
    state = make_state(jitter=0.0, rest_jitter=0.0)
    plugin = make_bending(state)
    i = 0
    normal = state.position[i] / np.linalg.norm(state.position[i])
    state.position[i] -= 0.05 * normal
    f = mechanics.forces_of(plugin, state)
    assert f[i] @ normal > 0


@pytest.mark.parametrize("rest_jitter", [0.0, 0.2])
def test_stiffness_rows_bound_the_highest_frequency(make_state, rest_jitter):
    state = make_state(rest_jitter=rest_jitter)
    check_stiffness_rows(make_bending(state), state, tight=4.0)


def test_elasticity_and_bending_together_are_bounded_by_the_summed_rows(make_state, mechanics):
    """Row sums add over plugins, as the core adds them."""
    from foldframe_plugins.elasticity import Elasticity, ElasticityParams

    state = make_state(rest_jitter=0.1)
    elasticity = Elasticity(ElasticityParams())
    setup_plugins(state, [elasticity])
    both = [elasticity, make_bending(state)]

    class Sum:
        def add_force(self, s):
            for p in both:
                p.add_force(s)

        def add_stiffness(self, s, out):
            for p in both:
                p.add_stiffness(s, out)

    true = mechanics.largest_mass_normalised_eigenvalue(mechanics.numeric_hessian(Sum(), state), state.mass)
    assert true <= mechanics.gershgorin_bound(Sum(), state) * (1 + 1e-6)


def test_plasticity_relaxes_hinge_rest_distances(state):
    plugin = make_bending(state, tau_cb=4.0)
    h = state.surface.hinges
    d = np.linalg.norm(state.position[h[:, 0]] - state.position[h[:, 1]], axis=1)
    r0 = state.rest_hinge_length.copy()
    plugin.update(state, 1.0)
    np.testing.assert_allclose(state.rest_hinge_length, d - (d - r0) * math.exp(-0.25), rtol=1e-13)


def test_plasticity_leaves_edge_rest_lengths_alone(state):
    r0 = state.rest_edge_length.copy()
    make_bending(state, tau_cb=1.0).update(state, 0.5)
    np.testing.assert_array_equal(state.rest_edge_length, r0)


def test_defaults_are_the_papers():
    p = BendingParams()
    assert (p.Kb, p.tau_cb, p.form, p.plasticity_update) == (5.0, 1000.0, "length", "exponential")


@pytest.mark.parametrize("bad", [{"Kb": -5.0}, {"tau_cb": -1.0}, {"Kc": 1.0}])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        BendingParams(**bad)
