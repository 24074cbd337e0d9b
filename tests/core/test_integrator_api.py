"""Integrators are plugins: registered by name, chosen in the spec, run in the core's stage order."""
import types

import numpy as np
import pytest

from foldframe.errors import InstabilityError, SpecError
from foldframe.experiments.experiment import build_simulation
from foldframe.core.hookspecs import hookimpl
from foldframe.core.integrator_api import ExplicitIntegrator, Integrator
from foldframe.core.newmark import NewmarkIntegrator, correct_kernel, predict_in_place_kernel, take_restricted_kernel
from foldframe.core.plugin_api import Params, param
from foldframe.core.registry import PluginRegistry, discover
from foldframe.io.scenes import builtin_scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.experiments.spec_loader import spec_from_file as load_spec
from foldframe_plugins.bending import Bending, BendingParams
from foldframe_plugins.damping import Damping, DampingParams
from foldframe_plugins.elasticity import Elasticity, ElasticityParams
from foldframe_plugins.skull import SkullConstraint, SkullParams


@pytest.fixture(scope="module")
def scene():
    return builtin_scene("fetal22", subdivisions=3)


def paper_model(scene, integrator=None, dt=0.05, stability="error", fuse=True):
    forces = [Elasticity(ElasticityParams()), Bending(BendingParams()), Damping(DampingParams())]
    return Simulation(scene, forces, [SkullConstraint(SkullParams())], integrator,
                      TimeSettings(t_end=100.0, dt=dt, snapshot_every=1.0), stability=stability, fuse=fuse)


def test_the_explicit_newmark_is_built_in_and_the_others_are_discovered():
    assert PluginRegistry().integrator("newmark").cls is NewmarkIntegrator
    registry = discover(refresh=True)
    assert {"newmark", "implicit-newmark", "quasi-static"} <= set(registry.integrators)
    assert registry.integrator("implicit-newmark").distribution == "foldframe"
    assert any(info.kind == "integrator" for info in registry.all())


def test_foldframe_plugins_lists_the_integrators(capsys):
    from foldframe.cli import main

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "integrator newmark  (foldframe " in out and "integrator quasi-static  (foldframe " in out
    assert "beta = 0.25" in out  # implicit-newmark's default


def test_the_spec_selects_the_integrator_by_name_with_its_parameters(write_spec):
    spec = load_spec(write_spec(_with_integrator(write_spec, "name = 'implicit-newmark'\nbeta = 0.3\ngamma = 0.6")))
    assert spec.integrator.name == "implicit-newmark"
    assert spec.integrator.params["beta"] == 0.3 and spec.integrator.params["tangent"] == "auto"
    sim = build_simulation(spec, scene=builtin_scene("fetal22", subdivisions=3))
    assert sim.integrator.name == "implicit-newmark" and sim.integrator.params.gamma == 0.6
    assert sim.stability is None and "does not apply" in sim.stability_note


def test_the_default_spec_is_the_explicit_newmark_with_its_defaults(write_spec):
    spec = load_spec(write_spec(_with_integrator(write_spec, "")))
    assert spec.integrator.name == "newmark" and spec.integrator.params == {
        "beta": 0.0, "gamma": 0.5, "rest_update": "before-forces", "damping_velocity": "predictor"}
    sim = build_simulation(spec, scene=builtin_scene("fetal22", subdivisions=3))
    assert isinstance(sim.integrator, NewmarkIntegrator) and sim.stability.stable


def test_switching_to_quasi_static_over_a_base_that_sets_newmark_parameters(write_spec):
    write_spec(name="base.toml")  # its [integrator] sets gamma = 0.5
    child = write_spec('extends = "base.toml"\n[integrator]\nname = "quasi-static"\ntol = 0.001\n', name="c.toml")
    spec = load_spec(child)
    assert spec.integrator.params["tol"] == 0.001 and "gamma" not in spec.integrator.params


