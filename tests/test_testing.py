"""foldframe.testing: the small state, and checks that pass on right plugins and fail, with a message
naming the fault, on wrong ones.  Also the stiffness-row convention for one-ended (anchored)
springs that docs/write_a_force_plugin.md states: half the block norm, and then Gershgorin's
bound is the measured highest frequency exactly."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.plugin import Force, Params, param
from foldframe.testing import (check_adds_not_assigns, check_force_is_gradient, check_momentum,
                               check_stiffness_rows, find_plugin, forces_of, hessian_row_sums,
                               largest_mass_normalised_eigenvalue, make_plugin, make_scene, make_state,
                               numeric_hessian)


class EdgeSprings(Force):
    """Zero-rest-length edge springs, E = k/2 sum |x_i - x_j|^2, with a few ways to get them wrong."""

    name = "edge-springs"
    sign = 1.0       # -1: the force points the wrong way
    share = 1.0      # of the block norm k added to each end's stiffness row
    assign = False   # state.force[:] = ... instead of +=
    rebind = False   # state.force = ...

    class Params(Params):
        k: float = param(0.5, "force/mm", "spring constant")

    def add_force(self, state):
        x, e = state.position, state.surface.edges
        pull = self.sign * self.params.k * (x[e[:, 0]] - x[e[:, 1]])
        f = np.zeros_like(x)
        np.add.at(f, e[:, 0], -pull)
        np.add.at(f, e[:, 1], pull)
        if self.rebind:
            state.force = state.force + f
        elif self.assign:
            state.force[:] = f
        else:
            state.force += f

    def energy(self, state):
        x, e = state.position, state.surface.edges
        return 0.5 * self.params.k * float(np.sum((x[e[:, 0]] - x[e[:, 1]]) ** 2))

    def add_stiffness(self, state, out):
        out += self.share * self.params.k * np.bincount(state.surface.edges.ravel(), minlength=len(out))


def variant(**attrs) -> type[EdgeSprings]:
    return type("Variant", (EdgeSprings,), attrs)


class Tether(Force):
    """One-ended springs: each vertex of ``region`` tied to a fixed point (90% of its position at setup)
    with rest length ``r``; E = k/2 sum (d - r)^2.  Each spring's only Hessian block is its
    diagonal one, B = k [u u^T + (1 - r/d)(I - u u^T)], so it adds share * ||B|| to its vertex's row."""

    name = "tether"
    share = 0.5

    class Params(Params):
        k: float = param(2.0, "force/mm", "spring constant")
        r: float = param(0.0, "mm", "rest length")
        region: str = param("top", "", "scene region whose vertices are tied")

    def setup(self, state):
        self.vertices = np.flatnonzero(state.scene.regions[self.params.region])
        self.anchors = 0.9 * state.position[self.vertices]

    def _offsets(self, state):
        delta = state.position[self.vertices] - self.anchors
        return delta, np.linalg.norm(delta, axis=1)

    def add_force(self, state):
        delta, d = self._offsets(state)
        np.add.at(state.force, self.vertices, -(self.params.k * (d - self.params.r) / d)[:, None] * delta)

    def energy(self, state):
        d = self._offsets(state)[1]
        return 0.5 * self.params.k * float(np.sum((d - self.params.r) ** 2))

    def add_stiffness(self, state, out):
        d = self._offsets(state)[1]
        norm = self.params.k * np.maximum(1.0, np.abs(1.0 - self.params.r / d))
        np.add.at(out, self.vertices, self.share * norm)


def tethered_state():
    return make_state(subdivisions=1, regions={"top": lambda x: x[:, 2] > 3.0})


# --- the state ---------------------------------------------------------------------------------
def test_make_state_is_a_seeded_perturbed_icosphere_with_regions():
    a = make_state(regions={"top": lambda x: x[:, 2] > 5.0})
    b = make_state(regions={"top": lambda x: x[:, 2] > 5.0})
    assert a.surface.n_vertices == 162 and make_state(subdivisions=3).surface.n_vertices == 642
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.rest_edge_length, b.rest_edge_length)
    lengths = np.linalg.norm(a.position[a.surface.edges[:, 0]] - a.position[a.surface.edges[:, 1]], axis=1)
    stretch = a.rest_edge_length / lengths - 1.0
    assert 0.05 < np.abs(stretch).max() <= 0.1  # rest lengths scaled by up to 1 +- rest_jitter
    radius = np.linalg.norm(a.position, axis=1)
    assert radius.std() > 0.01 and np.all(np.abs(radius - 10.0) < 1.0)
    assert a.scene.regions["top"].dtype == bool and a.scene.regions["top"].sum() == np.sum(a.position[:, 2] > 5.0)
    at_rest = make_state(rest_jitter=0.0, velocity=0.0)
    e = at_rest.surface.edges
    assert np.all(at_rest.velocity == 0.0) and np.all(a.velocity != 0.0)
    np.testing.assert_allclose(at_rest.rest_edge_length,
                               np.linalg.norm(at_rest.position[e[:, 0]] - at_rest.position[e[:, 1]], axis=1))
    with pytest.raises(ValueError, match="region 'bad' has shape"):
        make_scene(regions={"bad": np.ones(3, dtype=bool)})


# --- the checks pass on a right plugin, fail on wrong ones -------------------------------------
def test_the_checks_pass_on_a_right_plugin():
    state = make_state()
    plugin = make_plugin(EdgeSprings, state)
    assert check_force_is_gradient(plugin, state) < 1e-6
    assert check_adds_not_assigns(plugin, state) < 1e-10
    net, torque = check_momentum(plugin, state)
    assert net < 1e-12 and torque < 1e-11
    true, bound = check_stiffness_rows(plugin, state)
    assert true < bound < 2.0 * true


