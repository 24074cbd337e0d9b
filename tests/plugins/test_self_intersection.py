"""The `self-intersection` constraint on hard cases: zero intersections at every step.

Each case runs a tiny driver loop (the real integrator lives elsewhere): per step
``x_new = x_old + proposed move``, ``restrict(state, x_old, x_new)``, then the exact
checker (:func:`foldframe.geometry.intersections.find_self_intersections`) must find nothing
and the kept gap must hold; then ``x_old = x_new``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import pydantic
import pytest
import trimesh

from foldframe.errors import ConstraintError
from foldframe.geometry.intersections import find_self_intersections
from foldframe.core.registry import PluginRegistry
from foldframe.core.scene import Scene
from foldframe.geometry.near_pairs import near_pairs
from foldframe.core.state import State
from foldframe.core.surface import Surface
from foldframe_plugins import self_intersection
from foldframe_plugins.self_intersection import SelfIntersection, SelfIntersectionParams
from foldframe.core.declarations import setup_plugins

try:  # the IPC toolkit, a second judge that also sees crossings between triangles sharing a vertex
    import ipctk
except ImportError:  # pragma: no cover - ipctk is a test-only extra
    ipctk = None

Move = Callable[[np.ndarray, int], np.ndarray]


def ipctk_crosses(x: np.ndarray, surface: Surface) -> bool:
    if ipctk is None:
        return False
    mesh = ipctk.CollisionMesh(np.asfortranarray(x), np.asfortranarray(surface.edges.astype(np.int32)),
                               np.asfortranarray(surface.faces.astype(np.int32)))
    return bool(ipctk.has_intersections(mesh, np.asfortranarray(x)))


def icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.creation.icosphere(subdivisions)
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def make_state(vertices: np.ndarray, faces: np.ndarray) -> State:
    return State.initial(Scene(surface=Surface.from_arrays(vertices, faces)))


def make_plugin(state: State, **params) -> SelfIntersection:
    plugin = SelfIntersection(SelfIntersectionParams(**params))
    setup_plugins(state, [plugin])
    return plugin


def gap_violations(plugin: SelfIntersection, state: State, x: np.ndarray) -> int:
    """Pairs on disjoint triangles closer than min_separation that were not already close at setup."""
    s = state.surface
    near = near_pairs(x, s.faces, s.edges, s.edge_faces, plugin._vf_ptr, plugin._vf_idx,
                      plugin.min_distance * (1.0 - 1e-9))
    if plugin.n_close_start_pairs == 0:
        return near.n_pairs
    vt_keys = near.vt[:, 0] * s.n_faces + near.vt[:, 1]
    ee_keys = near.ee[:, 0] * s.n_edges + near.ee[:, 1]
    return int((~np.isin(vt_keys, plugin._close_vt_keys)).sum() + (~np.isin(ee_keys, plugin._close_ee_keys)).sum())


def drive(plugin: SelfIntersection, state: State, move: Move, n_steps: int) -> dict[str, int]:
    """Run ``n_steps`` of proposed moves through ``restrict``; check every step; return counts."""
    x_old = state.position
    restricted = 0
    for step in range(n_steps):
        x_new = x_old + move(x_old, step)
        state.restricted[:] = False
        n = plugin.restrict(state, x_old, x_new)
        assert n == int(state.restricted.sum())
        pairs = find_self_intersections(x_new, state.surface.faces)
        assert len(pairs) == 0, f"step {step}: triangles {pairs[0].tolist()} intersect"
        assert gap_violations(plugin, state, x_new) == 0, f"step {step}: gap not kept"
        if step % 20 == 19 or step == n_steps - 1:
            assert not ipctk_crosses(x_new, state.surface), f"step {step}: ipctk finds a crossing"
        restricted += n
        x_old[:] = x_new
    return {"restricted": restricted}


def unconstrained_crossings(state: State, move: Move, n_steps: int) -> int:
    x = state.position.copy()
    for step in range(n_steps):
        x = x + move(x, step)
    return len(find_self_intersections(x, state.surface.faces))


# --------------------------------------------------------------------------
# hard cases
# --------------------------------------------------------------------------


def test_two_sheets_of_a_flattened_sphere_driven_into_each_other():
    v, f = icosphere(3)
    state = make_state(v * [1.0, 1.0, 0.15], f)
    plugin = make_plugin(state)
    h = plugin.edge_length

    def squeeze(x: np.ndarray, step: int) -> np.ndarray:  # 6x the per-step cap, towards z = 0
        return np.where(x[:, 2:] > 0, -1.0, 1.0) * np.array([0.0, 0.0, 0.3 * h])

    assert unconstrained_crossings(make_state(v * [1.0, 1.0, 0.15], f), squeeze, 10) > 0
    counts = drive(plugin, state, squeeze, 80)
    assert counts["restricted"] > 0
    centre = np.linalg.norm(state.position[:, :2], axis=1) < 0.5
    top, bottom = centre & (v[:, 2] > 0), centre & (v[:, 2] < 0)
    # the sheets closed to within a few gaps of each other, and no closer than the gap
    gap = state.position[top, 2].min() - state.position[bottom, 2].max()
    assert plugin.min_distance * 0.99 < gap < 4.0 * plugin.min_distance


def grooved_sphere(subdivisions: int, depth: float = 0.6, width: float = 0.12) -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere with a deep, narrow groove around the great circle x = 0 (a radial graph: clean)."""
    v, f = icosphere(subdivisions)
    radius = 1.0 - depth * np.exp(-(v[:, 0] / width) ** 2)
    return v * radius[:, None], f


