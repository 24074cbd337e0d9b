"""The skull constraint: static, none and dynamic (eq. 7), on a hand-made voxel mask."""
import numpy as np
import pytest
import trimesh

from foldframe.errors import PluginError
from foldframe.geometry.voxel_mask import BASAL_GANGLIA_THALAMI, SKULL, VoxelMask
from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface
from foldframe_plugins.skull import SkullConstraint, SkullParams
from foldframe.core.declarations import setup_plugins


def sphere_scene(with_mask=True):
    """A 10 mm sphere inside a skull shell beyond 12 mm, with inner tissue inside 4 mm; 1 mm voxels."""
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    surface = Surface.from_arrays(mesh.vertices, mesh.faces)
    if not with_mask:
        return Scene(surface=surface)
    n = 31
    centres = np.arange(n) - 15.0  # voxel centres at -15..15 mm
    gx, gy, gz = np.meshgrid(centres, centres, centres, indexing="ij")
    r = np.sqrt(gx ** 2 + gy ** 2 + gz ** 2)
    labels = np.zeros((n, n, n), dtype=np.uint8)
    labels[r > 12.0] = SKULL
    labels[r < 4.0] = BASAL_GANGLIA_THALAMI
    affine = np.eye(4)
    affine[:3, 3] = -15.0
    return Scene(surface=surface, mask=VoxelMask(labels=labels, affine=affine, source="test-mask"))


def constraint(scene, **params):
    state = State.initial(scene)
    plugin = SkullConstraint(SkullParams(**params))
    setup_plugins(state, [plugin])
    return plugin, state


def push(plugin, state, radius):
    """Propose moving every vertex radially to ``radius`` mm and let the constraint restrict it."""
    x_old = state.position.copy()
    x_new = x_old / np.linalg.norm(x_old, axis=1, keepdims=True) * radius
    state.restricted[:] = False
    moved = plugin.restrict(state, x_old, x_new)
    return x_new, moved


def blocked_at(plugin, state, points):
    from foldframe.geometry.voxel_mask import lookup_labels

    out = np.empty(len(points), dtype=np.uint8)
    lookup_labels(np.ascontiguousarray(points), state.scene.mask.inverse_affine, plugin.blocked, out)
    return out != 0


def test_static_skull_stops_every_vertex_outside_the_intracranial_space():
    plugin, state = constraint(sphere_scene(), mode="static")
    x_new, moved = push(plugin, state, 14.0)
    assert moved == state.surface.n_vertices and state.restricted.all()
    assert (state.scene.mask.lookup(x_new) == 0).all()
    assert np.linalg.norm(x_new, axis=1).max() < 12.6  # no further than the skull's voxels allow


def test_a_move_along_the_skull_is_kept_not_cancelled():
    plugin, state = constraint(sphere_scene(), mode="static")
    state.position[:] *= 11.5 / 10.0   # against the skull
    x_old = state.position.copy()
    tangent = np.cross(x_old, [0.0, 0.0, 1.0])
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    x_new = x_old + 0.3 * tangent + 0.5 * x_old / np.linalg.norm(x_old, axis=1, keepdims=True)
    plugin.restrict(state, x_old, x_new)
    assert (state.scene.mask.lookup(x_new) == 0).all()
    slid = np.einsum("ij,ij->i", x_new - x_old, tangent)
    assert np.median(slid) > 0.15  # the outward part is removed, the tangential part kept


def test_no_skull_lets_the_surface_out_but_inner_tissue_still_holds():
    plugin, state = constraint(sphere_scene(), mode="none")
    x_new, moved = push(plugin, state, 14.0)
    assert moved == 0 and np.allclose(np.linalg.norm(x_new, axis=1), 14.0)
    x_new, moved = push(plugin, state, 2.0)
    assert moved == state.surface.n_vertices
    assert (state.scene.mask.lookup(x_new) == 0).all()


