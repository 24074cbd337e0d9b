"""A fused pass: every term of an element set in one numba loop, on one thread or several."""
from __future__ import annotations

import numba
import numpy as np
import pytest
from numba import njit

from foldframe.core.fusion.fused_pass import FusedPass
from foldframe.core.fusion.generated_module import load_pass_module
from foldframe.core.fusion.kinds import pair_pass_source
from foldframe.core.fusion.passes import Fusion, may_share_a_loop
from foldframe.core.fusion.terms import ElementTerm
from foldframe.errors import PluginError
from foldframe.testing import check_element_terms, find_plugin, make_plugin, make_state


@njit(cache=True)
def double_rest(e, i, j, d, data):
    rest, = data
    rest[e] *= 2.0


@njit(cache=True)
def pull_to_rest(e, i, j, d, rate, data):
    rest, = data
    return -(d - rest[e])


@njit(cache=True)
def face_pull(e, c0, c1, c2, u0, u1, u2, w0, w1, w2, data):
    k, = data  # E = k (|u|^2 + |w|^2) / 2
    return -k * u0, -k * u1, -k * u2, -k * w0, -k * w1, -k * w2


@njit(cache=True)
def angle_spring(e, q0, q1, q2, q3, theta, rate, data):
    k, = data  # E = k theta^2 / 2
    return -k * theta


@njit(cache=True)
def record_angle(e, q0, q1, q2, q3, theta, data):
    out, = data
    out[e] = theta


def rest_edges(state):
    return (state.rest_edge_length,)


@pytest.mark.parametrize("name, params", [
    ("elasticity", {}), ("elasticity", {"form": "strain", "plasticity_lengths": "end"}),
    ("bending", {"tau_cb": 10.0}), ("damping", {}), ("damping", {"hinges": False}), ("logistic-growth", {"m": 0.05}),
])
def test_each_plugins_update_and_force_in_one_pass_are_its_update_then_its_force(name, params):
    state = make_state(subdivisions=3)
    plugin = make_plugin(find_plugin(name).cls, state, **params)
    result = check_element_terms(plugin, state, dt=0.5)
    assert max(result.values()) <= 1e-12  # one pass, and 1 against 2 threads


