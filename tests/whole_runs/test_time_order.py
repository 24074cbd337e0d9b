"""The order of the time discretisation: the whole model is second order in dt by default, first with the
paper's update order; the rest state's updates alternate their order step by step."""
import numpy as np
import pytest

from foldframe.studies.reference_error import relative_shape_error
from foldframe.experiments.experiment import build_simulation
from foldframe.experiments.spec_loader import spec_from_dict


def final_positions(dt, rest_update="before-forces", plasticity="step-average", damping=False):
    springs = {"tau_ce": 100.0, "plasticity_lengths": plasticity}
    forces = {"elasticity": springs, "bending": {"Kb": 5.0, "tau_cb": 100.0, "plasticity_lengths": plasticity},
              "logistic-growth": {"m": 0.01}}
    if damping:
        forces["damping"] = {"mode": "relative", "c": 0.5}
    spec = spec_from_dict({
        "scene": {"builtin": "fetal22", "params": {"subdivisions": 3}, "noise": 0.01},
        "time": {"t_end": 10.0, "dt": dt, "snapshot_every": 10.0},
        "integrator": {"name": "newmark", "gamma": 0.5, "rest_update": rest_update, "stability": "off"},
        "forces": forces}, "order")
    sim = build_simulation(spec)
    sim.run(progress=False)
    return sim.state.position.copy()


def halving_ratio(**kw):
    """Error at dt over error at dt/2, both against dt/8: 2.33 for first order, 4.2 for second."""
    reference = final_positions(0.1 / 8, **kw)
    return (relative_shape_error(final_positions(0.1, **kw), reference)
            / relative_shape_error(final_positions(0.05, **kw), reference))


def test_growth_and_plasticity_between_move_and_forces_make_the_scheme_second_order():
    assert halving_ratio() == pytest.approx(4.2, abs=0.3)


def test_the_papers_update_after_the_step_is_first_order():
    assert halving_ratio(rest_update="after-step") == pytest.approx(2.33, abs=0.15)


def test_the_damping_read_at_the_predicted_velocity_is_first_order():
    # the remaining first-order term of the default model (docs/speed_vs_error.md)
    assert halving_ratio(damping=True) == pytest.approx(2.33, abs=0.15)


def test_the_rest_state_updates_alternate_their_order():
    from foldframe.core.plugin_api import Force
    from foldframe.io.scenes import builtin_scene
    from foldframe.core.simulation import Simulation, TimeSettings

    calls = []

    class Recorder(Force):
        def __init__(self, name):
            super().__init__(None)
            self.name = name

        def add_force(self, state):
            pass

        def update(self, state, dt):
            calls.append((state.step, self.name))

    sim = Simulation(builtin_scene("fetal22", subdivisions=3), [Recorder("a"), Recorder("b")],
                     time_settings=TimeSettings(t_end=0.2, dt=0.05))
    sim.run(progress=False)
    assert calls == [(0, "a"), (0, "b"), (1, "b"), (1, "a"), (2, "a"), (2, "b"), (3, "b"), (3, "a")]
    assert sim.state.extra["rest_updates"][0] == 4


def test_damping_read_at_the_euler_velocity_makes_the_whole_model_second_order():
    import foldframe.core.newmark  # noqa: F401  (the option lives on the newmark integrator)

    reference = final_positions_with(0.1 / 8)
    ratio = (relative_shape_error(final_positions_with(0.1), reference)
             / relative_shape_error(final_positions_with(0.05), reference))
    assert ratio == pytest.approx(4.2, abs=0.3)


def final_positions_with(dt):
    forces = {"elasticity": {"tau_ce": 100.0}, "bending": {"Kb": 5.0, "tau_cb": 100.0},
              "logistic-growth": {"m": 0.01}, "damping": {"mode": "relative", "c": 0.5}}
    spec = spec_from_dict({
        "scene": {"builtin": "fetal22", "params": {"subdivisions": 3}, "noise": 0.01},
        "time": {"t_end": 10.0, "dt": dt, "snapshot_every": 10.0},
        "integrator": {"name": "newmark", "gamma": 0.5, "damping_velocity": "forward-euler", "stability": "off"},
        "forces": forces}, "order")
    sim = build_simulation(spec)
    sim.run(progress=False)
    return sim.state.position.copy()
