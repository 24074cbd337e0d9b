"""`fetal22`: a synthetic fetal brain at about 22 gestational weeks, built from formulas.

The paper's initial surface came from one non-public fetal MRI (22 weeks, 21,136
triangles).  This scene is a deterministic synthetic stand-in of the same size and
stage: a nearly smooth, brain-shaped closed surface with a shallow interhemispheric
groove, a skull a few mm outside it, lateral ventricles and basal ganglia / thalami
inside, and a labelled "central" band for the regional hypotheses (3 and 4).

Coordinates are world mm, RAS (+x right, +y anterior, +z superior), brain centre at
the origin.  The surface is star-shaped about the centre: vertex ``i`` lies at
``r(u_i) u_i`` for the unit directions ``u_i`` of an icosphere, so the smooth surface's
inside test is ``|p| < r(p / |p|)``; the mesh's flat triangles are chords of it, within
0.1 mm of it at subdivisions=5 (0.03 mm at 6): inside where it is convex, outside in
the groove.

Dimensions (approximate by design; measured on the built surface, subdivisions=5)

=============================  ============  ================================================
quantity                       value         note
=============================  ============  ================================================
fronto-occipital length (y)    65 mm         brain (not skull) FOD at 21-23 GW
biparietal width (x)           55 mm         widest posterior of centre; frontal lobes narrower
height (z)                     47 mm         flatter base; slight temporal bulge
interhemispheric groove        3 mm deep     below the groove-free surface at the vertex
                                             (2.3-2.5 mm below the surface 6 mm to either
                                             side); 5 mm wide (FWHM); fades towards the base
skull                          2 mm gap      radial gap outside the groove-free surface
                                             (``skull_gap``); it does not follow the groove
ventricles                     2 ellipsoids  one per hemisphere, posterior ends diverging
basal ganglia / thalami        4 ellipsoids  paired, near the centre
inner tissue clearance         >= 8 mm       from the initial surface (measured 9.8 mm)
surface area                   10,100 mm2    enclosed volume 92 mL (with the ventricles and
                                             deep grey matter)
=============================  ============  ================================================

The linear dimensions were chosen to lie within the normal ranges that fetal MRI
biometry reports for 21-23 gestational weeks; they are round approximate values, not
the medians of any one table.  Sources: Canto Moreira et al. 2011, "Measurements of
the normal fetal brain at gestation weeks 17 to 23: a MRI study", Neuroradiology
53:43-48; Conte et al. 2018, "Prenatal brain MR imaging: reference linear biometric
centiles between 20 and 24 gestational weeks", AJNR 39:963-967; Kyriakopoulou et al.
2017, "Normative biometry of the fetal brain using magnetic resonance imaging", Brain
Struct Funct 222:2295-2307.  The positions and sizes of the deep structures are
schematic (a 22-week brain's ventricular zone is thick and its ventricles relatively
large), chosen to keep the inner tissue within about 60% of the brain's size.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from foldframe.errors import FoldframeError
from foldframe.geometry.vertex_order import VERTEX_ORDERS, locality_order, renumbered
from foldframe.io.icosphere_cache import cached_icosphere
from foldframe.geometry.voxel_mask import BASAL_GANGLIA_THALAMI, SKULL, STANDARD_LABEL_NAMES, VENTRICLES, VoxelMask
from foldframe.core.scene import Scene
from foldframe.core.surface import Surface

NAME = "fetal22"

# The documented extents of the surface (mm): the table above, checked by the tests.
DIMENSIONS_MM = {"x": 55.0, "y": 65.0, "z": 47.0}
INNER_CLEARANCE_MM = 8.0  # least distance from the initial surface to ventricles and deep grey matter

# Groove-free shape: a superellipsoid-like radial function (semi-axes in mm).
HALF_WIDTH = 27.3            # x, before the fronto-occipital taper
HALF_LENGTH_FRONT = 33.0     # +y
HALF_LENGTH_BACK = 33.2      # -y
HALF_HEIGHT_TOP = 25.0       # +z
HALF_HEIGHT_BOTTOM = 22.5    # -z
FRONTAL_TAPER = 0.10         # relative narrowing of the width towards the frontal pole
BASE_FLATTENING = 0.5        # extra superellipse exponent at the base (2 = ellipsoid)
TEMPORAL_BULGE = 0.05        # relative bulge of each temporal lobe
TEMPORAL_DIRECTION = np.array([0.82, 0.15, -0.55])  # right temporal lobe; mirrored for the left
TEMPORAL_SPREAD = 0.06       # angular spread of the bulge (in 1 - cos(angle))

GROOVE_DEPTH = 3.0           # mm below the groove-free surface at the dorsal midline
GROOVE_FWHM = 5.0            # mm, full width at half depth
GROOVE_FADE = (-0.3, 0.3)    # u_z over which the groove fades in, from nothing at the base

CENTRAL_Y = -2.0             # mm, centre line of the central band (slightly posterior of mid)
CENTRAL_WIDTH = 9.0          # mm, along y
CENTRAL_X_MAX = -4.0         # mm: the band starts just lateral of the groove, left hemisphere
CENTRAL_Z_MIN = -3.0         # mm: about the level of the lateral (Sylvian) fissure

GRID_MARGIN = 3              # voxels of skull beyond the box of the skull's inner surface


@dataclass(frozen=True)
class _Ellipsoid:
    """An ellipsoid (mm) turned by ``yaw`` degrees about z; for the left-hemisphere ones a
    positive yaw turns the posterior end of the y axis outwards (to -x)."""

    centre: tuple[float, float, float]
    semi_axes: tuple[float, float, float]
    yaw: float = 0.0

    def mirrored(self) -> "_Ellipsoid":
        """The mirror image in the midsagittal plane x = 0."""
        return _Ellipsoid((-self.centre[0], self.centre[1], self.centre[2]), self.semi_axes, -self.yaw)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: points (n, 3) mm inside (or on) the ellipsoid."""
        c, s = np.cos(np.radians(self.yaw)), np.sin(np.radians(self.yaw))
        axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # columns: the ellipsoid's axes
        local = (points - np.asarray(self.centre)) @ axes
        return ((local / np.asarray(self.semi_axes)) ** 2).sum(axis=1) <= 1.0


