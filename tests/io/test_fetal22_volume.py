"""The built-in `fetal22-volume` scene: fetal22 with its inside tetrahedralized, the mesh cached."""
import numpy as np
import pytest

from foldframe.errors import FoldframeError
from foldframe.io import tet_cache
from foldframe.io.scenes import builtin_region_names, builtin_scene


def test_the_volume_scene_is_fetal22_with_tets_under_its_surface(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLDFRAME_CACHE_DIR", str(tmp_path))
    surface_scene = builtin_scene("fetal22", subdivisions=3)
    scene = builtin_scene("fetal22-volume", subdivisions=3, edge_length=6.0)
    volume = scene.volume
    assert scene.name == "fetal22-volume"
    assert np.array_equal(scene.surface.vertices, surface_scene.surface.vertices)
    assert np.array_equal(scene.surface.faces, surface_scene.surface.faces)
    assert np.array_equal(volume.nodes[:volume.n_surface], scene.surface.vertices)  # surface nodes first, in order
    assert np.array_equal(volume.boundary_faces, scene.surface.faces)
    assert volume.n_nodes > volume.n_surface and (volume.tet_volumes() > 0).all()
    assert volume.tet_volumes().sum() == pytest.approx(92_000, rel=0.02)  # the 92 mL of docs (subdivisions 5)
    assert all(np.array_equal(scene.regions[k], surface_scene.regions[k]) for k in surface_scene.regions)
    assert builtin_region_names("fetal22-volume") == list(scene.regions)
    assert np.array_equal(scene.mask.labels, surface_scene.mask.labels)
    assert f"{volume.n_tets} tets" in scene.description


def test_the_mesh_is_made_once_and_then_read_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLDFRAME_CACHE_DIR", str(tmp_path))
    first = builtin_scene("fetal22-volume", subdivisions=3, edge_length=8.0).volume
    assert len(list((tmp_path / "tetmeshes").glob("*.npz"))) == 1
    (tmp_path / "tetmeshes" / "stray.tmp").touch()  # a half-written file of another process is ignored

    def no_mesher(*args, **kwargs):
        raise AssertionError("meshed again")

    monkeypatch.setattr(tet_cache, "tetrahedralize", no_mesher)
    second = builtin_scene("fetal22-volume", subdivisions=3, edge_length=8.0).volume
    assert np.array_equal(first.nodes, second.nodes) and np.array_equal(first.tets, second.tets)


def test_a_bad_edge_length_is_one_line():
    with pytest.raises(FoldframeError, match=r"fetal22-volume: edge_length must be in 0.1..20 mm, got -1"):
        builtin_scene("fetal22-volume", subdivisions=3, edge_length=-1.0)


def _edges_and_depths(volume):
    """Each tet's mean edge and its centroid's distance to the nearest surface vertex (mm)."""
    from scipy.spatial import cKDTree

    corners = volume.nodes[volume.tets]
    depth = cKDTree(volume.nodes[:volume.n_surface]).query(corners.mean(axis=1))[0]
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    edges = np.mean([np.linalg.norm(corners[:, a] - corners[:, b], axis=1) for a, b in pairs], axis=0)
    return edges, depth


def test_plate_edge_grades_the_mesh_fine_under_the_surface_and_coarse_in_the_core(tmp_path, monkeypatch):
    monkeypatch.setenv("FOLDFRAME_CACHE_DIR", str(tmp_path))
    uniform = builtin_scene("fetal22-volume", subdivisions=3).volume  # tets of the surface's 4.3 mm
    graded = builtin_scene("fetal22-volume", subdivisions=3, plate_edge=2.0, plate_depth=3.0).volume
    assert len(list((tmp_path / "tetmeshes").glob("*.npz"))) == 2  # cached apart
    assert np.array_equal(graded.nodes[:graded.n_surface], uniform.nodes[:uniform.n_surface])
    edges, depth = _edges_and_depths(graded)
    flat_edges, flat_depth = _edges_and_depths(uniform)
    plate, core = edges[depth < 2.5].mean(), edges[depth > 12].mean()
    # measured: 2.8 mm in the plate (its tets touching the 4.3 mm surface edges), 5.6 in the core (3 x 2.0
    # asked), the uniform mesh 4.2 in both
    assert plate < 0.75 * flat_edges[flat_depth < 2.5].mean() and core > 1.5 * plate
    assert (graded.tet_volumes() > 0).all()
    assert graded.tet_volumes().sum() == pytest.approx(uniform.tet_volumes().sum(), rel=1e-9)


@pytest.mark.parametrize("params, expected", [
    (dict(plate_edge=0.0), "plate_edge must be in 0.1..20 mm, got 0.0"),
    (dict(plate_edge=2.0, plate_depth="3"), "plate_depth must be in 0.1..30 mm, got '3'"),
])
def test_a_plate_outside_its_range_is_refused_in_one_line(params, expected):
    with pytest.raises(FoldframeError, match=f"^fetal22-volume: {expected}$"):
        builtin_scene("fetal22-volume", subdivisions=3, **params)
