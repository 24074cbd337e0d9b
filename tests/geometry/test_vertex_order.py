"""Vertex orders with locality: the same surface, its neighbours numbered close together."""
from __future__ import annotations

import numpy as np
import pytest

from foldframe.core.surface import Surface
from foldframe.errors import FoldframeError
from foldframe.geometry.vertex_order import bandwidth, locality_order, renumbered
from foldframe.io.scenes import builtin_scene


def area(s: Surface) -> float:
    v, f = s.vertices, s.faces
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()


def volume(s: Surface) -> float:  # the orientation is kept: the enclosed volume keeps its sign
    v, f = s.vertices, s.faces
    return np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0


def test_the_rcm_order_is_the_same_surface_with_a_narrow_band():
    surface = builtin_scene("fetal22", subdivisions=4).surface
    perm = locality_order(surface.edges, surface.n_vertices)
    assert np.array_equal(np.sort(perm), np.arange(surface.n_vertices))
    moved = Surface.from_arrays(*renumbered(surface.vertices, surface.faces, perm))  # checked: a closed manifold
    np.testing.assert_array_equal(moved.vertices, surface.vertices[perm])
    assert moved.n_edges == surface.n_edges and moved.n_faces == surface.n_faces
    old_triangles = {tuple(sorted(perm[f])) for f in moved.faces}  # back to the old numbers
    assert old_triangles == {tuple(sorted(f)) for f in surface.faces}
    assert area(moved) == pytest.approx(area(surface), rel=1e-12)
    assert volume(moved) == pytest.approx(volume(surface), rel=1e-12) and volume(moved) > 0
    assert bandwidth(moved.edges) < bandwidth(surface.edges) / 10  # 2,562 vertices: 81 against 2,495 (measured)
    assert np.all(np.diff(moved.faces.min(axis=1)) >= 0)  # faces in vertex order


def test_a_scene_in_the_rcm_order_keeps_its_regions_on_the_same_points():
    built = builtin_scene("fetal22", subdivisions=4)
    rcm = builtin_scene("fetal22", subdivisions=4, vertex_order="rcm")
    perm = locality_order(built.surface.edges, built.surface.n_vertices)
    np.testing.assert_array_equal(rcm.surface.vertices, built.surface.vertices[perm])
    for name, members in built.regions.items():
        np.testing.assert_array_equal(rcm.regions[name], members[perm], err_msg=name)
    assert "vertex_order=rcm" in rcm.description and "vertex_order" not in built.description


def test_an_unknown_vertex_order_is_one_line():
    with pytest.raises(FoldframeError, match="vertex_order must be one of 'as-built', 'rcm', got 'morton'"):
        builtin_scene("fetal22", subdivisions=3, vertex_order="morton")
