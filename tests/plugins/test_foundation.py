"""foundation: no force under an expansion that follows the growth, a spring along the normal otherwise."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe_plugins import foundation
from foldframe_plugins.foundation import Foundation, FoundationParams
from foldframe.core.declarations import setup_plugins


def make_foundation(state, **params) -> Foundation:
    plugin = Foundation(FoundationParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def grow_uniformly(state, factor: float) -> None:
    """What a uniform growth followed by the surface does: rest areas x factor^2, positions scaled
    about the centroid by factor."""
    centre = state.position.mean(axis=0)
    state.position[:] = centre + factor * (state.position - centre)
    state.rest_face_area *= factor ** 2


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(foundation)
    assert registry.force("foundation").cls is Foundation


def test_uniform_expansion_that_follows_growth_costs_nothing(make_state, mechanics):
    state = make_state(subdivisions=2)
    plugin = make_foundation(state, k_f=2.0)
    grow_uniformly(state, 1.25)
    assert np.abs(mechanics.forces_of(plugin, state)).max() < 1e-12
    assert plugin.energy(state) < 1e-20
    state_fixed = make_state(subdivisions=2)
    fixed = make_foundation(state_fixed, k_f=2.0, reference="fixed")
    grow_uniformly(state_fixed, 1.25)
    assert np.abs(mechanics.forces_of(fixed, state_fixed)).max() > 0.1  # a fixed reference pushes back


def test_a_normal_push_is_resisted_with_k_f_times_area(make_state, mechanics):
    state = make_state(subdivisions=2)
    plugin = make_foundation(state, k_f=3.0)
    normals = state.surface.vertex_normals()
    state.position[5] += 0.2 * normals[5]
    f = mechanics.forces_of(plugin, state)
    area = np.bincount(state.surface.faces.ravel(), np.repeat(state.rest_face_area / 3, 3))
    np.testing.assert_allclose(f[5], -3.0 * area[5] * 0.2 * normals[5], rtol=1e-12)
    assert np.abs(np.delete(f, 5, axis=0)).max() == 0.0


def test_force_is_minus_the_energy_gradient(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_foundation(state, k_f=1.5)
    grow_uniformly(state, 1.1)
    state.position += 0.1 * np.random.default_rng(2).normal(size=state.position.shape)
    f = mechanics.forces_of(plugin, state)
    grad = mechanics.numeric_gradient(lambda: plugin.energy(state), state.position)
    assert np.abs(f + grad).max() <= 1e-7 * np.abs(f).max()


def test_stiffness_blocks_and_rows(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_foundation(state, k_f=1.5)
    state.position += 0.1 * np.random.default_rng(2).normal(size=state.position.shape)
    n = state.surface.n_vertices
    blocks = plugin.stiffness_blocks(state)
    matrix = np.zeros((3 * n, 3 * n))
    for (i,), b in zip(blocks.elements, blocks.element_blocks):
        matrix[3 * i:3 * i + 3, 3 * i:3 * i + 3] += b[0, 0]
    numeric = mechanics.numeric_hessian(plugin, state)
    assert np.allclose(matrix, numeric, atol=1e-6)
    true = mechanics.largest_mass_normalised_eigenvalue(numeric, state.mass)
    assert true <= mechanics.gershgorin_bound(plugin, state) <= 1.5 * true  # 3x3 diagonal blocks: nearly exact


def test_a_sphere_held_off_its_reference_may_turn_freely():
    """The curvature term keeps the distance to a curved reference when a vertex slides: rotating a
    sphere held 5% outside a fixed reference by 0.05 rad raises the energy by 0.2% (second order in
    (s - 1) and the angle); the plain ``N . d`` would lower it by 3.5%: the sphere would turn."""
    import trimesh

    from foldframe.core.scene import Scene
    from foldframe.core.state import State
    from foldframe.core.surface import Surface

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    state = State.initial(Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces)))
    plugin = make_foundation(state, reference="fixed")
    state.position *= 1.05
    held = plugin.energy(state)
    angle = 0.05
    c, s = math.cos(angle), math.sin(angle)
    state.position[:] = state.position @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    turned = plugin.energy(state)
    assert held <= turned <= held * (1 + 5e-3)


def test_reference_relaxes_toward_the_surface(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_foundation(state, tau=20.0)
    state.position += 0.3 * state.surface.vertex_normals()
    before = plugin.deviation(state)
    plugin.update(state, 2.0)
    np.testing.assert_allclose(plugin.deviation(state), before * math.exp(-2.0 / 20.0), rtol=1e-12)
