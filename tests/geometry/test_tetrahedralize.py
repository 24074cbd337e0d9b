"""Tetrahedralizing closed surfaces with gmsh: the surface stays the boundary, the tets are good."""
import numpy as np
import pytest
import trimesh

from foldframe.core.volume import Volume
from foldframe.errors import SurfaceError
from foldframe.geometry.tet_quality import dihedral_angles, radius_ratios, tet_quality
from foldframe.geometry.tetrahedralize import PlateGrading, ball_mesh, mean_edge_length, tetrahedralize
from foldframe.io.scenes import builtin_scene

# gmsh's Delaunay refinement with its and Netgen's optimisers: measured 23-31 degrees and a radius
# ratio of 0.39-0.55 on these surfaces (docs/volume_meshes.md); a sliver has a few degrees
MIN_DIHEDRAL_DEG = 18.0
MIN_RADIUS_RATIO = 0.3


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """The volume a closed, outward-oriented triangle surface encloses (divergence theorem)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def boundary_is_the_surface(nodes, tets, vertices, faces) -> bool:
    volume = Volume.from_arrays(nodes, tets)  # its boundary found from the tets
    kept = volume.n_surface == len(vertices) and np.array_equal(volume.nodes[:len(vertices)], vertices)
    same = np.array_equal(np.unique(np.sort(volume.boundary_faces, axis=1), axis=0),
                          np.unique(np.sort(faces, axis=1), axis=0))
    return kept and same


def median_interior_edge(nodes: np.ndarray, tets: np.ndarray, n_surface: int) -> float:
    edges = np.unique(np.sort(np.concatenate([tets[:, [i, j]] for i in range(4) for j in range(i + 1, 4)]), axis=1),
                      axis=0)
    interior = edges[(edges >= n_surface).all(axis=1)]
    return float(np.median(np.linalg.norm(nodes[interior[:, 0]] - nodes[interior[:, 1]], axis=1)))


FETAL22_EDGE_MM = 6.0  # inside; its surface's edges are 4.3 mm at subdivisions=3 (fewer tets: a faster test)


@pytest.fixture(scope="module")
def fetal22_mesh():
    surface = builtin_scene("fetal22", subdivisions=3).surface
    return surface.vertices, surface.faces, tetrahedralize(surface.vertices, surface.faces, FETAL22_EDGE_MM)


@pytest.mark.parametrize("surface_name", ["sphere", "fetal22"])
def test_the_surface_is_the_boundary_and_the_tets_fill_it_well(surface_name, fetal22_mesh):
    if surface_name == "sphere":  # at the default edge length: the surface's mean edge
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
        vertices, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64)
        nodes, tets = tetrahedralize(vertices, faces)
        edge = mean_edge_length(vertices, faces)
    else:
        vertices, faces, (nodes, tets) = fetal22_mesh
        edge = FETAL22_EDGE_MM
    assert np.array_equal(nodes[:len(vertices)], vertices)  # bit for bit, in the surface's order
    assert boundary_is_the_surface(nodes, tets, vertices, faces)
    q = tet_quality(nodes, tets)
    assert q.min_volume > 0  # every tet positively oriented
    assert q.total_volume == pytest.approx(enclosed_volume(vertices, faces), rel=1e-12)
    assert q.min_dihedral > MIN_DIHEDRAL_DEG and q.min_radius_ratio > MIN_RADIUS_RATIO, q.row()
    assert len(nodes) > 1.3 * len(vertices)  # interior nodes were added, at about the edge asked for
    assert median_interior_edge(nodes, tets, len(vertices)) == pytest.approx(edge, rel=0.15)


def mean_tet_edges(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Each tet's mean edge length, (n_tets,)."""
    first, second = tets[:, [0, 0, 0, 1, 1, 2]], tets[:, [1, 2, 3, 2, 3, 3]]
    return np.linalg.norm(nodes[first] - nodes[second], axis=2).mean(axis=1)


