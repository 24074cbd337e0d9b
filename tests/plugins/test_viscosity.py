"""viscosity: dashpots with viscosities for coefficients, so a smooth mode's damping rate does not
depend on the mesh (unlike ``damping``'s mass-weighted dashpots); exact damping blocks; rigid motions free."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe_plugins import viscosity
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.viscosity import Viscosity, ViscosityParams
from foldframe.core.declarations import setup_plugins
from foldframe.testing import check_element_terms, dense_matrix
from shell_meshes import sphere_state


def make_viscosity(state, **params) -> Viscosity:
    plugin = Viscosity(ViscosityParams(**params))
    setup_plugins(state, [plugin])
    return plugin



def mode(state, kind: str) -> np.ndarray:
    """A smooth velocity field on a sphere: ``normal``: (xyz / R^3) n (degree 3, normal);
    ``tangential``: the surface gradient of xy / R (degree 2, in-plane)."""
    x = state.position
    n = x / np.linalg.norm(x, axis=1, keepdims=True)
    radius = np.linalg.norm(x, axis=1).mean()
    if kind == "normal":
        return (x[:, 0] * x[:, 1] * x[:, 2] / radius ** 3)[:, None] * n
    grad = np.stack([x[:, 1], x[:, 0], np.zeros(len(x))], axis=1) / radius
    return grad - np.sum(grad * n, axis=1, keepdims=True) * n


def rate(plugin, state, v: np.ndarray) -> float:
    """The mode's kinetic-energy decay rate under the damping alone, ``2 v.Cv / v.Mv`` (1/time)."""
    state.velocity[:] = v
    state.force[:] = 0.0
    plugin.add_force(state)
    return float(-2.0 * np.sum(state.force * v) / np.sum(state.mass[:, None] * v * v))


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(viscosity)
    assert registry.force("viscosity").cls is Viscosity


@pytest.mark.parametrize("params", [{"eta_m": 0.4, "eta_b": 0.7}, {"eta_b": 0.7}, {"eta_m": 0.4}])
def test_the_edge_and_dihedral_terms_are_its_force(make_state, params):
    state = make_state(subdivisions=2)
    plugin = make_viscosity(state, **params)
    assert [term.elements for term in plugin.element_terms(state)] == [
        name for name, key in (("edges", "eta_m"), ("dihedrals", "eta_b")) if key in params]
    assert max(check_element_terms(plugin, state).values()) <= 1e-12  # one pass, and 1 against 2 threads


@pytest.mark.parametrize("params, kind", [({"eta_m": 0.3}, "tangential"), ({"eta_m": 0.3}, "normal"),
                                          ({"eta_b": 0.2}, "normal")])
def test_a_smooth_mode_decays_at_the_same_rate_at_two_resolutions(params, kind):
    rates = []
    for subdivisions in (3, 4):  # 642 and 2562 vertices: h halves
        state = sphere_state(subdivisions, radius=10.0)
        rates.append(rate(make_viscosity(state, **params), state, mode(state, kind)))
    assert rates[0] > 0
    assert rates[1] == pytest.approx(rates[0], rel=0.03)


def test_the_mass_weighted_dashpots_fade_with_h_where_these_do_not():
    rates = []
    for subdivisions in (3, 4):
        state = sphere_state(subdivisions, radius=10.0)
        plugin = Damping(DampingParams(c=1.0))
        setup_plugins(state, [plugin])
        rates.append(rate(plugin, state, mode(state, "tangential")))
    assert rates[0] / rates[1] > 3.0  # about 4: the coefficient c m_ij goes as h^2


def test_damping_blocks_are_minus_the_velocity_derivative_and_rigid_motion_is_free(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_viscosity(state, eta_m=0.4, eta_b=0.7)
    n = state.surface.n_vertices
    base = mechanics.forces_of(plugin, state).reshape(-1)
    numeric = np.empty((3 * n, 3 * n))
    v = state.velocity.reshape(-1)
    for k in range(3 * n):  # linear in v: a unit difference is exact
        v[k] += 1.0
        numeric[:, k] = -(mechanics.forces_of(plugin, state).reshape(-1) - base)
        v[k] -= 1.0
    blocks = dense_matrix(plugin.damping_blocks(state), n)
    assert np.allclose(blocks, numeric, atol=1e-9 * np.abs(numeric).max())
    assert np.linalg.eigvalsh(blocks).min() > -1e-9  # power never positive
    state.velocity[:] = np.cross([0.3, -1.0, 0.5], state.position) + [1.0, 2.0, 3.0]
    assert np.abs(mechanics.forces_of(plugin, state)).max() < 1e-10


def test_both_families_in_one_pass_are_the_sum_of_each(make_state, mechanics):
    state = make_state(subdivisions=2)
    both = mechanics.forces_of(make_viscosity(state, eta_m=0.4, eta_b=0.7), state)
    edges = mechanics.forces_of(make_viscosity(state, eta_m=0.4), state)
    hinges = mechanics.forces_of(make_viscosity(state, eta_b=0.7), state)
    assert np.abs(hinges).max() > 0.1 * np.abs(edges).max() > 0
    assert np.abs(both - (edges + hinges)).max() < 1e-13 * np.abs(both).max()


def test_damping_rows_bound_the_highest_damping_rate(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_viscosity(state, eta_m=0.4, eta_b=0.7)
    rows = np.zeros(state.surface.n_vertices)
    plugin.add_damping(state, rows)
    n = state.surface.n_vertices
    c = dense_matrix(plugin.damping_blocks(state), n)
    scale = 1.0 / np.sqrt(np.repeat(state.mass, 3))
    true = np.linalg.eigvalsh(scale[:, None] * c * scale[None, :]).max()
    assert true <= (rows / state.mass).max() <= 10 * true
