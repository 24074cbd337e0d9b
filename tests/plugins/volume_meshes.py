"""Deterministic tetrahedral "brains" for the volumetric tests, and the ``.mesh`` file format.

:func:`ball_mesh` is a Kuhn lattice (6 tets per cube, the cubes all cut along the same diagonal, so
the tets conform) of ``n_cells``^3 cubes on [-1, 1]^3, jittered, mapped onto the unit ball (the elliptical grid map), then
stretched into an ellipsoid of semi-axes 1 x 0.8 x 0.7 with a dent on top: normalised units (the
brain's half size is 1).  The dent brings part of the outer surface inside the presets' no-growth
ellipsoid (``r < 0.6``), so the growth mask's ramp is exercised; the jitter breaks the lattice's
symmetries, so no node is equidistant from two surface nodes (the nearest surface node ``s(i)`` is
unambiguous); a few sweeps of Laplacian smoothing of the interior nodes lift the tets the map
flattens (smallest volume / longest edge^3: 1.0e-3 at ``n_cells = 8``, 3.6e-4 at 18; Tallinen's
meshes: above 1e-3; a regular tet: 0.118).  Half the tets and half the faces are written with the opposite orientation, as the
files of other implementations may be: a reader must orient them itself.

``n_cells = 8`` gives 729 nodes, 3,072 tets, 386 surface nodes; ``n_cells = 18`` gives 6,859 nodes,
34,992 tets, 1,946 surface nodes (the size of Tallinen's sphere5 mesh).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse

SEMI_AXES = np.array([1.0, 0.8, 0.7])
DENT_DIRECTION = np.array([-0.1, 0.05, 1.0]) / np.linalg.norm([-0.1, 0.05, 1.0])
DENT_DEPTH = 0.3
"""The radius on the dent's axis is 1 - DENT_DEPTH of the ellipsoid's (the top at z ~ 0.49)."""
DENT_WIDTH = 0.45
"""Gaussian width of the dent, in unit-direction distance."""
JITTER = 0.12
"""Node jitter, in lattice spacings (surface nodes jitter within their cube face only)."""
SMOOTHING_SWEEPS = 10


def kuhn_lattice(n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The cube [-1, 1]^3 cut into ``n_cells``^3 cubes of 6 tets each: nodes ((n_cells+1)^3, 3) and
    positively oriented tets (6 n_cells^3, 4) int64 (each along x, then y, then z in some order)."""
    m = n_cells + 1
    g = np.linspace(-1.0, 1.0, m)
    nodes = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    i, j, k = (c.ravel() for c in np.meshgrid(*(np.arange(n_cells),) * 3, indexing="ij"))
    unit = np.eye(3, dtype=np.int64)
    tets = []
    for p in ([0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]):
        corner = np.stack([i, j, k], 1)
        path = [corner]
        for axis in p:
            path.append(path[-1] + unit[axis])
        tets.append(np.stack([(c[:, 0] * m + c[:, 1]) * m + c[:, 2] for c in path], 1))
    tets = np.concatenate(tets)
    a, b, c = (nodes[tets[:, q]] - nodes[tets[:, 0]] for q in (1, 2, 3))
    negative = np.einsum("ij,ij->i", a, np.cross(b, c)) < 0
    tets[negative, 2], tets[negative, 3] = tets[negative, 3], tets[negative, 2].copy()
    return nodes, tets


