"""The stages of a step: what a plugin sees, in order, under every integrator and setting, is what
the integrator declares (``stage_order``) and what docs/architecture.md describes."""
import numpy as np
import pytest

from foldframe.core import stages
from foldframe.core.hookspecs import hookimpl
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.registry import discover
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.io.scenes import builtin_scene
from foldframe.plugin import Constraint, Force
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.elasticity import Elasticity, ElasticityParams

CALLS: list[str] = []


class RecordingForce(Force):
    name = "recording-force"

    def add_force(self, state):
        CALLS.append(stages.FORCES)

    def update(self, state, dt):
        CALLS.append(stages.REST_UPDATE)


class RecordingConstraint(Constraint):
    name = "recording-constraint"

    def restrict(self, state, x_old, x_new):
        CALLS.append(stages.CONSTRAIN)
        return 0


def integrator_settings():
    """Every standard integrator, and each setting that changes its stage order."""
    registry = discover()
    out = [("newmark", {"rest_update": "before-forces"}), ("newmark", {"rest_update": "after-step"}),
           ("implicit-newmark", {"newton_iterations": 1}), ("implicit-newmark", {"newton_iterations": 3}),
           ("adaptive-newmark", {}), ("quasi-static", {"extrapolate": False}), ("quasi-static", {"extrapolate": True}),
           ("semi-implicit-euler", {})]
    assert {name for name, _ in out} == set(registry.integrators), "a new integrator needs a row here"
    return out


def build(name: str, params: dict) -> Simulation:
    cls = discover().integrator(name).cls
    integrator = cls.from_params(cls.Params(**params))
    scene = builtin_scene("fetal22", subdivisions=3)
    forces = [Elasticity(ElasticityParams()), Damping(DampingParams(c=0.5)), RecordingForce(None)]
    return Simulation(scene, forces, [RecordingConstraint(None)], integrator, TimeSettings(t_end=1.0, dt=0.05),
                      stability="off")


@pytest.mark.parametrize(("name", "params"), integrator_settings(), ids=lambda v: str(v))
def test_a_plugin_sees_the_stages_its_integrator_declares(name, params):
    sim = build(name, params)
    assert sim.integrator.stage_order is not None
    for _ in range(3):
        CALLS.clear()
        sim.step()
        own = CALLS if sim.integrator.calls_rest_update else CALLS[:-1]
        if not sim.integrator.calls_rest_update:
            assert CALLS[-1] == stages.REST_UPDATE, "the core updates the rest state after the step"
        assert stages.matches(sim.integrator.stage_order, own), (name, params, CALLS)
        assert CALLS.count(stages.REST_UPDATE) >= 1


def test_the_default_step_updates_the_rest_state_between_the_move_and_the_forces():
    sim = build("newmark", {})
    CALLS.clear()
    sim.step()
    assert CALLS == [stages.CONSTRAIN, stages.REST_UPDATE, stages.FORCES]
    assert sim.integrator.step_description() == "constrain -> rest-update -> forces"
    paper = build("newmark", {"rest_update": "after-step"})
    assert paper.integrator.step_description() == "constrain -> forces -> rest-update"


def test_rest_updates_alternate_their_plugin_order_step_by_step():
    order: list[str] = []

    class Named(Force):
        def add_force(self, state):
            pass

        def update(self, state, dt):
            order.append(self.name)

    first, second = type("A", (Named,), {"name": "a"})(None), type("B", (Named,), {"name": "b"})(None)
    sim = Simulation(builtin_scene("fetal22", subdivisions=3), [first, second], [], NewmarkIntegrator(),
                     TimeSettings(t_end=1.0, dt=0.05), stability="off")
    for _ in range(4):
        sim.step()
    assert order == ["a", "b", "b", "a", "a", "b", "b", "a"]


def test_the_architecture_page_describes_the_default_step_as_the_code_runs_it():
    from pathlib import Path

    page = (Path(__file__).parents[2] / "docs" / "architecture.md").read_text()
    assert build("newmark", {}).integrator.step_description() in page


def test_matches_reads_repeated_groups():
    order = ((stages.CONSTRAIN,), stages.FORCES, (stages.CONSTRAIN, stages.FORCES))
    assert stages.matches(order, ["forces"])
    assert stages.matches(order, ["constrain", "forces", "constrain", "forces", "constrain", "forces"])
    assert not stages.matches(order, ["forces", "constrain"])
    assert not stages.matches((stages.CONSTRAIN, stages.FORCES), ["forces", "constrain"])
    assert stages.describe(order) == "(constrain)* -> forces -> (constrain -> forces)*"


class Timer:
    def __init__(self):
        self.heard: list[tuple[str, str]] = []

    @hookimpl
    def foldframe_stage_done(self, simulation, stage, name, seconds):
        assert seconds >= 0.0
        self.heard.append((stage, name))


def test_an_observer_hears_every_plugin_call_of_a_step_in_order():
    sim, unobserved = build("newmark", {}), build("newmark", {})
    for s in (sim, unobserved):
        s.state.velocity[:] = np.random.default_rng(0).normal(0.0, 0.1, s.state.velocity.shape)
    timer = Timer()
    sim.observe(timer)
    sim.step()
    assert timer.heard == [
        (stages.CONSTRAIN, "recording-constraint"),
        (stages.REST_UPDATE, "elasticity"), (stages.REST_UPDATE, "damping"),
        (stages.REST_UPDATE, "recording-force"), (stages.REST_UPDATE, "recording-constraint"),
        # the fused passes first (they finish the rest update), then the plugins on their own
        (stages.FORCES, "pass:edges[elasticity+damping]+hinges[damping]"),
        (stages.FORCES, "recording-force"),
        (stages.INTEGRATOR, "newmark"),
    ]
    unobserved.step()
    np.testing.assert_array_equal(sim.state.position, unobserved.state.position)  # observing changes nothing


def test_paused_observers_hear_nothing_and_hear_again_after():
    sim = build("newmark", {})
    timer = Timer()
    sim.observe(timer)
    with sim.observers_paused():
        sim.step()
    assert timer.heard == []
    sim.step()
    assert (stages.INTEGRATOR, "newmark") in timer.heard
