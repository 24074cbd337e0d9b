"""The studies' simulations: the continuum preset, fused and unfused, steps alike."""
from __future__ import annotations

import numpy as np

from foldframe.studies.simulations import build_continuum_simulation, stable_dt


def relative_error(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.abs(got - want).max() / np.abs(want).max())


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


def test_the_bench_halves_dt_per_level_above_the_default_scene():
    assert [stable_dt(s) for s in (3, 5, 6, 7)] == [0.05, 0.05, 0.025, 0.0125]