def _jitter_on_cube(nodes: np.ndarray, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Each node moved by up to JITTER spacings, except along the axes on which it lies on the cube's
    boundary (so surface nodes stay on the cube's faces, edges and corners)."""
    shift = rng.uniform(-JITTER, JITTER, nodes.shape) * spacing
    shift[np.isclose(np.abs(nodes), 1.0)] = 0.0
    return nodes + shift


def _cube_to_ball(q: np.ndarray) -> np.ndarray:
    """The elliptical grid map of [-1, 1]^3 onto the unit ball (each coordinate scaled by
    ``sqrt(1 - v^2/2 - w^2/2 + v^2 w^2/3)`` of the other two): smooth, faces onto the sphere."""
    sq = q * q
    out = np.empty_like(q)
    for k in range(3):
        v, w = sq[:, (k + 1) % 3], sq[:, (k + 2) % 3]
        out[:, k] = q[:, k] * np.sqrt(1.0 - v / 2.0 - w / 2.0 + v * w / 3.0)
    return out


def _smoothed(nodes: np.ndarray, tets: np.ndarray, fixed: np.ndarray, sweeps: int = SMOOTHING_SWEEPS) -> np.ndarray:
    """Damped Laplacian smoothing of the nodes not ``fixed``: each sweep moves a node halfway to the
    mean of its tet neighbours (it lifts the flattened tets under the cube's former edges)."""
    pairs = np.concatenate([tets[:, [i, j]] for i in range(4) for j in range(4) if i != j])
    adjacency = scipy.sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                                        shape=(len(nodes), len(nodes))).tocsr()
    adjacency.data[:] = 1.0
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    for _ in range(sweeps):
        mean = adjacency @ nodes / degree[:, None]
        nodes = np.where(fixed[:, None], nodes, 0.5 * (nodes + mean))
    return nodes


def _dented_ellipsoid(p: np.ndarray) -> np.ndarray:
    """Ball points stretched onto the ellipsoid SEMI_AXES, pulled in radially near DENT_DIRECTION."""
    e = p * SEMI_AXES
    radius = np.linalg.norm(e, axis=1)
    direction = np.divide(e, radius[:, None], out=np.zeros_like(e), where=radius[:, None] > 0)
    near = np.sum((direction - DENT_DIRECTION) ** 2, axis=1)
    return e * (1.0 - DENT_DEPTH * np.exp(-near / DENT_WIDTH ** 2))[:, None]


def outer_faces(tets: np.ndarray) -> np.ndarray:
    """The triangles of positively oriented ``tets`` that belong to one tet only, counter-clockwise
    seen from outside, (n_faces, 3) int64."""
    local = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    faces = tets[:, local].reshape(-1, 3)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def ball_mesh(n_cells: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A dented-ellipsoid brain: nodes (n, 3) float64 (normalised units), tets (n_tets, 4) int64 and
    boundary faces (n_faces, 3) int64, 0-based; half the tets and faces reversed (see the module)."""
    rng = np.random.default_rng(seed)
    cube, tets = kuhn_lattice(n_cells)
    nodes = _dented_ellipsoid(_cube_to_ball(_jitter_on_cube(cube, 2.0 / n_cells, rng)))
    faces = outer_faces(tets)
    on_surface = np.zeros(len(nodes), dtype=bool)
    on_surface[faces.ravel()] = True
    nodes = _smoothed(nodes, tets, on_surface)
    flip = rng.random(len(tets)) < 0.5
    tets[flip, 1], tets[flip, 2] = tets[flip, 2], tets[flip, 1].copy()
    flip = rng.random(len(faces)) < 0.5
    faces[flip, 0], faces[flip, 1] = faces[flip, 1], faces[flip, 0].copy()
    return nodes, tets, faces


def quality(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """|signed volume| / longest edge^3 per tet, (n_tets,) (a regular tet: 0.118)."""
    a, b, c = (nodes[tets[:, q]] - nodes[tets[:, 0]] for q in (1, 2, 3))
    volume = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    longest = np.max([np.linalg.norm(nodes[tets[:, i]] - nodes[tets[:, j]], axis=1) for i, j in pairs], axis=0)
    return volume / longest ** 3


def write_mesh(path: Path, nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray) -> Path:
    """Write Tallinen's / BrainGrowth's plain-text ``.mesh`` (1-based indices, label 1); returns ``path``."""
    lines = [str(len(nodes))]
    lines += [f"{x!r} {y!r} {z!r}" for x, y, z in nodes.tolist()]
    lines.append(str(len(tets)))
    lines += ["1 " + " ".join(str(i + 1) for i in t) for t in tets.tolist()]
    lines.append(str(len(faces)))
    lines += ["1 " + " ".join(str(i + 1) for i in f) for f in faces.tolist()]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a ``.mesh`` file: nodes (n, 3), tets (n_tets, 4) and faces (n_faces, 3), 0-based, as written."""
    tokens = Path(path).read_text().split()
    pos = 0

    def block(width: int, skip: int, kind):
        nonlocal pos
        count = int(tokens[pos])
        rows = np.array(tokens[pos + 1: pos + 1 + count * width], dtype=kind).reshape(count, width)
        pos += 1 + count * width
        return rows[:, skip:]

    nodes = block(3, 0, np.float64)
    tets = block(5, 1, np.int64) - 1
    faces = block(4, 1, np.int64) - 1
    return nodes, tets, faces
