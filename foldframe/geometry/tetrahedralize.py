"""Tetrahedralizing a closed surface with gmsh, keeping the surface as the boundary exactly.

:func:`tetrahedralize` fills a closed, outward-oriented triangle surface with tetrahedra: the
surface's vertices are the first nodes of the result, unchanged to the bit, and its triangles
are the boundary of the tets (no Steiner point on the boundary), so a volumetric scene's outer
surface is the surface it was made from (its regions, mask and measures apply as they are).
Interior nodes are inserted by gmsh's 3D Delaunay refinement at a target edge length (by default
the surface's mean edge), and the tets are then optimised by gmsh's optimiser (sliver removal).
A :class:`PlateGrading` grades the size instead: fine tets through a layer under the surface (the
volumetric model's cortical plate), growing to the coarse edge length in the core.
Why gmsh (against TetGen, fTetWild and others, measured) is in docs/volume_meshes.md.

:func:`ball_mesh` makes a deterministic quality mesh of the unit ball with about a given number
of tets (for validation tests and benchmarks).

gmsh is a process-wide library: these functions use their own model and leave gmsh as they
found it (initialised or not); they are not safe to call from two threads at once.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from foldframe.errors import FoldframeError, SurfaceError
from foldframe.geometry.tet_quality import boundary_faces, positively_oriented

MESHER_VERSION = 1
"""Bumped when the meshing settings change (caches of meshes key on it and on gmsh's version)."""

REGULAR_TET_VOLUME = 1.0 / (6.0 * np.sqrt(2.0))
"""Volume of a regular tet of unit edge."""

EDGE_PER_GMSH_SIZE = 1.38
"""The median interior edge of gmsh's Delaunay meshes (after optimisation) per unit of its mesh size
option (measured 1.37-1.39 on a sphere and on fetal22); the size asked of gmsh is the edge wanted
divided by this."""


@dataclass(frozen=True)
class PlateGrading:
    """A mesh size graded by the depth below the surface (gmsh's Distance and Threshold fields).

    Tets within ``depth`` of the surface have edges of about ``edge``; from there the edge grows
    linearly with the depth to the volume's ``edge_length`` (the core's), reached at ``depth + ramp``.
    All lengths in the units of the surface (e.g. mm).  ``ramp`` None: twice the edge's growth
    (core edge - ``edge``), which keeps the size's gradient at 0.5 and the tets' quality.
    The surface's own edges are kept whatever ``edge`` is: give a surface meshed at about ``edge``.
    """

    edge: float
    depth: float
    ramp: float | None = None

    def ramp_for(self, core_edge: float) -> float:
        """The ramp's length for a core of edge ``core_edge``."""
        return 2.0 * max(core_edge - self.edge, 0.0) if self.ramp is None else float(self.ramp)

def mean_edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean length of the surface's edges (each counted once), in the units of ``vertices``."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges = np.unique(edges, axis=0)
    return float(np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1).mean())


def tetrahedralize(vertices: np.ndarray, faces: np.ndarray, edge_length: float | None = None, *,
                   plate: PlateGrading | None = None, source: str = "surface") -> tuple[np.ndarray, np.ndarray]:
    """Tets filling the closed surface ``vertices`` (n, 3) float64, ``faces`` (n_faces, 3).

    edge_length : target edge of the interior tets (units of ``vertices``, e.g. mm); None: the
        surface's mean edge length.  The boundary keeps the surface's own edges whatever it is.
    plate : grade the size instead: ``plate.edge`` within ``plate.depth`` of the surface, growing to
        ``edge_length`` (then the core's edge; None: 3 ``plate.edge``) deeper in (:class:`PlateGrading`)
    source : names the surface in messages

    Returns ``nodes`` (n_nodes, 3) float64, of which ``nodes[:n]`` is ``vertices`` exactly, and
    ``tets`` (n_tets, 4) int64, positively oriented, whose boundary triangles are ``faces``.
    Deterministic (gmsh on one thread).  Raises :class:`SurfaceError` in one line when gmsh
    cannot mesh the surface (it is open, self-intersecting, ...) or changed its boundary.
    """
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if plate is None:
        h = mean_edge_length(vertices, faces) if edge_length is None else float(edge_length)
    else:
        _check_plate(plate, source)
        h = 3.0 * plate.edge if edge_length is None else float(edge_length)
    if not np.isfinite(h) or h <= 0:
        raise SurfaceError(f"{source}: edge_length must be a positive length, got {edge_length!r}")
    with _gmsh_model(h / EDGE_PER_GMSH_SIZE) as gmsh:
        nodes, tets = _mesh_volume(gmsh, vertices, faces, source, plate, h)
    tets = positively_oriented(nodes, tets)
    _check_boundary(vertices, faces, nodes, tets, source)
    return nodes, tets