LEFT_VENTRICLE = _Ellipsoid((-8.0, -3.0, 5.0), (3.5, 15.0, 5.0), yaw=8.0)
LEFT_THALAMUS = _Ellipsoid((-5.5, -6.0, -1.0), (4.5, 7.0, 5.5))
LEFT_BASAL_GANGLIA = _Ellipsoid((-12.0, 4.0, -2.0), (3.5, 8.0, 6.0))


def build_fetal22(subdivisions: int = 5, voxel_size: float = 0.75, skull_gap: float = 2.0,
                  vertex_order: Literal["as-built", "rcm"] = "as-built") -> Scene:
    """Build the synthetic 22-week fetal brain scene.

    subdivisions : icosphere subdivisions of the surface (5 -> 10,242 vertices and 20,480
        faces, near the paper's 21,136 triangles; 6 -> 40,962; 7 -> 163,842); the same
        shape at every level.  Below 5 the 5 mm groove is barely resolved.
    voxel_size : mm, isotropic voxel edge of the mask
    skull_gap : mm, radial gap between the groove-free surface and the skull
    vertex_order : ``"as-built"`` (the icosphere's) or ``"rcm"``, a locality order that makes
        steps on 40k vertices and more faster (:mod:`foldframe.geometry.vertex_order`); the same
        surface and regions, its vertices numbered otherwise (so per-vertex seed noise differs)

    Deterministic (no random numbers).  Raises :class:`FoldframeError` for parameters
    out of range or that would put initial vertices inside constraint voxels.
    """
    _check_params(subdivisions, voxel_size, skull_gap)
    if vertex_order not in VERTEX_ORDERS:
        raise FoldframeError(f"{NAME}: vertex_order must be one of {', '.join(map(repr, VERTEX_ORDERS))}, "
                             f"got {vertex_order!r}")
    surface = build_surface(subdivisions, vertex_order)
    mask = build_mask(voxel_size, skull_gap)
    touching = np.flatnonzero(mask.lookup(surface.vertices))
    if touching.size:
        raise FoldframeError(f"{NAME}: with voxel_size={voxel_size} and skull_gap={skull_gap}, {touching.size} "
                             "initial vertices lie in constraint voxels; use a skull_gap above about half a voxel "
                             f"diagonal ({voxel_size * np.sqrt(3) / 2:.2f} mm) or a smaller voxel_size")
    return Scene(surface=surface, mask=mask, regions=build_regions(surface.vertices), name=NAME,
                 description=(f"Synthetic fetal brain at about 22 gestational weeks (foldframe built-in, "
                              f"subdivisions={subdivisions}, voxel_size={voxel_size} mm, skull_gap={skull_gap} mm"
                              + (f", vertex_order={vertex_order}" if vertex_order != "as-built" else "") + "): "
                              "a nearly smooth 65 x 55 x 47 mm surface with a shallow interhemispheric groove, "
                              "a skull mask, lateral ventricles and basal ganglia / thalami; a stand-in for the "
                              "paper's non-public fetal MRI."))


