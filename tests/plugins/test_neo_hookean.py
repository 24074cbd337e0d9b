"""The neo-hookean force: minus the gradient of its energy, momentum-free, zero at rest, and continuous
where a compressed tet enters the inverted-element branch."""
import numpy as np
import pytest

from foldframe.core.declarations import setup_plugins
from foldframe.core.state import State
from foldframe.errors import PluginError
from foldframe.testing import (check_adds_not_assigns, check_force_is_gradient, check_momentum, forces_of,
                               make_plugin, make_state, make_volume_scene)
from foldframe_plugins.neo_hookean import NeoHookean


def grown_state(seed: int = 0, strain: float = 0.05):
    """A 162-tet cube whose rest shapes are grown by random transversely isotropic tensors near I
    (``G = g_t I + (g_n - g_t) n n^T``, random directions and stretches), with random cortical fractions."""
    state = State.initial(make_volume_scene(3, seed=seed))
    plugin = make_plugin(NeoHookean, state)
    rng = np.random.default_rng(seed)
    n_tets = state.scene.volume.n_tets
    direction = rng.normal(size=(n_tets, 3))
    state.extra["growth_direction"][:] = direction / np.linalg.norm(direction, axis=1, keepdims=True)
    state.extra["growth_tangential"][:] = 1.0 + strain * rng.uniform(-1, 1, n_tets)
    state.extra["growth_normal"][:] = 1.0 + strain * rng.uniform(-1, 1, n_tets)
    state.extra["cortical_fraction"][:] = rng.uniform(0, 1, n_tets)
    return state, plugin


def test_force_is_minus_the_energy_gradient_with_growth_and_the_nodal_jbar():
    state, plugin = grown_state()
    assert plugin.energy(state) > 0.0
    check_force_is_gradient(plugin, state, rtol=1e-6)


def test_force_adds_and_carries_no_net_force_or_torque():
    state, plugin = grown_state(seed=1)
    check_adds_not_assigns(plugin, state)
    check_momentum(plugin, state, rtol=1e-10)


def test_no_force_at_the_reference_shape():
    state = State.initial(make_volume_scene(3))
    plugin = make_plugin(NeoHookean, state)
    f = forces_of(plugin, state)
    assert np.abs(f).max() < 1e-13
    assert plugin.energy(state) == pytest.approx(0.0, abs=1e-13)


def test_a_uniformly_compressed_cube_pushes_outward_with_the_bulk_modulus():
    state = State.initial(make_volume_scene(2, jitter=0.0))
    plugin = make_plugin(NeoHookean, state, bulk=5.0)
    state.position *= 0.9  # J = 0.729: the deviatoric stress vanishes, sigma = K (J - 1) I
    f = forces_of(plugin, state)
    surface = state.surface_position
    outward = np.einsum("ij,ij->i", f[:len(surface)], surface)
    assert (outward > 0).all()
    # the total normal force on a face of the cube of area A is -sigma A = K (1 - J) A
    top = np.isclose(surface[:, 2], 0.9)
    assert f[:len(surface)][top, 2].sum() == pytest.approx(5.0 * (1 - 0.9 ** 3) * 1.8 ** 2, rel=1e-12)


def stretched_tet_force(l1: float) -> tuple[np.ndarray, int]:
    """The force on the corner at (1, 0, 0) of a single unit tet stretched to ``l1`` along x (1 along y, z),
    and the number of inverted tets."""
    from foldframe.core.scene import Scene
    from foldframe.core.surface import Surface
    from foldframe.core.volume import Volume

    nodes = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    volume = Volume.from_arrays(nodes, np.array([[0, 1, 2, 3]]))
    scene = Scene(surface=Surface.from_arrays(volume.nodes, volume.boundary_faces), volume=volume)
    state = State.initial(scene)
    plugin = make_plugin(NeoHookean, state, eps=0.1)
    state.position[:, 0] *= l1
    tip = int(np.argmax(volume.nodes[:, 0]))
    return forces_of(plugin, state)[tip], plugin.inverted


