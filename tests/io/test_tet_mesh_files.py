"""Reading and writing `.mesh` files (Tallinen's plain format and MEDIT) and scenes made from them."""
import numpy as np
import pytest

from foldframe.geometry.tet_quality import signed_volumes
from foldframe.errors import MeshFileError, SurfaceError
from foldframe.io.tet_mesh_files import read_mesh, write_mesh
from foldframe.io.volume_scenes import load_volume_scene, normalisation

# a unit cube split into 5 tets (a central one and four corners), corner orders mixed on purpose
CUBE_NODES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]], float)
CUBE_TETS = np.array([[0, 1, 2, 4], [1, 3, 2, 7], [1, 4, 5, 7], [2, 6, 4, 7], [1, 2, 4, 7]])


def cube_faces() -> np.ndarray:
    """The 12 boundary triangles of the cube split above (each face of the cube in two)."""
    local = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    faces = CUBE_TETS[:, local].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def plain_text(faces: bool = True) -> str:
    lines = [str(len(CUBE_NODES))] + [" ".join(map(repr, p)) for p in CUBE_NODES.tolist()]
    lines += [str(len(CUBE_TETS))] + [f"{k + 1} " + " ".join(str(i + 1) for i in t) for k, t in enumerate(CUBE_TETS)]
    if faces:
        f = cube_faces()
        lines += [str(len(f))] + ["7 " + " ".join(str(i + 1) for i in t) for t in f]
    return "\n".join(lines) + "\n"


def test_a_plain_file_is_read_0_based_with_its_label_columns(tmp_path):
    path = tmp_path / "cube.mesh"
    path.write_text(plain_text().replace("\n", "  \n\n", 3))  # trailing spaces and blank lines are fine
    mesh = read_mesh(path)
    assert np.array_equal(mesh.nodes, CUBE_NODES)
    assert np.array_equal(mesh.tets, CUBE_TETS) and mesh.tets.dtype == np.int64
    assert mesh.tet_labels.tolist() == [1, 2, 3, 4, 5]
    assert mesh.faces.shape == (12, 3) and np.array_equal(mesh.faces, cube_faces())
    assert set(mesh.face_labels.tolist()) == {7}


def test_write_then_read_gives_the_same_arrays_bit_for_bit(tmp_path):
    rng = np.random.default_rng(3)
    nodes = CUBE_NODES + rng.normal(0, 0.01, CUBE_NODES.shape)  # coordinates with 17 significant digits
    path = write_mesh(tmp_path / "out.mesh", nodes, CUBE_TETS, cube_faces(), tet_labels=[4, 4, 5, 5, 6],
                      face_labels=np.arange(12))
    mesh = read_mesh(path)
    assert np.array_equal(mesh.nodes, nodes)
    assert np.array_equal(mesh.tets, CUBE_TETS) and mesh.tet_labels.tolist() == [4, 4, 5, 5, 6]
    assert np.array_equal(mesh.faces, cube_faces()) and mesh.face_labels.tolist() == list(range(12))
    assert path.read_text().splitlines()[10] == "4 1 2 3 5"  # 1-based, label first


@pytest.mark.parametrize("change, line, expected", [
    (lambda t: t.replace("5 2 3 5 8", "5 2 3 5"), 15, "expected a tet record 'label n1 n2 n3 n4' (5 numbers), found 4"),
    (lambda t: t.replace("1.0 1.0 1.0", "1.0 one 1.0"), 9, "expected a node record 'x y z' of numbers"),
    (lambda t: t.replace("5 2 3 5 8", "5 2 3 5 9"), 15, "tet node indices must lie in 1..8 (1-based), found 2 3 5 9"),
    (lambda t: t.replace("\n5\n", "\nfive\n", 1), 10, "expected the number of tets (one integer), found 'five'"),
    (lambda t: t.rsplit("\n", 3)[0] + "\n", 16, "12 faces announced here, but the file ends at line 26 after 10"),
    (lambda t: t + "junk\n", 29, "expected the end of the file after the faces"),
])
def test_a_bad_line_is_named_with_its_number_and_what_was_expected(tmp_path, change, line, expected):
    path = tmp_path / "bad.mesh"
    path.write_text(change(plain_text()))
    with pytest.raises(MeshFileError) as info:
        read_mesh(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}:{line}: "), message
    assert expected in message, message


def test_a_medit_file_is_read_too_with_its_references_as_labels(tmp_path):
    import meshio

    path = tmp_path / "cube_medit.mesh"
    meshio.write(path, meshio.Mesh(CUBE_NODES, [("tetra", CUBE_TETS), ("triangle", cube_faces())],
                                   cell_data={"medit:ref": [np.arange(5) + 10, np.full(12, 3)]}), file_format="medit")
    assert path.read_text().lstrip().startswith("MeshVersionFormatted")
    mesh = read_mesh(path)
    assert np.array_equal(mesh.nodes, CUBE_NODES) and np.array_equal(mesh.tets, CUBE_TETS)
    assert mesh.tet_labels.tolist() == [10, 11, 12, 13, 14] and np.array_equal(mesh.faces, cube_faces())