def _check_params(subdivisions: int, voxel_size: float, skull_gap: float) -> None:
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)) or not 3 <= subdivisions <= 8:
        raise FoldframeError(f"{NAME}: subdivisions must be an integer in 3..8, got {subdivisions!r}")
    if not (_is_number(voxel_size) and 0.1 <= voxel_size <= 3.0):
        raise FoldframeError(f"{NAME}: voxel_size must be in 0.1..3 mm, got {voxel_size!r}")
    if not (_is_number(skull_gap) and 0.0 < skull_gap <= 20.0):
        raise FoldframeError(f"{NAME}: skull_gap must be in (0, 20] mm, got {skull_gap!r}")


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and bool(np.isfinite(value))


# --- shape -----------------------------------------------------------------------------------------
def smooth_radius(u: np.ndarray) -> np.ndarray:
    """Radius of the groove-free brain, (n,) float64 mm, along unit directions u (n, 3)."""
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    ax = HALF_WIDTH * (1.0 - FRONTAL_TAPER * uy)
    ay = np.where(uy > 0, HALF_LENGTH_FRONT, HALF_LENGTH_BACK)
    az = np.where(uz > 0, HALF_HEIGHT_TOP, HALF_HEIGHT_BOTTOM)
    # The halves join smoothly at u_y = 0 and u_z = 0, where their terms vanish.
    p = 2.0 + BASE_FLATTENING * np.clip(-uz, 0.0, None) ** 2
    r = (np.abs(ux / ax) ** p + np.abs(uy / ay) ** p + np.abs(uz / az) ** p) ** (-1.0 / p)
    temporal = TEMPORAL_DIRECTION / np.linalg.norm(TEMPORAL_DIRECTION)
    for side in (1.0, -1.0):
        d = temporal * np.array([side, 1.0, 1.0])
        r *= 1.0 + TEMPORAL_BULGE * np.exp(-(1.0 - u @ d) / TEMPORAL_SPREAD)
    return r


def groove_depth(u: np.ndarray, r_smooth: np.ndarray) -> np.ndarray:
    """Depth of the interhemispheric groove, (n,) float64 mm, at directions u (n, 3).

    A Gaussian across the midline in mm (lateral distance ``r_smooth * u_x``), full
    depth on the dorsal half, fading out over ``GROOVE_FADE`` towards the base.
    """
    sigma = GROOVE_FWHM / (2.0 * np.sqrt(2.0 * np.log(2.0)))
    t = np.clip((u[:, 2] - GROOVE_FADE[0]) / (GROOVE_FADE[1] - GROOVE_FADE[0]), 0.0, 1.0)
    fade = t * t * (3.0 - 2.0 * t)  # smoothstep
    return GROOVE_DEPTH * fade * np.exp(-0.5 * (r_smooth * u[:, 0] / sigma) ** 2)


def radius(u: np.ndarray) -> np.ndarray:
    """Radius of the brain surface with its groove, (n,) float64 mm, along unit directions u (n, 3)."""
    r_smooth = smooth_radius(u)
    return r_smooth - groove_depth(u, r_smooth)


def build_surface(subdivisions: int, vertex_order: str = "as-built") -> Surface:
    """The brain surface: icosphere directions mapped radially, (4^s * 10 + 2) vertices, in the
    icosphere's vertex order or (``"rcm"``) a locality order (:mod:`foldframe.geometry.vertex_order`)."""
    u, faces = cached_icosphere(subdivisions)
    u /= np.linalg.norm(u, axis=1)[:, None]
    # A radial map (r > 0) of an outward-oriented icosphere is a closed, outward-oriented
    # 2-manifold without self-intersections by construction, so the load-time checks
    # (75% of the build time at subdivisions=7) are skipped; the tests run them.
    surface = Surface.from_arrays(u * radius(u)[:, None], faces, source=NAME,
                                  check=False)
    if vertex_order == "as-built":
        return surface
    vertices, faces = renumbered(surface.vertices, surface.faces, locality_order(surface.edges, surface.n_vertices))
    return Surface.from_arrays(vertices, faces, source=NAME, check=False)


