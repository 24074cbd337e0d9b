"""A force written as element terms alone: its add_force and update come from the core."""
from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from foldframe.plugin import ElementTerm, Force
from foldframe.testing import check_force_is_gradient, forces_of, make_plugin, make_state


@njit(cache=True)
def stretched_spring(e, i, j, d, rate, data):
    rest, k, scale = data
    return -k * (d - rest[e])


@njit(cache=True)
def grow_rest(e, i, j, d, data):
    rest, k, scale = data
    rest[e] *= scale


class GrowingSprings(Force):
    """Edge springs whose rest lengths grow by a factor per unit time: terms, and nothing else."""

    name = "growing-springs"
    reads = ("position", "rest_edge_length")
    writes = ("force", "rest_edge_length")

    def element_terms(self, state):
        self.scale = 1.0
        return [ElementTerm("edges", lambda: (state.rest_edge_length, 0.7, self.scale), stretched_spring, grow_rest)]

    def fused_update(self, state, dt):
        self.scale = 1.0 + 0.1 * dt

    def energy(self, state):
        x, edges = state.position, state.surface.edges
        d = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
        return 0.35 * float(np.sum((d - state.rest_edge_length) ** 2))


def test_its_add_force_is_its_terms_force():
    state = make_state()
    plugin = make_plugin(GrowingSprings, state)
    x, edges, rest = state.position, state.surface.edges, state.rest_edge_length
    delta = x[edges[:, 0]] - x[edges[:, 1]]
    d = np.linalg.norm(delta, axis=1)
    expected = np.zeros_like(x)
    np.add.at(expected, edges[:, 0], (-0.7 * (d - rest) / d)[:, None] * delta)
    np.add.at(expected, edges[:, 1], (0.7 * (d - rest) / d)[:, None] * delta)
    np.testing.assert_allclose(forces_of(plugin, state), expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    check_force_is_gradient(plugin, state)


def test_its_update_is_its_fused_update_then_its_terms_updates():
    state = make_state()
    plugin = make_plugin(GrowingSprings, state)
    rest = state.rest_edge_length.copy()
    plugin.update(state, 0.5)
    np.testing.assert_allclose(state.rest_edge_length, 1.05 * rest, rtol=1e-15)


def test_a_force_with_neither_add_force_nor_terms_says_so():
    class Nothing(Force):
        name = "nothing"
        writes = ("force",)

    state = make_state(subdivisions=1)
    with pytest.raises(NotImplementedError, match="'nothing' has neither an add_force method nor element terms"):
        make_plugin(Nothing, state).add_force(state)
