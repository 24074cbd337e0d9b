"""The explicit Newmark scheme shows the amplification docs/model.md predicts."""
import numba
import numpy as np
import pytest

from foldframe.errors import InstabilityError
from foldframe.core import newmark
from foldframe.core.newmark import NewmarkIntegrator, correct_kernel, predict_in_place_kernel
from foldframe.core.stability import amplification


def oscillate(w2, c, dt, gamma, n_steps):
    """A single oscillator x'' = -w^2 x - c x', stepped with the integrator's own kernels."""
    x = np.array([[1.0, 0.0, 0.0]])
    v = np.zeros((1, 3))
    a = -w2 * x
    mass = np.ones(1)
    x_old, force = np.zeros((1, 3)), np.zeros((1, 3))
    energies = []
    for _ in range(n_steps):
        predict_in_place_kernel(x, v, a, dt, gamma, x_old, force)  # x <- x_new, v <- v_pred, force <- 0
        force += -w2 * x - c * v
        correct_kernel(force, mass, v, dt, gamma, a, v)
        energies.append(0.5 * (v[0, 0] ** 2 + w2 * x[0, 0] ** 2))
    return np.array(energies)


def test_paper_corner_without_damping_grows_at_the_predicted_rate():
    # docs/model.md: beta = gamma = 0, Z = 0: amplification 1.0025 per step at W = w dt = 0.1
    dt, w = 0.05, 2.0
    energy = oscillate(w * w, 0.0, dt, 0.0, 4000)
    rate = amplification(np.array(w * w), np.array(0.0), dt, 0.0)
    assert rate == pytest.approx(1.0025, abs=2e-5)
    measured = (energy[-1] / energy[999]) ** (1.0 / (2 * 3000))  # energy ~ amplitude^2
    assert measured == pytest.approx(float(rate), rel=2e-4)
    assert energy[-1] > 1e3 * energy[0]


def test_paper_corner_is_stable_with_damping_inside_the_jury_bounds():
    dt, w2 = 0.05, 47.0  # the prototype's largest eigenvalue
    low = w2 * dt / 2    # c must exceed w^2 dt / 2 = 1.175 ...
    assert amplification(np.array(w2), np.array(1.1 * low), dt, 0.0) < 1.0
    assert amplification(np.array(w2), np.array(0.9 * low), dt, 0.0) > 1.0
    assert amplification(np.array(w2), np.array(0.99 * 2 / dt), dt, 0.0) < 1.0  # ... and stay below 2/dt
    assert amplification(np.array(w2), np.array(1.01 * 2 / dt), dt, 0.0) > 1.0
    energy = oscillate(w2, 1.1 * low, dt, 0.0, 4000)
    assert energy[-1] < 1e-3 * energy[0]


def test_central_difference_is_stable_below_w_dt_2_and_conserves_energy():
    dt = 0.05
    w = 1.9 / dt
    energy = oscillate(w * w, 0.0, dt, 0.5, 4000)
    assert energy.max() < 20 * energy[0]          # bounded (energy oscillates near the bound)
    assert amplification(np.array(w * w), np.array(0.0), dt, 0.5) == pytest.approx(1.0, abs=1e-9)
    blown = oscillate((2.1 / dt) ** 2, 0.0, dt, 0.5, 400)
    assert blown[-1] > 1e6 * blown[0]


def test_small_mesh_shows_the_same_amplification():
    """A spring mesh: its highest mode grows without damping under gamma = 0 and stays bounded
    under gamma = 1/2 below the bound (see also tests/core/test_simulation.py)."""
    import trimesh

    from foldframe.core.scene import Scene
    from foldframe.core.simulation import Simulation, TimeSettings
    from foldframe_plugins.elasticity import Elasticity, ElasticityParams

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    from foldframe.core.surface import Surface

    scene = Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces))
    rng = np.random.default_rng(1)
    start = mesh.vertices + 0.05 * rng.normal(size=mesh.vertices.shape)

    def kinetic_growth(gamma):
        force = Elasticity(ElasticityParams(Kc=1.0, tau_ce=1e12))
        sim = Simulation(scene, [force], time_settings=TimeSettings(t_end=200, dt=0.05),
                         integrator=NewmarkIntegrator(gamma=gamma), stability="off")
        sim.state.position[:] = start  # rest lengths from the unperturbed sphere: springs now vibrate
        force.add_force(sim.state)

        def energy():
            s = sim.state
            d = np.linalg.norm(s.position[s.surface.edges[:, 0]] - s.position[s.surface.edges[:, 1]], axis=1)
            return 0.5 * (s.mass[:, None] * s.velocity ** 2).sum() + 0.5 * ((d - s.rest_edge_length) ** 2).sum()

        sim.state.force[:] = 0
        force.add_force(sim.state)
        sim.state.acceleration[:] = sim.state.force / sim.state.mass[:, None]
        e0 = energy()
        for _ in range(2000):
            sim.step()
        return energy() / e0, sim.check_stability()

    growth0, report0 = kinetic_growth(0.0)
    growth_half, report_half = kinetic_growth(0.5)
    assert not report0.stable and report_half.stable
    assert growth0 > 2.0            # the paper's corner amplifies without damping
    assert 0.5 < growth_half < 1.5  # central difference conserves energy to the scheme's accuracy