# --- mask ------------------------------------------------------------------------------------------
def build_mask(voxel_size: float, skull_gap: float) -> VoxelMask:
    """The constraint mask: skull outside ``smooth_radius + skull_gap``, ventricles, deep grey matter.

    The grid is a box of ``voxel_size`` mm voxels with centres on multiples of
    ``voxel_size`` (so x = 0 is a voxel plane and the two hemispheres are mirror
    images), covering the skull's inner surface plus ``GRID_MARGIN`` voxels.
    """
    lo, hi = _skull_box(skull_gap)
    first = np.floor(lo / voxel_size).astype(int) - GRID_MARGIN
    last = np.ceil(hi / voxel_size).astype(int) + GRID_MARGIN
    axes = [voxel_size * np.arange(a, b + 1) for a, b in zip(first, last)]
    shape = tuple(len(a) for a in axes)
    labels = np.zeros(shape, dtype=np.uint8)
    yz = np.stack(np.meshgrid(axes[1], axes[2], indexing="ij"), axis=-1).reshape(-1, 2)
    for i, x in enumerate(axes[0]):  # one x-plane at a time keeps memory small at fine voxel sizes
        plane = np.column_stack([np.full(len(yz), x), yz])
        labels[i][_outside_skull(plane, skull_gap).reshape(shape[1:])] = SKULL
    # The ventricles come last: they win where they overlap the deep grey matter.
    for left, label in ((LEFT_THALAMUS, BASAL_GANGLIA_THALAMI), (LEFT_BASAL_GANGLIA, BASAL_GANGLIA_THALAMI),
                        (LEFT_VENTRICLE, VENTRICLES)):
        for ellipsoid in (left, left.mirrored()):
            _paint(labels, axes, ellipsoid, label)

    affine = np.diag([voxel_size, voxel_size, voxel_size, 1.0])
    affine[:3, 3] = voxel_size * first
    return VoxelMask(labels=labels, affine=affine, label_names=dict(STANDARD_LABEL_NAMES), source=NAME)


def _skull_box(skull_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """World box (lo, hi), (3,) each, mm, of the skull's inner surface, from a fixed set of directions."""
    u = cached_icosphere(4)[0]
    points = u * (smooth_radius(u) + skull_gap)[:, None]
    return points.min(axis=0), points.max(axis=0)


def _outside_skull(points: np.ndarray, skull_gap: float) -> np.ndarray:
    """(n,) bool: points (n, 3) mm at or beyond the skull's inner surface ``smooth_radius + skull_gap``."""
    d = np.linalg.norm(points, axis=1)
    u = np.where(d[:, None] > 0, points / np.maximum(d, 1e-300)[:, None], np.array([0.0, 0.0, 1.0]))
    return d >= smooth_radius(u) + skull_gap


def _paint(labels: np.ndarray, axes: list[np.ndarray], e: _Ellipsoid, label: int) -> None:
    """Set ``label`` on the voxels of ``labels`` (grid coordinates ``axes``, mm) whose centres lie inside e."""
    reach = max(e.semi_axes)
    box = tuple(slice(np.searchsorted(a, c - reach), np.searchsorted(a, c + reach, side="right"))
                for a, c in zip(axes, e.centre))
    sub = np.stack(np.meshgrid(*[a[b] for a, b in zip(axes, box)], indexing="ij"), axis=-1)
    region = labels[box]
    region[e.contains(sub.reshape(-1, 3)).reshape(region.shape)] = label


# --- regions ---------------------------------------------------------------------------------------
def build_regions(vertices: np.ndarray) -> dict[str, np.ndarray]:
    """Named per-vertex regions, each (n_vertices,) bool, from vertex positions (n_vertices, 3) mm.

    ``left`` (x < 0) and ``right`` (x > 0) hemispheres (vertices exactly on x = 0 are in
    neither); ``central``: a band ``CENTRAL_WIDTH`` mm wide in y around ``CENTRAL_Y``
    on the left lateral-dorsal surface, from just lateral of the groove down to the
    level of the lateral fissure, meant to become a central-sulcus-like fold.
    """
    x, y, z = vertices[:, 0], vertices[:, 1], vertices[:, 2]
    central = (np.abs(y - CENTRAL_Y) <= CENTRAL_WIDTH / 2) & (x <= CENTRAL_X_MAX) & (z >= CENTRAL_Z_MIN)
    return {"central": central, "left": x < 0, "right": x > 0}