@contextmanager
def _gmsh_model(size: float):
    """gmsh (initialised for the block if it was not) with a new current model set up for mesh ``size``."""
    try:
        import gmsh
    except (ImportError, OSError) as exc:  # the Linux wheel links X11/OpenGL libraries the system may lack
        raise FoldframeError(f"gmsh, the tetrahedral mesher, cannot be loaded ({type(exc).__name__}: {exc}); on "
                             "Linux it needs libGLU, libXrender, libXcursor, libXft and libXinerama (Debian: "
                             "apt-get install libglu1-mesa libxrender1 libxcursor1 libxft2 libxinerama1)"
                             .splitlines()[0]) from None

    owner = not gmsh.isInitialized()
    if owner:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    previous = None if owner else gmsh.model.getCurrent()
    try:
        gmsh.model.add("foldframe-tetrahedralize")
        _set_options(gmsh, size)
        yield gmsh
    finally:
        if owner:
            gmsh.finalize()
        else:  # a caller's gmsh session: its own model made current again
            gmsh.model.remove()
            if previous:
                gmsh.model.setCurrent(previous)


def _set_options(gmsh, size: float) -> None:
    """gmsh settings: quiet, one thread, Delaunay 3D at mesh ``size`` inside, optimised, surface as given."""
    for name, value in (("General.Terminal", 0), ("General.Verbosity", 0), ("General.NumThreads", 1),
                        ("Mesh.Algorithm3D", 1),  # Delaunay (deterministic; HXT is parallel)
                        ("Mesh.MeshSizeMin", size), ("Mesh.MeshSizeMax", size),
                        ("Mesh.MeshSizeFromCurvature", 0), ("Mesh.MeshSizeExtendFromBoundary", 0),
                        ("Mesh.Optimize", 1), ("Mesh.OptimizeNetgen", 1),
                        ("Mesh.ElementOrder", 1), ("Mesh.Binary", 0)):
        gmsh.option.setNumber(name, value)


def _check_plate(plate: PlateGrading, source: str) -> None:
    """The grading's edge and depth are positive lengths, its ramp (when given) not negative."""
    for name, value in (("edge", plate.edge), ("depth", plate.depth), ("ramp", plate.ramp)):
        if value is None and name == "ramp":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or \
                value < 0 or (value == 0 and name != "ramp"):
            raise SurfaceError(f"{source}: the plate's {name} must be a positive length, got {value!r}")


def _grade_by_depth(gmsh, surface: int, plate: PlateGrading, core_edge: float) -> None:
    """gmsh's size field: ``plate.edge`` to ``plate.depth`` below ``surface``, linear to ``core_edge``."""
    fields = gmsh.model.mesh.field
    distance = fields.add("Distance")
    fields.setNumbers(distance, "SurfacesList", [surface])
    threshold = fields.add("Threshold")
    fields.setNumber(threshold, "InField", distance)
    for name, value in (("SizeMin", plate.edge / EDGE_PER_GMSH_SIZE), ("SizeMax", core_edge / EDGE_PER_GMSH_SIZE),
                        ("DistMin", plate.depth), ("DistMax", plate.depth + plate.ramp_for(core_edge))):
        fields.setNumber(threshold, name, value)
    fields.setAsBackgroundMesh(threshold)
    low, high = sorted((plate.edge, core_edge))
    gmsh.option.setNumber("Mesh.MeshSizeMin", low / EDGE_PER_GMSH_SIZE)
    gmsh.option.setNumber("Mesh.MeshSizeMax", high / EDGE_PER_GMSH_SIZE)


