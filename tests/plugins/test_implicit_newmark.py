"""implicit-newmark: the matrices the forces provide, the solve, stability far above the explicit
bound, energy conservation in the linear case and second-order convergence."""
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from foldframe.errors import InstabilityError
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.scene import Scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.stability import gershgorin_w_max
from foldframe.core.surface import Surface
from foldframe_plugins.bending import Bending, BendingParams
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.elasticity import Elasticity, ElasticityParams
from foldframe_plugins.implicit_newmark import BlockMatrix, ImplicitNewmark, ImplicitNewmarkParams, pcg_kernel
from foldframe.core.declarations import setup_plugins
from foldframe.testing import dense_matrix



def test_spring_stiffness_blocks_are_the_hessian_of_the_energy(make_state, mechanics):
    state = make_state(subdivisions=1, rest_jitter=0.0)
    state.rest_edge_length *= 0.9            # every spring stretched: the exact and clamped Hessians agree
    state.rest_hinge_length *= 0.9
    n = state.surface.n_vertices
    springs = (Elasticity(ElasticityParams(Kc=1.3)), Bending(BendingParams(Kb=5.0, form="strain")))
    setup_plugins(state, springs)
    for plugin in springs:
        numeric = mechanics.numeric_hessian(plugin, state)
        for psd in (False, True):
            assert np.allclose(dense_matrix(plugin.stiffness_blocks(state, psd=psd), n), numeric, atol=1e-6)


def test_compressed_springs_give_an_indefinite_exact_and_a_psd_clamped_stiffness(make_state, mechanics):
    state = make_state(subdivisions=1, rest_jitter=0.0)
    state.rest_edge_length *= 1.2            # every spring compressed
    plugin = Elasticity(ElasticityParams())
    setup_plugins(state, [plugin])
    n = state.surface.n_vertices
    exact = dense_matrix(plugin.stiffness_blocks(state), n)
    assert np.allclose(exact, mechanics.numeric_hessian(plugin, state), atol=1e-6)
    assert np.linalg.eigvalsh(exact).min() < -1e-3
    assert np.linalg.eigvalsh(dense_matrix(plugin.stiffness_blocks(state, psd=True), n)).min() > -1e-9


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_damping_blocks_are_minus_the_velocity_derivative_of_the_force(make_state, mechanics, mode):
    state = make_state(subdivisions=1)
    plugin = Damping(DampingParams(mode=mode, c=0.7))
    setup_plugins(state, [plugin])
    n = state.surface.n_vertices
    base = mechanics.forces_of(plugin, state).reshape(-1)
    numeric = np.empty((3 * n, 3 * n))
    v = state.velocity.reshape(-1)
    for k in range(3 * n):  # the force is linear in v: a unit difference is exact
        v[k] += 1.0
        numeric[:, k] = -(mechanics.forces_of(plugin, state).reshape(-1) - base)
        v[k] -= 1.0
    assert np.allclose(dense_matrix(plugin.damping_blocks(state), n), numeric, atol=1e-9)


def test_the_block_matrix_and_the_numba_cg_solve_agree_with_dense_algebra(make_state):
    state = make_state(subdivisions=1)
    forces = [Elasticity(ElasticityParams()), Bending(BendingParams()), Damping(DampingParams())]
    setup_plugins(state, [forces[2]])
    n = state.surface.n_vertices
    terms = [(forces[0].stiffness_blocks(state, psd=True), 0.3), (forces[1].stiffness_blocks(state, psd=True), 0.3),
             (forces[2].damping_blocks(state), 0.05)]
    matrix = BlockMatrix(n, [t.pairs for t, _ in terms[:2]] + [terms[2][0].pairs])
    matrix.fill(state.mass, terms)
    expected = np.diag(np.repeat(state.mass, 3)) + sum(c * dense_matrix(t, n) for t, c in terms)
    assert np.allclose(matrix.scipy_matrix().toarray(), expected)
    b = np.random.default_rng(0).normal(size=(n, 3))
    x = np.zeros((n, 3))
    scratch = [np.zeros((n, 3)) for _ in range(4)]
    iterations, rel, status = pcg_kernel(matrix.diag, matrix.pairs, matrix.off, matrix.inverse_diagonal, b, x,
                                         1e-10, 500, *scratch)
    assert status == 0 and rel <= 1e-10 and 0 < iterations < 100
    assert np.allclose(x.reshape(-1), np.linalg.solve(expected, b.reshape(-1)), rtol=1e-7, atol=1e-9)


# -- a single oscillator: two masses on one spring, moving along it (a linear system) -------------
class Context:
    """A minimal StepContext: a state, forces, no constraints."""

    def __init__(self, state, forces):
        self.state, self.forces, self.constraints = state, forces, []
        self.sum_forces()
        state.acceleration[:] = state.force / state.mass[:, None]

    def sum_forces(self):
        self.state.force.fill(0.0)
        for force in self.forces:
            force.add_force(self.state)

    def constrain(self, x_old, x_new):
        self.state.restricted.fill(False)
        return 0


def oscillator(k=4.0, m=1.0, stretch=0.2):
    x = np.array([[0.5 + stretch / 2, 0.0, 0.0], [-0.5 - stretch / 2, 0.0, 0.0]])
    state = SimpleNamespace(position=x, velocity=np.zeros((2, 3)), acceleration=np.zeros((2, 3)),
                            force=np.zeros((2, 3)), mass=np.full(2, m), restricted=np.zeros(2, bool), t=0.0,
                            surface=SimpleNamespace(edges=np.array([[0, 1]])), rest_edge_length=np.array([1.0]),
                            extra={"implicit_newmark_da": np.zeros((2, 3)),  # what the core allocates
                                   "elasticity_last_length": np.zeros(1)})
    spring = Elasticity(ElasticityParams(Kc=k, tau_ce=1e300))
    spring.setup(state)
    return Context(state, [spring])


