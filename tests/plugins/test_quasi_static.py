"""quasi-static: FIRE relaxes to equilibrium, every move goes through the constraints, and the
growth model runs macro step by macro step."""
import numpy as np
import pytest
import trimesh

from foldframe.errors import InstabilityError
from foldframe.core.plugin_api import Constraint
from foldframe.core.scene import Scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.surface import Surface
from foldframe_plugins.bending import Bending, BendingParams
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.elasticity import Elasticity, ElasticityParams
from foldframe_plugins.quasi_static import QuasiStatic, QuasiStaticParams


class Ceiling(Constraint):
    """No vertex above z = height; counts the moves it is shown."""

    name = "ceiling"

    def __init__(self, height):
        super().__init__(None)
        self.height = height
        self.calls = 0

    def restrict(self, state, x_old, x_new):
        self.calls += 1
        above = x_new[:, 2] > self.height
        x_new[above, 2] = self.height
        state.restricted |= above
        return int(above.sum())


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    return Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces))


def relaxing(sphere, constraints=(), inflate=1.0, **params):
    """Springs at rest on the sphere, the start perturbed (or the rest lengths inflated)."""
    forces = [Elasticity(ElasticityParams(tau_ce=1e300)), Bending(BendingParams(tau_cb=1e300)),
              Damping(DampingParams())]
    sim = Simulation(sphere, forces, list(constraints), QuasiStatic(QuasiStaticParams(**params)),
                     TimeSettings(t_end=10.0, dt=1.0, snapshot_every=1.0))
    sim.state.rest_edge_length *= inflate
    sim.state.rest_hinge_length *= inflate
    if inflate == 1.0:
        rng = np.random.default_rng(2)
        sim.state.position += 0.1 * rng.normal(size=sim.state.position.shape)
    return sim


def residual(sim):
    sim.state.velocity.fill(0.0)
    sim.sum_forces()
    return np.linalg.norm(sim.state.force / sim.state.mass[:, None], axis=1)


def elastic_energy(sim):
    return sum(f.energy(sim.state) or 0.0 for f in sim.forces)


def test_fire_relaxes_a_perturbed_mesh_to_equilibrium(sphere):
    sim = relaxing(sphere, tol=1e-6)
    e0 = elastic_energy(sim)
    sim.step()
    stats = sim.integrator.stats
    assert stats["unconverged_steps"] == 0 and 0 < stats["iterations"] < 5000
    assert residual(sim).max() < 1e-6
    assert elastic_energy(sim) < 1e-6 * e0
    assert np.array_equal(sim.state.velocity, np.zeros_like(sim.state.velocity))  # a static state
    assert sim.stability is None and "quasi-static" in sim.stability_note


def test_every_fire_move_goes_through_the_constraints_and_held_vertices_do_not_block_convergence(sphere):
    ceiling = Ceiling(9.5)   # the sphere (radius 10) wants to grow; its top is held below z = 9.5
    sphere_top = sphere.surface.vertices[:, 2].max()
    assert sphere_top > 9.5
    sim = Simulation(sphere, [Elasticity(ElasticityParams(tau_ce=1e300))], [], QuasiStatic(), TimeSettings(dt=1.0),
                     positions=np.minimum(sphere.surface.vertices, [np.inf, np.inf, 9.5]))
    sim.constraints.append(ceiling)
    sim.state.rest_edge_length *= 1.05
    sim.step()
    stats = sim.integrator.stats
    assert ceiling.calls == stats["iterations"] > 0          # one constraint pass per FIRE move
    assert sim.state.position[:, 2].max() <= 9.5
    assert stats["unconverged_steps"] == 0 and stats["last_held"] > 0
    free = sim.state.position[:, 2] < 9.5 - 1e-9
    assert residual(sim)[free].max() < 1e-4                   # equilibrium where the ceiling does not hold
    assert residual(sim)[~free].max() > 1e-3                  # ... the held vertices press on it


def test_the_growth_model_runs_by_macro_steps_with_the_skull(write_spec):
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import spec_from_file as load_spec

    text = write_spec(t_end=6.0, snapshot_every=3.0).read_text()
    text = text.replace("dt = 0.05", "dt = 3.0").replace("[integrator]\ngamma = 0.5",
                                                         "[integrator]\nname = 'quasi-static'\ntol = 0.003")
    sim = build_simulation(load_spec(write_spec(text)))
    area0 = sim.state.rest_face_area.sum()
    snaps = []
    sim.run(on_snapshot=lambda s: snaps.append(s.t), progress=False)
    assert snaps == [0.0, 3.0, 6.0] and sim.state.step == 2
    assert sim.state.rest_face_area.sum() > area0
    assert sim.integrator.stats["macro_steps"] == 2 and sim.integrator.stats["unconverged_steps"] == 0
    assert np.isnan(sim.state.extra["quasi_static_previous"]).sum() == 0   # checkpointed with the state
    assert sim.constraints[0].check(sim.state, sim.state.position) is None  # the skull held every move


def test_an_unconverged_relaxation_can_stop_the_run_with_one_line(sphere):
    sim = relaxing(sphere, tol=1e-12, max_iterations=5, unconverged="error")
    with pytest.raises(InstabilityError, match=r"quasi-static: relaxation at t = 0 did not reach tol = 1e-12 "
                                               r"mm/time\^2 in 5 moves") as info:
        sim.step()
    assert "\n" not in str(info.value)
    sim = relaxing(sphere, tol=1e-12, max_iterations=5)
    sim.step()
    assert sim.integrator.stats["unconverged_steps"] == 1