@pytest.mark.parametrize("body, expected", [
    ("name = 'rk4'", r":\d+: integrator\.name: unknown integrator plugin 'rk4'; known: .*newmark"),
    ("name = 'implicit-newmark'\nbeta = 0.25\nsolvr = 'cg'",
     r":\d+: integrator\.solvr: unknown parameter of integrator 'implicit-newmark'; allowed: beta, gamma"),
    ("beta = 0.25", r":\d+: integrator\.beta: .*explicit scheme .*implicit-newmark"),
    ("name = 'implicit-newmark'\nbeta = 0.25\nsolver = 'magic'", r":\d+: integrator\.solver: .*'cg'"),
    ("name = 'quasi-static'\ntol = -1", r":\d+: integrator\.tol: .*greater than 0"),
])
def test_bad_integrator_settings_give_one_line_with_file_line_and_key(write_spec, body, expected):
    path = write_spec(_with_integrator(write_spec, body))
    with pytest.raises(SpecError, match=expected) as info:
        load_spec(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(f"{path}:")


def _with_integrator(write_spec, body: str) -> str:
    """The small test spec with its [integrator] table replaced by ``body``."""
    text = write_spec().read_text()
    head, rest = text.split("[integrator]\n", 1)
    tail = rest[rest.index("\n[") + 1:]
    return f"{head}[integrator]\n{body}\n\n{tail}"


def test_the_explicit_newmark_plugin_step_is_bitwise_the_stage_order_replayed_by_hand(scene):
    """Move, constraints, rest-state updates (alternating their order), forces, correction.
    (Without fused passes: they sum the same forces in another order, tests/core/fusion/test_passes.py.)"""
    sim = paper_model(scene, fuse=False)
    ref = paper_model(scene, fuse=False)
    rng = np.random.default_rng(3)
    kick = 0.05 * rng.normal(size=sim.state.position.shape)
    sim.state.velocity[:] = kick
    ref.state.velocity[:] = kick
    s, dt = ref.state, ref.time.dt
    x_old = np.zeros_like(s.position)
    for _ in range(60):
        sim.step()
        predict_in_place_kernel(s.position, s.velocity, s.acceleration, dt, 0.5, x_old, s.force)  # x_new, v_pred
        s.restricted.fill(False)
        for constraint in ref.constraints:
            constraint.restrict(s, x_old, s.position)
        if s.restricted.any():
            take_restricted_kernel(x_old, s.position, s.restricted, dt, s.velocity)
        plugins = [*ref.forces, *ref.constraints]
        for plugin in plugins if s.step % 2 == 0 else plugins[::-1]:
            plugin.update(s, dt)
        assert not s.force.any()  # the predictor zeroed it for the force sum
        for force in ref.forces:
            force.add_force(s)
        correct_kernel(s.force, s.mass, s.velocity, dt, 0.5, s.acceleration, s.velocity)
        s.step += 1
    for name in ("position", "velocity", "acceleration", "rest_edge_length", "rest_hinge_length"):
        assert np.array_equal(sim.state.get(name), s.get(name)), name


class Frozen(Integrator):
    """Never moves; counts the calls the core makes (a hand-registered third-party integrator)."""

    name = "frozen"

    class Params(Params):
        wobble: float = param(0.0, "mm", "a move proposed each step (the constraints may restrict it)", ge=0)

    def setup(self, ctx):
        self.calls = []

    def step(self, ctx, dt):
        state = ctx.state
        self.calls.append(("step", state.step))
        x_old = state.position.copy()
        x_new = x_old + self.params.wobble
        ctx.constrain(x_old, x_new)
        state.position[:] = x_new
        ctx.sum_forces()


def test_a_third_party_integrator_registers_through_the_hook_and_runs(scene):
    module = types.SimpleNamespace(foldframe_register_plugins=hookimpl(lambda: [Frozen]))
    registry = PluginRegistry()
    registry.add_module(module, "my-dist", "0.1")
    info = registry.integrator("frozen")
    assert info.cls is Frozen and info.version == "0.1" and "newmark" in registry.integrators
    integrator = info.cls.from_params(info.cls.Params(wobble=0.0))
    sim = Simulation(scene, [Elasticity(ElasticityParams())], [], integrator, TimeSettings(t_end=0.5, dt=0.05))
    sim.run(progress=False)
    assert [c[1] for c in integrator.calls] == list(range(10)) and sim.state.t == pytest.approx(0.5)
    assert sim.stability is None and "frozen" in sim.stability_note


def test_a_class_claiming_a_kind_it_does_not_derive_from_is_refused():
    from foldframe.errors import PluginError

    class NotReallyAnIntegrator(Elasticity):
        kind = "integrator"

    module = types.SimpleNamespace(foldframe_register_plugins=hookimpl(lambda: [NotReallyAnIntegrator]))
    with pytest.raises(PluginError, match="not a subclass of Force, Constraint or Integrator"):
        PluginRegistry().add_module(module, "bad-dist")


class Exploding(Frozen):
    name = "exploding"

    def step(self, ctx, dt):
        super().step(ctx, dt)
        if ctx.state.step == 7:
            ctx.state.position[3, 0] = np.nan


def test_blow_up_checks_apply_to_every_integrator(scene):
    sim = Simulation(scene, [Elasticity(ElasticityParams())], [], Exploding(),
                     TimeSettings(t_end=5.0, dt=0.05, snapshot_every=1.0, check_every=4))
    with pytest.raises(InstabilityError, match=r"stopped at t = 0\.4 .*non-finite.*exploding"):
        sim.run(progress=False)


def test_the_start_of_run_bound_is_for_the_explicit_family_only(scene):
    from foldframe_plugins.implicit_newmark import ImplicitNewmark

    with pytest.raises(InstabilityError, match="w_max dt < 2"):
        paper_model(scene, dt=2.0)
    sim = paper_model(scene, ImplicitNewmark(), dt=2.0)
    assert sim.stability is None and "unconditionally stable" in sim.stability_note
    assert isinstance(NewmarkIntegrator(), ExplicitIntegrator) and not ImplicitNewmark.explicit


def test_timed_step_splits_an_integrators_step_into_forces_constraints_and_the_rest(scene):
    from foldframe_plugins.implicit_newmark import ImplicitNewmark

    sim = paper_model(scene, ImplicitNewmark(), dt=0.5)
    for _ in range(3):
        sim.timed_step()
    assert {"integrator", "force:pass:edges[elasticity+damping]+hinges[bending+damping]", "constraint:skull",
            "update:elasticity", "update:pass:edges[elasticity+damping]+hinges[bending+damping]"} <= set(sim.timings)
    assert all(len(v) == 3 for v in sim.timings.values())
