"""The start-of-run bound: closed-form amplification, the measured (Lanczos) rates, and the policies."""
import numpy as np
import pytest

from foldframe.errors import InstabilityError
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.scene import Scene
from foldframe.io.scenes import builtin_scene
from foldframe.core.surface import Surface
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.stability import (amplification, gershgorin_rates, largest_stable_dt, measured_rates, step_matrices,
                                 with_measured_bound)
from foldframe_plugins.bending import Bending, BendingParams
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.elasticity import Elasticity, ElasticityParams


@pytest.fixture(scope="module")
def scene():
    return builtin_scene("fetal22", subdivisions=3)


@pytest.fixture(scope="module")
def small_sphere():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    return Scene(surface=Surface.from_arrays(np.array(mesh.vertices), mesh.faces))


def springs(c=None):
    forces = [Elasticity(ElasticityParams()), Bending(BendingParams())]
    if c is not None:
        forces.append(Damping(DampingParams(mode="relative", c=c)))
    return forces


@pytest.mark.parametrize("dt,gamma", [(0.05, 0.5), (0.05, 0.0), (0.3, 0.7), (0.01, 1.0)])
def test_closed_form_amplification_equals_the_eigenvalues_of_the_step_matrix(dt, gamma):
    rng = np.random.default_rng(1)
    w2, c = rng.uniform(0, 500, 5000), rng.uniform(0, 50, 5000)
    dense = np.abs(np.linalg.eigvals(step_matrices(w2, c, dt, gamma))).max(axis=-1)
    np.testing.assert_allclose(amplification(w2, c, dt, gamma), dense, rtol=1e-10, atol=1e-12)


def dense_top_rates(sim):
    """Top eigenvalues of M^-1/2 (-dF/dx) M^-1/2 and of M^-1/2 (-dF/dv) M^-1/2 by a full
    finite-difference Jacobian: the oracle for the Lanczos estimate."""
    state = sim.state
    n = state.position.shape[0]
    scale = 1.0 / np.sqrt(state.mass).repeat(3)
    tops = []
    for array in (state.position, state.velocity):
        sim.sum_forces()
        f0 = state.force.ravel().copy()
        jac = np.zeros((3 * n, 3 * n))
        flat = array.reshape(-1)
        for j in range(3 * n):
            flat[j] += 1e-6
            sim.sum_forces()
            jac[:, j] = -(state.force.ravel() - f0) / 1e-6
            flat[j] -= 1e-6
        sym = scale[:, None] * jac * scale[None, :]
        tops.append(np.linalg.eigvalsh(0.5 * (sym + sym.T)).max())
    sim.sum_forces()
    return np.sqrt(tops[0]), tops[1]


def test_measured_rates_match_the_dense_eigenvalues_and_lie_below_gershgorin(small_sphere):
    sim = Simulation(small_sphere, springs(c=0.5), time_settings=TimeSettings(dt=0.01))
    sim.state.position += 0.2 * np.random.default_rng(0).normal(size=sim.state.position.shape)
    sim.sum_forces()
    force_before, position_before = sim.state.force.copy(), sim.state.position.copy()
    w_max, c_max = measured_rates(sim)
    np.testing.assert_array_equal(sim.state.force, force_before)  # the state is left as found
    np.testing.assert_array_equal(sim.state.position, position_before)
    w_dense, c_dense = dense_top_rates(sim)
    # Lanczos' Ritz values approach the top eigenvalue from below
    assert 0.98 * w_dense <= w_max <= w_dense * (1 + 1e-6)
    assert 0.98 * c_dense <= c_max <= c_dense * (1 + 1e-6)
    stiffness, d_rel, _ = gershgorin_rates(sim.forces, sim.state)
    assert w_max < np.sqrt(np.max(2 * stiffness / sim.state.mass))
    assert c_max < np.max(d_rel / sim.state.mass)


def test_largest_stable_dt_is_the_edge_of_the_check():
    w2 = np.array([10.0, 400.0, 90.0])
    stiffness, mass = w2 / 2, np.ones(3)
    d_rel, c_abs = np.array([1.0, 8.0, 3.0]), np.zeros(3)
    dt = largest_stable_dt(stiffness, d_rel, c_abs, mass, 0.5, 1.0)
    assert amplification(400.0 * np.array([1.0]), np.array([8.0]), dt, 0.5).max() <= 1 + 1e-9
    assert amplification(w2, d_rel, 1.01 * dt, 0.5).max() > 1 + 1e-9
    assert 0.0 < dt < 2 / 20.0  # damping lag makes it shorter than 2 / w_max


def test_the_measured_bound_is_where_the_mesh_really_goes_unstable(scene):
    """Undamped springs with central difference: a step 5% under the measured bound keeps the
    energy bounded for 3,000 steps, one 10% over it blows up, though Gershgorin refuses both."""
    probe = Simulation(scene, springs(), time_settings=TimeSettings(dt=0.01))
    dt_max = with_measured_bound(probe.check_stability(), probe).measured_dt_max
    outcomes = {}
    for factor in (0.95, 1.10):
        sim = Simulation(scene, springs(), time_settings=TimeSettings(t_end=3000 * factor * dt_max,
                                                                      dt=factor * dt_max,
                                                                      snapshot_every=3000 * factor * dt_max),
                         stability="off")
        assert not sim.check_stability().stable  # Gershgorin refuses both
        sim.state.position += 1e-4 * np.random.default_rng(0).normal(size=sim.state.position.shape)
        try:
            sim.run(progress=False)
            outcomes[factor] = float(np.abs(sim.state.velocity).max())
        except InstabilityError:
            outcomes[factor] = "blew up"
    assert outcomes[1.10] == "blew up"
    assert outcomes[0.95] != "blew up" and outcomes[0.95] < 0.1


