"""A simulation with fused passes runs the same model as one calling each plugin by itself; a
plugin that cannot join the passes says so."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from numba import njit

from foldframe.errors import FusionWarning
from foldframe.plugin import ElementTerm, Force, Params, param

from foldframe.core.registry import discover
from foldframe.experiments.experiment import build_simulation
from foldframe.experiments.paper_model import paper_model
from foldframe.experiments.spec_loader import spec_from_dict


@njit(cache=True)
def surface_tension(e, i, j, d, rate, data):
    k, = data
    return -k * d


class SurfaceTension(Force):
    """A third-party force written once, as an element term of the edges."""

    name = "tension"
    reads = ("position",)
    writes = ("force",)

    class Params(Params):
        k: float = param(0.01, "force/mm", "zero-rest-length edge springs", ge=0)

    def element_terms(self, state):
        return [ElementTerm("edges", lambda: (self.params.k,), force=surface_tension)]


def paper_simulation(fuse: bool, integrator: dict | None = None, subdivisions: int = 3, **forces):
    model = paper_model()
    model["scene"] = {"builtin": "fetal22", "params": {"subdivisions": subdivisions}, "noise": 0.01}
    model["time"] = {"t_end": 10.0, "dt": 0.05, "snapshot_every": 5.0}
    if integrator:
        model["integrator"] = {**model["integrator"], **integrator}
    for name, params in forces.items():
        model["forces"][name] = params
    return build_simulation(spec_from_dict(model, "fusion-test"), discover(), fuse=fuse)


def assert_same_run(fused, alone, steps: int, rtol: float = 1e-12) -> None:
    for _ in range(steps):
        fused.step()
        alone.step()
    for name in ("position", "velocity", "force", "rest_edge_length", "rest_hinge_length", "mass"):
        a, b = getattr(fused.state, name), getattr(alone.state, name)
        assert np.abs(a - b).max() <= rtol * np.abs(b).max(), name


def test_the_paper_model_fuses_into_one_pass_per_element_set():
    sim = paper_simulation(True)
    assert [p.elements for p in sim.fusion.passes] == ["edges+hinges"]  # edge e and its hinge in one loop
    assert {f.name for f in sim.fusion.members} == {"elasticity", "bending", "logistic-growth", "damping"}


def test_fused_steps_equal_the_plugins_steps_of_the_paper_model():
    assert_same_run(paper_simulation(True), paper_simulation(False), steps=60)


def test_fused_steps_equal_with_the_papers_update_order_after_the_step():
    # the rest update is not followed by a force sum here: the passes run it on its own
    order = {"rest_update": "after-step"}
    assert_same_run(paper_simulation(True, order), paper_simulation(False, order), steps=60)


@pytest.mark.parametrize("integrator", [{"name": "implicit-newmark", "beta": 0.25, "gamma": 0.5},
                                        {"name": "adaptive-newmark", "tol": 1e-4}])
def test_fused_steps_equal_under_other_integrators(integrator):
    fused, alone = (paper_simulation(f, integrator) for f in (True, False))
    assert_same_run(fused, alone, steps=10, rtol=1e-10)


def test_absolute_damping_has_no_terms_and_runs_on_its_own():
    sim = paper_simulation(True, damping={"mode": "absolute", "c": 0.5})
    assert "damping" not in {f.name for f in sim.fusion.members}
    assert_same_run(sim, paper_simulation(False, damping={"mode": "absolute", "c": 0.5}), steps=20)


def test_timed_steps_name_each_pass():
    sim = paper_simulation(True)
    sim.timed_step()
    assert "force:pass:edges[elasticity+logistic-growth+damping]+hinges[bending+logistic-growth+damping]" in sim.timings
    assert "update:elasticity" in sim.timings


def with_force(sim, force, fuse: bool, at: int | None = None):
    """``sim``'s model with ``force`` inserted among its forces at ``at`` (default: last)."""
    from foldframe.core.simulation import Simulation

    at = len(sim.forces) if at is None else at
    return Simulation(sim.scene, [*sim.forces[:at], force, *sim.forces[at:]], sim.constraints, sim.integrator,
                      sim.time, positions=sim.state.position, fuse=fuse)