def test_implicit_and_out_of_range_parameters_are_refused():
    with pytest.raises(InstabilityError, match="beta"):
        NewmarkIntegrator(beta=0.25)
    with pytest.raises(InstabilityError, match="gamma"):
        NewmarkIntegrator(gamma=1.5)


class NumpyNewmark(NewmarkIntegrator):
    """The explicit Newmark step written out with numpy, one array operation after another: the
    reference the fused kernels must reproduce bit for bit."""

    def allocate(self, n_vertices: int) -> None:
        self.x_old, self.x_new, self.v_pred = (np.zeros((n_vertices, 3)) for _ in range(3))

    def propose(self, state, dt):
        x, v, a = state.position, state.velocity, state.acceleration
        self.x_old[:] = x
        self.x_new[:] = x + dt * v + (0.5 * dt * dt) * a
        self.v_pred[:] = v + (dt * (1.0 - self.gamma)) * a
        return self.x_old, self.x_new

    def accept(self, state, dt):
        r = state.restricted
        self.v_pred[r] = (self.x_new[r] - self.x_old[r]) * (1.0 / dt)
        state.position[:] = self.x_new
        if self.lam is None:
            state.velocity[:] = self.v_pred
        else:
            state.velocity[:] = np.where(r[:, None], self.v_pred, self.v_pred + (dt * self.gamma) * state.acceleration)

    def finish(self, state, dt):
        state.acceleration[:] = state.force * (1.0 / state.mass)[:, None]
        state.velocity[:] = self.v_pred + (dt * self.gamma) * state.acceleration


def whole_model(integrator):
    """The paper's whole model (forces, static skull, self-intersection) on the coarse default scene."""
    from foldframe.core.registry import discover
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.paper_model import paper_constraints, paper_forces
    from foldframe.experiments.spec_loader import spec_from_dict

    spec = spec_from_dict({"scene": {"builtin": "fetal22", "params": {"subdivisions": 3}},
                           "time": {"dt": 0.05, "snapshot_every": 1.0},
                           "forces": paper_forces(), "constraints": paper_constraints()}, "test")
    sim = build_simulation(spec, discover())
    sim.integrator = integrator
    integrator.setup(sim)
    return sim


@pytest.mark.parametrize("gamma, damping_velocity", [(0.5, "predictor"), (0.0, "predictor"),
                                                      (0.5, "forward-euler")])
@pytest.mark.parametrize("parallel", [False, True])
def test_the_fused_step_is_bitwise_the_scheme_written_out(gamma, damping_velocity, parallel, monkeypatch, request):
    """A kick outwards (4 mm per time unit) drives vertices into the skull and past the self-intersection's
    largest move, so restricted vertices are in the comparison;
    with ``parallel`` the threaded kernels run (on any mesh) and must give the same bits."""
    if parallel:
        monkeypatch.setattr(newmark, "PARALLEL_MIN_VERTICES", 1)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        request.addfinalizer(lambda: numba.set_num_threads(1))
    sims = [whole_model(cls(gamma=gamma, damping_velocity=damping_velocity))
            for cls in (NewmarkIntegrator, NumpyNewmark)]
    centre = sims[0].state.position.mean(axis=0)
    kick = 4.0 * (sims[0].state.position - centre) / np.linalg.norm(sims[0].state.position - centre, axis=1)[:, None]
    for sim in sims:
        sim.state.velocity[:] = kick
    restricted = 0
    for _ in range(12):
        for sim in sims:
            sim.step()
        restricted += int(sims[0].state.restricted.sum())
        assert np.array_equal(sims[0].state.restricted, sims[1].state.restricted)
    assert restricted > 0
    for name in ("position", "velocity", "acceleration", "force"):
        assert np.array_equal(sims[0].state.get(name), sims[1].state.get(name)), name
