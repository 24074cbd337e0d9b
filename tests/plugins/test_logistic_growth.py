"""Logistic growth (eq. 6): exact closed-form steps, isometric scaling of the rest state."""
from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe_plugins import logistic_growth
from foldframe_plugins.logistic_growth import LogisticGrowth, LogisticGrowthParams
from foldframe.core.declarations import setup_plugins


def make_growth(state, **params) -> LogisticGrowth:
    plugin = LogisticGrowth(LogisticGrowthParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def run(plugin, state, steps: int, dt: float) -> None:
    for _ in range(steps):
        plugin.update(state, dt)


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(logistic_growth)
    assert registry.force("logistic-growth").cls is LogisticGrowth


def test_setup_sets_every_face_rate_to_m(state):
    make_growth(state, m=0.004)
    np.testing.assert_array_equal(state.growth_rate, 0.004)


def test_a_paper_run_reaches_the_closed_form(state):
    """4,000 steps of dt = 0.05 (t = 200) give S = 3 / (1 + 2 e^(-m t)) = 1.2817 at m = 0.002
    (docs/model.md's "1.28", rounded)."""
    area0, edges0, hinges0 = (state.rest_face_area.copy(), state.rest_edge_length.copy(),
                              state.rest_hinge_length.copy())
    plugin = make_growth(state)
    run(plugin, state, 4000, 0.05)
    expected = 3.0 / (1.0 + 2.0 * math.exp(-0.002 * 200.0))
    assert expected == pytest.approx(1.2817, abs=5e-5)
    np.testing.assert_allclose(state.growth, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.rest_face_area, area0 * expected, rtol=1e-12)
    assert state.rest_face_area.sum() == pytest.approx(area0.sum() * expected, rel=1e-12)
    # isometric: lengths scale with the square root of the area
    np.testing.assert_allclose(state.rest_edge_length, edges0 * math.sqrt(expected), rtol=1e-12)
    np.testing.assert_allclose(state.rest_hinge_length, hinges0 * math.sqrt(expected), rtol=1e-12)


def test_masses_follow_the_rest_areas(make_state):
    state = make_state(density=1.7)
    plugin = make_growth(state, m=0.01)
    run(plugin, state, 50, 0.5)
    assert state.mass.sum() == pytest.approx(1.7 * state.rest_face_area.sum(), rel=1e-12)
    expected = np.zeros(state.surface.n_vertices)
    np.add.at(expected, state.surface.faces.ravel(), np.repeat(1.7 * state.rest_face_area / 3.0, 3))
    np.testing.assert_allclose(state.mass, expected, rtol=1e-12)


def test_one_step_with_varying_rates_matches_numpy_reference(state):
    rng = np.random.default_rng(3)
    plugin = make_growth(state)
    state.growth_rate[:] = rng.uniform(0.0, 0.05, state.surface.n_faces)
    state.growth[:] = rng.uniform(1.0, 2.5, state.surface.n_faces)
    s0, m_f = state.growth.copy(), state.growth_rate.copy()
    area0, edges0, hinges0 = (state.rest_face_area.copy(), state.rest_edge_length.copy(),
                              state.rest_hinge_length.copy())
    plugin.update(state, 0.7)
    s1 = 3.0 / (1.0 + (3.0 / s0 - 1.0) * np.exp(-m_f * 0.7))
    g = s1 / s0
    edge_factor = np.sqrt(g[state.surface.edge_faces].mean(axis=1))
    np.testing.assert_allclose(state.growth, s1, rtol=1e-14)
    np.testing.assert_allclose(state.rest_face_area, area0 * g, rtol=1e-14)
    np.testing.assert_allclose(state.rest_edge_length, edges0 * edge_factor, rtol=1e-14)
    np.testing.assert_allclose(state.rest_hinge_length, hinges0 * edge_factor, rtol=1e-14)


def test_steps_of_any_length_are_stable(state):
    """m dt = 10 (the forward update overshoots beyond m dt = 2): S rises monotonically to k."""
    plugin = make_growth(state, m=1.0, k=3.0)
    previous = state.growth.copy()
    for _ in range(5):
        plugin.update(state, 10.0)
        assert np.all(state.growth >= previous) and np.all(state.growth <= 3.0)
        previous = state.growth.copy()
    np.testing.assert_allclose(state.growth, 3.0, rtol=1e-12)


def test_no_force_and_no_growth_without_rate(state, mechanics):
    plugin = make_growth(state, m=0.0)
    assert np.all(mechanics.forces_of(plugin, state) == 0.0)
    area0 = state.rest_face_area.copy()
    plugin.update(state, 1.0)
    np.testing.assert_array_equal(state.rest_face_area, area0)


@pytest.mark.parametrize("bad", [{"k": 1.0}, {"m": -0.1}, {"rate": 0.1}])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        LogisticGrowthParams(**bad)


def test_uniform_growth_over_two_threads_is_bitwise_the_serial_growth():
    import numba

    from foldframe_plugins.logistic_growth import grow_uniformly, grow_uniformly_parallel

    rng = np.random.default_rng(3)
    n_faces, n_vertices = 2000, 1002
    arrays = {"growth": np.full(n_faces, 1.3), "rate": np.full(n_faces, 0.002),
              "area": rng.uniform(0.5, 1.5, n_faces), "mass": rng.uniform(0.1, 0.3, n_vertices)}
    results = []
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        for grow in (grow_uniformly, grow_uniformly_parallel):
            a = {k: v.copy() for k, v in arrays.items()}
            factor = np.zeros(n_faces)
            assert grow(a["growth"], a["rate"], 3.0, 0.05, a["area"], a["mass"], factor, True)
            results.append((a, factor))
        a = {k: v.copy() for k, v in arrays.items()}
        a["rate"][7] = 0.001  # not uniform: nothing is changed
        assert not grow_uniformly_parallel(a["growth"], a["rate"], 3.0, 0.05, a["area"], a["mass"], factor, True)
        assert all(np.array_equal(a[k], arrays[k]) for k in ("growth", "area", "mass"))
    finally:
        numba.set_num_threads(1)
    (serial, f_serial), (parallel, f_parallel) = results
    for key in serial:
        np.testing.assert_array_equal(serial[key], parallel[key])
    np.testing.assert_array_equal(f_serial, f_parallel)
    assert serial["growth"][0] > 1.3 and np.all(f_serial == f_serial[0])