def test_deep_narrow_fold_closing():
    v, f = grooved_sphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    assert len(find_self_intersections(v, f)) == 0

    def close_the_groove(x: np.ndarray, step: int) -> np.ndarray:
        push = 0.25 * h * np.exp(-(x[:, 0] / 0.3) ** 2)
        return np.stack([-np.sign(x[:, 0]) * push, np.zeros(len(x)), np.zeros(len(x))], axis=1)

    assert unconstrained_crossings(make_state(v, f), close_the_groove, 30) > 0
    counts = drive(plugin, state, close_the_groove, 60)
    assert counts["restricted"] > 0
    s = state.surface
    closed = near_pairs(state.position, s.faces, s.edges, s.edge_faces, plugin._vf_ptr, plugin._vf_idx,
                        1.5 * plugin.min_distance)
    assert closed.n_pairs > 100  # the walls are in contact along the groove


def test_fast_random_crumpling_motion():
    v, f = icosphere(3)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    rng = np.random.default_rng(2)

    def crumple(x: np.ndarray, step: int) -> np.ndarray:
        # large random kicks plus a squash towards the centre: the mesh tangles quickly
        return rng.normal(0.0, 0.5 * h, x.shape) - 0.05 * h * x / np.linalg.norm(x, axis=1, keepdims=True)

    rng_free = np.random.default_rng(2)
    free = lambda x, step: rng_free.normal(0.0, 0.5 * h, x.shape)  # noqa: E731
    assert unconstrained_crossings(make_state(v, f), free, 3) > 0
    counts = drive(plugin, state, crumple, 120)
    assert counts["restricted"] > 0
    assert plugin.n_rounds > 0 and plugin.n_near_pairs > 0


def sliver_sphere() -> tuple[np.ndarray, np.ndarray, int, int]:
    """An icosphere with needle slivers (edges shortened to 2%) and cap slivers (apex near its base)."""
    v, f = icosphere(3)
    x = v.copy()
    surface = Surface.from_arrays(v, f)
    rng = np.random.default_rng(4)
    used = np.zeros(len(v), dtype=bool)
    needles = caps = 0
    for e in rng.permutation(surface.n_edges)[:120]:
        a, b = surface.edges[e]
        p, q = surface.hinges[e]
        if used[[a, b, p, q]].any():
            continue
        used[[a, b, p, q]] = True
        if needles <= caps:
            x[a] = x[b] + 0.02 * (x[a] - x[b])
            needles += 1
        else:
            mid = 0.5 * (x[a] + x[b])
            x[p] = mid + 0.03 * (x[p] - mid)
            caps += 1
    return x, f, needles, caps


