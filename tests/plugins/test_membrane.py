"""membrane: St. Venant-Kirchhoff triangles on the rest edge lengths: exact uniform-stretch energy,
exact forces, momentum, stability rows and Hessian blocks; growth of the rest lengths is stress-free."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe.errors import PluginError
from foldframe_plugins import membrane
from foldframe_plugins.membrane import Membrane, MembraneParams
from foldframe.core.declarations import setup_plugins
from foldframe.testing import check_element_terms, dense_matrix
from shell_meshes import sphere_state


def make_membrane(state, **params) -> Membrane:
    plugin = Membrane(MembraneParams(**params))
    setup_plugins(state, [plugin])
    return plugin



def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(membrane)
    assert registry.force("membrane").cls is Membrane


def test_the_face_term_composes_into_a_pass(make_state):
    """The face term in the pass the core runs: the same force as add_force on one thread and two."""
    state = make_state(subdivisions=2)
    result = check_element_terms(make_membrane(state, E_c=2.0, nu=0.3), state)
    assert max(result.values()) <= 1e-14  # one pass, and 1 against 2 threads


@pytest.mark.parametrize("stretch", [0.9, 1.02, 1.3])
def test_uniform_stretch_energy_is_the_closed_form(stretch):
    state = sphere_state(2, radius=8.0)
    E_c, nu, t = 2.5, 0.3, 1.2
    plugin = make_membrane(state, E_c=E_c, nu=nu, thickness=t)
    rest_area = state.surface.face_areas().sum()
    state.position *= stretch
    expected = rest_area * t * E_c * (stretch ** 2 - 1) ** 2 / (4 * (1 - nu))
    assert plugin.energy(state) == pytest.approx(expected, rel=1e-12)


def test_growth_of_the_rest_lengths_is_stress_free(make_state, mechanics):
    state = make_state(subdivisions=2, rest_jitter=0.0)
    plugin = make_membrane(state)
    state.position *= 1.2
    assert np.abs(mechanics.forces_of(plugin, state)).max() > 1e-3
    state.rest_edge_length *= 1.2  # what logistic growth does to every edge at g = 1.44
    assert np.abs(mechanics.forces_of(plugin, state)).max() < 1e-12


def test_force_is_minus_the_energy_gradient(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_membrane(state, E_c=1.7, nu=0.4, thickness=0.8)
    f = mechanics.forces_of(plugin, state)
    grad = mechanics.numeric_gradient(lambda: plugin.energy(state), state.position)
    assert np.abs(f + grad).max() <= 1e-6 * np.abs(f).max()


def test_forces_and_torques_sum_to_zero(make_state, mechanics):
    state = make_state(subdivisions=2)
    f = mechanics.forces_of(make_membrane(state), state)
    scale = np.abs(f).max() * len(f)
    assert np.abs(f.sum(axis=0)).max() <= 1e-13 * scale
    assert np.abs(mechanics.net_torque(state.position, f)).max() <= 1e-12 * scale * np.abs(state.position).max()


def test_stiffness_rows_bound_the_highest_mode(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_membrane(state, nu=0.3)
    true = mechanics.largest_mass_normalised_eigenvalue(mechanics.numeric_hessian(plugin, state), state.mass)
    bound = mechanics.gershgorin_bound(plugin, state)
    assert true <= bound <= 10.0 * true


def test_hessian_blocks_are_exact_and_the_clamped_ones_psd(make_state, mechanics):
    state = make_state(subdivisions=1)
    state.rest_edge_length *= 1.1  # mostly compressed: the geometric term is negative
    plugin = make_membrane(state, nu=0.3)
    n = state.surface.n_vertices
    numeric = mechanics.numeric_hessian(plugin, state)
    exact = dense_matrix(plugin.stiffness_blocks(state), n)
    assert np.allclose(exact, numeric, atol=1e-6 * np.abs(numeric).max())
    assert np.linalg.eigvalsh(exact).min() < 0
    assert np.linalg.eigvalsh(dense_matrix(plugin.stiffness_blocks(state, psd=True), n)).min() > -1e-9


def test_rest_lengths_that_make_no_triangle_are_refused(make_state):
    state = make_state(subdivisions=1, rest_jitter=0.0)
    state.rest_edge_length[state.surface.face_edges[3, 0]] = 100.0
    with pytest.raises(PluginError, match="rest edge lengths .* do not make a triangle"):
        make_membrane(state)
