"""`Volume`: tetrahedra over nodes whose first ``n_surface`` are the outer surface's vertices.

A volumetric scene (Tallinen et al. 2016, ``../shared/VOLUME.md``) is a solid brain: a
tetrahedral mesh of nodes (mm, or the presets' normalised units), of which the outer boundary is
the cortical :class:`~foldframe.core.surface.Surface`.  foldframe numbers the nodes **surface
first**: node ``k < n_surface`` is vertex ``k`` of the scene's surface, so every surface plugin,
measure and constraint works on ``positions[:n_surface]`` (a contiguous view, no copy), and the
volume's forces act on all of ``positions``.  ``file_order`` maps back to the node order of the
file the volume came from, so results can be compared with another implementation's files.

On construction (:meth:`Volume.from_arrays`) the tetrahedra are checked: indices in range, no
repeated node, finite coordinates; each tet is oriented positively (its signed volume made
positive by swapping two corners, so that no sign flip reaches a mass); degenerate and sliver
tets (a volume below ``SLIVER_RATIO`` of the cube of their longest edge) are refused in one line
naming the source and the element.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foldframe.core.surface import INDEX
from foldframe.errors import SurfaceError
from foldframe.geometry.tet_quality import boundary_faces, positively_oriented, signed_volumes
from foldframe.geometry.vertex_order import locality_order

SLIVER_RATIO = 1e-6
"""A tet whose volume is below this times its longest edge cubed is refused as degenerate (a
regular tet has 0.118; the meshes of Tallinen's code have none below 1e-3)."""


@dataclass(frozen=True, eq=False)
class Volume:
    """A tetrahedral mesh, surface nodes first.

    nodes : (n_nodes, 3) float64, reference positions (mm, or normalised units)
    tets : (n_tets, 4) int64, positively oriented: ``det[x1-x0, x2-x0, x3-x0] > 0``
    n_surface : the first ``n_surface`` nodes are the outer surface's vertices, in its order
    boundary_faces : (n_faces, 3) int64, the outer surface's triangles over nodes ``< n_surface``
    file_order : (n_nodes,) int64, node ``k`` here is node ``file_order[k]`` (0-based) of the source
    labels : (n_tets,) int64, each tet's domain label from the file (0 when it had none), in this tet order
    source : where it came from, for messages
    """

    nodes: np.ndarray
    tets: np.ndarray
    n_surface: int
    boundary_faces: np.ndarray
    file_order: np.ndarray
    labels: np.ndarray
    source: str = "arrays"

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_tets(self) -> int:
        return len(self.tets)

    @classmethod
    def from_arrays(cls, nodes: np.ndarray, tets: np.ndarray, faces: np.ndarray | None = None, *,
                    labels: np.ndarray | None = None, source: str = "arrays") -> "Volume":
        """Check, orient and renumber a tet mesh (0-based ``tets`` (n_tets, 4) into ``nodes`` (n, 3)).

        ``faces`` (n_faces, 3): the boundary triangles; None: found from the tets (the faces that
        belong to one tet only).  Nodes are renumbered surface first (surface nodes in increasing
        file index, then the interior ones); the faces are re-oriented outward by the
        :class:`~foldframe.core.surface.Surface` built from them.  Nodes used by no tet are refused.
        """
        nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        tets = np.asarray(tets)
        if nodes.ndim != 2 or nodes.shape[1] != 3:
            raise SurfaceError(f"{source}: nodes must have shape (n, 3), got {nodes.shape}")
        if tets.ndim != 2 or tets.shape[1] != 4 or len(tets) == 0:
            raise SurfaceError(f"{source}: tetrahedra must have shape (n_tets, 4) with n_tets > 0, got {tets.shape}")
        tets = np.ascontiguousarray(tets, dtype=INDEX)
        n = len(nodes)
        bad = np.flatnonzero(~np.isfinite(nodes).all(axis=1))
        if bad.size:
            raise SurfaceError(f"{source}: node {bad[0]} has non-finite coordinates {nodes[bad[0]].tolist()}")
        if tets.min() < 0 or tets.max() >= n:
            raise SurfaceError(f"{source}: tet node indices must lie in 0..{n - 1} (0-based), "
                               f"found {int(tets.min())}..{int(tets.max())}")
        sorted_tets = np.sort(tets, axis=1)
        repeated = np.flatnonzero((np.diff(sorted_tets, axis=1) == 0).any(axis=1))
        if repeated.size:
            raise SurfaceError(f"{source}: tet {repeated[0]} {tets[repeated[0]].tolist()} repeats a node")
        unused = np.flatnonzero(np.bincount(tets.ravel(), minlength=n) == 0)
        if unused.size:
            raise SurfaceError(f"{source}: node {unused[0]} belongs to no tet ({unused.size} such nodes)")
        tets = oriented_tets(nodes, tets, source)
        if faces is None:
            faces = boundary_faces(tets)
        faces = np.ascontiguousarray(faces, dtype=INDEX)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise SurfaceError(f"{source}: boundary faces must have shape (n_faces, 3), got {faces.shape}")
        if faces.min() < 0 or faces.max() >= n:
            raise SurfaceError(f"{source}: face node indices must lie in 0..{n - 1} (0-based)")
        on_surface = np.zeros(n, dtype=bool)
        on_surface[faces.ravel()] = True
        # surface first, in the file's order (a surface's own vertex order is its scene's choice); the
        # interior in reverse Cuthill-McKee order, so that a tet's nodes lie near each other in memory
        pairs = tets[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2)
        local = locality_order(pairs, n)
        order = np.concatenate([np.flatnonzero(on_surface), local[~on_surface[local]]]).astype(INDEX)
        new_index = np.empty(n, dtype=INDEX)
        new_index[order] = np.arange(n, dtype=INDEX)
        new_tets = new_index[tets]
        tet_order = np.argsort(new_tets.min(axis=1), kind="stable")
        labels = np.zeros(len(tets), dtype=INDEX) if labels is None else np.ascontiguousarray(labels, dtype=INDEX)
        if labels.shape != (len(tets),):
            raise SurfaceError(f"{source}: tet labels must have shape ({len(tets)},), one per tet, got {labels.shape}")
        labels = labels[tet_order]
        return cls(nodes=np.ascontiguousarray(nodes[order]), tets=np.ascontiguousarray(new_tets[tet_order]),
                   n_surface=int(on_surface.sum()), boundary_faces=np.ascontiguousarray(new_index[faces]),
                   file_order=order, labels=labels, source=source)

    def tet_volumes(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Signed tet volumes ``det[x1-x0, x2-x0, x3-x0] / 6``, (n_tets,) float64 (mm^3)."""
        return signed_volumes(self.nodes if positions is None else positions, self.tets)

    def nodal_volumes(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Each node's share of the volume: a quarter of each of its tets', (n_nodes,) float64."""
        quarter = np.repeat(self.tet_volumes(positions) / 4.0, 4)
        return np.bincount(self.tets.ravel(), weights=quarter, minlength=self.n_nodes)

    def in_file_order(self, positions: np.ndarray) -> np.ndarray:
        """``positions`` (n_nodes, 3) in this volume's order, rearranged into the source file's node order."""
        out = np.empty_like(positions)
        out[self.file_order] = positions
        return out


def oriented_tets(nodes: np.ndarray, tets: np.ndarray, source: str) -> np.ndarray:
    """``tets`` with every negatively oriented tet's last two corners swapped; refuses a degenerate or
    sliver tet (volume below :data:`SLIVER_RATIO` times its longest edge cubed) in one line."""
    volume = signed_volumes(nodes, tets)
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    longest = np.max([np.linalg.norm(nodes[tets[:, i]] - nodes[tets[:, j]], axis=1) for i, j in pairs], axis=0)
    thin = np.flatnonzero(np.abs(volume) <= SLIVER_RATIO * longest ** 3)
    if thin.size:
        e = int(thin[0])
        raise SurfaceError(f"{source}: tet {e} {tets[e].tolist()} is degenerate or a sliver (volume {volume[e]:.3g}, "
                           f"longest edge {longest[e]:.3g}; {thin.size} such tets): remesh the volume")
    return positively_oriented(nodes, tets)
