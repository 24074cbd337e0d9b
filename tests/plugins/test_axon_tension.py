"""Axon tension: constant-tension fibres between vertices or to fixed interior points."""
from __future__ import annotations

import numpy as np
import pydantic
import pytest

from foldframe.errors import PluginError
from foldframe.core.registry import PluginRegistry
from foldframe.testing import check_force_is_gradient, check_stiffness_rows
from foldframe_plugins import axon_tension
from foldframe_plugins.axon_tension import AxonTension, AxonTensionParams
from foldframe.core.declarations import setup_plugins


def make_fibres(state, **params) -> AxonTension:
    plugin = AxonTension(AxonTensionParams(**params))
    setup_plugins(state, [plugin])
    return plugin


@pytest.fixture
def regions_state(make_state):
    state = make_state()
    z = state.position[:, 2]
    state.scene.regions.update(top=z > 5.0, bottom=z < -5.0)
    return state


@pytest.fixture
def mixed_file(tmp_path):
    """Three vertex-vertex fibres and two fibres to fixed points, with comments."""
    path = tmp_path / "fibres.txt"
    path.write_text("# i j  or  i x y z (mm)\n0 5\n12 40\n\n7 100   # across the sphere\n"
                    "3 0.5 -1.0 2.0\n99 0 0 0\n")
    return path


def reference_fibres(state, plugin, tension):
    x = state.position
    f = np.zeros_like(x)
    p = plugin.fibre_pairs
    u = x[p[:, 0]] - x[p[:, 1]]
    u /= np.linalg.norm(u, axis=1)[:, None]
    np.add.at(f, p[:, 0], -tension * u)
    np.add.at(f, p[:, 1], tension * u)
    u = x[plugin.anchored_vertices] - plugin.anchor_points
    u /= np.linalg.norm(u, axis=1)[:, None]
    np.add.at(f, plugin.anchored_vertices, -tension * u)
    return f


def test_registered_under_its_name():
    registry = PluginRegistry()
    registry.add_module(axon_tension)
    assert registry.force("axon-tension").cls is AxonTension


def test_file_fibres_are_read(state, mixed_file):
    plugin = make_fibres(state, file=mixed_file)
    np.testing.assert_array_equal(plugin.fibre_pairs, [[0, 5], [12, 40], [7, 100]])
    np.testing.assert_array_equal(plugin.anchored_vertices, [3, 99])
    np.testing.assert_array_equal(plugin.anchor_points, [[0.5, -1.0, 2.0], [0, 0, 0]])


def test_csv_and_npy_files(state, tmp_path):
    (tmp_path / "f.csv").write_text("0,5\n3,0.5,-1,2\n")
    plugin = make_fibres(state, file=tmp_path / "f.csv")
    assert plugin.fibre_pairs.tolist() == [[0, 5]] and plugin.anchored_vertices.tolist() == [3]
    np.save(tmp_path / "f.npy", np.array([[1, 2], [3, 4]]))
    assert make_fibres(state, file=tmp_path / "f.npy").fibre_pairs.tolist() == [[1, 2], [3, 4]]


@pytest.mark.parametrize("source", ["file", "radial", "pairs"])
def test_force_is_minus_the_energy_gradient(regions_state, mixed_file, source):
    params = {"file": {"file": mixed_file}, "radial": {"rule": "radial", "every": 3},
              "pairs": {"rule": "pairs", "region": "top", "to_region": "bottom"}}[source]
    check_force_is_gradient(make_fibres(regions_state, tension=0.3, **params), regions_state, rtol=1e-6)


def test_matches_numpy_reference(state, mechanics, mixed_file):
    plugin = make_fibres(state, file=mixed_file, tension=0.2)
    expected = reference_fibres(state, plugin, 0.2)
    np.testing.assert_allclose(mechanics.forces_of(plugin, state), expected, rtol=0, atol=1e-15)


def test_vertex_fibres_conserve_momentum_and_anchored_ones_do_not(regions_state, mechanics):
    pairs = make_fibres(regions_state, rule="pairs", region="top", to_region="bottom")
    f = mechanics.forces_of(pairs, regions_state)
    assert np.abs(f.sum(axis=0)).max() <= 1e-15 * len(f)
    assert np.abs(mechanics.net_torque(regions_state.position, f)).max() <= 1e-13 * len(f)
    radial = make_fibres(regions_state, rule="radial", region="top", anchor=[0.0, 0.0, 0.0])
    assert np.linalg.norm(mechanics.forces_of(radial, regions_state).sum(axis=0)) > 0.1