def test_a_plate_grading_puts_the_asked_edge_through_the_plate_and_coarse_tets_in_the_core():
    radius = 40.0
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=radius)   # edges 6.0 mm
    vertices, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64)
    h = mean_edge_length(vertices, faces)
    plate = PlateGrading(edge=h, depth=1.5 * h, ramp=2.0 * h)
    nodes, tets = tetrahedralize(vertices, faces, 2.0 * h, plate=plate)   # the core's edge: 2 h
    assert boundary_is_the_surface(nodes, tets, vertices, faces)
    q = tet_quality(nodes, tets)
    assert q.total_volume == pytest.approx(enclosed_volume(vertices, faces), rel=1e-12)
    assert q.min_dihedral > MIN_DIHEDRAL_DEG and q.min_radius_ratio > MIN_RADIUS_RATIO, q.row()
    depth = radius - np.linalg.norm(nodes[tets].mean(axis=1), axis=1)    # of each tet's centroid
    edges = mean_tet_edges(nodes, tets)
    in_plate, in_core = depth < plate.depth, depth > plate.depth + plate.ramp + 0.5 * h
    assert in_plate.sum() > 1000 and in_core.sum() > 50
    assert np.median(edges[in_plate]) == pytest.approx(h, rel=0.1)       # measured 1.04 h
    assert np.median(edges[in_core]) == pytest.approx(2.0 * h, rel=0.1)  # measured 1.95 h
    uniform = 1.31 * q.total_volume / (h ** 3 / (6.0 * np.sqrt(2.0)))    # gmsh's tets at h everywhere (about)
    assert len(tets) < 0.8 * uniform                                      # the core's coarse tets are fewer


def test_a_plate_grading_of_no_depth_is_refused_in_one_line():
    sphere = trimesh.creation.icosphere(subdivisions=1)
    with pytest.raises(SurfaceError, match=r"^ball: the plate's depth must be a positive length, got 0"):
        tetrahedralize(np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64),
                       plate=PlateGrading(edge=0.5, depth=0.0), source="ball")


def test_the_same_surface_gives_the_same_mesh(fetal22_mesh):
    vertices, faces, (nodes, tets) = fetal22_mesh
    again = tetrahedralize(vertices, faces, FETAL22_EDGE_MM)
    assert np.array_equal(again[0], nodes) and np.array_equal(again[1], tets)


def test_an_open_surface_is_refused_in_one_line():
    sphere = trimesh.creation.icosphere(subdivisions=1)
    faces = np.asarray(sphere.faces, dtype=np.int64)[1:]  # a hole
    with pytest.raises(SurfaceError, match=r"^holey: ") as info:
        tetrahedralize(np.asarray(sphere.vertices), faces, source="holey")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("n_tets", [2_000, 5_000])
def test_ball_mesh_has_about_the_tets_asked_for_and_fills_the_ball(n_tets):
    nodes, tets = ball_mesh(n_tets)
    assert 0.8 * n_tets < len(tets) < 1.2 * n_tets
    volume = Volume.from_arrays(nodes, tets)
    assert np.array_equal(volume.nodes[:volume.n_surface], nodes[:volume.n_surface])  # surface nodes first already
    assert np.allclose(np.linalg.norm(nodes[:volume.n_surface], axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(nodes[volume.n_surface:], axis=1).max() < 1.0
    q = tet_quality(nodes, tets)
    assert q.min_volume > 0 and q.total_volume == pytest.approx(4.0 * np.pi / 3.0, rel=0.03)
    assert q.min_dihedral > MIN_DIHEDRAL_DEG and q.min_radius_ratio > MIN_RADIUS_RATIO, q.row()
    if n_tets == 2_000:
        again = ball_mesh(n_tets)
        assert np.array_equal(again[0], nodes) and np.array_equal(again[1], tets)


def test_quality_measures_of_a_regular_and_a_flat_tet():
    regular = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    tet = np.array([[0, 1, 2, 3]])
    assert radius_ratios(regular, tet)[0] == pytest.approx(1.0)
    assert np.allclose(dihedral_angles(regular, tet), np.degrees(np.arccos(1.0 / 3.0)))  # 70.53 degrees
    sliver = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0.0], [1, 1, 1e-3]])  # four nearly coplanar corners
    assert radius_ratios(sliver, tet)[0] < 0.01 and dihedral_angles(sliver, tet).min() < 1.0
