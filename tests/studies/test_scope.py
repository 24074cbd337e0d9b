"""`foldframe bench --scope` (foldframe.studies.scope and its three studies): behaviour, not timings.

A component a scene does not need does no work (the skull without a mask looks nothing
up), and the self-intersection constraint's pair work is its near list: empty on the
smooth start, the pinched patch's pairs with a patch, whose count follows the patch's
vertices and not the mesh's.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.studies import self_intersection_scaling as patch
from foldframe.studies.idle_components import COMPONENT_CASES, run_component_costs
from foldframe.studies.near_list_run import run_whole_run_cost
from foldframe.studies.scope import format_scope_bench
from foldframe.studies.self_intersection_scaling import (near_contact_positions, patch_gap_edges,
                                                         run_self_intersection_scaling)
from foldframe.studies.simulations import SI, SI_KEY, build_scope_simulation, plugin_named, scene_without_mask
from foldframe.geometry.intersections import find_self_intersections
from foldframe.io.scenes import builtin_scene
from foldframe.core.state import State
from foldframe.core.declarations import setup_plugins


@pytest.fixture(scope="module")
def scenes():
    return {sub: builtin_scene("fetal22", subdivisions=sub) for sub in (3, 4)}


def _forbid(monkeypatch, module, *names: str) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("a mask look-up was made")

    for name in names:
        monkeypatch.setattr(module, name, refuse)


# --------------------------------------------------------------------------
# (a) a component with nothing to do
# --------------------------------------------------------------------------


def test_skull_none_without_a_mask_looks_nothing_up_and_moves_nothing(scenes, monkeypatch):
    from foldframe_plugins import skull

    sim = build_scope_simulation(3, {"skull": {"mode": "none"}}, mask=False, scene=scenes[3])
    assert sim.scene.mask is None and sim.scene.surface is scenes[3].surface
    plugin = plugin_named(sim, "skull")
    _forbid(monkeypatch, skull, "restrict_to_free_kernel", "lookup_labels")
    state = sim.state
    x_old = state.position.copy()
    x_new = x_old + 5.0  # 5 mm in every axis: through the skull, were there one
    proposed = x_new.copy()
    state.restricted[:] = False
    assert plugin.restrict(state, x_old, x_new) == 0
    assert np.array_equal(x_new, proposed)
    assert not state.restricted.any()
    for _ in range(3):
        sim.step()  # whole steps too: no look-up anywhere


def test_skull_none_with_the_default_mask_still_looks_up_the_inner_tissue(scenes, monkeypatch):
    """The contrast that makes the test above able to fail: with a mask, mode none still blocks
    the ventricles and deep grey matter, so it calls the look-up kernel every step."""
    from foldframe_plugins import skull

    sim = build_scope_simulation(3, {"skull": {"mode": "none"}}, scene=scenes[3])
    plugin = plugin_named(sim, "skull")
    _forbid(monkeypatch, skull, "restrict_to_free_kernel")
    x_old = sim.state.position.copy()
    with pytest.raises(AssertionError, match="look-up"):
        plugin.restrict(sim.state, x_old, x_old.copy())


def test_scene_without_mask_keeps_surface_and_regions(scenes):
    scene = scenes[3]
    bare = scene_without_mask(scene)
    assert bare.mask is None and scene.mask is not None
    assert bare.surface is scene.surface and bare.regions.keys() == scene.regions.keys()


def test_component_costs_on_a_small_mesh_have_one_row_per_case():
    result = run_component_costs(n_steps=4, subdivisions=3, direct_calls=5)
    assert [row["name"] for row in result["rows"]] == list(COMPONENT_CASES)
    base = result["base_ms_per_step"]
    for row in result["rows"]:
        assert row["extra_ms"] == pytest.approx(row["ms_per_step"] - base, abs=2e-4)
        assert row["component_us_median"] > 0 and row["direct_us_median"] > 0
    rebuilds = {row["name"]: row["rebuilds"] for row in result["rows"]}
    assert rebuilds["skull static, default mask"] is None  # no near list
    assert rebuilds["self-intersection, smooth start"] == 0  # 4 steps stay within skin / 2


# --------------------------------------------------------------------------
# (b) the near-contact patch and the near list
# --------------------------------------------------------------------------


def _plugin_on(scene, positions):
    from foldframe.core.registry import discover

    cls = discover().constraint(SI).cls
    plugin = cls(cls.Params())
    setup_plugins(State.initial(scene, positions=positions), [plugin])
    return plugin


def test_the_pinch_changes_only_z_inside_the_disc_and_its_blend(scenes):
    x = scenes[4].surface.vertices
    y = near_contact_positions(x, gap_mm=0.5, radius_mm=3.0)
    r = np.hypot(x[:, 0] - patch.PATCH_CENTRE_MM[0], x[:, 1] - patch.PATCH_CENTRE_MM[1])
    assert np.array_equal(y[:, :2], x[:, :2])
    assert np.array_equal(np.sign(y[:, 2]), np.sign(x[:, 2]))
    assert np.allclose(np.abs(y[r <= 3.0, 2]), 0.25)
    far = r >= 3.0 + patch.PATCH_BLEND_MM
    assert np.array_equal(y[far], x[far])
    assert len(find_self_intersections(y, scenes[4].surface.faces)) == 0


def test_near_pairs_are_none_on_the_smooth_start_and_follow_the_patch(scenes):
    """Near pairs: 0 on the smooth start; with a patch, all on it, none closer than min_separation.

    A patch of fixed radius in edge lengths holds the same number of vertices at every
    subdivision, so its pair count may differ between meshes only by how the two sheets'
    triangulations overlap and by the rim where they converge (measured 2,123 and 1,372 pairs
    at 642 and 2,562 vertices): within a factor 2.  A patch of fixed radius in mm holds about
    4 times the vertices per subdivision, and its count follows (141 and 552): between 2x and 8x.
    """
    gap = patch_gap_edges()
    assert 0.1 < gap < 0.4  # between min_separation and the list distance at the defaults
    counts = {}
    for sub, scene in scenes.items():
        x = scene.surface.vertices
        h = scene.surface.mean_edge_length(x)
        assert _plugin_on(scene, None).n_near_pairs == 0
        for kind, radius in (("edges", 2.5 * h), ("mm", 3.0)):
            plugin = _plugin_on(scene, near_contact_positions(x, gap * h, radius))
            assert plugin.n_near_pairs > 0 and plugin.n_close_start_pairs == 0
            listed = np.unique(plugin._quads)
            r = np.hypot(x[listed, 0] - patch.PATCH_CENTRE_MM[0], x[listed, 1] - patch.PATCH_CENTRE_MM[1])
            # every listed pair lies on the patch: a corner of a listed element at most an edge beyond it
            assert r.max() < radius + patch.PATCH_BLEND_MM + h
            counts[kind, sub] = plugin.n_near_pairs
    assert 0.5 <= counts["edges", 4] / counts["edges", 3] <= 2.0
    assert 2.0 <= counts["mm", 4] / counts["mm", 3] <= 8.0


def test_a_step_measures_the_listed_pairs_and_no_others(scenes):
    scene = scenes[4]
    x = scene.surface.vertices
    h = scene.surface.mean_edge_length(x)
    patched = build_scope_simulation(4, {SI: {}}, positions=near_contact_positions(x, patch_gap_edges() * h, 3.0),
                                     scene=scene)
    smooth = build_scope_simulation(4, {SI: {}}, scene=scene)
    for sim, expect_pairs in ((patched, True), (smooth, False)):
        plugin = plugin_named(sim, SI)
        assert (plugin.n_near_pairs > 0) == expect_pairs
        for _ in range(5):
            tests, rounds = plugin.n_pair_tests, plugin.n_rounds
            sim.step()
            assert plugin.n_rounds == rounds  # nothing presses in the first steps
            assert plugin.n_pair_tests - tests == plugin.n_near_pairs  # one measurement per listed pair
        assert plugin.n_rebuilds == 1


def test_scaling_rows_on_small_meshes():
    result = run_self_intersection_scaling((3,), n_steps=4)
    rows = {row["situation"]: row for row in result["rows"]}
    assert set(rows) == {"smooth start", "patch r = 3 mm", "patch r = 2.5 h"}
    assert rows["smooth start"]["near_pairs"] == 0 and rows["smooth start"]["idle_tests_per_step"] == 0
    for label in ("patch r = 3 mm", "patch r = 2.5 h"):
        row = rows[label]
        assert row["near_pairs"] > 0 and row["idle_tests_per_step"] == row["near_pairs"]
        assert row["near_us"] == pytest.approx(row["us_idle"] - rows["smooth start"]["us_idle"], abs=0.02)
    for row in rows.values():
        assert row["idle_steps"] + row["affine_steps"] + row["pressing_steps"] + row["rebuilds"] == 4


def test_whole_run_counts_rebuilds_and_shares():
    result = run_whole_run_cost(subdivisions=3, n_steps=30)
    assert result["n_vertices"] == 642 and result["n_steps"] == 30
    assert result["rebuilds"] == len(result["rebuild_steps"]) == 0  # 30 steps stay within skin / 2
    assert result["near_pairs_end"] == 0 and result["pair_tests"] == 0
    assert {SI_KEY, "constraint:skull", "force:pass:edges[elasticity+logistic-growth+damping]+hinges[bending+logistic-growth+damping]"} <= set(result["components"])
    assert 0.0 < result["self_intersection_share"] < 1.0
    text = format_scope_bench({"whole_run": result})
    assert text.startswith("(c) whole paper model") and "near-list rebuilds: 0" in text


# --------------------------------------------------------------------------
# the tables
# --------------------------------------------------------------------------


def test_format_scope_bench_prints_both_tables():
    result = {
        "components": {"n_vertices": 10242, "n_steps": 300, "base_ms_per_step": 1.5, "rows": [
            {"name": "skull none, no mask", "ms_per_step": 1.501, "extra_ms": 0.001, "extra_fraction": 0.0007,
             "component_us_median": 1.9, "component_us_mean": 2.1, "direct_us_median": 0.6, "rebuilds": None},
            {"name": "self-intersection, smooth start", "ms_per_step": 1.6, "extra_ms": 0.1, "extra_fraction": 0.0667,
             "component_us_median": 76.0, "component_us_mean": 392.2, "direct_us_median": 70.0, "rebuilds": 2}]},
        "self_intersection": {"n_steps": 400, "gap_edges": 0.25, "rows": [
            {"n_vertices": 2562, "situation": "smooth start", "near_pairs": 0, "idle_steps": 400, "us_idle": 28.0,
             "ns_per_vertex": 10.93, "idle_tests_per_step": 0.0, "affine_steps": 0, "us_affine": None,
             "pressing_steps": 0, "us_pressing": None, "rounds_per_pressing_step": None, "rebuilds": 0,
             "us_per_vertex_rebuild": None, "us_mean": 30.1},
            {"n_vertices": 2562, "situation": "patch r = 3 mm", "near_pairs": 552, "idle_steps": 341, "us_idle": 66.1,
             "ns_per_vertex": 25.8, "idle_tests_per_step": 552.0, "near_us": 38.1, "ns_per_near_pair": 69.0,
             "affine_steps": 58, "us_affine": 258.5, "pressing_steps": 0, "us_pressing": None,
             "rounds_per_pressing_step": None, "rebuilds": 1, "us_per_vertex_rebuild": 3.88, "us_mean": 129.5}]},
        "machine": {"cpu_count": 2, "python": "3.11.7", "load_average_1min": 1.8}, "wall_s": 30.0}
    text = format_scope_bench(result)
    lines = text.splitlines()
    assert lines[0].startswith("(a) idle components: default scene, 10242 vertices, medians of 300 steps")
    assert any(line.strip().startswith("skull none, no mask") and "+0.001" in line and "0.60" in line
               for line in lines)
    row = next(line for line in lines if "patch r = 3 mm" in line)
    assert row.split()[:6] == ["2562", "patch", "r", "=", "3", "mm"]
    assert "69.0" in row and "3.88" in row and "129.5" in row
    assert "load average 1.8" in lines[-1] and "30.0 s" in lines[-1]
    only_b = format_scope_bench({"self_intersection": result["self_intersection"]})
    assert only_b.startswith("(b) self-intersection restrict") and "(a)" not in only_b