def oscillator_energy(ctx):
    s = ctx.state
    d = np.linalg.norm(s.position[0] - s.position[1])
    return 0.5 * (s.mass[:, None] * s.velocity ** 2).sum() + 0.5 * ctx.forces[0].params.Kc * (d - 1.0) ** 2


def step_oscillator(dt, n_steps, **params):
    ctx = oscillator()
    integrator = ImplicitNewmark(ImplicitNewmarkParams(rtol=1e-13, **params))
    integrator.setup(ctx)
    energies = []
    for _ in range(n_steps):
        integrator.step(ctx, dt)
        energies.append(oscillator_energy(ctx))
    return ctx, np.array(energies)


def test_the_oscillator_is_stable_far_above_the_explicit_bound_and_conserves_energy():
    w = np.sqrt(2 * 4.0 / 1.0)                   # two unit masses, k = 4: w^2 = 2 k / m
    dt = 10 * 2.0 / w                           # ten times the central-difference bound
    ctx, energies = step_oscillator(dt, 2000)
    e0 = 0.5 * 4.0 * 0.2 ** 2
    assert np.abs(energies / e0 - 1).max() < 1e-9
    stretch = ctx.state.position[0, 0] - ctx.state.position[1, 0] - 1.0
    assert abs(stretch) <= 0.2 + 1e-9
    _, damped = step_oscillator(dt, 200, gamma=0.7, beta=0.36)  # gamma > 1/2: numerical damping
    assert damped[-1] < 0.5 * e0


def test_it_converges_to_the_exact_solution_at_second_order():
    w, t_end = np.sqrt(8.0), 5.0
    exact = 0.2 * np.cos(w * t_end)
    errors = []
    for dt in (0.1, 0.05, 0.025):
        ctx, _ = step_oscillator(dt, int(round(t_end / dt)))
        errors.append(abs(ctx.state.position[0, 0] - ctx.state.position[1, 0] - 1.0 - exact))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.7 < r < 4.3 for r in ratios), ratios


# -- a small spring mesh ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    start = mesh.vertices + 0.1 * np.random.default_rng(1).normal(size=mesh.vertices.shape)
    return Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces)), start


def mesh_simulation(sphere, integrator, dt, damping=None):
    scene, start = sphere
    forces = [Elasticity(ElasticityParams(tau_ce=1e300)), Bending(BendingParams(tau_cb=1e300))]
    if damping is not None:
        forces.append(Damping(DampingParams(c=damping)))
    sim = Simulation(scene, forces, integrator=integrator, time_settings=TimeSettings(t_end=1e6, dt=dt),
                     stability="off")
    sim.state.position[:] = start        # rest lengths from the unperturbed sphere: the springs vibrate
    sim.sum_forces()
    sim.state.acceleration[:] = sim.state.force / sim.state.mass[:, None]
    return sim


def mesh_energy(sim):
    s = sim.state
    return 0.5 * (s.mass[:, None] * s.velocity ** 2).sum() + sum(f.energy(s) or 0.0 for f in sim.forces)


@pytest.mark.parametrize("damping, params", [
    (0.5, {}),                                   # the paper model's relative dashpots, average acceleration
    (None, {"gamma": 0.6, "beta": 0.3025}),      # no damping: Newmark's numerical damping, beta = (gamma + 1/2)^2 / 4
])
def test_a_spring_mesh_stays_bounded_at_ten_times_the_explicit_bound(sphere, damping, params):
    probe = mesh_simulation(sphere, NewmarkIntegrator(), 0.05, damping)
    dt = 10 * 2.0 / gershgorin_w_max(probe.forces, probe.state)
    explicit = mesh_simulation(sphere, NewmarkIntegrator(), dt, damping)
    assert not explicit.check_stability().stable
    sim = mesh_simulation(sphere, ImplicitNewmark(ImplicitNewmarkParams(**params)), dt, damping)
    e0 = mesh_energy(sim)
    energies = []
    for _ in range(300):
        sim.step()
        energies.append(mesh_energy(sim))
    assert max(energies) < e0 and energies[-1] < 1e-3 * e0   # it settles instead of blowing up
    assert np.isfinite(sim.state.position).all() and sim.diagnose() is None


def test_on_a_mesh_it_converges_to_the_explicit_solution_as_dt_shrinks(sphere):
    t_end = 2.0
    reference = mesh_simulation(sphere, NewmarkIntegrator(), 0.0025)
    for _ in range(int(round(t_end / 0.0025))):
        reference.step()
    errors = []
    for dt in (0.1, 0.05, 0.025):
        sim = mesh_simulation(sphere, ImplicitNewmark(ImplicitNewmarkParams(rtol=1e-12)), dt)
        for _ in range(int(round(t_end / dt))):
            sim.step()
        errors.append(np.abs(sim.state.position - reference.state.position).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.0 < r < 5.0 for r in ratios), (errors, ratios)


def test_a_solve_that_cannot_converge_stops_with_one_line(sphere):
    sim = mesh_simulation(sphere, ImplicitNewmark(ImplicitNewmarkParams(max_iterations=1, rtol=1e-14,
                                                                        tangent="clamped")), 1.0)
    with pytest.raises(InstabilityError, match=r"implicit-newmark at t = 0, dt = 1: the cg solve did not converge "
                                               r"in 1 iterations") as info:
        sim.step()
    assert "\n" not in str(info.value)
