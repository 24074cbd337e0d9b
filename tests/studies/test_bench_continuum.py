"""The continuum yardstick is an honest one: the same step as the plugin pipeline, fused."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.errors import PluginError
from foldframe.studies.bench_continuum import (ContinuumYardstick, build_continuum_simulation, run_continuum_bench,
                                              yardstick_for)


def relative_error(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.abs(got - want).max() / np.abs(want).max())


@pytest.fixture(scope="module")
def moving_sim():
    """The continuum forces on 642 vertices, a few steps in: velocities, bending and dashpots all non-zero."""
    sim = build_continuum_simulation(subdivisions=3, constraints=False)
    for _ in range(5):
        sim.step()
    return sim


def test_one_fused_step_gives_the_plugins_forces_and_state(moving_sim):
    sim = moving_sim
    yardstick = ContinuumYardstick(sim)
    shell = next(force for force in sim.forces if force.name == "shell-bending")
    assert np.abs(sim.state.velocity).max() > 0 and np.abs(shell.theta0 - shell.theta0.mean()).max() > 0
    sim.step()
    yardstick.step()
    got, state = yardstick.arrays, sim.state
    assert relative_error(got["force"], state.force) < 1e-12
    assert relative_error(got["acceleration"], state.acceleration) < 1e-12
    assert relative_error(got["velocity"], state.velocity) < 1e-12
    assert relative_error(got["position"], state.position) < 1e-14
    for name in ("mass", "rest_edge_length", "rest_hinge_length", "rest_face_area", "growth"):
        assert relative_error(got[name], state.get(name)) < 1e-14, name
    assert relative_error(got["shell_bending_rest_angle"], shell.theta0) < 1e-12


def test_the_fused_passes_step_the_continuum_as_its_plugins_do_one_by_one():
    fused = build_continuum_simulation(subdivisions=3, constraints=False)
    alone = build_continuum_simulation(subdivisions=3, constraints=False, fuse=False)
    assert [p.name for p in fused.fusion.passes] == [
        "edges[viscosity+logistic-growth]+hinges[logistic-growth]", "dihedrals[shell-bending+viscosity]",
        "faces[membrane]"]
    assert not alone.fusion.passes
    for _ in range(4):  # both rest-update orders, twice
        fused.step()
        alone.step()
        assert relative_error(fused.state.force, alone.state.force) < 1e-12
    for name in ("position", "velocity", "rest_edge_length", "rest_face_area", "mass"):
        assert relative_error(fused.state.get(name), alone.state.get(name)) < 1e-12, name
    assert relative_error(fused.state.extra["shell_bending_rest_angle"],
                          alone.state.extra["shell_bending_rest_angle"]) < 1e-12


def test_each_force_counts_in_the_yardstick(moving_sim):
    """Switching one coefficient off changes the fused force: none of the terms is dead code."""
    base = ContinuumYardstick(moving_sim)
    base.step()
    for name in ("mu", "D", "k_f", "eta_m", "eta_b"):
        other = ContinuumYardstick(moving_sim)
        other.coefficients[name] = 0.0
        other.step()
        assert relative_error(other.arrays["force"], base.arrays["force"]) > 1e-6, name


def test_yardstick_for_a_whole_model_steps_a_copy_and_leaves_the_simulation_alone():
    sim = build_continuum_simulation(subdivisions=3, constraints=True)
    start = sim.state.position.copy()
    step = yardstick_for(sim)
    step()
    assert np.array_equal(sim.state.position, start)


def test_the_yardstick_refuses_another_force_set():
    sim = build_continuum_simulation(subdivisions=3, constraints=False)
    sim.forces = [force for force in sim.forces if force.name != "viscosity"]
    with pytest.raises(PluginError, match="viscosity"):
        ContinuumYardstick(sim)


def test_bench_reports_ms_and_ratios_on_a_small_mesh():
    result = run_continuum_bench(subdivisions=3, n_steps=5)
    assert result["n_vertices"] == 642
    assert result["model"]["constraints"] == ["skull", "self-intersection"]
    for key in ("yardstick_ms_per_step", "continuum_forces_ms_per_step", "whole_model_ms_per_step"):
        assert result[key] > 0
    assert result["continuum_forces_over_yardstick"] == pytest.approx(
        result["continuum_forces_ms_per_step"] / result["yardstick_ms_per_step"], rel=1e-2)
    assert {"force:pass:dihedrals[shell-bending+viscosity]", "force:pass:faces[membrane]", "force:foundation",
            "integrator"} <= set(result["continuum_forces_components"])
