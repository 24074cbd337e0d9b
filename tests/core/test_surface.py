"""Surface: topology built once at load, and the checks that refuse what cannot be simulated."""
import numpy as np
import pytest
import trimesh

from foldframe.errors import SurfaceError
from foldframe.core.surface import Surface


def icosphere(subdivisions=2, radius=10.0):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.array(mesh.vertices), np.array(mesh.faces)


def test_topology_of_a_closed_sphere():
    v, f = icosphere(2)
    s = Surface.from_arrays(v, f)
    assert s.n_vertices - s.n_edges + s.n_faces == 2  # Euler characteristic of a sphere
    assert s.edges.dtype == np.int64 and (s.edges[:, 0] < s.edges[:, 1]).all()
    # every hinge vertex p, q completes the edge to one of its two faces
    for e in range(0, s.n_edges, 7):
        for side in range(2):
            face = set(s.faces[s.edge_faces[e, side]])
            assert face == {*s.edges[e], s.hinges[e, side]}
    # CSR adjacency: the edges at a vertex all touch it, and every edge is listed twice
    for i in range(0, s.n_vertices, 11):
        at_i = s.vertex_edge_idx[s.vertex_edge_ptr[i]:s.vertex_edge_ptr[i + 1]]
        assert (s.edges[at_i] == i).any(axis=1).all()
    assert len(s.vertex_edge_idx) == 2 * s.n_edges


def test_face_edges_join_consecutive_corners():
    v, f = icosphere(1)
    s = Surface.from_arrays(v, f)
    for face in range(s.n_faces):
        for k in range(3):
            a, b = sorted((s.faces[face, k], s.faces[face, (k + 1) % 3]))
            assert tuple(s.edges[s.face_edges[face, k]]) == (a, b)


def test_lumped_masses_sum_to_density_times_area():
    v, f = icosphere(2)
    s = Surface.from_arrays(v, f)
    areas = s.face_areas()
    assert s.lumped_masses(areas, density=2.0).sum() == pytest.approx(2.0 * areas.sum(), rel=1e-12)


def test_inward_orientation_is_flipped_silently():
    v, f = icosphere(1)
    s = Surface.from_arrays(v, f[:, ::-1])
    normals = s.vertex_normals()
    assert (np.einsum("ij,ij->i", normals, v) > 0).all()  # outward on a sphere centred at 0


@pytest.mark.parametrize("damage, message", [
    (lambda v, f: (v, f[:-1]), "not closed"),
    (lambda v, f: (v, np.vstack([f, f[:1]])), "duplicated"),
    (lambda v, f: (v, np.vstack([f[:-1], [[f[-1, 0], f[-1, 0], f[-1, 1]]]])), "repeats a vertex"),
    (lambda v, f: (np.where(np.arange(len(v))[:, None] == 3, np.nan, v), f), "non-finite"),
    (lambda v, f: (v, np.vstack([f[:1], f[1:2][:, ::-1], f[2:]])), "orientation"),
    (lambda v, f: (v, f + 1000), "indices"),
])
def test_bad_meshes_are_refused_in_one_line(damage, message):
    v, f = icosphere(1)
    bad_v, bad_f = damage(v.copy(), f.copy())
    with pytest.raises(SurfaceError, match=message) as info:
        Surface.from_arrays(bad_v, bad_f, source="brain.gii")
    assert "\n" not in str(info.value) and str(info.value).startswith("brain.gii")


def test_non_manifold_edge_is_refused():
    v, f = icosphere(1)
    extra_vertex = v.mean(axis=0, keepdims=True) + 0.5
    n = len(v)
    # a fin: two more faces on an existing edge make it shared by four faces
    a, b = f[0, 0], f[0, 1]
    bad_f = np.vstack([f, [[a, b, n], [b, a, n + 1]]])
    with pytest.raises(SurfaceError, match="not 2-manifold"):
        Surface.from_arrays(np.vstack([v, extra_vertex, extra_vertex + 0.3]), bad_f)


def test_bow_tie_vertex_is_refused():
    """Two spheres sharing one vertex: every edge has two faces, but the vertex has two fans."""
    v, f = icosphere(1)
    v2 = v.copy()
    v2[:, 0] += 2 * np.abs(v[:, 0]).max()
    shared = int(np.argmax(v[:, 0]))
    other = int(np.argmin(v2[:, 0]))
    f2 = f + len(v)
    f2[f2 == other + len(v)] = shared
    vertices = np.vstack([v, v2])
    faces = np.vstack([f, f2])
    used = np.unique(faces)
    remap = -np.ones(len(vertices), dtype=int)
    remap[used] = np.arange(len(used))
    with pytest.raises(SurfaceError, match="separate fans"):
        Surface.from_arrays(vertices[used], remap[faces])
