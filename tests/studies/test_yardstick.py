"""The minimal yardstick does the plugins' arithmetic: one step of it is one step of elasticity +
bending + absolute damping."""
from __future__ import annotations

import numpy as np

from foldframe.studies.simulations import build_minimal_simulation
from foldframe.studies.yardstick import minimal_arrays, minimal_fused_step, minimal_parameters, minimal_yardstick_for


def _stretched_moving_start(seed: int = 0):
    """The plugins' minimal model (elasticity, bending, absolute damping) on 642 vertices, with rest
    lengths off by up to 5% and random velocities, so every term of the step is at work."""
    sim = build_minimal_simulation(3)
    rng = np.random.default_rng(seed)
    state = sim.state
    state.rest_edge_length *= rng.uniform(0.95, 1.05, state.rest_edge_length.shape)
    state.rest_hinge_length *= rng.uniform(0.95, 1.05, state.rest_hinge_length.shape)
    state.velocity[:] = rng.normal(0.0, 0.05, state.velocity.shape)
    sim.sum_forces()  # accelerations of the stretched start, as a run would have them
    np.divide(state.force, state.mass[:, None], out=state.acceleration)
    return sim


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_the_minimal_yardstick_does_the_plugins_step():
    sim = _stretched_moving_start()
    x, v, a, mass, _, _, rest_e, rest_h, last_e, last_h = args = minimal_arrays(sim)
    minimal_fused_step(*args, *minimal_parameters(sim.time.dt))
    sim.step()
    state = sim.state
    assert np.abs(state.force).max() > 1e-3  # the springs pull and the drag acts
    assert _relative(a * mass[:, None], state.force) < 1e-12  # a holds f / m
    assert _relative(a, state.acceleration) < 1e-12
    assert _relative(x, state.position) < 1e-12
    assert _relative(v, state.velocity) < 1e-12
    assert _relative(rest_e, state.rest_edge_length) < 1e-12
    assert _relative(rest_h, state.rest_hinge_length) < 1e-12
    assert _relative(last_e, state.extra["elasticity_last_length"]) < 1e-12
    assert _relative(last_h, state.extra["bending_last_length"]) < 1e-12


def test_the_minimal_yardstick_would_see_a_missing_term():
    """The comparison above can fail: the same step without the drag is far off the plugins'."""
    sim = _stretched_moving_start()
    args = minimal_arrays(sim)
    kc, kb, _, alpha_e, alpha_h, dt = minimal_parameters(sim.time.dt)
    minimal_fused_step(*args, kc, kb, 0.0, alpha_e, alpha_h, dt)
    sim.step()
    assert _relative(args[2], sim.state.acceleration) > 1e-6


def test_the_yardstick_closure_steps_a_copy_and_leaves_the_simulation_alone():
    sim = _stretched_moving_start()
    start = sim.state.position.copy()
    step = minimal_yardstick_for(sim)
    step()
    assert np.array_equal(sim.state.position, start)