def test_growth_terms_follow_regional_rates_face_by_face():
    state = make_state(subdivisions=3)
    growth = make_plugin(find_plugin("logistic-growth").cls, state, m=0.05)
    state.growth_rate[: state.surface.n_faces // 2] *= 0.5  # as regional growth does in its setup
    check_element_terms(growth, state, dt=1.0)


def test_growth_that_stops_being_uniform_during_a_run_still_grows_each_edge_by_its_faces():
    state = make_state(subdivisions=3)
    growth = make_plugin(find_plugin("logistic-growth").cls, state, m=0.05)
    fusion = Fusion([growth], state)  # uniform now: its terms read one number
    state.growth_rate[: state.surface.n_faces // 2] *= 0.5  # then a plugin changes some rates
    size, rate, edge_faces = state.growth.copy(), state.growth_rate.copy(), state.surface.edge_faces
    new_size = 3.0 / (1.0 + (3.0 / size - 1.0) * np.exp(-rate * 1.0))  # the closed-form logistic step, k = 3
    g = new_size / size
    factor = np.sqrt(0.5 * (g[edge_faces[:, 0]] + g[edge_faces[:, 1]]))
    expected = state.rest_edge_length * factor, state.rest_hinge_length * factor
    growth.fused_update(state, 1.0)
    fusion.run(state, True, True, False)
    np.testing.assert_allclose(state.rest_edge_length, expected[0], rtol=1e-14)
    np.testing.assert_allclose(state.rest_hinge_length, expected[1], rtol=1e-14)
    assert not np.allclose(factor, factor[0])  # the edges grew by their own faces


def test_one_pass_composes_the_terms_of_every_plugin_on_its_set_in_spec_order():
    state = make_state(subdivisions=3)
    plugins = [make_plugin(find_plugin(n).cls, state) for n in ("elasticity", "bending", "logistic-growth", "damping")]
    fusion = Fusion(plugins, state)
    assert [p.name for p in fusion.passes] == [
        "edges[elasticity+logistic-growth+damping]+hinges[bending+logistic-growth+damping]"]
    assert all(plugin in fusion for plugin in plugins)


@njit(cache=True)
def pull_to_edge_rest(e, i, j, d, rate, data):
    rest_edges, = data  # a hinge term reading the edge's rest length
    return -(d - rest_edges[e])


def paper_terms_as_two_passes_and_one(state):
    plugins = [make_plugin(find_plugin(n).cls, state) for n in ("elasticity", "bending", "logistic-growth", "damping")]
    joint = Fusion(plugins, state).passes[0]
    for plugin in plugins:  # this step's plasticity fractions and growth factor
        plugin.fused_update(state, 0.5)
    terms, owners = joint.terms, joint.owners
    apart = [FusedPass(lane, [t for t in terms if t.elements == lane],
                       [o for t, o in zip(terms, owners) if t.elements == lane]) for lane in ("edges", "hinges")]
    return joint, apart


@pytest.mark.parametrize("threads", [1, 2])
def test_the_joint_edge_and_hinge_pass_does_what_the_two_passes_do(threads):
    state = make_state(subdivisions=3)
    rng = np.random.default_rng(1)
    state.velocity[:] = rng.normal(0.0, 0.01, state.velocity.shape)
    state.position += rng.normal(0.0, 0.05, state.position.shape)  # off rest: plasticity has work
    joint, apart = paper_terms_as_two_passes_and_one(state)
    assert joint.elements == "edges+hinges" and "pairs_1[e, 0]" in joint.source
    joint.min_parallel_elements = 0
    names = ("force", "rest_edge_length", "rest_hinge_length", "elasticity_last_length", "bending_last_length")
    start = {name: state.get(name).copy() for name in names}
    results = []
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        for passes in ([joint], apart):
            for name in names:
                state.get(name)[:] = start[name]
            for forward in (True, False):  # both update orders, with the forces
                state.force.fill(0.0)
                for fused in passes:
                    fused.run(state, do_update=True, forward=forward, do_force=True)
            results.append({name: state.get(name).copy() for name in names})
    finally:
        numba.set_num_threads(1)
    for name in names:
        scale = np.abs(results[1][name]).max()
        assert np.abs(results[0][name] - results[1][name]).max() <= 1e-12 * scale, name
    assert not np.array_equal(results[0]["rest_edge_length"], start["rest_edge_length"])  # the updates ran


def test_a_hinge_term_reading_what_an_edge_update_writes_keeps_its_own_pass():
    state = make_state(subdivisions=2)
    edge = ElementTerm("edges", lambda: (state.rest_edge_length,), update=double_rest)
    hinge = ElementTerm("hinges", lambda: (state.rest_edge_length,), force=pull_to_edge_rest)
    assert not may_share_a_loop([edge], [hinge])  # hinge e + 1 would read edge e + 1 before its update
    assert may_share_a_loop([edge], [ElementTerm("hinges", lambda: (state.rest_hinge_length,), force=pull_to_rest)])


def test_two_terms_writing_one_array_see_each_other_in_the_parallel_kernel():
    # numba's prange body took two names of one array for two arrays: the second update read a stale value
    state = make_state(subdivisions=3)
    terms = [ElementTerm("edges", lambda: (state.rest_edge_length,), update=double_rest),
             ElementTerm("edges", lambda: (state.rest_edge_length,), update=double_rest),
             ElementTerm("edges", lambda: (state.rest_edge_length,), force=pull_to_rest)]
    fused = FusedPass("edges", terms, ["a", "b", "c"])
    fused.min_parallel_elements = 0
    start = state.rest_edge_length.copy()
    results = []
    for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        state.rest_edge_length[:] = start
        state.force.fill(0.0)
        numba.set_num_threads(threads)
        fused.run(state, do_update=True, forward=True, do_force=True)
        results.append((state.rest_edge_length.copy(), state.force.copy()))
    numba.set_num_threads(1)
    for rest, force in results:
        np.testing.assert_array_equal(rest, 4.0 * start)
        x = state.position
        d = np.linalg.norm(x[state.surface.edges[:, 0]] - x[state.surface.edges[:, 1]], axis=1)
        expected = np.zeros_like(force)
        u = (x[state.surface.edges[:, 0]] - x[state.surface.edges[:, 1]]) / d[:, None]
        np.add.at(expected, state.surface.edges[:, 0], -(d - rest)[:, None] * u)
        np.add.at(expected, state.surface.edges[:, 1], (d - rest)[:, None] * u)
        np.testing.assert_allclose(force, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_parallel_kernel_is_bitwise_the_same_run_to_run():
    state = make_state(subdivisions=4)
    plugins = [make_plugin(find_plugin(n).cls, state) for n in ("elasticity", "damping")]
    fusion = Fusion(plugins, state)
    fusion.passes[0].min_parallel_elements = 0
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    forces = []
    for _ in range(3):
        state.force.fill(0.0)
        fusion.run(state, False, True, True)
        forces.append(state.force.copy())
    numba.set_num_threads(1)
    assert all(np.array_equal(forces[0], f) for f in forces[1:])


def test_the_generated_module_is_written_once_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLDFRAME_CACHE_DIR", str(tmp_path))
    state = make_state(subdivisions=1)
    terms = [ElementTerm("edges", lambda: (state.rest_edge_length,), force=pull_to_rest)]
    source = pair_pass_source(terms)
    first = load_pass_module(source + "\n# variant for this test\n", [__name__])
    again = load_pass_module(source + "\n# variant for this test\n", [__name__])
    assert first is again
    assert len(list(tmp_path.glob("foldframe_fused_*.py"))) == 1
    assert "def serial_force" in source and "def parallel_force" in source


def test_a_term_that_is_not_a_module_level_numba_function_is_refused_in_one_line():
    def not_jitted(e, i, j, d, rate, data):
        return 0.0

    with pytest.raises(PluginError, match="my-force: the force of its term on 'edges' is not a numba"):
        ElementTerm("edges", lambda: (), force=not_jitted).check("my-force")
    with pytest.raises(PluginError, match="element term on 'cells': expected one of"):
        ElementTerm("cells", lambda: (), force=pull_to_rest).check("my-force")


def test_a_face_term_gets_its_edge_vectors_and_its_forces_reach_the_corners():
    state = make_state(subdivisions=2)
    fused = FusedPass("faces", [ElementTerm("faces", lambda: (2.0,), force=face_pull)], ["pull"])
    state.force.fill(0.0)
    fused.run(state, do_update=False, forward=True, do_force=True)
    x, faces = state.position, state.surface.faces
    u, w = x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]
    expected = np.zeros_like(x)
    np.add.at(expected, faces[:, 1], -2.0 * u)
    np.add.at(expected, faces[:, 2], -2.0 * w)
    np.add.at(expected, faces[:, 0], 2.0 * (u + w))
    np.testing.assert_allclose(state.force, expected, rtol=0, atol=1e-13 * np.abs(expected).max())


def test_dihedral_terms_share_one_angle_and_its_gradient():
    state = make_state(subdivisions=2)
    angles = np.zeros(state.surface.n_edges)
    terms = [ElementTerm("dihedrals", lambda: (1.0,), force=angle_spring),
             ElementTerm("dihedrals", lambda: (angles,), update=record_angle),
             ElementTerm("dihedrals", lambda: (2.0,), force=angle_spring)]
    fused = FusedPass("dihedrals", terms, ["a", "b", "c"])
    kernel = fused.source[fused.source.index("def serial_forward_force"):fused.source.index("def block_forward_force")]
    assert kernel.count("hinge_angle_and_tip_gradients(") == 1
    state.force.fill(0.0)
    fused.run(state, do_update=True, forward=True, do_force=True)
    force = state.force.copy()

    def energy(x: np.ndarray) -> float:  # 3 theta^2 / 2 summed, the angles from the update term
        saved = state.position.copy()
        state.position[:] = x
        fused.run(state, do_update=True, forward=True, do_force=False)
        state.position[:] = saved
        return 1.5 * float(np.sum(angles ** 2))

    x = state.position.copy()
    for vertex, axis in [(0, 0), (5, 1), (17, 2)]:
        h = 1e-6
        plus, minus = x.copy(), x.copy()
        plus[vertex, axis] += h
        minus[vertex, axis] -= h
        numeric = -(energy(plus) - energy(minus)) / (2 * h)
        assert force[vertex, axis] == pytest.approx(numeric, rel=1e-6, abs=1e-9)



def test_terms_sharing_an_array_pass_it_once_and_a_term_that_changes_array_is_followed():
    state = make_state(subdivisions=2)
    rest = state.rest_edge_length
    held = {"rest": rest}
    terms = [ElementTerm("edges", lambda: (rest,), update=double_rest),
             ElementTerm("edges", lambda: (held["rest"],), force=pull_to_rest)]
    fused = FusedPass("edges", terms, ["grow", "pull"])
    assert "data_1 = (u_0,)" in fused.source  # one argument for the one array both hold
    x, edges = state.position, state.surface.edges
    d = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    start = rest.copy()
    state.force.fill(0.0)
    fused.run(state, do_update=True, forward=True, do_force=True)
    np.testing.assert_array_equal(rest, 2.0 * start)  # the pull read the doubled rest lengths
    first = state.force.copy()
    assert np.abs(first).max() > 0.1
    held["rest"] = d.copy()  # the force's term now holds another array: the springs at rest
    state.force.fill(0.0)
    fused.run(state, do_update=True, forward=True, do_force=True)
    assert "data_1 = (u_1,)" in fused.source
    np.testing.assert_array_equal(rest, 4.0 * start)
    assert np.abs(state.force).max() < 1e-12
