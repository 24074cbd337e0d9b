"""Damping: relative (edge dashpots) and absolute (drag against the fixed frame)."""
from __future__ import annotations

import numpy as np
import pydantic
import pytest

from foldframe.core.registry import PluginRegistry
from foldframe.testing import check_momentum
from foldframe_plugins import damping
from foldframe_plugins.damping import Damping, DampingParams
from foldframe.core.declarations import setup_plugins


def make_damping(state, **params) -> Damping:
    plugin = Damping(DampingParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def reference_relative(state, c, pairs):
    x, v, m = state.position, state.velocity, state.mass
    u = x[pairs[:, 0]] - x[pairs[:, 1]]
    u /= np.linalg.norm(u, axis=1)[:, None]
    closing = np.einsum("ij,ij->i", v[pairs[:, 0]] - v[pairs[:, 1]], u)
    pull = (c * 0.5 * (m[pairs[:, 0]] + m[pairs[:, 1]]) * closing)[:, None] * u
    f = np.zeros_like(x)
    np.add.at(f, pairs[:, 0], -pull)
    np.add.at(f, pairs[:, 1], pull)
    return f


def all_pairs(state):
    return np.concatenate([state.surface.edges, state.surface.hinges])


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(damping)
    assert registry.force("damping").cls is Damping


@pytest.mark.parametrize("params", [{}, {"hinges": False}, {"mode": "absolute", "c": 2.0}])
def test_damping_never_adds_energy(state, mechanics, params):
    f = mechanics.forces_of(make_damping(state, **params), state)
    assert np.abs(f).max() > 0
    assert np.sum(f * state.velocity) < 0


@pytest.mark.parametrize("hinges", [False, True])
def test_relative_damping_ignores_rigid_motion(state, mechanics, hinges):
    plugin = make_damping(state, c=3.0, hinges=hinges)
    state.velocity[:] = [0.3, -1.0, 2.0] + np.cross([0.5, 0.2, -0.7], state.position)
    f = mechanics.forces_of(plugin, state)
    typical = 3.0 * state.mass.max() * np.abs(state.velocity).max()
    assert np.abs(f).max() <= 1e-13 * typical


def test_absolute_damping_drags_rigid_motion(state, mechanics):
    state.velocity[:] = [0.3, -1.0, 2.0]
    f = mechanics.forces_of(make_damping(state, mode="absolute", c=2.0), state)
    np.testing.assert_allclose(f, -2.0 * state.mass[:, None] * state.velocity, rtol=1e-15)


@pytest.mark.parametrize("hinges", [False, True])
def test_relative_forces_and_torques_sum_to_zero(state, hinges):
    check_momentum(make_damping(state, hinges=hinges), state, rtol=1e-13)


@pytest.mark.parametrize("hinges", [False, True])
def test_relative_matches_numpy_reference(state, mechanics, hinges):
    f = mechanics.forces_of(make_damping(state, c=0.7, hinges=hinges), state)
    pairs = all_pairs(state) if hinges else state.surface.edges
    expected = reference_relative(state, 0.7, pairs)
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def damping_matrix(plugin, state, mechanics) -> np.ndarray:
    """C with f = -C v, assembled column by column (the force is linear in v)."""
    n3 = state.velocity.size
    columns = []
    for k in range(n3):
        state.velocity[:] = 0.0
        state.velocity.reshape(-1)[k] = 1.0
        columns.append(-mechanics.forces_of(plugin, state).reshape(-1))
    return np.array(columns).T


@pytest.mark.parametrize("params", [{}, {"hinges": False}, {"mode": "absolute"}])
def test_add_damping_bounds_the_fastest_damped_mode(make_state, mechanics, params):
    """C is symmetric positive semi-definite, and add_damping's rates bound the largest
    eigenvalue of M^-1 C (the fastest decay rate of any velocity pattern)."""
    state = make_state(subdivisions=1)
    plugin = make_damping(state, c=0.8, **params)
    c_matrix = damping_matrix(plugin, state, mechanics)
    np.testing.assert_allclose(c_matrix, c_matrix.T, atol=1e-14)
    scale = 1.0 / np.sqrt(np.repeat(state.mass, 3))
    eigenvalues = np.linalg.eigvalsh(scale[:, None] * c_matrix * scale[None, :])
    assert eigenvalues.min() >= -1e-12
    relative = np.zeros(state.surface.n_vertices)
    absolute = np.zeros(state.surface.n_vertices)
    plugin.add_damping(state, relative)
    plugin.add_absolute_damping(state, absolute)
    assert eigenvalues.max() <= np.max(relative / state.mass + absolute) * (1 + 1e-12)


@pytest.mark.parametrize("hinges", [False, True])
def test_add_damping_rates(state, hinges):
    """Absolute: the rate c for every vertex (and no relative part); relative: 2 c m_ij summed
    over the dashpots at i (and no absolute part)."""
    rates = np.zeros(state.surface.n_vertices)
    absolute = make_damping(state, mode="absolute", c=0.3)
    absolute.add_absolute_damping(state, rates)
    np.testing.assert_allclose(rates, 0.3, rtol=1e-15)
    rates[:] = 0.0
    absolute.add_damping(state, rates)
    assert not rates.any()
    pairs, m = (all_pairs(state) if hinges else state.surface.edges), state.mass
    expected = np.zeros_like(m)
    np.add.at(expected, pairs.ravel(), np.repeat(0.3 * (m[pairs[:, 0]] + m[pairs[:, 1]]), 2))
    rates[:] = 0.0
    make_damping(state, c=0.3, hinges=hinges).add_damping(state, rates)
    np.testing.assert_allclose(rates, expected, rtol=1e-14)


def explicit_step_spectral_radius(state, stiffness_plugins, damping_plugin, dt, mechanics) -> float:
    """Spectral radius of one step of the paper's explicit Newmark corner (beta = gamma = 0),
    linearised about the current state: x' = x + dt v + dt^2/2 a, v' = v + dt a, a = -A x - B v."""
    n3 = state.position.size

    class Sum:
        def add_force(self, s):
            for p in stiffness_plugins:
                p.add_force(s)

    inverse_mass = 1.0 / np.repeat(state.mass, 3)
    a = inverse_mass[:, None] * mechanics.numeric_hessian(Sum(), state)
    b = inverse_mass[:, None] * damping_matrix(damping_plugin, state, mechanics)
    eye = np.eye(n3)
    step = np.block([[eye - dt * dt / 2 * a, dt * eye - dt * dt / 2 * b], [-dt * a, eye - dt * b]])
    return float(np.max(np.abs(np.linalg.eigvals(step))))


@pytest.mark.parametrize("Kb", [5.0, 10.0])
def test_relative_damping_stabilises_the_papers_explicit_scheme(make_state, mechanics, Kb):
    """The paper's Kc = 1, Kb = 5 (and Table 1's Kb = 10), dt = 0.05, beta = gamma = 0, on a mesh
    whose vertex masses (about 0.22) match a 10k-vertex brain-sized surface: undamped,
    absolutely damped at the same c, too weakly damped, or without the hinge dashpots the step
    amplifies; the default relative damping is stable."""
    from foldframe_plugins.bending import Bending, BendingParams
    from foldframe_plugins.elasticity import Elasticity, ElasticityParams

    state = make_state(subdivisions=1, rest_jitter=0.0, radius=0.88)
    assert state.mass.mean() == pytest.approx(0.22, rel=0.05)
    springs = [Elasticity(ElasticityParams()), Bending(BendingParams(Kb=Kb))]
    setup_plugins(state, springs)
    paper_corner_c = 1.5  # the docstring's choice for gamma = 0 at Kb = 5 and 10

    def radius(**params):
        return explicit_step_spectral_radius(state, springs, make_damping(state, **params), 0.05, mechanics)

    assert radius(c=paper_corner_c) <= 1 + 1e-6
    assert radius(c=0.0) > 1.01
    assert radius(c=0.2) > 1.01
    assert radius(mode="absolute", c=paper_corner_c) > 1.01
    assert radius(c=paper_corner_c, hinges=False) > 1.001


@pytest.mark.parametrize("bad", [{"c": -1.0}, {"mode": "viscous"}, {"rate": 1.0}])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        DampingParams(**bad)


def test_defaults():
    p = DampingParams()
    assert (p.mode, p.c, p.hinges) == ("relative", 0.5, True)
