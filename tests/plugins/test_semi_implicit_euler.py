"""semi-implicit-euler: the velocity kicked by the forces, then the positions drift with the new velocity."""
import numpy as np

from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.testing import make_volume_scene
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.neo_hookean import NeoHookean, NeoHookeanParams
from foldframe_plugins.semi_implicit_euler import SemiImplicitEuler


def test_one_step_is_kick_then_drift_with_the_forces_of_the_new_state():
    scene = make_volume_scene(3)
    start = scene.volume.nodes * 1.02  # a stretched cube: the elastic forces pull it back
    forces = [NeoHookean(NeoHookeanParams()), Damping(DampingParams(mode="absolute", c=50.0))]
    dt = 1e-3
    sim = Simulation(scene, forces, [], SemiImplicitEuler(), TimeSettings(t_end=2 * dt, dt=dt), positions=start,
                     density=0.01)
    state = sim.state
    x0, v0, a0 = state.position.copy(), state.velocity.copy(), state.acceleration.copy()
    assert np.abs(a0).max() > 0
    sim.step()
    v1 = v0 + dt * a0
    assert np.array_equal(state.velocity, v1)
    assert np.array_equal(state.position, x0 + dt * v1)
    sim.sum_forces()  # the accelerations the step left are those of the new positions and velocities
    assert np.allclose(state.acceleration, state.force / state.mass[:, None], rtol=1e-14, atol=0)
    assert "does not apply" in sim.stability_note
