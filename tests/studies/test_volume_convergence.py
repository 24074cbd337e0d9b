"""The converged-brain study's pieces on tiny meshes: geodesic spheres, snapshot checks, comparisons."""
import numpy as np
import pytest
import trimesh
import xarray as xr

from foldframe.geometry.tetrahedralize import ball_mesh
from foldframe.geometry.tet_quality import boundary_faces
from foldframe.errors import FoldframeError
from foldframe.io.tet_mesh_files import read_mesh
from foldframe.studies.volume_convergence import (check_snapshots, claim_margin, compare_resolutions,
                                                 fetal22_surface, geodesic_sphere, main, self_intersecting)

pytest.importorskip("ipctk")


def test_geodesic_sphere_is_a_closed_outward_sphere_of_10_n2_plus_2_vertices():
    for n in (1, 3, 5):
        u, faces = geodesic_sphere(n)
        assert u.shape == (10 * n * n + 2, 3) and faces.shape == (20 * n * n, 3)
        mesh = trimesh.Trimesh(u, faces, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert 0.6 * 4 / 3 * np.pi < mesh.volume < 4 / 3 * np.pi   # outward (> 0), inscribed in the unit ball
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, atol=1e-15)


def test_frequency_two_is_the_once_subdivided_icosphere():
    u, _ = geodesic_sphere(2)
    ico = np.asarray(trimesh.creation.icosphere(subdivisions=1).vertices)
    ours, theirs = u[np.lexsort(np.round(u, 9).T)], ico[np.lexsort(np.round(ico, 9).T)]
    np.testing.assert_allclose(ours, theirs, atol=1e-12)


def test_fetal22_surface_has_the_built_in_brain_size():
    vertices, faces = fetal22_surface(6)
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    np.testing.assert_allclose(extent, [55.0, 65.0, 47.0], rtol=0.05)   # fetal22's documented x, y, z (mm)
    assert not self_intersecting(vertices, faces)


def test_the_mesh_command_writes_fetal22_graded_by_depth(tmp_path, capsys):
    path = tmp_path / "f6.mesh"                       # surface edges about 5.7 mm: a small mesh
    assert main(["mesh", "6", str(path), "--plate-edge", "5.7", "--edge", "11.4", "--plate-depth", "6",
                 "--ramp", "6"]) == 0
    assert capsys.readouterr().out.strip() == str(path)
    mesh = read_mesh(path)
    vertices, faces = fetal22_surface(6)
    np.testing.assert_array_equal(mesh.nodes[:len(vertices)], vertices)   # the surface kept, first
    depth = np.linalg.norm(mesh.nodes[mesh.tets].mean(axis=1), axis=1)    # from the centre: the core is deep
    edges = np.linalg.norm(mesh.nodes[mesh.tets[:, 0]] - mesh.nodes[mesh.tets[:, 1]], axis=1)
    core = depth < 0.25 * np.linalg.norm(vertices, axis=1).min()
    assert core.sum() > 5 and np.median(edges[core]) > 1.5 * 5.7           # coarse tets inside


def test_self_intersection_is_found_when_a_vertex_is_pushed_through_the_far_side():
    u, faces = geodesic_sphere(4)
    assert not self_intersecting(u, faces)
    pushed = u.copy()
    top = int(np.argmax(u[:, 2]))
    pushed[top] = [0.0, 0.0, -1.5]                    # through the bottom of the sphere
    assert self_intersecting(pushed, faces)


def _run_dataset(nodes: np.ndarray, tets: np.ndarray, moved: np.ndarray) -> xr.Dataset:
    """A two-snapshot store-like Dataset: the ball at rest, then ``moved`` (node positions)."""
    faces = boundary_faces(tets)
    n_surface = int(faces.max()) + 1                  # ball_mesh numbers the surface nodes first
    node_position = np.stack([nodes, moved])
    return xr.Dataset({"node_position": (("time", "node", "xyz"), node_position),
                       "position": (("time", "vertex", "xyz"), node_position[:, :n_surface]),
                       "faces": (("face", "corner"), faces),
                       "gyrification_index": ("time", [1.0, 1.2]), "fold_wavelength": ("time", [np.nan, 9.0]),
                       "inverted_tets": ("time", [0.0, 1.0])}, coords={"time": [0.0, 0.5]})


def test_snapshot_checks_count_an_inverted_tet_from_the_positions():
    nodes, tets = ball_mesh(300)
    interior = int(boundary_faces(tets).max()) + 1    # the first interior node
    tet = int(np.flatnonzero((tets == interior).any(axis=1))[0])
    others = [c for c in tets[tet] if c != interior]
    opposite = nodes[others].mean(axis=0)
    moved = nodes.copy()
    moved[interior] = opposite + 0.3 * (opposite - nodes[interior])   # past its opposite face: inverts
    rows = check_snapshots(_run_dataset(nodes, tets, moved), tets)
    assert [r.inverted_tets for r in rows][0] == 0 and rows[1].inverted_tets >= 1
    assert rows[0].smallest_volume_ratio == pytest.approx(1.0) and rows[1].smallest_volume_ratio < 0
    assert [r.self_intersecting for r in rows] == [False, False]     # the surface was not touched
    assert rows[1].plugin_inverted_tets == 1.0 and rows[1].gyrification_index == 1.2


def test_compare_resolutions_pairs_snapshots_by_time():
    nodes, tets = ball_mesh(300)
    coarse = check_snapshots(_run_dataset(nodes, tets, nodes * 1.1), tets)
    fine = check_snapshots(_run_dataset(nodes, tets, nodes * 1.1), tets)[1:]    # only t = 0.5
    (row,) = compare_resolutions(coarse, fine)
    assert row["time"] == 0.5 and row["gi_difference"] == 0.0 and row["wavelength_relative_difference"] == 0.0


def test_claim_margin_is_the_smallest_seed_difference_against_the_seed_spread():
    margin = claim_margin({1: 1.30, 2: 1.32, 3: 1.31}, {1: 1.20, 2: 1.25, 3: 1.21})
    assert margin["smallest_difference"] == pytest.approx(0.07)
    assert margin["mean_difference"] == pytest.approx(0.09)
    assert margin["seed_spread"] == pytest.approx(0.05) and margin["n_seeds"] == 3


def test_compare_refuses_a_store_without_its_spec_in_one_line():
    with pytest.raises(FoldframeError, match=r"^compare: 2 stores and 1 specs; give at least two stores"):
        main(["compare", "coarse.zarr", "fine.zarr", "--specs", "coarse.toml"])
