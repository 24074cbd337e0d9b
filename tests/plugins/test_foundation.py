"""foundation: no force under an expansion that follows the growth (all of it, none, or a fraction f), a spring
along the normal otherwise."""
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


@pytest.mark.parametrize("reference", ["growth", "fixed", 0.5])
def test_force_is_minus_the_energy_gradient(make_state, mechanics, reference):
    state = make_state(subdivisions=1)
    plugin = make_foundation(state, k_f=1.5, reference=reference)
    grow_uniformly(state, 1.1)
    state.position += 0.1 * np.random.default_rng(2).normal(size=state.position.shape)
    f = mechanics.forces_of(plugin, state)
    grad = mechanics.numeric_gradient(lambda: plugin.energy(state), state.position)
    assert np.abs(f + grad).max() <= 1e-7 * np.abs(f).max()


@pytest.mark.parametrize("reference", ["growth", 0.5])
def test_stiffness_blocks_and_rows(make_state, mechanics, reference):
    state = make_state(subdivisions=1)
    plugin = make_foundation(state, k_f=1.5, reference=reference)
    grow_uniformly(state, 1.2)  # the reference's scale r (1.2, 1.1) enters phi and the curvature H / r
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


def test_a_core_growing_half_as_much_as_the_cortex(make_state, mechanics):
    """With ``reference = 0.5`` and a cortex grown by 20% (linear) the reference is the initial
    surface scaled by 1.1: a surface there costs nothing, and the surface grown with the cortex sits
    outside it by half of what it would be outside a fixed reference."""
    state = make_state(subdivisions=2)
    half = make_foundation(state, k_f=2.0, reference=0.5)
    fixed = make_foundation(state, k_f=2.0, reference="fixed")
    initial = state.position.copy()
    centre = initial.mean(axis=0)
    state.rest_face_area *= 1.2 ** 2
    assert half.scale(state) == pytest.approx(1.1, rel=1e-14)
    state.position[:] = centre + 1.1 * (initial - centre)
    assert np.abs(mechanics.forces_of(half, state)).max() < 1e-12
    assert half.energy(state) < 1e-20
    state.position[:] = centre + 1.2 * (initial - centre)
    # normal offsets (1.2 - r) |X0 - c| up to the tangential part the vertex normals leave (jittered mesh)
    np.testing.assert_allclose(half.deviation(state), 0.5 * fixed.deviation(state), rtol=2e-3)


def test_the_ends_of_the_ratio_are_fixed_and_growth_to_the_bit(make_state, mechanics):
    """``reference = 0`` is ``"fixed"`` and ``1`` is ``"growth"``: forces, energy and Hessian bitwise equal."""
    state = make_state(subdivisions=1)
    grow = 1.15
    plugins = {ref: make_foundation(state, k_f=1.5, reference=ref) for ref in ("fixed", 0, "growth", 1.0)}
    grow_uniformly(state, grow)
    state.position += 0.1 * np.random.default_rng(3).normal(size=state.position.shape)
    for name, number in (("fixed", 0), ("growth", 1.0)):
        a, b = plugins[name], plugins[number]
        assert a.scale(state) == b.scale(state)
        assert np.array_equal(mechanics.forces_of(a, state), mechanics.forces_of(b, state))
        assert a.energy(state) == b.energy(state)
        assert np.array_equal(a.stiffness_blocks(state).element_blocks, b.stiffness_blocks(state).element_blocks)
        rows_a, rows_b = np.zeros(len(state.position)), np.zeros(len(state.position))
        a.add_stiffness(state, rows_a)
        b.add_stiffness(state, rows_b)
        assert np.array_equal(rows_a, rows_b)
    assert plugins["fixed"].scale(state) == 1.0
    assert plugins["growth"].scale(state) == pytest.approx(grow, rel=1e-14)


@pytest.mark.parametrize("value", [1.5, -0.1, "core", "0.5", True, float("nan")])
def test_a_reference_is_an_end_or_a_ratio_from_0_to_1(value):
    with pytest.raises(ValueError, match="expected 'growth', 'fixed' or a number from 0 to 1"):
        FoundationParams(reference=value)
    assert FoundationParams(reference=0).core_ratio == 0.0 and FoundationParams().core_ratio == 1.0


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
