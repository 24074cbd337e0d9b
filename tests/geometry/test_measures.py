"""Tests of foldframe.geometry.measures against shapes whose geometry is known exactly.

Tolerances come from the mesh resolution (edge length h, angular step) and the
order of each estimator; where an estimator is known not to converge pointwise
(irregular vertices, obtuse triangles) the test says so and bounds the error
instead of pretending it vanishes.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from scipy.integrate import quad
from scipy.special import elliprg

from foldframe.geometry.snapshot_measures import SnapshotMeasures, measure_snapshot
from foldframe.geometry.measures import (
    convex_hull_area,
    curvature_map_difference,
    face_areas,
    gaussian_curvature,
    gyrification_index,
    mean_abs_gaussian_curvature,
    mean_curvature,
    region_mean,
    total_area,
    vertex_areas,
)

# --------------------------------------------------------------------------
# test shapes
# --------------------------------------------------------------------------


def icosphere(level: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Subdivided icosahedron with every vertex on the sphere (outward faces)."""
    mesh = trimesh.creation.icosphere(subdivisions=level, radius=radius)
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def ellipsoid(level: int, semi_axes: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere stretched along x, y, z: every vertex is on the ellipsoid."""
    vertices, faces = icosphere(level)
    return vertices * np.asarray(semi_axes), faces


def torus(major: float, minor: float, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Regular (sections x sections) grid torus around z, outward faces.

    Vertex rings sit at minor angle 2 pi j / sections, so with an even number
    of sections there are vertices exactly on the outer and inner equators.
    """
    mesh = trimesh.creation.torus(major_radius=major, minor_radius=minor,
                                  major_sections=sections, minor_sections=sections)
    return np.array(mesh.vertices), np.array(mesh.faces, dtype=np.int64)


def valence(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Number of faces (= of edges, on a closed mesh) at each vertex."""
    return np.bincount(faces.ravel(), minlength=n_vertices)


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(n_faces, 3)`` lengths of the edge opposite each corner."""
    corners = vertices[faces]
    return np.linalg.norm(corners[:, [2, 0, 1]] - corners[:, [1, 2, 0]], axis=2)


def vertex_at(vertices: np.ndarray, point) -> int:
    """Index of the mesh vertex exactly at ``point``."""
    index = int(np.argmin(np.linalg.norm(vertices - np.asarray(point), axis=1)))
    assert np.allclose(vertices[index], point, atol=1e-12)
    return index


def ellipsoid_curvatures(points: np.ndarray, semi_axes) -> tuple[np.ndarray, np.ndarray]:
    """Exact (H, K) of x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 at points on it.

    K = 1 / (a^2 b^2 c^2 (x^2/a^4 + y^2/b^4 + z^2/c^4)^2); H = div(n) / 2 with
    n = grad F / |grad F| (outward, so H > 0): for F with gradient g and
    constant Hessian D, div(n) = (tr(D) |g|^2 - g.D.g) / |g|^3.
    """
    inverse_sq = np.asarray(semi_axes, dtype=float) ** -2
    gradient = 2.0 * points * inverse_sq
    hessian_diagonal = 2.0 * inverse_sq
    gradient_norm = np.linalg.norm(gradient, axis=1)
    divergence = (hessian_diagonal.sum() * gradient_norm ** 2
                  - (gradient ** 2 * hessian_diagonal).sum(axis=1)) / gradient_norm ** 3
    a, b, c = semi_axes
    k = 1.0 / ((a * b * c) ** 2 * ((points ** 2 * inverse_sq ** 2).sum(axis=1)) ** 2)
    return divergence / 2.0, k


def ellipsoid_area(semi_axes) -> float:
    """Exact ellipsoid area 4 pi abc R_G(1/a^2, 1/b^2, 1/c^2) (Carlson's integral)."""
    a, b, c = semi_axes
    return float(4.0 * np.pi * a * b * c * elliprg(a ** -2, b ** -2, c ** -2))


# --------------------------------------------------------------------------
# small hand-checked example
# --------------------------------------------------------------------------

# The corner of the unit cube: three right triangles of area 1/2 and the
# equilateral face of side sqrt(2), area sqrt(3)/2.  Faces counter-clockwise
# from outside.
TETRA_VERTICES = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TETRA_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def test_areas_of_a_unit_corner_tetrahedron():
    np.testing.assert_allclose(face_areas(TETRA_VERTICES, TETRA_FACES),
                               [0.5, 0.5, 0.5, np.sqrt(3) / 2], rtol=1e-15)
    assert total_area(TETRA_VERTICES, TETRA_FACES) == pytest.approx(1.5 + np.sqrt(3) / 2, rel=1e-15)
    # origin: a third of the three right triangles; the others also get the
    # equilateral face's third.
    third = 1.0 / 3.0
    np.testing.assert_allclose(vertex_areas(TETRA_VERTICES, TETRA_FACES),
                               [1.5 * third] + [third * (1.0 + np.sqrt(3) / 2)] * 3, rtol=1e-15)


def test_angle_defect_of_a_unit_corner_tetrahedron():
    # Angles at the origin: three right angles -> defect 2 pi - 3 pi/2 = pi/2.
    # At each other vertex: 2 x 45 degrees + 60 degrees -> defect 2 pi - 5 pi/6.
    defect = np.array([np.pi / 2] + [2 * np.pi - 5 * np.pi / 6] * 3)
    k = gaussian_curvature(TETRA_VERTICES, TETRA_FACES)
    np.testing.assert_allclose(k * vertex_areas(TETRA_VERTICES, TETRA_FACES), defect, rtol=1e-14)


# --------------------------------------------------------------------------
# sphere
# --------------------------------------------------------------------------

SPHERE_RADIUS = 10.0  # mm
SPHERE_LEVEL = 4      # 2562 vertices, edges h <= 0.083 R


@pytest.fixture(scope="module")
def sphere():
    return icosphere(SPHERE_LEVEL, SPHERE_RADIUS)


def test_sphere_area_is_below_4_pi_r2_by_at_most_the_circumradius_bound(sphere):
    vertices, faces = sphere
    # The mesh is a convex polyhedron inscribed in the sphere, so its area is
    # smaller.  Projecting each flat face radially onto the sphere magnifies
    # area by at most (R/d)^2 with d = sqrt(R^2 - rho^2) the distance of the
    # face plane from the centre (rho its circumradius), hence
    # 0 < 1 - A_mesh / (4 pi R^2) <= (rho_max / R)^2.
    lengths = edge_lengths(vertices, faces)
    circumradii = lengths.prod(axis=1) / (4.0 * face_areas(vertices, faces))
    deficit = 1.0 - total_area(vertices, faces) / (4.0 * np.pi * SPHERE_RADIUS ** 2)
    assert 0.0 < deficit <= (circumradii.max() / SPHERE_RADIUS) ** 2


def test_sphere_is_its_own_convex_hull(sphere):
    vertices, faces = sphere
    assert convex_hull_area(vertices) == pytest.approx(total_area(vertices, faces), rel=1e-12)
    assert gyrification_index(vertices, faces) == pytest.approx(1.0, abs=1e-9)


def test_sphere_gauss_bonnet_is_exact(sphere):
    vertices, faces = sphere
    k = gaussian_curvature(vertices, faces)
    # sum of angle defects = 2 pi chi exactly for any closed mesh; only
    # round-off remains.
    assert np.sum(k * vertex_areas(vertices, faces)) == pytest.approx(4.0 * np.pi, abs=1e-9)


def test_sphere_gaussian_curvature_is_1_over_r2(sphere):
    vertices, faces = sphere
    k_times_r2 = gaussian_curvature(vertices, faces) * SPHERE_RADIUS ** 2
    h_over_r = edge_lengths(vertices, faces).max() / SPHERE_RADIUS
    # The mean over vertices is a second-order estimate: allow (h/R)^2 (~0.7%).
    assert abs(mean_abs_gaussian_curvature(vertices, faces) * SPHERE_RADIUS ** 2 - 1.0) <= h_over_r ** 2
    # Pointwise, the valence-6 vertices are within 1% (measured <= 0.5% for
    # levels 3-5).  The 12 valence-5 vertices of an icosphere carry a ~15% error
    # that does NOT shrink with refinement: the barycentric area is the wrong
    # normalisation there.  Bound it so a regression shows.
    regular = valence(faces, len(vertices)) == 6
    assert np.abs(k_times_r2[regular] - 1.0).max() < 0.01
    assert np.abs(k_times_r2[~regular] - 1.0).max() < 0.16


def test_sphere_mean_curvature_is_plus_1_over_r(sphere):
    vertices, faces = sphere
    h = mean_curvature(vertices, faces)
    h_over_r = edge_lengths(vertices, faces).max() / SPHERE_RADIUS
    # Positive on a convex sphere, second order in h (measured 1e-5 relative).
    assert np.all(h > 0)
    np.testing.assert_allclose(h * SPHERE_RADIUS, 1.0, atol=h_over_r ** 2)


# --------------------------------------------------------------------------
# ellipsoid
# --------------------------------------------------------------------------

SEMI_AXES = (30.0, 20.0, 10.0)  # mm


def test_ellipsoid_area_converges_at_second_order_to_the_exact_value():
    exact = ellipsoid_area(SEMI_AXES)
    deficits = [1.0 - total_area(*ellipsoid(level, SEMI_AXES)) / exact for level in (3, 4)]
    # Inscribed convex polyhedron: always below the exact area; halving the
    # edges divides the deficit by ~4 (measured 3.99).
    assert all(d > 0 for d in deficits)
    assert deficits[1] < 0.002
    assert 3.5 < deficits[0] / deficits[1] < 4.5


def test_ellipsoid_gaussian_curvature_matches_the_closed_form():
    vertices, faces = ellipsoid(4, SEMI_AXES)
    _, k_exact = ellipsoid_curvatures(vertices, SEMI_AXES)
    relative_error = np.abs(gaussian_curvature(vertices, faces) / k_exact - 1.0)
    regular = valence(faces, len(vertices)) == 6
    # Regular vertices: first order in h (3.7% -> 1.5% -> 0.8% for levels
    # 3, 4, 5); at level 4 allow 2%.  The 12 valence-5 vertices: the same
    # resolution-independent ~15% as on the sphere.
    assert relative_error[regular].max() < 0.02
    assert relative_error.max() < 0.16
    coarser_vertices, coarser_faces = ellipsoid(3, SEMI_AXES)
    _, k_coarser = ellipsoid_curvatures(coarser_vertices, SEMI_AXES)
    coarser_error = np.abs(gaussian_curvature(coarser_vertices, coarser_faces) / k_coarser - 1.0)
    assert relative_error[regular].max() < 0.6 * coarser_error[valence(coarser_faces, len(coarser_vertices)) == 6].max()


def test_ellipsoid_curvatures_at_the_ends_of_the_axes():
    a, b, c = SEMI_AXES
    vertices, faces = ellipsoid(4, SEMI_AXES)
    k = gaussian_curvature(vertices, faces)
    h = mean_curvature(vertices, faces)
    # At (a, 0, 0) the principal curvatures are a/b^2 and a/c^2, etc.
    for end, (kappa1, kappa2) in {(a, 0, 0): (a / b ** 2, a / c ** 2),
                                  (0, b, 0): (b / a ** 2, b / c ** 2),
                                  (0, 0, c): (c / a ** 2, c / b ** 2)}.items():
        i = vertex_at(vertices, end)
        # level 4: measured <= 1.1% for K and H at these (valence-6) vertices.
        assert k[i] == pytest.approx(kappa1 * kappa2, rel=0.02)
        assert h[i] == pytest.approx((kappa1 + kappa2) / 2, rel=0.02)


def test_ellipsoid_mean_curvature_matches_the_closed_form():
    errors = {}
    for level in (3, 4):
        vertices, faces = ellipsoid(level, SEMI_AXES)
        h_exact, _ = ellipsoid_curvatures(vertices, SEMI_AXES)
        errors[level] = np.abs(mean_curvature(vertices, faces) / h_exact - 1.0)
    # The cotangent formula converges in the mean but not pointwise on a mesh
    # with obtuse, non-Delaunay triangles (40% of this stretched icosphere's
    # faces are obtuse): the worst vertex stays at ~8% whatever the level,
    # while the RMS error is first order (1.2% -> 0.5% -> 0.23%).
    assert errors[4].max() < 0.10
    assert np.sqrt(np.mean(errors[4] ** 2)) < 0.01
    assert np.sqrt(np.mean(errors[4] ** 2)) < 0.6 * np.sqrt(np.mean(errors[3] ** 2))


# --------------------------------------------------------------------------
# torus
# --------------------------------------------------------------------------

MAJOR, MINOR = 20.0, 12.0   # mm; r/R = 0.6 so that the area beats the hull's
TORUS_SECTIONS = 64


@pytest.fixture(scope="module")
def fat_torus():
    return torus(MAJOR, MINOR, TORUS_SECTIONS)


def test_torus_gauss_bonnet_total_curvature_is_zero(fat_torus):
    vertices, faces = fat_torus
    k = gaussian_curvature(vertices, faces)
    assert np.sum(k * vertex_areas(vertices, faces)) == pytest.approx(0.0, abs=1e-9)


def test_torus_gaussian_curvature_on_the_equators(fat_torus):
    vertices, faces = fat_torus
    k = gaussian_curvature(vertices, faces)
    outer = vertex_at(vertices, (MAJOR + MINOR, 0, 0))
    inner = vertex_at(vertices, (MAJOR - MINOR, 0, 0))
    # Regular grid: second order in the angular step 2 pi / n; measured
    # constant ~0.1, allow 0.25 (here 0.24%).
    tolerance = 0.25 * (2 * np.pi / TORUS_SECTIONS) ** 2
    assert k[outer] == pytest.approx(1.0 / (MINOR * (MAJOR + MINOR)), rel=tolerance)
    assert k[inner] == pytest.approx(-1.0 / (MINOR * (MAJOR - MINOR)), rel=tolerance)


def test_torus_mean_curvature_everywhere(fat_torus):
    vertices, faces = fat_torus
    # At minor angle phi: H = (R + 2 r cos phi) / (2 r (R + r cos phi)).
    cos_phi = (np.hypot(vertices[:, 0], vertices[:, 1]) - MAJOR) / MINOR
    h_exact = (MAJOR + 2 * MINOR * cos_phi) / (2 * MINOR * (MAJOR + MINOR * cos_phi))
    # Second order in 2 pi / n as above, in units of 1/r.
    tolerance = 0.25 * (2 * np.pi / TORUS_SECTIONS) ** 2 / MINOR
    np.testing.assert_allclose(mean_curvature(vertices, faces), h_exact, atol=tolerance)


def test_torus_area_hull_and_gyrification_index(fat_torus):
    vertices, faces = fat_torus
    area = total_area(vertices, faces)
    hull = convex_hull_area(vertices)
    # The grid is inscribed: deficit second order in the step (measured
    # 0.58 (pi/n)^2).
    step_sq = (np.pi / TORUS_SECTIONS) ** 2
    assert 0.0 < 1.0 - area / (4 * np.pi ** 2 * MAJOR * MINOR) < step_sq
    # Exact hull: outer half of the tube 2 pi r (pi R + 2 r) + two flat discs pi R^2.
    exact_hull = 2 * np.pi * MINOR * (np.pi * MAJOR + 2 * MINOR) + 2 * np.pi * MAJOR ** 2
    assert 0.0 < 1.0 - hull / exact_hull < step_sq
    gi = gyrification_index(vertices, faces)
    assert gi == pytest.approx(area / hull, rel=1e-12)
    assert gi > 1.04  # exact value 1.0457


def test_thin_torus_has_gyrification_index_below_one():
    # The 3D GI is not bounded below by 1: for r/R < 0.44 the hull (outer half
    # tube plus two flat discs) has more area than the whole torus.
    vertices, faces = torus(20.0, 5.0, 48)
    assert gyrification_index(vertices, faces) < 1.0


# --------------------------------------------------------------------------
# a folded (non-convex) sphere
# --------------------------------------------------------------------------

FOLD_RADIUS, FOLD_DEPTH, FOLD_RINGS = 10.0, 0.1, 8  # mm, fraction, ridges


def folded_sphere(level: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sphere with ring-shaped gyri and sulci, r = R (1 + eps cos(k theta)).

    cos(k theta) is a polynomial in z for even k, so the surface is smooth.
    Returns vertices, faces and cos(k theta) per vertex (+1 crowns, -1 fundi).
    """
    unit, faces = icosphere(level)
    theta = np.arccos(np.clip(unit[:, 2], -1.0, 1.0))
    fold = np.cos(FOLD_RINGS * theta)
    return unit * (FOLD_RADIUS * (1.0 + FOLD_DEPTH * fold))[:, None], faces, fold


def folded_sphere_area() -> float:
    """Exact area by quadrature: 2 pi int r sqrt(r^2 + r'^2) sin(theta) dtheta."""
    def r(theta):
        return FOLD_RADIUS * (1.0 + FOLD_DEPTH * np.cos(FOLD_RINGS * theta))

    def dr(theta):
        return -FOLD_RADIUS * FOLD_DEPTH * FOLD_RINGS * np.sin(FOLD_RINGS * theta)

    integral, _ = quad(lambda t: r(t) * np.sqrt(r(t) ** 2 + dr(t) ** 2) * np.sin(t),
                       0.0, np.pi, limit=200, epsabs=0.0, epsrel=1e-12)
    return 2.0 * np.pi * integral


def test_folded_sphere_area_converges_and_its_gi_exceeds_one():
    exact = folded_sphere_area()
    errors = [abs(1.0 - total_area(*folded_sphere(level)[:2]) / exact) for level in (3, 4, 5)]
    # second order: each subdivision divides the error by ~4 (measured 3.9, 4.0)
    assert errors[0] / errors[1] > 3.5 and errors[1] / errors[2] > 3.5
    gi = gyrification_index(*folded_sphere(5)[:2])
    # GI excess (~0.0096) is far above the level-5 area error (~0.0011).
    assert gi - 1.0 > 5 * errors[-1]


def test_folded_sphere_crowns_positive_fundi_negative():
    vertices, faces, fold = folded_sphere(5)
    h = mean_curvature(vertices, faces)
    assert np.all(h[fold > 0.95] > 0)
    assert np.all(h[fold < -0.95] < 0)


# --------------------------------------------------------------------------
# degenerate triangles
# --------------------------------------------------------------------------


@pytest.mark.parametrize("offset", [0.0, 1e-14, 1e-9])
def test_sliver_triangle_gives_finite_values(offset):
    vertices, faces = icosphere(2, 10.0)
    i, j, k = faces[0]
    # Move k onto (or just off) the middle of edge ij: face 0 becomes a sliver,
    # its neighbours very obtuse.  Offsets 0 and 1e-14 mm fall under the
    # degeneracy threshold (zero cotangent weights); 1e-9 mm gives cotangents
    # ~1e9 whose contributions must still cancel.
    midpoint = (vertices[i] + vertices[j]) / 2
    vertices[k] = midpoint + offset * midpoint / np.linalg.norm(midpoint)
    snapshot = measure_snapshot(vertices, faces)
    for values in (face_areas(vertices, faces), vertex_areas(vertices, faces),
                   gaussian_curvature(vertices, faces), mean_curvature(vertices, faces),
                   snapshot.mean_curvature,
                   [snapshot.area, snapshot.gyrification_index, snapshot.mean_abs_gaussian_curvature]):
        assert np.all(np.isfinite(values))
    # and of the size of a sphere's curvature (1/R = 0.1/mm; measured 0.19)
    assert np.abs(snapshot.mean_curvature).max() < 3.0 / 10.0
    # the angles stay well defined, so Gauss-Bonnet still holds
    k_values = gaussian_curvature(vertices, faces)
    assert np.sum(k_values * vertex_areas(vertices, faces)) == pytest.approx(4 * np.pi, abs=1e-9)


def test_coincident_vertices_give_finite_values():
    vertices, faces = icosphere(2, 10.0)
    i, j, _ = faces[0]
    vertices[j] = vertices[i]  # zero-length edge
    assert np.all(np.isfinite(gaussian_curvature(vertices, faces)))
    assert np.all(np.isfinite(mean_curvature(vertices, faces)))


# --------------------------------------------------------------------------
# snapshot
# --------------------------------------------------------------------------


def test_measure_snapshot_agrees_with_the_single_measures():
    vertices, faces, _ = folded_sphere(3)
    snapshot = measure_snapshot(vertices, faces)
    assert isinstance(snapshot, SnapshotMeasures)
    assert snapshot.area == pytest.approx(total_area(vertices, faces), rel=1e-14)
    assert snapshot.gyrification_index == pytest.approx(gyrification_index(vertices, faces), rel=1e-14)
    assert snapshot.mean_abs_gaussian_curvature == pytest.approx(
        mean_abs_gaussian_curvature(vertices, faces), rel=1e-14)
    np.testing.assert_allclose(snapshot.mean_curvature, mean_curvature(vertices, faces), rtol=1e-14)
    assert snapshot.mean_curvature.shape == (len(vertices),)


def test_snapshot_is_frozen():
    snapshot = measure_snapshot(*icosphere(1))
    with pytest.raises(dataclasses.FrozenInstanceError):
        snapshot.area = 0.0
    with pytest.raises(ValueError):
        snapshot.mean_curvature[0] = 0.0


# --------------------------------------------------------------------------
# region statistics
# --------------------------------------------------------------------------


def test_region_mean_over_a_mask():
    values = np.array([1.0, 2.0, 3.0, 10.0])
    assert region_mean(values, np.array([True, True, True, False])) == pytest.approx(2.0)
    assert region_mean(values, np.array([False, False, False, True])) == 10.0


@pytest.mark.parametrize("mask, message", [
    (np.zeros(4, dtype=bool), "selects no vertex"),
    (np.ones(3, dtype=bool), "shape"),
    (np.ones(4, dtype=int), "boolean"),
])
def test_region_mean_rejects_bad_masks(mask, message):
    with pytest.raises(ValueError, match=message) as caught:
        region_mean(np.arange(4.0), mask)
    assert "\n" not in str(caught.value)


def test_curvature_map_difference_inside_and_outside():
    h = np.array([1.0, 1.0, 0.0, 0.0, 5.0])
    baseline = np.array([0.0, 2.0, 0.0, 0.0, 1.0])
    inside = np.array([True, True, False, False, False])
    # inside: differences (1, -1) -> RMS 1; outside: (0, 0, 4) -> RMS 4/sqrt(3)
    result = curvature_map_difference(h, baseline, inside)
    assert result == pytest.approx({"rms_inside": 1.0, "rms_outside": 4.0 / np.sqrt(3.0)})
    # without a region: all five differences (1, -1, 0, 0, 4) -> sqrt(18/5)
    assert curvature_map_difference(h, baseline) == pytest.approx({"rms_all": np.sqrt(18.0 / 5.0)})


def test_curvature_map_difference_rejects_bad_inputs():
    h = np.zeros(3)
    with pytest.raises(ValueError, match="shape"):
        curvature_map_difference(h, np.zeros(4))
    with pytest.raises(ValueError, match="shape"):
        curvature_map_difference(h, h, np.ones(4, dtype=bool))
    with pytest.raises(ValueError, match="selects no vertex"):
        curvature_map_difference(h, h, np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="no outside"):
        curvature_map_difference(h, h, np.ones(3, dtype=bool))
