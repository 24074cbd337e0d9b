"""The pressure plugin's own tests, written with foldframe.testing; run them with
``python -m pytest docs/examples/foldframe-pressure/tests`` once the package is installed."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from foldframe.plugin import Scene, State, Surface
from foldframe.testing import (check_adds_not_assigns, check_force_is_gradient, check_momentum,
                               check_stiffness_rows, find_plugin, forces_of, make_plugin, make_state)
from foldframe_pressure import Pressure, enclosed_volume


def test_found_through_the_entry_point_group():
    info = find_plugin("pressure")
    assert (info.cls, info.distribution, info.kind) == (Pressure, "foldframe-pressure", "force")
    assert info.cls.Params.model_fields["p"].json_schema_extra["units"] == "force/mm^2"
    assert set(Pressure.reports) == {"enclosed_volume"}  # declared: units go into the result's attrs


@pytest.mark.parametrize("p", [0.37, -0.2])
def test_force_is_minus_the_energy_gradient(p):
    state = make_state(subdivisions=1)
    check_force_is_gradient(make_plugin(Pressure, state, p=p), state, rtol=1e-6, h=1e-5)


def test_force_adds_into_state_force():
    state = make_state(subdivisions=1)
    check_adds_not_assigns(make_plugin(Pressure, state, p=0.05), state)


@pytest.mark.parametrize("p", [0.01, -0.01])
def test_net_force_and_torque_vanish_and_outward_means_outward(p):
    state = make_state(subdivisions=1, seed=1)
    plugin = make_plugin(Pressure, state, p=p)
    check_momentum(plugin, state, rtol=1e-13)
    radial = np.einsum("ij,ij->i", forces_of(plugin, state), state.position - state.position.mean(axis=0))
    assert np.all(np.sign(radial) == np.sign(p))  # p > 0 pushes every vertex of a sphere outwards


def test_stiffness_rows_bound_the_highest_frequency():
    """Rows are exactly half of Gershgorin's block row sums (the diagonal blocks vanish), and the
    bound is within 4 times of the largest eigenvalue of the finite-difference Hessian."""
    state = make_state(subdivisions=1, seed=2)
    true, bound = check_stiffness_rows(make_plugin(Pressure, state, p=-0.3), state, tight=4.0)
    assert true > 0.0


def test_energy_is_minus_p_times_the_enclosed_volume():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    state = State.initial(Scene(surface=Surface.from_arrays(mesh.vertices, mesh.faces)))
    plugin = make_plugin(Pressure, state, p=0.002)
    assert plugin.energy(state) == pytest.approx(-0.002 * mesh.volume, rel=1e-12)
    assert plugin.report(state)["enclosed_volume"] == pytest.approx(mesh.volume, rel=1e-12)
    assert enclosed_volume(state.position, state.surface.faces) == pytest.approx(4 / 3 * np.pi * 1000.0, rel=0.02)