def test_a_scene_from_a_mesh_file_has_positive_tets_and_its_boundary_as_surface(tmp_path):
    path = tmp_path / "cube.mesh"
    path.write_text(plain_text())
    scene = load_volume_scene(path)
    volume = scene.volume
    assert scene.name == "cube" and volume.n_surface == 8 and volume.n_tets == 5  # every cube node is on the surface
    assert (volume.tet_volumes() > 0).all() and np.isclose(volume.tet_volumes().sum(), 1.0)
    assert np.array_equal(scene.surface.vertices, volume.nodes[:8])
    assert scene.surface.n_faces == 12 and np.isclose(scene.surface.face_areas().sum(), 6.0)
    # the file's faces, in the file's order, each now oriented outward
    assert np.array_equal(np.sort(volume.file_order[volume.boundary_faces], axis=1), np.sort(cube_faces(), axis=1))
    assert np.array_equal(volume.in_file_order(volume.nodes), CUBE_NODES)
    # each tet keeps its file label (the volume may order its tets otherwise)
    label_of = {tuple(sorted(t)): k + 1 for k, t in enumerate(CUBE_TETS.tolist())}
    assert [label_of[tuple(sorted(t))] for t in volume.file_order[volume.tets].tolist()] == volume.labels.tolist()


def test_missing_or_wrong_faces_are_found_from_the_tets(tmp_path):
    no_faces = tmp_path / "no_faces.mesh"
    no_faces.write_text(plain_text(faces=False))
    wrong = tmp_path / "wrong.mesh"
    wrong.write_text(plain_text().replace("\n12\n", "\n11\n").rsplit("\n", 2)[0] + "\n")  # one face short
    for path, note in ((no_faces, "the file has none"), (wrong, "the file's 11 faces are not the tets' 12")):
        scene = load_volume_scene(path)
        assert scene.surface.n_faces == 12 and np.isclose(scene.surface.face_areas().sum(), 6.0)
        assert note in scene.description


def test_normalisation_centres_on_the_mean_node_and_scales_by_the_largest_half_extent(tmp_path):
    # the mean of the nodes, not the box's centre: from (1, 0.5, 0.25) the box reaches 3 mm along x
    centre, scale = normalisation(np.array([[0.0, 0, 0], [4, 0, 0], [0, 2, 0], [0, 0, 1]]))
    assert np.allclose(centre, [1.0, 0.5, 0.25]) and scale == 3.0
    nodes = CUBE_NODES * [4.0, 2.0, 1.0] + [10.0, 20.0, 30.0]  # a box 4 x 2 x 1 mm at (10, 20, 30)
    path = write_mesh(tmp_path / "box.mesh", nodes, CUBE_TETS)
    scene = load_volume_scene(path, normalise=True)
    x = scene.volume.nodes
    assert np.allclose(x.mean(axis=0), 0.0, atol=1e-15)
    assert np.allclose(x.min(axis=0), [-1.0, -0.5, -0.25]) and np.allclose(x.max(axis=0), [1.0, 0.5, 0.25])
    as_written = load_volume_scene(path, normalise=False).volume.nodes
    assert np.allclose(as_written.max(axis=0), [14.0, 22.0, 31.0])  # no axis swapped or mirrored


def test_a_degenerate_tet_is_refused_naming_the_file_and_element(tmp_path):
    nodes = np.vstack([CUBE_NODES, [[0.5, 0.5, 0.0]]])  # node 8 on the bottom face: a flat tet with it
    tets = np.vstack([CUBE_TETS, [[0, 1, 2, 8]]])
    path = write_mesh(tmp_path / "flat.mesh", nodes, tets)
    with pytest.raises(SurfaceError, match=r"flat\.mesh: tet 5 .* is degenerate or a sliver"):
        load_volume_scene(path)


def test_a_missing_file_is_one_line():
    with pytest.raises(MeshFileError, match="nope.mesh: mesh file not found"):
        read_mesh("nope.mesh")


def test_signed_volumes_of_the_cube_split_sum_to_its_volume():
    assert np.isclose(np.abs(signed_volumes(CUBE_NODES, CUBE_TETS)).sum(), 1.0)


def test_a_volume_refuses_labels_that_are_not_one_per_tet():
    from foldframe.core.volume import Volume

    with pytest.raises(SurfaceError, match=r"cube: tet labels must have shape \(5,\), one per tet, got \(4,\)"):
        Volume.from_arrays(CUBE_NODES, CUBE_TETS, labels=[1, 2, 3, 4], source="cube")
