"""Conformalized mean curvature flow irons out small bumps first and keeps the overall shape."""
import numpy as np

from foldframe.geometry.curvature_flow import conformal_mean_curvature_flow
from foldframe.geometry.measures import mean_curvature, total_area
from foldframe.geometry.remesh import gpytoolbox


def bump_pattern(u):
    """(n,) the bumps' pattern on unit directions u: 8 periods around the equator (about 20 mm apart)."""
    return np.sin(8 * np.arctan2(u[:, 1], u[:, 0])) * np.sin(8 * np.arccos(u[:, 2]))


def bumpy_ellipsoid():
    """An ellipsoid of half-axes 20 x 30 x 15 mm with bumps 3% of its radius high; and the unit directions."""
    v, f = gpytoolbox().icosphere(5)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    bumps = 1.0 + 0.03 * bump_pattern(u)
    return u * bumps[:, None] * np.array([20.0, 30.0, 15.0]), np.asarray(f, dtype=np.int64), u


def test_the_bumps_go_the_ellipsoid_stays_and_area_and_centroid_are_kept():
    vertices, faces, u = bumpy_ellipsoid()
    flowed = conformal_mean_curvature_flow(vertices, faces, steps=3, delta=1e-3)
    pattern = bump_pattern(u)
    bumps = [abs(mean_curvature(x, faces) @ pattern) / (pattern @ pattern) for x in (vertices, flowed)]
    assert bumps[0] > 0.02 and bumps[1] < bumps[0] / 5     # 1/mm: the bumps' curvature mostly gone
    extents = np.ptp(flowed, axis=0)
    assert np.allclose(extents / extents[1], [40 / 60, 1.0, 30 / 60], atol=0.05)   # the ellipsoid's proportions
    assert abs(total_area(flowed, faces) / total_area(vertices, faces) - 1) < 1e-9
    assert np.allclose(flowed.mean(axis=0), vertices.mean(axis=0), atol=1e-9)
