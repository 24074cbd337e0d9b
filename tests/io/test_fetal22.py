"""The built-in fetal22 scene: a synthetic 22-week fetal brain with skull, inner tissue and regions."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from foldframe.errors import FoldframeError
from foldframe.geometry.voxel_mask import BASAL_GANGLIA_THALAMI, SKULL, VENTRICLES
from foldframe.io.scenes import BUILTIN_SCENES, builtin_region_names, builtin_scene
from foldframe.io.scenes import fetal22
from foldframe.core.surface import Surface

_BUILT: dict[tuple, object] = {}


def scene(subdivisions: int = 5, **params):
    """Build once per parameter set: the scene is deterministic, so tests can share it."""
    key = (subdivisions, *sorted(params.items()))
    if key not in _BUILT:
        _BUILT[key] = builtin_scene("fetal22", subdivisions=subdivisions, **params)
    return _BUILT[key]


def voxel_centres(mask, labels) -> np.ndarray:
    """World positions (k, 3) mm of the voxels holding any of ``labels``."""
    index = np.argwhere(np.isin(mask.labels, labels))
    return index @ mask.affine[:3, :3].T + mask.affine[:3, 3]


def top_height(surface: Surface, x: float, y: float) -> float:
    """z (mm) where a vertical ray at (x, y) first meets the surface from above."""
    a, b, c = (surface.vertices[surface.faces[:, k]] for k in range(3))
    # barycentric coordinates of (x, y) in each face's projection onto the xy-plane
    e1, e2, q = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2], np.array([x, y]) - a[:, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (q[:, 0] * e2[:, 1] - q[:, 1] * e2[:, 0]) / det
        t = (e1[:, 0] * q[:, 1] - e1[:, 1] * q[:, 0]) / det
    hit = (s >= 0) & (t >= 0) & (s + t <= 1)
    return float((a[hit, 2] + s[hit] * (b[hit, 2] - a[hit, 2]) + t[hit] * (c[hit, 2] - a[hit, 2])).max())


def test_fetal22_is_the_builtin_scene():
    assert BUILTIN_SCENES["fetal22"] is fetal22.build_fetal22
    s = scene()
    assert s.name == "fetal22" and "22 gestational weeks" in s.description
    assert set(s.regions) == {"central", "left", "right"}


@pytest.mark.parametrize("subdivisions, n_vertices, n_faces",
                         [(5, 10_242, 20_480), (6, 40_962, 81_920), (7, 163_842, 327_680)])
def test_vertex_and_face_counts(subdivisions, n_vertices, n_faces):
    s = scene(subdivisions)
    assert (s.surface.n_vertices, s.surface.n_faces) == (n_vertices, n_faces)
    assert s.regions["central"].shape == (n_vertices,)
    assert not s.mask.lookup(s.surface.vertices).any(), "an initial vertex lies in a constraint voxel"


@pytest.mark.parametrize("subdivisions", [5, 6])
def test_dimensions_match_the_documented_ones(subdivisions):
    v = scene(subdivisions).surface.vertices
    extent = v.max(axis=0) - v.min(axis=0)
    for axis, size in zip("xyz", extent):
        assert abs(size - fetal22.DIMENSIONS_MM[axis]) < 1.0, (axis, size)
    assert v[:, 1].argmax() != v[:, 1].argmin()
    # anterior is +y: the frontal lobes are the narrower end
    front, back = v[v[:, 1] > 20], v[v[:, 1] < -20]
    assert np.ptp(front[:, 0]) < np.ptp(back[:, 0])


@pytest.mark.parametrize("subdivisions", [5, 6])
def test_surface_passes_the_full_checks_with_positive_volume(subdivisions):
    built = scene(subdivisions).surface
    checked = Surface.from_arrays(built.vertices, built.faces, source="fetal22")  # closed, manifold, oriented
    np.testing.assert_array_equal(checked.faces, built.faces)  # already outward: nothing was flipped
    a, b, c = (built.vertices[built.faces[:, k]] for k in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    assert 85_000 < volume < 100_000  # mm^3: about 93 mL, inside an ellipsoid of the stated axes


def test_triangles_are_well_shaped():
    s = scene()
    x = s.surface.vertices
    lengths = np.linalg.norm(x[s.surface.faces] - x[np.roll(s.surface.faces, 1, axis=1)], axis=2)
    assert (lengths.min(axis=1) / lengths.max(axis=1)).min() > 0.5
    assert 0.9 < s.surface.mean_edge_length() < 1.3  # mm


def test_surface_does_not_intersect_itself():
    ipctk = pytest.importorskip("ipctk")
    s = scene()
    edges = np.ascontiguousarray(s.surface.edges, dtype=np.int32)
    mesh = ipctk.CollisionMesh(s.surface.vertices, edges, np.ascontiguousarray(s.surface.faces, dtype=np.int32))
    assert not ipctk.has_intersections(mesh, s.surface.vertices)


def test_interhemispheric_groove_on_the_dorsal_midline():
    surface = scene(6).surface
    for y in (-15.0, -5.0, 5.0, 15.0):
        midline = top_height(surface, 0.0, y)
        for side in (-6.0, 6.0):
            assert 2.0 <= top_height(surface, side, y) - midline <= 3.0, (y, side)
    # it fades out towards the base: no groove under the brain
    below = np.array([[0.0, 0.0, -1.0], [0.0, 0.5, -1.0], [0.0, -0.5, -1.0]])
    below /= np.linalg.norm(below, axis=1)[:, None]
    np.testing.assert_array_equal(fetal22.radius(below), fetal22.smooth_radius(below))


@pytest.mark.parametrize("skull_gap", [2.0, 3.0])
def test_skull_begins_about_skull_gap_outside(skull_gap):
    s = scene(skull_gap=skull_gap)
    voxel = s.mask.voxel_size[0]
    u = s.surface.vertices / np.linalg.norm(s.surface.vertices, axis=1)[:, None]
    skull_radius = fetal22.smooth_radius(u) + skull_gap  # the skull does not follow the groove
    assert not s.mask.lookup(u * (skull_radius - voxel)[:, None]).any()
    assert (s.mask.lookup(u * (skull_radius + voxel)[:, None]) == SKULL).all()
    gap, _ = cKDTree(voxel_centres(s.mask, [SKULL])).query(s.surface.vertices)
    assert gap.min() > skull_gap - voxel  # normal rather than radial gap, less half a voxel diagonal
    assert abs(np.median(gap) - skull_gap) < voxel


def test_inner_tissue_lies_deep_inside():
    s = scene()
    v = s.surface.vertices
    for label in (VENTRICLES, BASAL_GANGLIA_THALAMI):
        centres = voxel_centres(s.mask, [label])
        assert (centres[:, 0] < 0).sum() == (centres[:, 0] > 0).sum() > 0  # one of each pair per hemisphere
    inner = voxel_centres(s.mask, [VENTRICLES, BASAL_GANGLIA_THALAMI])
    nearest_vertex, _ = cKDTree(v).query(inner)
    # the surface may come nearer than its nearest vertex, by less than an edge
    assert nearest_vertex.min() - s.surface.mean_edge_length() * 1.6 >= fetal22.INNER_CLEARANCE_MM
    assert (np.ptp(inner, axis=0) <= 0.6 * np.ptp(v, axis=0)).all()


def test_central_region_is_a_band_on_the_left_hemisphere():
    s = scene()
    v = s.surface.vertices
    central, left, right = s.regions["central"], s.regions["left"], s.regions["right"]
    assert central.dtype == bool and central.sum() > 100
    assert not (central & ~left).any()
    band = v[central]
    assert 8.0 <= np.ptp(band[:, 1]) <= fetal22.CENTRAL_WIDTH  # mm, fronto-occipital width
    assert abs(band[:, 1].mean() - fetal22.CENTRAL_Y) < 0.5     # about mid-way front to back
    assert band[:, 0].max() > -6.0                              # from near the dorsal midline ...
    assert band[:, 2].min() < -2.0 and band[:, 2].max() > 20.0  # ... down to the lateral fissure's level
    assert not (left & right).any() and left.sum() == right.sum()
    assert np.all((v[:, 0] == 0) == ~(left | right))


def test_the_region_names_are_known_without_building_the_scene():
    assert builtin_region_names("fetal22") == list(builtin_scene("fetal22", subdivisions=3).regions)
    with pytest.raises(FoldframeError, match="unknown scene 'fetal23'; known scenes: fetal22"):
        builtin_region_names("fetal23")


def test_two_builds_are_identical():
    a = fetal22.build_fetal22()
    b = fetal22.build_fetal22()
    np.testing.assert_array_equal(a.surface.vertices, b.surface.vertices)
    np.testing.assert_array_equal(a.surface.faces, b.surface.faces)
    np.testing.assert_array_equal(a.mask.labels, b.mask.labels)
    np.testing.assert_array_equal(a.mask.affine, b.mask.affine)
    for name in a.regions:
        np.testing.assert_array_equal(a.regions[name], b.regions[name])


def test_mask_grid_is_ras_and_covers_the_skull_with_a_margin():
    mask = scene().mask
    assert np.all(np.diag(mask.affine)[:3] == 0.75) and mask.labels.dtype == np.uint8
    border = np.concatenate([mask.labels[[0, -1]].ravel(), mask.labels[:, [0, -1]].ravel(),
                             mask.labels[:, :, [0, -1]].ravel()])
    assert (border == SKULL).all()
    mask.check_covers(scene().surface.vertices, source="fetal22")


def test_unknown_scene_and_bad_parameters_are_one_line_errors():
    with pytest.raises(FoldframeError, match="unknown scene 'fetal23'; known scenes: fetal22"):
        builtin_scene("fetal23")
    with pytest.raises(FoldframeError, match="scene 'fetal22': .*gap"):
        builtin_scene("fetal22", gap=2.0)
    with pytest.raises(FoldframeError, match="skull_gap must be in"):
        builtin_scene("fetal22", skull_gap=0.0)
    with pytest.raises(FoldframeError, match=r"skull_gap=0.5, \d+ initial vertices lie in constraint voxels"):
        builtin_scene("fetal22", skull_gap=0.5, voxel_size=0.75)
    assert builtin_scene("fetal22", skull_gap=0.5, voxel_size=0.5).mask.shape[0] > 120  # a tight skull, finer voxels
    with pytest.raises(FoldframeError, match="subdivisions must be an integer"):
        builtin_scene("fetal22", subdivisions=2.5)