def test_mesh_with_sliver_triangles():
    x, f, needles, caps = sliver_sphere()
    state = make_state(x, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    assert needles > 5 and caps > 5
    assert plugin.n_close_start_pairs > 0  # needles put vertices within 2% of an edge of other triangles
    assert plugin._limit.min() < 0.5 * plugin._limit.max()
    rng = np.random.default_rng(9)

    def squash_and_shake(p: np.ndarray, step: int) -> np.ndarray:
        down = np.where(p[:, 2:] > 0, -1.0, 1.0) * np.array([0.0, 0.0, 0.2 * h])
        return down + rng.normal(0.0, 0.1 * h, p.shape)

    counts = drive(plugin, state, squash_and_shake, 100)
    assert counts["restricted"] > 0


# --------------------------------------------------------------------------
# cost, registry, refusal, parameters
# --------------------------------------------------------------------------


def test_a_step_with_nothing_near_tests_no_pairs():
    v, f = icosphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    rng = np.random.default_rng(0)
    x_old = state.position
    for _ in range(20):
        x_new = x_old + rng.normal(0.0, 0.005 * h, x_old.shape)
        proposed = x_new.copy()
        assert plugin.restrict(state, x_old, x_new) == 0
        assert np.array_equal(x_new, proposed)
        x_old[:] = x_new
    assert plugin.n_near_pairs == 0
    assert plugin.n_pair_tests == 0
    assert plugin.n_rebuilds == 1  # the build at setup; 20 small steps stay within skin / 2


def test_uniform_growth_keeps_the_near_list():
    """Growth drifts every vertex far from the list's reference but brings nothing closer."""
    v, f = icosphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    rng = np.random.default_rng(3)
    grow = lambda x, step: 0.001 * x + rng.normal(0.0, 0.002 * h, x.shape)  # noqa: E731
    drive(plugin, state, grow, 300)
    assert np.linalg.norm(state.position - v, axis=1).min() > 5 * plugin.skin_distance
    assert plugin.n_rebuilds == 1 and plugin.n_pair_tests == 0


def test_the_plugin_is_found_through_the_registry():
    registry = PluginRegistry()
    registry.add_module(self_intersection)
    info = registry.constraint("self-intersection")
    assert info.cls is SelfIntersection
    assert info.kind == "constraint"


def test_a_start_that_intersects_is_refused_with_the_first_pair():
    v, f = icosphere(3)
    squashed = v.copy()
    squashed[squashed[:, 2] > 0.2, 2] -= 1.6
    state = make_state(squashed, f)
    plugin = SelfIntersection(SelfIntersectionParams())
    message = plugin.check(state, state.position)
    first = find_self_intersections(squashed, state.surface.faces)[0]
    assert message is not None and f"triangles {first[0]} " in message and "\n" not in message
    with pytest.raises(ConstraintError, match=f"triangles {first[0]} .* and {first[1]} "):
        setup_plugins(state, [plugin])
    assert plugin.check(make_state(v, f), v) is None


def test_parameters_have_units_and_are_checked():
    from foldframe.core.plugin_api import param_units

    assert param_units(SelfIntersectionParams, "min_separation") == "edge lengths"
    assert param_units(SelfIntersectionParams, "skin") == "edge lengths"
    with pytest.raises(pydantic.ValidationError, match="skin"):
        SelfIntersectionParams(min_separation=0.5, skin=0.1)
    with pytest.raises(pydantic.ValidationError):
        SelfIntersectionParams(max_move=0.5)  # 1/2 would let two parts meet within one step
    with pytest.raises(pydantic.ValidationError):
        SelfIntersectionParams(gap=1.0)


# --------------------------------------------------------------------------
# the `contact` force reuses the same near-pair search
# --------------------------------------------------------------------------


def squeezed_sheets() -> State:
    """A flattened sphere whose top and bottom sheets are within a fraction of an edge length."""
    v, f = icosphere(3)
    state = make_state(v * [1.0, 1.0, 0.15], f)
    h = state.surface.mean_edge_length()
    x = state.position
    x[:, 2] = np.sign(x[:, 2]) * np.minimum(np.abs(x[:, 2]), 0.1 * h)
    return state


def test_contact_pushes_the_sheets_apart_and_conserves_momentum():
    from foldframe_plugins.contact import Contact, ContactParams

    state = squeezed_sheets()
    contact = Contact(ContactParams())
    setup_plugins(state, [contact])
    state.force[:] = 0.0
    contact.add_force(state)
    assert contact.n_contacts > 100
    assert np.allclose(state.force.sum(axis=0), 0.0, atol=1e-12 * np.abs(state.force).sum())
    top = state.position[:, 2] > 0
    assert state.force[top, 2].sum() > 0 and state.force[~top, 2].sum() < 0
    stiffness = np.zeros(state.surface.n_vertices)
    contact.add_stiffness(state, stiffness)
    assert (stiffness >= 0).all() and stiffness.max() >= 2.0 * contact.params.stiffness


def test_contact_force_is_minus_the_energy_gradient():
    from foldframe_plugins.contact import Contact, ContactParams

    state = squeezed_sheets()
    contact = Contact(ContactParams(stiffness=3.0))
    setup_plugins(state, [contact])
    state.force[:] = 0.0
    contact.add_force(state)
    force = state.force.copy()
    rng = np.random.default_rng(1)
    eps = 1e-7 * contact.contact_distance
    for v in rng.choice(np.flatnonzero(np.abs(force).sum(axis=1) > 0), 5, replace=False):
        for axis in range(3):
            state.position[v, axis] += eps
            e_plus = contact.energy(state)
            state.position[v, axis] -= 2 * eps
            e_minus = contact.energy(state)
            state.position[v, axis] += eps
            assert -(e_plus - e_minus) / (2 * eps) == pytest.approx(force[v, axis], rel=1e-4, abs=1e-9)


def test_contact_costs_nothing_where_nothing_is_near_and_is_registered():
    from foldframe_plugins import contact as contact_module
    from foldframe_plugins.contact import Contact, ContactParams

    v, f = icosphere(3)
    state = make_state(v, f)
    contact = Contact(ContactParams())
    setup_plugins(state, [contact])
    contact.add_force(state)
    assert contact.n_near_pairs == 0 and not state.force.any()
    registry = PluginRegistry()
    registry.add_module(contact_module)
    assert registry.force("contact").cls is Contact


# --------------------------------------------------------------------------
# local near-list updates
# --------------------------------------------------------------------------


def list_keys(plugin: SelfIntersection) -> tuple[set, set]:
    """The plugin's near list as sets of (vertex, face) and (edge, edge) pairs."""
    return set(map(tuple, plugin._vt.tolist())), set(map(tuple, plugin._ee.tolist()))


def rebuild_keys(plugin: SelfIntersection) -> tuple[set, set]:
    """What a whole rebuild at the plugin's reference positions lists."""
    near = plugin.reference_near_pairs()
    return set(map(tuple, near.vt.tolist())), set(map(tuple, near.ee.tolist()))


def test_a_local_drift_updates_the_list_locally():
    """A bump rising near one pole (non-affine, 5% of the vertices) on a growing sphere."""
    v, f = icosphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    bump = np.clip((v[:, 0] - 0.9) / 0.1, 0.0, 1.0)
    assert 0 < (bump > 0).mean() < 0.1

    def grow_and_bump(x: np.ndarray, step: int) -> np.ndarray:
        return 0.001 * x + 0.01 * h * bump[:, None] * v

    drive(plugin, state, grow_and_bump, 150)
    assert plugin.n_rebuilds == 1 and plugin.stats["full_rebuilds"] == 1
    assert plugin.n_local_updates >= 2 and plugin.stats["local_updates"] == plugin.n_local_updates
    assert 0 < plugin.stats["local_vertices"] < 0.2 * len(v) * plugin.n_local_updates
    assert list_keys(plugin) == rebuild_keys(plugin)


def pinched_disc(vertices: np.ndarray, gap: float, radius: float, blend: float) -> np.ndarray:
    """Sheets of a flattened sphere pinched to ``gap`` within ``radius`` of the z axis (smoothstep blend)."""
    x = vertices.copy()
    t = np.clip((np.hypot(x[:, 0], x[:, 1]) - radius) / blend, 0.0, 1.0)
    w = 1.0 - t * t * (3.0 - 2.0 * t)
    x[:, 2] = (1.0 - w) * x[:, 2] + w * np.sign(x[:, 2]) * 0.5 * gap
    return x


def test_a_local_update_lists_what_a_rebuild_would():
    """Near pairs across a pinched disc; the sheets slide past each other there (non-affine), so
    the pairs holding drifted vertices change; after every local update the list is, pair for pair,
    what a whole rebuild at the same (reference) positions gives."""
    v, f = icosphere(4)
    flat = v * [1.0, 1.0, 0.3]
    h0 = Surface.from_arrays(flat, f).mean_edge_length()
    x0 = pinched_disc(flat, 0.25 * h0, 0.25, 0.25)
    state = make_state(x0, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    assert plugin.n_near_pairs > 50 and plugin.n_close_start_pairs == 0
    r = np.hypot(x0[:, 0], x0[:, 1])
    slide = (np.sign(x0[:, 2]) * np.clip(1.0 - r / 0.35, 0.0, 1.0))[:, None] * np.array([1.0, 0.0, 0.0])

    def grow_and_slide(x: np.ndarray, step: int) -> np.ndarray:
        return 0.0005 * x + 0.01 * h * slide

    x_old = state.position
    checked = touched = 0
    for step in range(120):
        x_new = x_old + grow_and_slide(x_old, step)
        before = plugin.n_local_updates
        old_pairs = list_keys(plugin)
        plugin.restrict(state, x_old, x_new)
        assert len(find_self_intersections(x_new, f)) == 0
        if plugin.n_local_updates > before:
            assert list_keys(plugin) == rebuild_keys(plugin), f"step {step}"
            checked += 1
            touched += list_keys(plugin) != old_pairs
        x_old[:] = x_new
    assert plugin.n_rebuilds == 1
    assert checked >= 2 and touched >= 1
    assert plugin.n_near_pairs > 50


def test_a_closing_fold_stays_clean_with_local_updates():
    """One side of a narrow groove pushed shut onto the other at 5x the step cap while the sphere
    grows: the drift is local, so the list is updated locally, and nothing ever crosses."""
    v, f = grooved_sphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    push = (0.25 * h * np.exp(-((v[:, 0] - 0.06) / 0.06) ** 2) * np.exp(-(v[:, 1] / 0.3) ** 2)
            * (v[:, 2] > 0))

    def grow_and_close(x: np.ndarray, step: int) -> np.ndarray:
        move = 0.0005 * x
        move[:, 0] -= push
        return move

    assert unconstrained_crossings(make_state(v, f), grow_and_close, 40) > 0
    counts = drive(plugin, state, grow_and_close, 80)
    assert counts["restricted"] > 0 and plugin.n_rounds > 0
    assert plugin.n_local_updates >= 2
    assert plugin.n_local_updates > plugin.n_rebuilds - 1
    assert list_keys(plugin) == rebuild_keys(plugin)


def test_the_cap_over_two_threads_is_bitwise_the_serial_cap():
    import numba

    from foldframe_plugins._self_intersection_kernels import cap_moves_kernel, cap_moves_parallel_kernel

    v, f = icosphere(3)
    state = make_state(v, f)
    plugin = make_plugin(state)
    x_old = state.position.copy()
    x_new = x_old + 2.0 * plugin.edge_length * np.random.default_rng(5).normal(size=x_old.shape)
    results = []
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        for cap in (cap_moves_kernel, cap_moves_parallel_kernel):
            out, restricted, changed = x_new.copy(), np.zeros(len(v), dtype=bool), np.zeros(len(v), dtype=np.int64)
            n, drift2 = cap(x_old, out, plugin._limit, plugin._image, plugin._cy, plugin._allowed2, restricted,
                            changed, 7)
            results.append((n, drift2, out, restricted, changed))
    finally:
        numba.set_num_threads(1)
    (n1, d1, o1, r1, c1), (n2, d2, o2, r2, c2) = results
    assert n1 == n2 > 0 and d1 == d2
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(c1, c2)


def test_the_drift_each_step_measures_is_the_offset_from_the_cached_maps_image():
    """The per-step drift reads the reference's image cached with the map: after affine refits
    and local updates it is still the largest offset of x_old or x_new from ``cy + a (x_ref - cr)``,
    measured against each vertex's own allowed offset."""
    from foldframe_plugins._self_intersection_kernels import cap_moves_kernel

    v, f = icosphere(4)
    state = make_state(v, f)
    plugin = make_plugin(state)
    h = plugin.edge_length
    bump = np.clip((v[:, 0] - 0.9) / 0.1, 0.0, 1.0)
    drive(plugin, state, lambda x, step: 0.001 * x + 0.01 * h * bump[:, None] * v, 60)
    assert plugin.stats["affine_fits"] > 0 and plugin.n_local_updates > 0
    x_old = state.position.copy()
    x_new = x_old + 0.2 * h * np.random.default_rng(0).normal(size=x_old.shape)
    image = plugin._cy + (plugin._x_ref - plugin._cr) @ plugin._a.T
    offset2 = np.maximum(*(((x - image) ** 2).sum(axis=1) for x in (x_old, x_new)))
    expected = (offset2 - plugin._allowed2).max()
    assert expected > 0.0
    _, excess = cap_moves_kernel(x_old, x_new, np.full(len(v), np.inf), plugin._image, plugin._cy, plugin._allowed2,
                                 np.zeros(len(v), dtype=bool), np.zeros(len(v), dtype=np.int64), -1)
    assert excess == pytest.approx(expected, rel=1e-9, abs=1e-24)


def clearance_holds(plugin: SelfIntersection) -> bool:
    """Every vertex's clearance is at most the reference distance of every pair off the list holding it."""
    s = plugin._faces, plugin._edges
    near = near_pairs(plugin._x_ref, plugin._faces, plugin._edges, plugin._edge_faces, plugin._vf_ptr,
                      plugin._vf_idx, plugin.clearance_distance)
    listed_vt, listed_ee = list_keys(plugin)
    for (v, t), d in zip(near.vt.tolist(), near.vt_distance):
        if (v, t) not in listed_vt and plugin._clearance[[v, *s[0][t]]].max() > d:
            return False
    for (a, b), d in zip(near.ee.tolist(), near.ee_distance):
        if (a, b) not in listed_ee and plugin._clearance[[*s[1][a], *s[1][b]]].max() > d:
            return False
    return True


def test_a_vertex_crossing_its_clearance_fast_is_caught():
    """Nothing is near on a flattened sphere (empty list, each vertex's clearance from its own
    neighbourhood); one vertex of the top sheet is driven through the gap at 5x the step cap.
    Its drift crosses its clearance within a few steps: the list is updated (not rebuilt), the
    vertex is held at the gap above the bottom sheet, and nothing crosses; clearances stay lower
    bounds of the distances off the list, and the list is what a rebuild would give."""
    v, f = icosphere(2)
    flat = v * [1.0, 1.0, 0.5]
    state = make_state(flat, f)
    plugin = make_plugin(state)
    assert plugin.n_near_pairs == 0
    assert (plugin._clearance >= plugin.list_distance).all() and (plugin._clearance < plugin.clearance_distance).any()
    top = int(np.argmin(np.hypot(flat[:, 0], flat[:, 1]) - flat[:, 2]))
    cap = plugin._limit[top]
    drive_down = np.zeros_like(flat)
    drive_down[top, 2] = -5.0 * cap
    steps_to_cross = int(np.ceil((flat[top, 2] + 0.5) / cap))
    counts = drive(plugin, state, lambda x, step: drive_down, steps_to_cross + 20)
    assert counts["restricted"] > 0 and plugin.n_rounds > 0
    assert plugin.n_rebuilds == 1 and plugin.n_local_updates >= 2
    assert plugin.n_near_pairs > 0
    x = state.position
    bottom = f[(flat[f, 2] < -0.2).all(axis=1)]
    closest = trimesh.triangles.closest_point(x[bottom], np.repeat(x[top][None], len(bottom), axis=0))
    gap = np.linalg.norm(closest - x[top], axis=1).min()
    assert plugin.min_distance * (1 - 1e-12) <= gap < plugin.min_distance + 2.0 * cap
    assert list_keys(plugin) == rebuild_keys(plugin)
    assert clearance_holds(plugin)
