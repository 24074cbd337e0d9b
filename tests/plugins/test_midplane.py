"""midplane: a surface node that started more than a/2 on one side of the plane and is now on the
other is pulled back to it, k (y_m - y); nothing else is touched (free nodes near the plane, nodes
that stayed, interior nodes of a volumetric scene)."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe import testing
from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface
from foldframe_plugins.midplane import Midplane, add_midplane_forces, reference_sides

# Tallinen 2016 / BrainGrowth (normalised units): a = 0.01, h_c = 0.2 a, K = 5, y_m = -0.004
A, H_C, K, Y_M = 0.01, 0.002, 5.0, -0.004
PRESET = dict(plane=Y_M, axis="y", spacing=A, stiffness=A ** 2 * K / H_C)


def crossed_state(plane: float, spacing: float, subdivisions: int = 2) -> tuple[State, np.ndarray, np.ndarray]:
    """The test sphere (radius 10 mm; 162 vertices, 42 with ``subdivisions = 1``), and the vertices
    that lie more than ``spacing / 2`` from the plane y = plane (every fifth of them) and within it."""
    state = testing.make_state(subdivisions=subdivisions)
    offset = state.position[:, 1] - plane
    far = np.flatnonzero(np.abs(offset) > 0.5 * spacing)
    near = np.flatnonzero((np.abs(offset) <= 0.5 * spacing) & (np.abs(offset) > 0.0))
    return state, far[::5], near


def test_a_node_that_crossed_is_pulled_back_and_no_other_node_feels_anything():
    state, far, near = crossed_state(plane=1.0, spacing=4.0)
    plugin = testing.make_plugin(Midplane, state, plane=1.0, spacing=4.0, stiffness=3.0)
    assert len(far) > 10 and len(near) > 3
    start = state.position.copy()
    state.position[far, 1] = 1.0 - 0.5 * (start[far, 1] - 1.0)  # across, at half the distance
    state.position[near, 1] = 1.0 - (start[near, 1] - 1.0)  # free: within a/2 of the plane at the start
    f = testing.forces_of(plugin, state)
    assert plugin.n_crossed == len(far)
    expected = 3.0 * (1.0 - state.position[far, 1])
    assert f[far, 1] == pytest.approx(expected, rel=1e-15)
    assert np.all(np.sign(f[far, 1]) == np.sign(start[far, 1] - 1.0))  # back toward where they started
    untouched = np.ones(len(f), dtype=bool)
    untouched[far] = False
    assert not f[untouched].any() and not f[:, [0, 2]].any()
    assert plugin.report(state) == {"midplane_crossed": float(len(far))}


def test_the_preset_form_gives_the_preset_force():
    x = np.array([[0.0, 0.1, 0.0], [0.0, -0.3, 0.0], [0.0, Y_M + 0.004, 0.0], [0.0, Y_M - 0.2, 0.0]])
    sides = reference_sides(x, 1, PRESET["plane"], PRESET["spacing"])
    assert sides.tolist() == [1.0, -1.0, 0.0, -1.0]  # node 2 lies within a/2 = 0.005 of the plane
    now = x.copy()
    now[:3, 1] = [Y_M - 0.001, Y_M + 0.0015, Y_M - 0.002]
    f = np.zeros_like(now)
    assert add_midplane_forces(now, sides, 1, PRESET["plane"], PRESET["stiffness"], f) == 2
    preset = (Y_M - now[:2, 1]) / H_C * A ** 2 * K  # VOLUME.md, step 7
    assert preset == pytest.approx([2.5e-4, -3.75e-4])
    assert f[:2, 1] == pytest.approx(preset, rel=1e-13)
    assert not f[2:].any()


def test_interior_nodes_beyond_the_surface_are_left_alone():
    """n_nodes > n_s rows (a volumetric scene): the kernel reads and writes the first n_s only."""
    rng = np.random.default_rng(0)
    reference = rng.uniform(-1.0, 1.0, (20, 3))
    sides = reference_sides(reference[:12], 2, 0.0, 0.1)  # 12 surface nodes, 8 interior
    x = reference.copy()
    x[:, 2] *= -1.0  # everything crossed
    f = np.full_like(x, 7.0)
    n = add_midplane_forces(x, sides, 2, 0.0, 2.0, f)
    assert n == np.count_nonzero(sides) > 8
    assert (f[12:] == 7.0).all()
    assert f[:12, 2] == pytest.approx(np.where(sides != 0, 7.0 - 2.0 * x[:12, 2], 7.0), rel=1e-15)


def test_the_force_is_minus_the_energy_gradient_and_the_stiffness_bounds_it():
    state, far, _ = crossed_state(plane=0.5, spacing=2.0, subdivisions=1)
    plugin = testing.make_plugin(Midplane, state, plane=0.5, spacing=2.0, stiffness=3.0)
    state.position[far, 1] = 0.5 - 0.5 * (state.position[far, 1] - 0.5)
    assert plugin.energy(state) > 0.0
    testing.check_force_is_gradient(plugin, state)
    testing.check_adds_not_assigns(plugin, state)
    testing.check_stiffness_rows(plugin, state)
    exact = testing.dense_matrix(plugin.stiffness_blocks(state), state.surface.n_vertices)
    assert exact == pytest.approx(testing.numeric_hessian(plugin, state), abs=1e-6)
    assert len(far) > 3 and np.trace(exact) == pytest.approx(3.0 * len(far))


def test_without_a_crossing_it_costs_nothing_and_it_is_installed():
    state = testing.make_state()
    plugin = testing.make_plugin(Midplane, state)
    assert not testing.forces_of(plugin, state).any() and plugin.energy(state) == 0.0
    assert testing.find_plugin("midplane").cls is Midplane


@pytest.mark.parametrize("axis, column", [("x", 0), ("z", 2)])
def test_the_axis_names_the_plane_normal(axis, column):
    vertices = np.array([[1.0, 1.0, 1.0], [-1.0, 1.0, 1.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    state = State.initial(Scene(surface=Surface.from_arrays(vertices, np.array([[0, 1, 2], [0, 3, 1],
                                                                                [1, 3, 2], [2, 3, 0]]))))
    plugin = testing.make_plugin(Midplane, state, axis=axis, spacing=0.5)
    state.position[:, column] *= -1.0
    f = testing.forces_of(plugin, state)
    moved = np.abs(vertices[:, column]) > 0.25
    assert f[moved, column] == pytest.approx(vertices[moved, column])  # k = 1: back by what crossed
    assert not np.delete(f, column, axis=1).any() and not f[~moved].any()