def _mesh_volume(gmsh, vertices: np.ndarray, faces: np.ndarray, source: str, plate: PlateGrading | None = None,
                 core_edge: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The surface as a discrete gmsh surface (node tags 1..n), the volume it bounds, meshed (graded by
    ``plate`` down to ``core_edge`` when given)."""
    n = len(vertices)
    surface = gmsh.model.addDiscreteEntity(2)
    gmsh.model.mesh.addNodes(2, surface, np.arange(1, n + 1), vertices.ravel())
    gmsh.model.mesh.addElementsByType(surface, 2, [], (faces + 1).ravel())
    gmsh.model.geo.addVolume([gmsh.model.geo.addSurfaceLoop([surface])])  # a discrete volume is not meshed
    gmsh.model.geo.synchronize()
    if plate is not None:
        _grade_by_depth(gmsh, surface, plate, core_edge)
    try:
        gmsh.model.mesh.generate(3)
    except Exception as exc:  # gmsh raises a bare Exception with its last error
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SurfaceError(f"{source}: gmsh could not tetrahedralize the surface ({message}); it must be "
                           "closed, outward oriented and free of self-intersections") from None
    return _nodes_and_tets(gmsh, n, source)


def _nodes_and_tets(gmsh, n_first: int, source: str) -> tuple[np.ndarray, np.ndarray]:
    """The model's nodes in tag order and its tets (0-based); nodes no tet uses dropped, except the first
    ``n_first`` (the input surface's vertices, kept so that they stay the first nodes)."""
    tags, coords, _ = gmsh.model.mesh.getNodes()
    tet_types, tet_tags, tet_nodes = gmsh.model.mesh.getElements(3)
    if not len(tet_types):
        raise SurfaceError(f"{source}: gmsh made no tetrahedra from the surface")
    order = np.argsort(tags)
    tags = np.asarray(tags)[order]
    nodes = np.ascontiguousarray(np.asarray(coords).reshape(-1, 3)[order])
    tets = np.searchsorted(tags, np.asarray(tet_nodes[0])).reshape(-1, 4)
    used = np.zeros(len(nodes), dtype=bool)
    used[tets.ravel()] = True
    used[:n_first] = True
    if not used.all():  # nodes gmsh made but no tet uses (none in practice): dropped
        new_index = np.cumsum(used) - 1
        nodes, tets = nodes[used], new_index[tets]
    return nodes, tets.astype(np.int64)


def _check_boundary(vertices: np.ndarray, faces: np.ndarray, nodes: np.ndarray, tets: np.ndarray,
                    source: str) -> None:
    """The first nodes are the surface's vertices unchanged and the tets' boundary is its triangles."""
    n = len(vertices)
    if len(nodes) < n or not np.array_equal(nodes[:n], vertices):
        raise SurfaceError(f"{source}: the mesher moved surface vertices; the surface cannot be kept as the boundary")
    boundary = np.unique(np.sort(boundary_faces(tets), axis=1), axis=0)  # tets positively oriented
    expected = np.unique(np.sort(faces, axis=1), axis=0)
    if boundary.shape != expected.shape or not np.array_equal(boundary, expected):
        raise SurfaceError(f"{source}: the tets' boundary ({len(boundary)} triangles) is not the surface "
                           f"({len(expected)} triangles); the surface may self-intersect")


def ball_mesh(n_tets: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A quality tet mesh of a ball (centre 0, ``radius``) with about ``n_tets`` tets (within ~15%).

    gmsh meshes the sphere's surface and the ball at one edge length chosen for ``n_tets``
    (surface nodes lie on the sphere); deterministic.  Returns ``nodes`` (n_nodes, 3) float64,
    surface nodes first, and ``tets`` (n_tets, 4) int64, positively oriented.  E.g.
    ``ball_mesh(5_000)``, or ``ball_mesh(35_000)`` (the size of the presets' sphere meshes).
    """
    if n_tets < 100:
        raise ValueError(f"ball_mesh: n_tets must be at least 100, got {n_tets}")
    edge = radius * (_TETS_PER_REGULAR_VOLUME * 4.0 * np.pi / 3.0 / (n_tets * REGULAR_TET_VOLUME)) ** (1.0 / 3.0)
    with _gmsh_model(edge / EDGE_PER_GMSH_SIZE) as gmsh:
        gmsh.model.occ.addSphere(0.0, 0.0, 0.0, radius)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.generate(3)
        nodes, tets = _nodes_and_tets(gmsh, 0, "ball_mesh")
    tets = positively_oriented(nodes, tets)
    on_surface = np.zeros(len(nodes), dtype=bool)
    on_surface[boundary_faces(tets).ravel()] = True
    order = np.concatenate([np.flatnonzero(on_surface), np.flatnonzero(~on_surface)])
    new_index = np.empty(len(nodes), dtype=np.int64)
    new_index[order] = np.arange(len(nodes))
    return np.ascontiguousarray(nodes[order]), np.ascontiguousarray(new_index[tets])


_TETS_PER_REGULAR_VOLUME = 1.31
"""gmsh's meshes of median edge h hold about this many tets per regular tet volume h^3 / (6 sqrt 2)
(measured on balls of 2k to 35k tets); used to aim :func:`ball_mesh` at its tet count."""