def test_a_wrong_sign_fails_the_gradient_check():
    state = make_state(subdivisions=1)
    with pytest.raises(AssertionError, match=r"edge-springs: force is not -dE/dx: at vertex \d+ \([xyz]\)"):
        check_force_is_gradient(make_plugin(variant(sign=-1.0), state), state)


def test_a_plugin_without_energy_is_named():
    class NoEnergy(EdgeSprings):
        name = "no-energy"

        def energy(self, state):
            return None

    state = make_state(subdivisions=1)
    with pytest.raises(AssertionError, match="no-energy: energy\\(\\) returned None"):
        check_force_is_gradient(make_plugin(NoEnergy, state), state)


@pytest.mark.parametrize("fault, message", [({"assign": True}, "were erased \\(assigned, not added\\)"),
                                            ({"rebind": True}, "replaced the state.force array")])
def test_assigning_or_rebinding_fails_the_adds_check(fault, message):
    state = make_state(subdivisions=1)
    with pytest.raises(AssertionError, match=message):
        check_adds_not_assigns(make_plugin(variant(**fault), state), state)


def test_a_net_force_or_a_net_torque_fails_the_momentum_check():
    class Pull(Force):
        name = "pull"

        def add_force(self, state):
            state.force[:, 2] += 0.1

    class Spin(Force):
        """f = z x (x - c): no net force, a net torque about the z axis."""
        name = "spin"

        def add_force(self, state):
            state.force += np.cross([0.0, 0.0, 1.0], state.position - state.position.mean(axis=0))

    state = make_state(subdivisions=1)
    with pytest.raises(AssertionError, match="pull: the forces do not sum to zero"):
        check_momentum(Pull(Params()), state)
    with pytest.raises(AssertionError, match="spin: the torques do not sum to zero"):
        check_momentum(Spin(Params()), state)
    check_momentum(Spin(Params()), state, torque=False)  # the net force alone is zero


def test_too_small_or_too_loose_stiffness_rows_fail():
    state = make_state(subdivisions=1)
    with pytest.raises(AssertionError, match=r"row of vertex \d+ is .* less than half the Hessian's block row sum"):
        check_stiffness_rows(make_plugin(variant(share=0.5), state), state)
    with pytest.raises(AssertionError, match="do not bound the highest frequency"):
        check_stiffness_rows(make_plugin(variant(share=0.5), state), state, per_vertex=False)
    with pytest.raises(AssertionError, match="valid but loose"):
        check_stiffness_rows(make_plugin(variant(share=10.0), state), state)
    check_stiffness_rows(make_plugin(variant(share=10.0), state), state, tight=None)


# --- the stiffness-row convention of a one-ended spring ---------------------------------------
@pytest.mark.parametrize("r", [0.0, 0.5, 3.0])  # zero rest length, stretched (d ~ 1 mm), compressed (1 - r/d ~ -2)
def test_an_anchored_spring_adds_half_its_block_norm_and_the_bound_is_then_exact(r):
    state = tethered_state()
    plugin = make_plugin(Tether, state, r=r)
    check_force_is_gradient(plugin, state)
    true, bound = check_stiffness_rows(plugin, state)
    assert bound == pytest.approx(true, rel=1e-6)  # Gershgorin is exact for a block-diagonal Hessian
    # rows equal to half the Hessian's block row sums, vertex by vertex
    rows = np.zeros(state.surface.n_vertices)
    plugin.add_stiffness(state, rows)
    np.testing.assert_allclose(2.0 * rows, hessian_row_sums(numeric_hessian(plugin, state)),
                               rtol=1e-6, atol=1e-6 * rows.max())


def test_an_anchored_spring_counted_like_a_two_ended_one_doubles_the_bound():
    state = tethered_state()
    whole = make_plugin(type("Whole", (Tether,), {"share": 1.0}), state, r=0.5)
    true, bound = check_stiffness_rows(whole, state, tight=4.0)  # safe,
    assert bound == pytest.approx(2.0 * true, rel=1e-6)  # but twice the truth: it halves the stable dt's margin
    quarter = make_plugin(type("Quarter", (Tether,), {"share": 0.25}), state, r=0.5)
    with pytest.raises(AssertionError, match="do not bound the highest frequency"):
        check_stiffness_rows(quarter, state, per_vertex=False)


def test_a_two_ended_spring_adds_its_block_norm_to_both_ends():
    """One edge spring between two vertices of equal mass: the bound is the measured eigenvalue."""
    state = make_state(subdivisions=1, jitter=0.0)
    i, j = state.surface.edges[0]
    state.mass[:] = 1.0

    class One(EdgeSprings):
        def add_force(self, s):
            pull = self.params.k * (s.position[i] - s.position[j])
            s.force[i] -= pull
            s.force[j] += pull

        def add_stiffness(self, s, out):
            out[i] += self.params.k
            out[j] += self.params.k

    plugin = make_plugin(One, state, k=0.7)
    true = largest_mass_normalised_eigenvalue(numeric_hessian(plugin, state), state.mass)
    assert true == pytest.approx(2 * 0.7, rel=1e-6)
    assert check_stiffness_rows(plugin, state)[1] == pytest.approx(true, rel=1e-6)


def test_find_plugin_names_what_is_missing():
    assert find_plugin("elasticity").distribution == "foldframe"
    assert find_plugin("skull", kind="constraint").kind == "constraint"
    with pytest.raises(AssertionError, match="no installed force plugin 'nope' .*known: .*elasticity"):
        find_plugin("nope")


def test_forces_of_returns_a_copy_of_the_added_force():
    state = make_state(subdivisions=1)
    plugin = make_plugin(EdgeSprings, state)
    f = forces_of(plugin, state)
    state.force[:] = 0.0
    assert np.abs(f).max() > 0.0
