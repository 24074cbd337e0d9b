"""shell-bending: the discrete-shell energy's continuum constant, its exact forces, momentum, sign,
plasticity, the stability rows and the Hessian blocks the implicit integrator assembles."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe_plugins import shell_bending
from foldframe_plugins.implicit_newmark import BlockMatrix
from foldframe_plugins.shell_bending import ShellBending, ShellBendingParams, flexural_rigidity
from foldframe_plugins._shell_kernels import bending_energy, hinge_angles, oriented_hinges, wrapped
from foldframe.core.declarations import setup_plugins
from foldframe.testing import check_element_terms, dense_matrix
from shell_meshes import open_hinges, sphere_state, tube


def make_shell(state, **params) -> ShellBending:
    plugin = ShellBending(ShellBendingParams(**params))
    setup_plugins(state, [plugin])
    return plugin



def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(shell_bending)
    assert registry.force("shell-bending").cls is ShellBending


@pytest.mark.parametrize("tau", [10.0, math.inf])
def test_the_dihedral_term_relaxes_then_pulls_in_one_pass_as_update_then_add_force_do(make_state, tau):
    """The fused pass relaxes each rest angle and then reads it, element by element: the same numbers
    as the whole update, then the whole force, and the same on one thread as on two."""
    state = make_state(subdivisions=2)
    plugin = make_shell(state, tau=tau)
    state.position *= 1.0 + 0.05 * np.sin(np.arange(state.surface.n_vertices))[:, None]  # off the rest angles
    result = check_element_terms(plugin, state, dt=0.5)
    assert max(result.values()) <= 1e-14  # one pass, and 1 against 2 threads


def test_rigidity_is_the_plate_formula():
    assert flexural_rigidity(2.0, 1.5, 0.45) == pytest.approx(2.0 * 1.5 ** 3 / (12 * (1 - 0.45 ** 2)))


@pytest.mark.parametrize("n_around", [48, 96, 192, 384])
def test_cylinder_energy_per_area_is_half_D_kappa_squared(n_around):
    """Koiter's density on a cylinder, (D/2) kappa^2, has no Poisson content: the discrete sum
    gives it within 1% (near-equilateral tube, flat rest angles)."""
    radius, D = 5.0, 0.8
    vertices, faces = tube(radius, n_around, max(6, n_around // 8))
    edge_faces, tips, area = open_hinges(vertices, faces)
    quads = oriented_hinges(faces, edge_faces, tips)
    lengths = np.linalg.norm(vertices[quads[:, 0]] - vertices[quads[:, 1]], axis=1)
    per_edge = np.zeros(len(quads))
    bending_energy(vertices, quads, edge_faces, lengths, area, np.zeros(len(quads)), D, per_edge)
    # each hinge's energy shared by its two faces; faces on the open ends (fewer than 3 hinges) left out
    face_energy = np.bincount(edge_faces.ravel(), np.repeat(per_edge / 2, 2), minlength=len(faces))
    inner = np.bincount(edge_faces.ravel(), minlength=len(faces)) == 3
    density = face_energy[inner].sum() / area[inner].sum()
    assert density == pytest.approx(0.5 * D / radius ** 2, rel=0.01)  # measured: 0.04% at 48, 0.001% at 384


@pytest.mark.parametrize("subdivisions", [2, 3, 4, 5])
def test_sphere_energy_is_eight_pi_D_over_three_at_every_radius(subdivisions):
    """(D/2)((k1 + k2)^2 - (8/3) k1 k2) integrated over a sphere: 8 pi D / 3, i.e. Koiter's
    4 pi D (1 + nu) at nu = -1/3 (0.67 D / R^2 per area), whatever nu sets D."""
    for radius in (3.0, 20.0):
        state = sphere_state(subdivisions, radius)
        plugin = make_shell(state, rest_angle="flat", nu=0.3)
        assert plugin.energy(state) == pytest.approx(8.0 * math.pi * plugin.D / 3.0, rel=0.03)


def displaced(state, seed: int = 1, amount: float = 0.05):
    rng = np.random.default_rng(seed)
    state.position += amount * state.surface.mean_edge_length() * rng.normal(size=state.position.shape)
    return state


def test_force_is_minus_the_energy_gradient(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_shell(state, E_c=3.0, thickness=0.7)
    displaced(state)
    f = mechanics.forces_of(plugin, state)
    grad = mechanics.numeric_gradient(lambda: plugin.energy(state), state.position)
    assert np.abs(f).max() > 0
    assert np.abs(f + grad).max() <= 1e-6 * np.abs(f).max()


def test_forces_and_torques_sum_to_zero(make_state, mechanics):
    state = make_state(subdivisions=2)
    plugin = make_shell(state, rest_angle="flat")
    f = mechanics.forces_of(plugin, state)
    scale = np.abs(f).max() * len(f)
    assert np.abs(f.sum(axis=0)).max() <= 1e-13 * scale
    assert np.abs(mechanics.net_torque(state.position, f)).max() <= 1e-12 * scale * np.abs(state.position).max()


def test_no_force_in_the_initial_shape_and_under_uniform_scaling(make_state, mechanics):
    state = make_state(subdivisions=2)
    plugin = make_shell(state)
    assert np.abs(mechanics.forces_of(plugin, state)).max() < 1e-12
    state.position *= 1.3  # angles are scale-free
    assert np.abs(mechanics.forces_of(plugin, state)).max() < 1e-12


def test_a_gyrus_and_a_sulcus_have_opposite_angles_and_differ_in_energy():
    state = sphere_state(2, radius=10.0)
    plugin = make_shell(state, tau=math.inf)  # rest angles: the sphere's, all convex
    normals = state.surface.vertex_normals()
    vertex = 0
    angles = {}
    energies = {}
    for name, sign in (("gyrus", 1.0), ("sulcus", -1.0)):
        x = state.surface.vertices.copy()
        x[vertex] += sign * 1.0 * normals[vertex]
        state.position[:] = x
        theta = np.empty(state.surface.n_edges)
        hinge_angles(state.position, plugin.quads, theta)
        angles[name] = theta - plugin.theta0
        energies[name] = plugin.energy(state)
    at_vertex = np.any(state.surface.edges == vertex, axis=1)  # the spokes: pushed out they sharpen
    assert np.all(angles["gyrus"][at_vertex] > 0) and np.all(angles["sulcus"][at_vertex] < 0)
    assert abs(energies["gyrus"] - energies["sulcus"]) > 0.05 * energies["gyrus"]


def test_rest_angles_relax_exactly_over_a_step(make_state):
    state = make_state(subdivisions=1)
    plugin = make_shell(state, tau=50.0)
    state.position *= 1.0  # keep the shape; bend it instead
    state.position[0] *= 1.1
    theta = np.empty(state.surface.n_edges)
    hinge_angles(state.position, plugin.quads, theta)
    before = plugin.theta0.copy()
    plugin.update(state, 5.0)
    assert np.allclose(plugin.theta0 - before, (1 - math.exp(-5.0 / 50.0)) * (theta - before), atol=1e-14)
    frozen = make_shell(make_state(subdivisions=1), tau=math.inf)
    kept = frozen.theta0.copy()
    frozen.update(state, 5.0)
    assert np.array_equal(frozen.theta0, kept)


def test_the_relaxation_takes_the_short_way_round():
    """The wrap of ``theta - theta0`` into (-pi, pi] is a branch; it agrees with atan2(sin, cos)."""
    for d in np.concatenate([np.linspace(-9.0, 9.0, 2001), [math.pi, -math.pi, 3 * math.pi, -3 * math.pi]]):
        want = math.atan2(math.sin(d), math.cos(d))
        got = wrapped(float(d))
        assert -math.pi < got <= math.pi
        assert abs(got - want) < 1e-12 or abs(abs(got - want) - 2 * math.pi) < 1e-12  # +-pi: either end
        assert abs((got - d) / (2 * math.pi) - round((got - d) / (2 * math.pi))) < 1e-12


def test_stiffness_rows_bound_the_highest_mode(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_shell(state, rest_angle="flat")  # far from the rest angles: the curvature term counts
    displaced(state, amount=0.1)
    true = mechanics.largest_mass_normalised_eigenvalue(mechanics.numeric_hessian(plugin, state), state.mass)
    bound = mechanics.gershgorin_bound(plugin, state)
    assert true <= bound <= 10.0 * true


def test_gauss_newton_blocks_are_the_hessian_at_the_rest_angles(make_state, mechanics):
    state = make_state(subdivisions=1)
    plugin = make_shell(state)  # at its rest angles: the Gauss-Newton part is the whole Hessian
    n = state.surface.n_vertices
    blocks = plugin.stiffness_blocks(state)
    numeric = mechanics.numeric_hessian(plugin, state)
    assert np.allclose(dense_matrix(blocks, n), numeric, atol=1e-6 * np.abs(numeric).max())
    displaced(state, amount=0.2)
    assert np.linalg.eigvalsh(dense_matrix(plugin.stiffness_blocks(state, psd=False), n)).min() > -1e-9


def test_the_block_matrix_assembles_and_applies_element_terms(make_state):
    state = make_state(subdivisions=1)
    plugin = make_shell(state)
    displaced(state)
    blocks = plugin.stiffness_blocks(state)
    n = state.surface.n_vertices
    matrix = BlockMatrix(n, [state.surface.edges], [blocks.elements])
    matrix.fill(state.mass, [(blocks, 0.3)])
    expected = np.diag(np.repeat(state.mass, 3)) + 0.3 * dense_matrix(blocks, n)
    assert np.allclose(matrix.scipy_matrix().toarray(), expected, atol=1e-12)
    from foldframe_plugins.implicit_newmark import subtract_element_product_kernel

    vec = np.random.default_rng(3).normal(size=(n, 3))
    out = np.zeros((n, 3))
    subtract_element_product_kernel(blocks.elements, blocks.element_blocks, vec, out)
    assert np.allclose(out.reshape(-1), -dense_matrix(blocks, n) @ vec.reshape(-1), atol=1e-10)


def test_the_hinge_spring_has_no_quadratic_bending_term_where_the_shell_has_one():
    """A flat sheet rolled onto a cylinder (R = 5 mm): the paper's hinge springs (eq. 3, rest distances
    of the flat sheet) store an energy per area that falls as h^4 (ratio ~16 per halving of h), the
    discrete shell's stays at D kappa^2 / 2.  ``pytest -k hinge_spring -s`` prints the numbers."""
    from foldframe_plugins._spring_kernels import spring_energy

    radius, Kb, D = 5.0, 5.0, 1.0
    hinge, shell = [], []
    for n_around in (24, 48, 96):
        vertices, faces = tube(radius, n_around, n_around // 4)
        phi = np.arctan2(vertices[:, 1], vertices[:, 0])
        flat = np.stack([radius * np.unwrap(phi.reshape(-1, n_around), axis=1).ravel(), vertices[:, 2],
                         np.zeros(len(vertices))], axis=1)  # the unrolled sheet: the same arc lengths
        edge_faces, tips, area = open_hinges(vertices, faces)
        inner = np.abs(flat[tips[:, 0], 0] - flat[tips[:, 1], 0]) < np.pi * radius  # skip the seam
        pairs = np.ascontiguousarray(tips[inner])
        rest = np.linalg.norm(flat[pairs[:, 0]] - flat[pairs[:, 1]], axis=1)
        per_area = area[edge_faces[inner]].sum() / 3.0
        hinge.append(spring_energy(vertices, pairs, rest, Kb, False) / per_area)
        quads = oriented_hinges(faces, edge_faces, tips)
        lengths = np.linalg.norm(vertices[quads[:, 0]] - vertices[quads[:, 1]], axis=1)
        per_edge = np.zeros(len(quads))
        bending_energy(vertices, quads, edge_faces, lengths, area, np.zeros(len(quads)), D, per_edge)
        shell.append(per_edge.sum() / (area[edge_faces].sum() / 3.0))
    ratios = [hinge[k] / hinge[k + 1] for k in range(2)]
    print("hinge-spring energy per area", hinge, "ratios", ratios, "shell", shell)
    assert all(12.0 < r < 20.0 for r in ratios)
    assert shell[-1] == pytest.approx(shell[0], rel=0.1)