def test_a_third_party_term_joins_the_papers_edge_pass():
    def with_tension(fuse):
        return with_force(paper_simulation(fuse), SurfaceTension(SurfaceTension.Params(k=0.002)), fuse, at=2)

    fused, alone = with_tension(True), with_tension(False)
    fused.timed_step()
    alone.step()
    assert "force:pass:edges[elasticity+tension+logistic-growth+damping]+hinges[bending+logistic-growth+damping]" in fused.timings
    assert_same_run(fused, alone, steps=30)


class OwnPlasticity(Force):
    """A third-party plugin on its own that also relaxes the edges' rest lengths (no terms)."""

    name = "own-plasticity"
    reads = ("position", "rest_edge_length")
    writes = ("rest_edge_length",)

    def add_force(self, state):
        pass

    def update(self, state, dt):
        x, edges = state.position, state.surface.edges
        state.rest_edge_length += 0.01 * (np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
                                          - state.rest_edge_length)


def test_a_plugin_on_its_own_writing_what_fused_updates_write_keeps_those_plugins_out_of_the_passes():
    def with_own_plasticity(fuse):
        return with_force(paper_simulation(fuse), OwnPlasticity(OwnPlasticity.Params()), fuse)

    alone = with_own_plasticity(False)
    with pytest.warns(FusionWarning) as said:
        fused = with_own_plasticity(True)
    messages = [str(w.message) for w in said]
    assert any(m.startswith("elasticity runs on its own, not in the fused passes: own-plasticity, which runs on its "
                            "own, also writes rest_edge_length") for m in messages), messages
    assert any(m.startswith("bending runs on its own") and "logistic-growth" in m and "rest_hinge_length" in m
               for m in messages), messages
    assert len(messages) == 3  # once each: elasticity, logistic-growth, bending
    # elasticity and growth write the edges' rest lengths too: their updates must keep the spec's order;
    # then bending, which shares the hinges' rest lengths with growth, leaves as well
    assert {f.name for f in fused.fusion.members} == {"damping"}
    assert_same_run(fused, alone, steps=30)


def test_regional_growth_beside_logistic_growth_keeps_the_paper_model_fused():
    # both write the growth rates, but outside the passes (setup, update, fused_update), in the spec's
    # order: no conflict, so Table 1's regional runs (e) are fused like the others
    regional = {"region": "central", "factor": 0.5}
    with warnings.catch_warnings():
        warnings.simplefilter("error", FusionWarning)
        fused = paper_simulation(True, **{"regional-growth": regional})
    assert {f.name for f in fused.fusion.members} == {"elasticity", "bending", "logistic-growth", "damping"}
    assert_same_run(fused, paper_simulation(False, **{"regional-growth": regional}), steps=30)


class RestLengthReader(Force):
    """A plugin on its own whose force reads the rest lengths the passes grow in the same step."""

    name = "rest-reader"
    reads = ("position", "rest_edge_length")
    writes = ("force",)

    def add_force(self, state):  # springs of constant 0.3 on the edges' rest lengths
        x, edges = state.position, state.surface.edges
        delta = x[edges[:, 0]] - x[edges[:, 1]]
        d = np.linalg.norm(delta, axis=1)
        pull = (0.3 * (d - state.rest_edge_length) / d)[:, None] * delta
        np.add.at(state.force, edges[:, 0], -pull)
        np.add.at(state.force, edges[:, 1], pull)


def test_a_plugin_on_its_own_reads_the_rest_lengths_the_passes_grew_this_step():
    def with_reader(fuse):
        sim = paper_simulation(fuse, **{"logistic-growth": {"m": 0.02, "k": 3.0}})
        return with_force(sim, RestLengthReader(RestLengthReader.Params()), fuse)

    fused, alone = with_reader(True), with_reader(False)
    assert "rest-reader" not in {f.name for f in fused.fusion.members}
    assert_same_run(fused, alone, steps=30)