def test_the_inverted_branch_meets_the_regular_one_at_the_floor_stretch():
    above, inverted_above = stretched_tet_force(0.1 + 1e-9)
    below, inverted_below = stretched_tet_force(0.1 - 1e-9)
    assert (inverted_above, inverted_below) == (0, 1)
    assert np.abs(above - below).max() < 1e-6 * np.abs(above).max()


def test_an_inverted_tet_is_pushed_back_toward_positive_volume():
    f, inverted = stretched_tet_force(-0.3)  # node 1 pushed through the opposite face
    assert inverted == 1
    assert f[0] > 0.0  # back toward +x, where the tet has its volume


def test_a_surface_scene_is_refused_in_one_line():
    with pytest.raises(PluginError, match="needs a volumetric scene"):
        make_plugin(NeoHookean, make_state())


def test_the_state_of_a_volume_holds_every_node_with_masses_from_nodal_volumes():
    scene = make_volume_scene(3)
    state = State.initial(scene, density=0.01)
    assert state.position.shape == (scene.volume.n_nodes, 3)
    assert state.surface_position.shape == (scene.surface.n_vertices, 3)
    assert np.shares_memory(state.surface_position, state.position)
    assert state.mass.sum() == pytest.approx(0.01 * 8.0, rel=1e-12)  # the cube [-1, 1]^3
    setup_plugins(state, [])


def test_a_growing_run_is_bitwise_the_same_on_one_and_two_threads():
    import numba

    from foldframe.core.simulation import Simulation, TimeSettings
    from foldframe_plugins.cortical_growth import CorticalGrowth
    from foldframe_plugins.semi_implicit_euler import SemiImplicitEuler

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here")
    scene = make_volume_scene(10)  # 6,000 tets: above the kernels' parallel threshold
    ends = []
    for threads in (1, 2):
        numba.set_num_threads(threads)
        try:
            forces = [NeoHookean(NeoHookean.Params()), CorticalGrowth(CorticalGrowth.Params(rate=20.0, thickness=0.3))]
            sim = Simulation(scene, forces, [], SemiImplicitEuler(), TimeSettings(t_end=0.02, dt=1e-3), density=0.01)
            sim.run()
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        ends.append(sim.state.position.copy())
    assert np.abs(ends[0] - scene.volume.nodes).max() > 1e-4  # it moved
    assert np.array_equal(ends[0], ends[1])


def test_the_inverse_cube_root_from_the_last_steps_value_is_the_powers_to_rounding():
    from numba import njit

    from foldframe_plugins._tet_kernels import _inverse_cube_root

    root = njit(lambda j, guess: _inverse_cube_root(j, guess))
    rng = np.random.default_rng(0)
    for j in rng.uniform(0.2, 5.0, 200):
        exact = j ** (-1.0 / 3.0)
        for guess in (exact * (1 + 1e-3), exact * (1 - 1e-5), 1.0, 7.0):  # near (a step later) and far guesses
            assert root(j, guess) == pytest.approx(exact, rel=4e-16)


def test_a_resumed_growing_run_takes_the_same_steps_to_the_bit():
    from foldframe.core.simulation import Simulation, TimeSettings
    from foldframe.experiments.experiment import restore_state
    from foldframe_plugins.cortical_growth import CorticalGrowth
    from foldframe_plugins.semi_implicit_euler import SemiImplicitEuler

    scene = make_volume_scene(4)

    def simulation():
        forces = [NeoHookean(NeoHookean.Params()), CorticalGrowth(CorticalGrowth.Params(rate=20.0, thickness=0.3))]
        return Simulation(scene, forces, [], SemiImplicitEuler(), TimeSettings(t_end=0.02, dt=1e-3), density=0.01)

    whole = simulation()
    whole.run(progress=False)
    first = simulation()
    first.run(progress=False, n_steps=7)
    checkpoint = {name: array.copy() for name, array in first.state.arrays().items()}
    checkpoint.update(t=first.state.t, step=first.state.step)
    resumed = simulation()
    restore_state(resumed, checkpoint)  # growth, fractions, rest volumes and each tet's last J^(-1/3) come back
    resumed.run(progress=False)
    assert np.abs(whole.state.position - scene.volume.nodes).max() > 1e-4
    np.testing.assert_array_equal(resumed.state.position, whole.state.position)