def test_dynamic_skull_opens_a_voxel_after_one_over_lambda_pushes_and_reports_the_volume():
    plugin, state = constraint(sphere_scene(), mode="dynamic", lambda_L=0.25, update_interval=1.0)
    volume0 = plugin.report(state)["intracranial_volume"]
    dt = 0.5
    radii = []
    for update in range(12):
        for _ in range(2):  # two steps of dt = 0.5 per skull update
            x_new, _ = push(plugin, state, 14.0)
            assert not blocked_at(plugin, state, x_new).any()  # never inside a voxel blocking now
            state.position[:] = x_new
            plugin.update(state, dt)
        radii.append(np.linalg.norm(state.position, axis=1).max())
    assert radii[2] < 12.6            # held for the first 1/lambda = 4 updates
    assert radii[-1] > radii[2] + 0.5  # then the skull gives way, layer by layer
    assert plugin.report(state)["intracranial_volume"] > volume0
    level = state.extra["skull_level"]
    assert level.min() <= 0 and (level[state.scene.mask.labels == BASAL_GANGLIA_THALAMI] == 0).all()
    x_new, _ = push(plugin, state, 2.0)  # inner tissue never opens
    assert (state.scene.mask.lookup(x_new) != BASAL_GANGLIA_THALAMI).all()


def test_a_scene_without_a_mask_costs_nothing_in_none_mode_and_is_refused_otherwise():
    plugin, state = constraint(sphere_scene(with_mask=False), mode="none")
    x_new, moved = push(plugin, state, 20.0)
    assert moved == 0 and not plugin.active
    with pytest.raises(PluginError, match="needs a scene with a voxel mask"):
        constraint(sphere_scene(with_mask=False), mode="static")


def test_a_start_inside_the_mask_is_reported_in_one_line():
    plugin, state = constraint(sphere_scene(), mode="static")
    inside = state.position * 1.3
    message = plugin.check(state, inside)
    assert message and "inside a 'skull' voxel of test-mask" in message and "\n" not in message
    assert plugin.check(state, state.position) is None


def test_free_balls_hold_no_blocked_voxel_and_change_no_restriction():
    """A target inside its vertex's free ball skips the look-up: every ball is clear of blocked
    voxels, and small random moves are restricted exactly as by a plugin with no balls yet."""
    plugin, state = constraint(sphere_scene(), mode="static")
    rng = np.random.default_rng(0)
    x = state.position * 0.8  # 8 mm: free balls of one to three voxels, and moves into the skull and tissue
    for _ in range(6):
        x_old = x.copy()
        x_new = x_old + rng.normal(scale=1.5, size=x.shape)
        fresh, fresh_state = constraint(sphere_scene(), mode="static")
        expected = x_new.copy()
        fresh.restrict(fresh_state, x_old, expected)
        state.restricted[:] = False
        plugin.restrict(state, x_old, x_new)
        assert np.array_equal(x_new, expected) and np.array_equal(state.restricted, fresh_state.restricted)
        x = x_new
    radius = np.sqrt(plugin._free_radius2)
    assert (radius > 0).sum() > state.surface.n_vertices // 4  # the balls are there to be tested
    for v in np.flatnonzero(radius > 0):
        u = rng.normal(size=(200, 3))
        u *= (radius[v] * rng.random((200, 1)) ** (1 / 3)) / np.linalg.norm(u, axis=1, keepdims=True)
        assert not blocked_at(plugin, state, plugin._free_centre[v] + u).any()