def test_radial_rule(regions_state, mechanics):
    plugin = make_fibres(regions_state, rule="radial", region="top", every=2, tension=0.05)
    top = np.flatnonzero(regions_state.scene.regions["top"])
    np.testing.assert_array_equal(plugin.anchored_vertices, top[::2])
    np.testing.assert_allclose(plugin.anchor_points, np.tile(regions_state.position.mean(axis=0), (len(top[::2]), 1)))
    f = mechanics.forces_of(plugin, regions_state)
    # each tied vertex is pulled towards the centroid with a force of magnitude T
    np.testing.assert_allclose(np.linalg.norm(f[top[::2]], axis=1), 0.05, rtol=1e-14)
    every_vertex = make_fibres(regions_state, rule="radial")
    assert len(every_vertex.anchored_vertices) == regions_state.surface.n_vertices


def test_pairs_rule_ties_each_vertex_to_its_nearest_in_the_other_region(regions_state):
    plugin = make_fibres(regions_state, rule="pairs", region="top", to_region="bottom")
    x = regions_state.position
    bottom = np.flatnonzero(regions_state.scene.regions["bottom"])
    for i, j in plugin.fibre_pairs:
        assert j == bottom[np.argmin(np.linalg.norm(x[bottom] - x[i], axis=1))]
    assert len(plugin.fibre_pairs) == regions_state.scene.regions["top"].sum()


def test_stiffness_rows_bound_the_highest_frequency(regions_state, mixed_file):
    for params in ({"file": mixed_file}, {"rule": "radial"}):
        plugin = make_fibres(regions_state, tension=2.0, **params)
        check_stiffness_rows(plugin, regions_state, tight=None)  # per vertex, and the highest frequency


def test_zero_length_fibre_is_guarded(state, mechanics, tmp_path):
    (tmp_path / "f.txt").write_text("4 " + " ".join(repr(float(v)) for v in state.position[4]) + "\n")
    plugin = make_fibres(state, file=tmp_path / "f.txt")
    assert np.all(mechanics.forces_of(plugin, state) == 0.0)
    rows = np.zeros(state.surface.n_vertices)
    plugin.add_stiffness(state, rows)
    assert np.all(np.isfinite(rows))


@pytest.mark.parametrize("text, message", [
    ("0 5\n3 162\n", r"f.txt line 2: vertex index 162 is not an integer in 0..161"),
    ("0 5\n1.5 3\n", r"f.txt line 2: vertex index 1.5 is not an integer"),
    ("0 0\n", r"f.txt line 1: fibre joins vertex 0 to itself"),
    ("0 1 2\n", r"f.txt line 1: 3 values, expected 2"),
    ("0 one\n", r"f.txt line 1: '0 one' is not a list of numbers"),
])
def test_bad_rows_name_the_file_and_row(state, tmp_path, text, message):
    (tmp_path / "f.txt").write_text(text)
    with pytest.raises(PluginError, match=message):
        make_fibres(state, file=tmp_path / "f.txt")


def test_bad_files(state, tmp_path):
    with pytest.raises(PluginError, match=r"fibre file .*nowhere.txt not found"):
        make_fibres(state, file=tmp_path / "nowhere.txt")
    np.save(tmp_path / "f.npy", np.array([[0, 1], [2, -1]]))
    with pytest.raises(PluginError, match=r"f.npy row 2: vertex index -1"):
        make_fibres(state, file=tmp_path / "f.npy")
    with pytest.raises(PluginError, match=r"unknown region 'frontal'"):
        make_fibres(state, rule="radial", region="frontal")


@pytest.mark.parametrize("bad", [
    {},                                                   # neither file nor rule
    {"file": "f.txt", "rule": "radial"},
    {"rule": "pairs", "region": "top"},                   # no to_region
    {"rule": "pairs", "region": "a", "to_region": "b", "anchor": [0, 0, 0]},
    {"rule": "radial", "to_region": "b"},
    {"file": "f.txt", "every": 2},
    {"rule": "radial", "tension": -1.0},
    {"rule": "radial", "every": 0},
    {"rule": "spiral"},
    {"rule": "radial", "strength": 1.0},
])
def test_bad_params_are_refused(bad):
    with pytest.raises(pydantic.ValidationError):
        AxonTensionParams(**bad)
