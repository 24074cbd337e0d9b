"""The exact self-intersection checker against the IPC toolkit, and its primitives.

ipctk (PyPI ``ipctk``) is the independent oracle: ``has_intersections`` for whole meshes,
``is_edge_intersecting_triangle`` and its squared distances for single primitives.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from foldframe.geometry.intersections import (IntersectionReport, check_surface_positions, find_self_intersections,
                                     has_self_intersections, intersecting_pairs_among, vertices_in_mask)
from foldframe.geometry.voxel_mask import SKULL, VoxelMask
from foldframe.geometry.near_pairs import near_pairs, vertex_face_adjacency
from foldframe.geometry.spatial_grid import (box_pairs, build_grid, candidate_triangle_pairs, element_boxes,
                                             grid_cell_size, point_box_pairs)
from foldframe.core.surface import Surface
from foldframe.geometry.triangles import (point_triangle_closest, point_triangle_sq_distance,
                                         segment_segment_closest, segment_segment_sq_distance, triangles_intersect)

ipctk = pytest.importorskip("ipctk")


def ipctk_has_intersections(vertices: np.ndarray, faces: np.ndarray) -> bool:
    edges = trimesh.Trimesh(vertices, faces, process=False).edges_unique
    mesh = ipctk.CollisionMesh(np.asfortranarray(vertices), np.asfortranarray(edges.astype(np.int32)),
                               np.asfortranarray(faces.astype(np.int32)))
    return bool(ipctk.has_intersections(mesh, np.asfortranarray(vertices)))


@pytest.fixture(scope="module")
def sphere() -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.creation.icosphere(4)  # 2,562 vertices on the unit sphere
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def radial_folds(vertices: np.ndarray, amplitude: float, frequency: float = 9.0) -> np.ndarray:
    """Unit-sphere vertices moved radially to ``1 + amplitude * f``, ``|f| <= 1``.

    A radial graph with positive radius never self-intersects, also as a flat-triangle mesh:
    each triangle stays inside the cone over its own spherical triangle.
    """
    x, y, z = vertices.T
    f = np.sin(frequency * x) * np.sin(frequency * y + 0.3) * np.sin(frequency * z + 0.7)
    return vertices * (1.0 + amplitude * f)[:, None]


def squashed_through_itself(vertices: np.ndarray) -> np.ndarray:
    """The upper cap pushed down through the lower one."""
    out = vertices.copy()
    top = out[:, 2] > 0.2
    out[top, 2] -= 1.6
    return out


def halves_pushed_through(vertices: np.ndarray) -> np.ndarray:
    out = vertices.copy()
    out[:, 0] += np.where(out[:, 0] > 0, -0.6, 0.6)
    return out


# --------------------------------------------------------------------------
# whole meshes: agree with ipctk on yes / no
# --------------------------------------------------------------------------


def test_clean_sphere_has_no_intersections(sphere):
    v, f = sphere
    assert len(find_self_intersections(v, f)) == 0
    assert not has_self_intersections(v, f)
    assert not ipctk_has_intersections(v, f)


@pytest.mark.parametrize("amplitude", [0.1, 0.3, 0.6, 0.9])
def test_deep_folds_that_do_not_touch_are_clean(sphere, amplitude):
    v, f = sphere
    folded = radial_folds(v, amplitude)
    assert not ipctk_has_intersections(folded, f)
    assert not has_self_intersections(folded, f)


@pytest.mark.parametrize("name", ["random", "squashed", "halves"])
def test_crumpled_meshes_intersect(sphere, name):
    v, f = sphere
    rng = np.random.default_rng(3)
    x = {"random": lambda: v + rng.normal(0.0, 0.2, v.shape),
         "squashed": lambda: squashed_through_itself(v),
         "halves": lambda: halves_pushed_through(v)}[name]()
    pairs = find_self_intersections(x, f)
    assert ipctk_has_intersections(x, f)
    assert has_self_intersections(x, f)
    assert len(pairs) > 0
    # every reported pair is vertex-disjoint, sorted, and listed once
    assert (pairs[:, 0] < pairs[:, 1]).all()
    assert len(np.unique(pairs, axis=0)) == len(pairs)
    assert (np.lexsort((pairs[:, 1], pairs[:, 0])) == np.arange(len(pairs))).all()
    shared = (f[pairs[:, 0]][:, :, None] == f[pairs[:, 1]][:, None, :]).any(axis=(1, 2))
    assert not shared.any()


def test_slightly_random_sphere_agrees_with_ipctk(sphere):
    """Noise of 0.2 edge lengths: a few crossings or none, by seed; the two checkers agree on each."""
    v, f = sphere
    h = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean()
    answers = []
    for seed in range(6):
        x = v + np.random.default_rng(seed).normal(0.0, 0.2 * h, v.shape)
        ours = has_self_intersections(x, f)
        assert ours == ipctk_has_intersections(x, f), f"seed {seed}"
        answers.append(ours)
    assert any(answers) and not all(answers)


def test_grid_finds_exactly_the_brute_force_pairs():
    mesh = trimesh.creation.icosphere(2)
    v, f = np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)
    x = v + np.random.default_rng(1).normal(0.0, 0.15, v.shape)
    a, b = np.triu_indices(len(f), k=1)
    disjoint = ~(f[a][:, :, None] == f[b][:, None, :]).any(axis=(1, 2))
    every_pair = np.stack([a[disjoint], b[disjoint]], axis=1)
    expected = intersecting_pairs_among(x, f, every_pair)
    found = find_self_intersections(x, f)
    assert len(expected) > 10
    assert found.tolist() == sorted(map(list, expected.tolist()))


# --------------------------------------------------------------------------
# hand-made pairs
# --------------------------------------------------------------------------

TRIANGLE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
TWO_FACES = np.array([[0, 1, 2], [3, 4, 5]], dtype=np.int64)


def _pair(other: np.ndarray) -> np.ndarray:
    return np.vstack([TRIANGLE, other])


def test_crossing_triangles():
    crossing = np.array([[0.2, 0.2, -0.5], [0.2, 0.2, 0.5], [0.9, 0.9, 0.0]])
    x = _pair(crossing)
    assert find_self_intersections(x, TWO_FACES).tolist() == [[0, 1]]
    assert ipctk_has_intersections(x, TWO_FACES)


@pytest.mark.parametrize("gap", [1e-3, 1e-9, 1e-12])
def test_near_miss_is_not_an_intersection(gap):
    # the second triangle lies in the plane x = y and reaches z = 0 at x = y = 0.5 + gap,
    # just beyond the hypotenuse x + y = 1 of the first
    g = 0.5 + gap
    near = np.array([[g, g, -0.5], [g, g, 0.5], [2.0, 2.0, 0.0]])
    x = _pair(near)
    assert len(find_self_intersections(x, TWO_FACES)) == 0
    assert not ipctk_has_intersections(x, TWO_FACES)
    touching = _pair(np.array([[0.5, 0.5, -0.5], [0.5, 0.5, 0.5], [2.0, 2.0, 0.0]]))
    assert len(find_self_intersections(touching, TWO_FACES)) == 1  # closed triangles: touching counts


def test_coplanar_pairs():
    overlapping = TRIANGLE + [0.3, 0.3, 0.0]
    assert len(find_self_intersections(_pair(overlapping), TWO_FACES)) == 1
    inside = 0.2 * TRIANGLE + [0.1, 0.1, 0.0]  # no edges cross: containment
    assert len(find_self_intersections(_pair(inside), TWO_FACES)) == 1
    apart = TRIANGLE + [0.6, 0.6, 0.0]
    assert len(find_self_intersections(_pair(apart), TWO_FACES)) == 0
    almost_coplanar = TRIANGLE + [0.6, 0.6, 1e-300]
    assert len(find_self_intersections(_pair(almost_coplanar), TWO_FACES)) == 0


def test_pair_test_agrees_with_ipctk_edge_triangle_tests():
    rng = np.random.default_rng(7)
    disagree = 0
    for _ in range(1500):
        p = rng.normal(size=(6, 3))
        ours = triangles_intersect(p[0], p[1], p[2], p[3], p[4], p[5])
        theirs = any(ipctk.is_edge_intersecting_triangle(p[i], p[j], *p[[3, 4, 5] if k == 0 else [0, 1, 2]])
                     for k, (i, j) in [(0, (0, 1)), (0, (1, 2)), (0, (2, 0)), (1, (3, 4)), (1, (4, 5)),
                                        (1, (5, 3))])
        disagree += ours != theirs
    assert disagree == 0


def test_distances_agree_with_ipctk():
    rng = np.random.default_rng(11)
    for _ in range(400):
        p = rng.normal(size=(4, 3))
        if rng.random() < 0.3:
            p[3] = p[2] + 1e-9 * rng.normal(size=3) + 0.5 * (p[1] - p[0])  # nearly parallel edges
        assert point_triangle_sq_distance(p[0], p[1], p[2], p[3]) == pytest.approx(
            ipctk.point_triangle_distance(p[0], p[1], p[2], p[3]), rel=1e-9, abs=1e-12)
        assert segment_segment_sq_distance(p[0], p[1], p[2], p[3]) == pytest.approx(
            ipctk.edge_edge_distance(p[0], p[1], p[2], p[3]), rel=1e-6, abs=1e-12)
        # the closest points the *_closest variants name are that far apart
        d2, wa, wb, wc = point_triangle_closest(p[0], p[1], p[2], p[3])
        assert min(wa, wb, wc) >= 0.0 and wa + wb + wc == pytest.approx(1.0)
        assert np.sum((p[0] - (wa * p[1] + wb * p[2] + wc * p[3])) ** 2) == pytest.approx(d2, rel=1e-9, abs=1e-12)
        d2, s, t = segment_segment_closest(p[0], p[1], p[2], p[3])
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        gap = p[0] + s * (p[1] - p[0]) - p[2] - t * (p[3] - p[2])
        assert np.sum(gap ** 2) == pytest.approx(d2, rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------
# broad phase and proximity
# --------------------------------------------------------------------------


def test_candidates_cover_every_close_pair(sphere):
    v, f = sphere
    x = radial_folds(v, 0.6)
    surface = Surface.from_arrays(x, f)
    margin = 0.05
    candidates = {tuple(p) for p in candidate_triangle_pairs(x, surface.faces, surface.edges, margin).tolist()}
    ptr, idx = vertex_face_adjacency(surface.faces, len(x))
    near = near_pairs(x, surface.faces, surface.edges, surface.edge_faces, ptr, idx, margin)
    assert near.n_pairs > 0
    assert (near.vt_distance < margin).all() and (near.ee_distance < margin).all()
    # a near vertex-triangle pair lies on some candidate triangle pair
    faces_at = [set(idx[ptr[i]:ptr[i + 1]].tolist()) for i in range(len(x))]
    for vertex, face in near.vt[:200].tolist():
        assert any((min(g, face), max(g, face)) in candidates for g in faces_at[vertex])


@pytest.mark.parametrize("spread", [1.0, 1e4])
def test_box_pairs_match_brute_force_in_dense_and_hashed_grids(spread):
    rng = np.random.default_rng(6)
    centres = rng.uniform(0, 10, size=(400, 3))
    centres[200:] += spread  # far apart: a sparse grid, stored hashed
    lo = centres - rng.uniform(0.1, 1.0, size=(400, 3))
    hi = centres + rng.uniform(0.1, 1.0, size=(400, 3))
    grid = build_grid(lo, hi, 1.0)
    assert grid.dense == (spread == 1.0)
    elements = np.arange(400, dtype=np.int64)[:, None]  # no shared vertices
    found = sorted(map(tuple, box_pairs(grid, elements).tolist()))
    overlap = ((lo[:, None, :] <= hi[None]) & (lo[None] <= hi[:, None, :])).all(axis=2)
    a, b = np.nonzero(np.triu(overlap, k=1))
    assert found == sorted(zip(a.tolist(), b.tolist()))


def test_a_grid_spans_its_boxes_and_refuses_a_box_that_is_not_finite():
    rng = np.random.default_rng(7)
    lo = rng.uniform(-5, 5, size=(50, 3))
    hi = lo + rng.uniform(0.1, 1.0, size=(50, 3))
    grid = build_grid(lo, hi, 1.0)
    assert np.array_equal(grid.origin, lo.min(axis=0))
    assert (grid.origin + grid.dims * grid.cell_size >= hi.max(axis=0)).all()
    lo[17, 1] = np.nan
    with pytest.raises(ValueError, match="boxes must be finite"):
        build_grid(lo, hi, 1.0)


def test_the_cell_size_is_the_mean_edge_plus_twice_the_margin(sphere):
    v, f = sphere
    edges = Surface.from_arrays(v, f).edges
    h = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean()
    assert grid_cell_size(v, edges, 0.2, cell_factor=2.0) == pytest.approx(2.0 * (h + 0.4), rel=1e-12)


def test_point_queries_find_points_in_boxes_once():
    rng = np.random.default_rng(5)
    lo = rng.uniform(0, 10, size=(300, 3))
    hi = lo + rng.uniform(0.1, 2.0, size=(300, 3))
    grid = build_grid(lo, hi, 1.5)
    points = rng.uniform(0, 12, size=(500, 3))
    elements = np.full((300, 1), -1, dtype=np.int64)
    pairs = point_box_pairs(grid, points, elements)
    inside = ((points[:, None, :] >= lo[None]) & (points[:, None, :] <= hi[None])).all(axis=2)
    assert sorted(map(tuple, pairs.tolist())) == sorted(zip(*np.nonzero(inside)))
    lo2, hi2 = element_boxes(points, np.arange(500, dtype=np.int64)[:, None], 0.5)
    assert np.allclose(hi2 - lo2, 1.0)


# --------------------------------------------------------------------------
# mask look-up and the report
# --------------------------------------------------------------------------


def test_vertices_in_mask_and_report(sphere):
    v, f = sphere
    labels = np.zeros((30, 30, 30), dtype=np.uint8)
    labels[25:, :, :] = SKULL  # x >= 25 voxels: world x >= 1.0 - 0.05
    affine = np.diag([0.1, 0.1, 0.1, 1.0])
    affine[:3, 3] = -1.5
    mask = VoxelMask(labels=labels, affine=affine, source="test")
    inside = vertices_in_mask(v, mask)
    expected = np.flatnonzero(np.floor((v[:, 0] + 1.5) / 0.1 + 0.5) >= 25)
    assert inside.tolist() == expected.tolist() and len(inside) > 0
    far = v * 10.0  # outside the grid: free
    assert len(vertices_in_mask(far, mask)) == 0

    report = check_surface_positions(v, f, mask)
    assert isinstance(report, IntersectionReport)
    assert report.n_pairs == 0 and report.n_mask_vertices == len(inside) and not report.ok
    crumpled = check_surface_positions(squashed_through_itself(v), f)
    assert crumpled.n_pairs == len(crumpled.pairs) > 0 and crumpled.n_mask_vertices == 0
    assert "intersecting triangle pairs" in crumpled.describe()