def test_policies_error_refuses_and_points_at_measured_which_runs(scene):
    probe = Simulation(scene, springs(c=0.1), time_settings=TimeSettings(dt=0.01))
    bounds = with_measured_bound(probe.check_stability(), probe)
    assert bounds.gershgorin_dt_max < bounds.measured_dt_max
    dt = 0.5 * (bounds.gershgorin_dt_max + bounds.measured_dt_max)  # refused by Gershgorin only
    with pytest.raises(InstabilityError, match="stability = 'measured' runs it") as info:
        Simulation(scene, springs(c=0.1), time_settings=TimeSettings(dt=dt))
    assert "\n" not in str(info.value)
    sim = Simulation(scene, springs(c=0.1), time_settings=TimeSettings(dt=dt), stability="measured")
    assert sim.stability.measured_dt_max >= dt


def test_measured_policy_refuses_a_step_above_the_measured_bound(scene):
    with pytest.raises(InstabilityError, match="unstable on this mesh, not only by the bound"):
        Simulation(scene, springs(c=0.1), time_settings=TimeSettings(dt=2.0), stability="measured")


def test_an_unknown_policy_is_one_clear_error(scene):
    with pytest.raises(InstabilityError, match="integrator.stability = 'sometimes': expected one of"):
        Simulation(scene, springs(), time_settings=TimeSettings(dt=0.01), stability="sometimes")


def test_under_the_measured_policy_a_stiffening_mesh_stops_the_run_naming_the_new_bound(scene, monkeypatch):
    import foldframe.core.simulation as simulation

    probe = Simulation(scene, springs(c=0.1), time_settings=TimeSettings(dt=0.01))
    bounds = with_measured_bound(probe.check_stability(), probe)
    dt = 0.5 * (bounds.gershgorin_dt_max + bounds.measured_dt_max)
    ts = TimeSettings(t_end=200 * dt, dt=dt, snapshot_every=10 * dt)
    monkeypatch.setattr(simulation, "MEASURED_RECHECK_EVERY", 50 * dt)
    sim = Simulation(scene, springs(c=0.1), time_settings=ts, stability="measured")
    sim.run(n_steps=60, progress=False)  # re-measured once at t = 50 dt: still stable
    assert sim._measured_at == pytest.approx(50 * dt)
    monkeypatch.setattr(simulation, "measured_stable_dt", lambda *args: (0.5 * dt, 1.0, 1.0))
    with pytest.raises(InstabilityError, match=r"the mesh stiffened: the measured stable step is now .* < time.dt"):
        sim.run(progress=False)
    assert sim.state.t == pytest.approx(100 * dt)


def test_the_papers_corner_names_the_factor_to_scale_its_damping_by(scene):
    # gamma = 0 with too little damping: the message gives the window as factors of the damping in the spec
    with pytest.raises(InstabilityError, match=r"multiply the damping coefficients .* by a factor between "
                                               r"([0-9.]+) and ([0-9.]+)") as info:
        Simulation(scene, springs(c=0.005), integrator=NewmarkIntegrator(gamma=0.0),
                   time_settings=TimeSettings(dt=0.2))
    import re

    low, high = map(float, re.search(r"factor between ([0-9.e+-]+) and ([0-9.e+-]+)", str(info.value)).groups())
    assert 1.0 < low < high
    for factor, runs in ((1.05 * low, True), (0.95 * low, False), (0.95 * high, True), (1.05 * high, False)):
        try:
            Simulation(scene, springs(c=0.005 * factor), integrator=NewmarkIntegrator(gamma=0.0),
                       time_settings=TimeSettings(dt=0.2))
            assert runs, factor
        except InstabilityError:
            assert not runs, factor


@pytest.mark.parametrize("dt,gamma,lam", [(0.05, 0.5, 1.0), (0.3, 0.7, 0.9), (0.1, 0.5, 0.75)])
def test_amplification_with_another_damping_velocity_equals_the_eigenvalues(dt, gamma, lam):
    rng = np.random.default_rng(2)
    w2, c = rng.uniform(0, 500, 5000), rng.uniform(0, 50, 5000)
    dense = np.abs(np.linalg.eigvals(step_matrices(w2, c, dt, gamma, lam))).max(axis=-1)
    np.testing.assert_allclose(amplification(w2, c, dt, gamma, lam), dense, rtol=1e-8, atol=1e-10)


def test_damping_read_at_the_euler_velocity_narrows_the_stable_window():
    # the oscillator of docs/model.md, c dt = 0.5: central difference stable to w dt = 1.73 with Newmark's
    # predictor, to 1.41 when the damping reads v + dt a
    def largest_w(lam):
        ws = np.linspace(0.01, 2.5, 2000)
        ok = amplification(ws ** 2, np.full_like(ws, 0.5), 1.0, 0.5, lam) <= 1 + 1e-9
        return ws[ok].max()

    assert largest_w(None) == pytest.approx(1.73, abs=0.01)
    assert largest_w(1.0) == pytest.approx(1.41, abs=0.01)