@pytest.mark.parametrize("mode", ["static", "dynamic"])
def test_over_two_threads_the_skull_restricts_bitwise_as_on_one(mode, monkeypatch):
    import numba

    from foldframe.core import threads

    results = []
    for n_threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
        monkeypatch.setattr(threads, "PARALLEL_MIN_VERTICES", 1)
        numba.set_num_threads(n_threads)
        try:
            plugin, state = constraint(sphere_scene(), mode=mode)
            x = state.position * 0.8
            moved = []
            for seed in range(4):  # the free balls of one step serve the next
                x_old = x.copy()
                x_new = x_old + np.random.default_rng(seed).normal(scale=1.5, size=x.shape)
                state.restricted[:] = False
                moved.append(plugin.restrict(state, x_old, x_new))
                x = x_new
            results.append((x, state.restricted.copy(), moved, state.extra["skull_attempts"].copy()))
        finally:
            numba.set_num_threads(1)
    (x1, r1, m1, a1), (x2, r2, m2, a2) = results
    assert np.array_equal(x1, x2) and np.array_equal(r1, r2) and m1 == m2 and np.array_equal(a1, a2)
    assert sum(m1) > 0  # some targets were in the skull or the tissue


def test_a_vertex_pressed_on_one_voxel_again_moves_as_a_fresh_plugin_moves_it():
    """The direction into the skull is cached per vertex and voxel: pressing the same targets twice,
    and again after a dynamic update opened voxels, restricts exactly as a plugin with no cache."""
    plugin, state = constraint(sphere_scene(), mode="dynamic", lambda_L=1.0, update_interval=1.0)
    x_old = state.position.copy()
    for round_ in range(3):
        radius = 14.0 if round_ == 2 else 13.0  # into the skull shell (at 13 mm it has opened by round 2)
        target = x_old / np.linalg.norm(x_old, axis=1, keepdims=True) * radius
        moved = plugin.restrict(state, x_old, out := target.copy())
        fresh, fresh_state = constraint(sphere_scene(), mode="dynamic", lambda_L=1.0, update_interval=1.0)
        fresh_state.extra["skull_level"][...] = state.extra["skull_level"]
        fresh._refresh_blocked(fresh_state)
        expected = target.copy()
        assert fresh.restrict(fresh_state, x_old, expected) == moved > 0
        assert np.array_equal(out, expected)
        assert (plugin._pressed_voxel >= 0).sum() == moved  # every pressed vertex cached its voxel
        if round_ == 1:
            plugin.update(state, 1.0)  # the pushed skull voxels open: the cache must be cleared
            assert (plugin._pressed_voxel < 0).all()


def test_a_vertex_blocked_at_every_try_stays_as_after_trying_each():
    """Vertices just inside the skull pressed a little into it, with a sideways part, step after step
    from where they were kept: with the mask's affine diagonal, the four tries of a pressed vertex are
    decided from the first and the last (and the voxel it pressed on before needs no look-up); the
    positions are bitwise those of trying each, and most of the vertices stay where they were."""
    plugin, state = constraint(sphere_scene(), mode="static")
    slow, slow_state = constraint(sphere_scene(), mode="static")
    slow._monotone = False  # the tries one by one, as for a rotated mask
    assert plugin._monotone
    direction = state.position / np.linalg.norm(state.position, axis=1, keepdims=True)
    radius = np.full(len(direction), 12.5)
    while (inside := blocked_at(plugin, state, direction * radius[:, None])).any():
        radius[inside] -= 0.01  # just inside the last free voxel towards the skull
    x_old = direction * radius[:, None]
    rng = np.random.default_rng(1)
    stayed = 0
    for _ in range(5):
        push_in = direction * rng.uniform(0.02, 0.6, size=(len(direction), 1))
        x_new = x_old + push_in + rng.normal(scale=0.05, size=x_old.shape)
        fast_out, slow_out = x_new.copy(), x_new.copy()
        state.restricted[:] = slow_state.restricted[:] = False
        assert plugin.restrict(state, x_old, fast_out) == slow.restrict(slow_state, x_old, slow_out) > 0
        assert np.array_equal(fast_out, slow_out) and np.array_equal(state.restricted, slow_state.restricted)
        stayed += int((fast_out == x_old).all(axis=1).sum())
        assert not blocked_at(plugin, state, fast_out).any()
    assert stayed > len(direction)  # the path of every try blocked was taken, about half the time
