"""The `self-intersection` constraint: the surface never crosses itself, and keeps a gap.

If at ``x_old`` no two vertex-disjoint triangles intersect and every vertex-triangle and
edge-edge pair on two disjoint triangles is at least its threshold apart (``min_separation``,
or less for pairs already closer at setup), then after :meth:`SelfIntersection.restrict` the
same holds at ``x_new``: every move is capped below half a threshold, so nothing passes through
anything within one step, and the vertices of pairs that come too close are backed off along
their moves.  The near-pair list is kept up to date locally as vertices drift.  The argument,
the near-list bookkeeping and the limits (list this constraint last) are in
docs/self_intersection.md; the kernels are in :mod:`foldframe_plugins._self_intersection_kernels`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import model_validator

from foldframe.plugin import Constraint, ConstraintError, Params, hookimpl, node_kernels_parallel, param
from foldframe.geometry.intersections import find_self_intersections
from foldframe.geometry.near_pairs import NearPairs, affine_fit, near_pairs, vertex_face_adjacency
from foldframe.geometry.spatial_grid import box_query_pairs, build_grid, element_boxes, mean_edge_length_kernel

if TYPE_CHECKING:
    from foldframe.core.state import State

from foldframe_plugins._self_intersection_kernels import (
    affine_image_kernel,
    cap_moves_kernel,
    cap_moves_parallel_kernel,
    drifted_vertices_kernel,
    rereference_kernel,
    lower_clearance_kernel,
    allowed_offsets_kernel,
    faces_at_vertices_kernel,
    local_pairs_kernel,
    mark_violations_kernel,
    mark_violations_near_kernel,
    back_off_kernel,
    _withdraw_all_kernel,
    close_start_limits_kernel,
)

__all__ = ["SelfIntersectionParams", "SelfIntersection"]

class SelfIntersectionParams(Params):
    min_separation: float = param(
        0.1, "edge lengths",
        "smallest gap kept between vertex-disjoint parts of the surface, in mean initial edge lengths; "
        "vertices move at most max_move times this per step", gt=0, le=1)
    skin: float = param(
        0.3, "edge lengths",
        "extra distance of the near-pair list; it is rebuilt when a vertex has drifted skin/2 since the last "
        "build (at least 2 max_move min_separation)", gt=0)
    max_move: float = param(
        0.45, "min separations",
        "largest move of a vertex in one step, as a fraction of min_separation; below 1/2 nothing can pass "
        "through anything within one step", gt=0, lt=0.5)
    halvings: int = param(4, "", "times a violating vertex's move is cut (by half or more) before it stays "
                          "where it was", ge=0, le=30)
    close_start_fraction: float = param(
        0.5, "", "a pair already closer than min_separation at setup keeps this fraction of its setup distance",
        gt=0, lt=1)
    max_rounds: int = param(200, "", "back-off rounds in one step after which the whole step is withdrawn", ge=1)

    @model_validator(mode="after")
    def _skin_covers_one_step(self) -> "SelfIntersectionParams":
        if self.skin < 2.0 * self.max_move * self.min_separation:
            raise ValueError(f"skin = {self.skin} edge lengths is below 2 max_move min_separation = "
                             f"{2.0 * self.max_move * self.min_separation:g}: one capped step would not fit")
        return self




def _vertex_pairs(quads: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR vertex -> near pairs holding it: pairs of vertex ``i`` are ``idx[ptr[i]:ptr[i + 1]]``."""
    flat = quads.ravel()
    idx = (np.argsort(flat, kind="stable") // 4).astype(np.int64)
    ptr = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=n_vertices))]).astype(np.int64)
    return ptr, idx


def _pair_keys(pairs: np.ndarray, stride: int) -> np.ndarray:
    return pairs[:, 0] * np.int64(stride) + pairs[:, 1]


def _thresholds(keys: np.ndarray, close_keys: np.ndarray, close_min: np.ndarray, default: float) -> np.ndarray:
    """Per-pair thresholds (mm): ``default``, or the pair's own one if it was close at setup."""
    out = np.full(len(keys), default)
    if len(close_keys) and len(keys):
        idx = np.minimum(np.searchsorted(close_keys, keys), len(close_keys) - 1)
        hit = close_keys[idx] == keys
        out[hit] = close_min[idx[hit]]
    return out


_IDENTITY = np.eye(3)
_ORIGIN = np.zeros(3)


class SelfIntersection(Constraint):
    """No move may make the surface cross itself; vertex-disjoint parts keep ``min_separation`` apart.

    See the module docstring for the guarantee and the argument.  Counters for tests and
    reports: ``n_near_pairs`` (current list), ``n_rebuilds`` (whole-list rebuilds, the one at
    setup included), ``n_local_updates``, ``n_pair_tests`` (narrow-phase pair evaluations,
    cumulative), ``n_rounds`` (back-off rounds, cumulative), ``n_withdrawn_steps``; ``stats``
    holds these and the finer ones (``affine_fits``, ``local_vertices`` re-referenced in local
    updates, ``grid_builds`` of the local-update grid, and why full rebuilds happened).
    """

    name = "self-intersection"
    Params = SelfIntersectionParams
    reads = ("position",)
    writes = ("position", "restricted")

    full_rebuild_fraction: float = 0.15
    """A drift past the bound on more than this fraction of the vertices rebuilds the whole list
    (module docstring, "Local updates")."""
    hot_fraction: float = 0.5
    """Vertices whose offset from the affine image exceeds this fraction of the allowed offset are
    re-referenced with the ones past it (hysteresis: they would cross it a few steps later)."""
    clearance_skin: float = 0.2
    grid_slack: float = 0.25
    """How far (in clearance distances) a vertex's reference may move from where the local grid was
    built before the grid is built again."""
    """How far beyond the list distance (in mean initial edge lengths) a search looks for the pairs
    that set each vertex's clearance (docs/self_intersection.md, "Per-vertex clearance"): 0.2 re-
    referenced 46% fewer vertices than none over the paper run, 0.4 a further 29% at a dearer search."""

    # -- setup ---------------------------------------------------------------------------
    def setup(self, state: "State") -> None:
        p: SelfIntersectionParams = self.params
        surface = state.surface
        x = np.ascontiguousarray(state.surface_position, dtype=np.float64)  # a volume's outer surface: its first rows
        problem = self.check(state, x)
        if problem:
            raise ConstraintError(f"{_label(surface.source)}the start violates constraint '{self.name}': {problem}; "
                                  f"{self._start_fix(state)}")
        n = surface.n_vertices
        self.edge_length = surface.mean_edge_length(x)
        self.min_distance = p.min_separation * self.edge_length
        self.skin_distance = p.skin * self.edge_length
        self.list_distance = self.min_distance + self.skin_distance
        self.clearance_distance = self.list_distance + self.clearance_skin * self.edge_length
        self._faces, self._edges, self._edge_faces = surface.faces, surface.edges, surface.edge_faces
        self._face_edges = np.ascontiguousarray(surface.face_edges, dtype=np.int64)
        self._vf_ptr, self._vf_idx = vertex_face_adjacency(surface.faces, n)
        self._limit = np.full(n, p.max_move * self.min_distance)
        self._setup_close_pairs(x)
        self._max_limit = float(self._limit.max())
        self._x_ref = x.copy()
        self._image = np.empty((n, 3))
        self._move = np.zeros((n, 3))
        self._level = np.zeros(n, dtype=np.int64)
        self._scale = np.ones(n)
        self._factor = np.full(n, 0.5)
        self._touched = np.empty(n, dtype=np.int64)
        self._marked = np.empty(n, dtype=np.int64)
        self._mark_stamp = np.zeros(n, dtype=np.int64)
        self._moved = np.empty(n, dtype=np.int64)
        self._changed = np.zeros(n, dtype=np.int64)
        self._hot = np.empty(n, dtype=np.int64)
        self._is_hot = np.zeros(n, dtype=bool)
        self._face_stamp = np.zeros(len(self._faces), dtype=np.int64)
        self._face_buf = np.empty(len(self._faces), dtype=np.int64)
        self._face_stamp_id = 0
        self._grid = None
        self._x_grid = np.empty((0, 3))
        self._grid_shift = np.inf
        self._clearance = np.full(n, self.clearance_distance)
        self._allowed2 = np.empty(n)
        self._fit_allowed2 = np.empty(n)
        self._mark_id = 0
        self._step_id = 0
        self.n_rebuilds = 0
        self.n_local_updates = 0
        self.n_pair_tests = 0
        self.n_rounds = 0
        self.n_withdrawn_steps = 0
        self.stats = {"full_rebuilds": 0, "local_updates": 0, "local_vertices": 0, "affine_fits": 0,
                      "grid_builds": 0, "full_for_fraction": 0, "full_for_stretch": 0}
        self._rebuild(x)

    def _near(self, x: np.ndarray, distance: float) -> NearPairs:
        return near_pairs(x, self._faces, self._edges, self._edge_faces, self._vf_ptr, self._vf_idx, distance)

    def _setup_close_pairs(self, x: np.ndarray) -> None:
        """Pairs closer than min_separation at setup: their own thresholds and slower vertices."""
        p: SelfIntersectionParams = self.params
        close = self._near(x, self.min_distance)
        n_faces, n_edges = len(self._faces), len(self._edges)
        vt_keys, ee_keys = _pair_keys(close.vt, n_faces), _pair_keys(close.ee, n_edges)
        vt_order, ee_order = np.argsort(vt_keys), np.argsort(ee_keys)
        self._close_vt_keys = vt_keys[vt_order]
        self._close_vt_min = p.close_start_fraction * close.vt_distance[vt_order]
        self._close_ee_keys = ee_keys[ee_order]
        self._close_ee_min = p.close_start_fraction * close.ee_distance[ee_order]
        self.n_close_start_pairs = close.n_pairs
        if close.n_pairs:
            cap = p.max_move * p.close_start_fraction
            close_start_limits_kernel(self._faces, self._edge_faces, self._vf_ptr, self._vf_idx, close.vt,
                                      cap * close.vt_distance, close.ee, cap * close.ee_distance, self._limit)

    # -- the near list -------------------------------------------------------------------
    def _allowed_offset(self, stretch: float) -> float:
        """Largest offset (mm) of a vertex from its reference's image that keeps the list complete
        whatever the vertex's clearance (the one of a vertex with a pair just off the list)."""
        return 0.5 * (stretch * self.list_distance - self.min_distance)

    def _set_affine(self, cy: np.ndarray, cr: np.ndarray, a: np.ndarray, stretch: float) -> None:
        """Cache the map ``x -> cy + a (x - cr)``, the image of the reference under it (without ``cy``),
        which the per-step drift measure reads, and each vertex's allowed offset under the map's
        stretch; called whenever the map, the reference or the clearances change."""
        self._cy, self._cr, self._a = cy, cr, a
        affine_image_kernel(self._x_ref, cr, a, self._image)
        allowed_offsets_kernel(self._clearance, stretch, self.min_distance, self._allowed2)

    def _set_list(self, vt: np.ndarray, ee: np.ndarray) -> None:
        """Install near pairs ``vt`` (k, 2) (vertex, face) and ``ee`` (l, 2) (edge, edge) as the list."""
        self._vt, self._ee = vt, ee
        vt_min = _thresholds(_pair_keys(vt, len(self._faces)), self._close_vt_keys, self._close_vt_min,
                             self.min_distance)
        ee_min = _thresholds(_pair_keys(ee, len(self._edges)), self._close_ee_keys, self._close_ee_min,
                             self.min_distance)
        self._quads = np.ascontiguousarray(np.concatenate([
            np.column_stack([vt[:, :1], self._faces[vt[:, 1]]]), self._edges[ee].reshape(-1, 4)]), dtype=np.int64)
        self._n_vt = len(vt)
        self._min2 = np.concatenate([vt_min, ee_min]) ** 2
        self._pair_ptr, self._pair_idx = _vertex_pairs(self._quads, len(self._x_ref))
        self._pair_stamp = np.zeros(len(self._quads), dtype=np.int64)

    def _rebuild(self, x_ref: np.ndarray) -> None:
        """The whole list and every clearance from scratch at ``x_ref`` (which becomes the reference;
        the map the identity)."""
        near = self._near(x_ref, self.clearance_distance)
        self._x_ref[:] = x_ref
        self._clearance.fill(self.clearance_distance)
        lower_clearance_kernel(self._faces, self._edges, near.vt, near.vt_distance, near.ee, near.ee_distance,
                               self.list_distance, self._clearance)
        self._set_affine(_ORIGIN, _ORIGIN, _IDENTITY, 1.0)
        listed_vt, listed_ee = near.vt_distance < self.list_distance, near.ee_distance < self.list_distance
        self._set_list(np.ascontiguousarray(near.vt[listed_vt], dtype=np.int64),
                       np.ascontiguousarray(near.ee[listed_ee], dtype=np.int64))
        self._grid = None  # built again at the first local update, at the new reference
        self.n_rebuilds += 1
        self.stats["full_rebuilds"] = self.n_rebuilds

    def _refresh(self, x_old: np.ndarray, x_new: np.ndarray) -> None:
        """The list may be incomplete under the cached map: refit the map; re-reference the vertices
        past their allowed offsets and update their pairs, or rebuild the whole list (module docstring)."""
        fit = affine_fit(x_old, self._x_ref)
        if fit is None or self._allowed_offset(fit[3]) <= 1.01 * self._max_limit:
            self.stats["full_for_stretch"] += 1
            self._rebuild(x_old)
            return
        cy, cr, a, stretch = fit
        self.stats["affine_fits"] += 1
        allowed_offsets_kernel(self._clearance, stretch, self.min_distance, self._fit_allowed2)
        n_hot, excess = drifted_vertices_kernel(x_old, x_new, self._x_ref, cy, cr, a, self._fit_allowed2,
                                                self.hot_fraction ** 2, self._hot)
        if excess <= 0.0:
            self._set_affine(cy, cr, a, stretch)
            return
        for _ in range(4):
            if n_hot > self.full_rebuild_fraction * len(x_old):
                break
            if not self._local_update(x_old, x_new, self._hot[:n_hot].copy(), cy, cr, a, stretch):
                return
            # pairs found with the re-referenced vertices may have lowered other vertices' clearances
            n_hot, excess = drifted_vertices_kernel(x_old, x_new, self._x_ref, cy, cr, a, self._allowed2, 1.0,
                                                    self._hot)
            if excess <= 0.0:
                return
        self.stats["full_for_fraction"] += 1
        self._rebuild(x_old)

    def _build_local_grid(self) -> None:
        """Triangle boxes at the reference, inflated so that references moving up to ``grid_slack``
        clearance distances still fall inside (module docstring, "Local updates")."""
        self._x_grid = self._x_ref.copy()
        margin = (0.5 + self.grid_slack) * self.clearance_distance
        lo, hi = element_boxes(self._x_grid, self._faces, margin)
        cell = mean_edge_length_kernel(self._x_grid, self._edges) + 2.0 * margin  # as grid_cell_size
        self._grid = build_grid(lo, hi, cell)
        self._grid_shift = 0.0
        self.stats["grid_builds"] += 1

    def _hot_triangle_pairs(self, hot_faces: np.ndarray) -> np.ndarray:
        """Vertex-disjoint triangle pairs (hot face, any face) whose boxes at the reference, inflated by
        half the clearance distance, overlap (on the grid of every face's box).  (k, 2) int64."""
        hot = np.ascontiguousarray(self._faces[hot_faces])
        lo, hi = element_boxes(self._x_ref, hot, 0.5 * self.clearance_distance)
        tri_pairs = box_query_pairs(self._grid, lo, hi, np.arange(len(hot_faces), dtype=np.int64), hot, self._faces)
        tri_pairs[:, 0] = hot_faces[tri_pairs[:, 0]]
        return tri_pairs

    def _local_update(self, x_old: np.ndarray, x_new: np.ndarray, hot: np.ndarray, cy: np.ndarray,
                      cr: np.ndarray, a: np.ndarray, stretch: float) -> bool:
        """Re-reference ``hot`` vertices at x_old (through the map's inverse), replace the list's pairs
        holding them by those closer than the list distance at the new reference, and lower the
        clearances to the pairs found beyond it.  False when it had to rebuild the whole list instead."""
        if self._grid is None:
            self._build_local_grid()
        x_ref_before = self._x_ref[hot].copy()
        worst2, shift2 = rereference_kernel(x_old, x_new, self._x_ref, self._x_grid, hot, cy, cr, a,
                                            np.ascontiguousarray(np.linalg.inv(a)), self._is_hot)
        allowed = self._allowed_offset(stretch)
        if not worst2 <= allowed ** 2:  # rounding in the inverse map: never expected; stay safe
            self._is_hot[hot] = False
            self._x_ref[hot] = x_ref_before
            self._rebuild(x_old)
            return False
        self._grid_shift = max(self._grid_shift, float(np.sqrt(shift2)))
        if self._grid_shift > self.grid_slack * self.clearance_distance:
            self._build_local_grid()
        D, reach = self.list_distance, self.clearance_distance
        self._face_stamp_id += 1
        n_f = faces_at_vertices_kernel(self._vf_ptr, self._vf_idx, hot, self._face_stamp, self._face_stamp_id,
                                       self._face_buf)
        tri_pairs = self._hot_triangle_pairs(self._face_buf[:n_f].copy())
        m = len(tri_pairs)
        vt = np.empty((6 * m, 2), dtype=np.int64)
        vt_d = np.empty(6 * m)
        ee = np.empty((9 * m, 2), dtype=np.int64)
        ee_d = np.empty(9 * m)
        self._clearance[hot] = reach  # every pair holding a hot vertex closer than reach is on tri_pairs
        n_vt, n_ee = local_pairs_kernel(self._x_ref, self._faces, self._face_edges, self._edges, tri_pairs,
                                        self._is_hot, D, reach, self._clearance, vt, vt_d, ee, ee_d)
        n_faces, n_edges = len(self._faces), len(self._edges)
        vt_keys = np.unique(_pair_keys(vt[:n_vt], n_faces))
        ee_keys = np.unique(_pair_keys(ee[:n_ee], n_edges))
        keep_vt = ~self._is_hot[self._quads[:self._n_vt]].any(axis=1)
        keep_ee = ~self._is_hot[self._quads[self._n_vt:]].any(axis=1)
        new_vt = np.column_stack([vt_keys // n_faces, vt_keys % n_faces])
        new_ee = np.column_stack([ee_keys // n_edges, ee_keys % n_edges])
        self._set_list(np.ascontiguousarray(np.concatenate([self._vt[keep_vt], new_vt]), dtype=np.int64),
                       np.ascontiguousarray(np.concatenate([self._ee[keep_ee], new_ee]), dtype=np.int64))
        self._is_hot[hot] = False
        self._set_affine(cy, cr, a, stretch)
        self.n_local_updates += 1
        self.stats["local_updates"] = self.n_local_updates
        self.stats["local_vertices"] += len(hot)
        return True

    def reference_near_pairs(self) -> NearPairs:
        """What a whole rebuild at the current reference positions would list (for tests)."""
        return self._near(self._x_ref, self.list_distance)

    @property
    def n_near_pairs(self) -> int:
        """Vertex-triangle plus edge-edge pairs on the current near list."""
        return len(self._quads)

    # -- the contract --------------------------------------------------------------------
    def check(self, state: "State", positions: np.ndarray) -> str | None:
        """One line naming the first intersecting pair of vertex-disjoint triangles, or None."""
        faces = state.surface.faces
        pairs = find_self_intersections(positions, faces, state.surface.edges)
        if len(pairs) == 0:
            return None
        a, b = (int(i) for i in pairs[0])
        return (f"triangles {a} {faces[a].tolist()} and {b} {faces[b].tolist()} intersect "
                f"({len(pairs)} intersecting triangle pairs at these positions)")

    def _start_fix(self, state: "State") -> str:
        """What to change when the start intersects itself: the file, or the start's noise and push."""
        surface = state.surface
        if len(find_self_intersections(surface.vertices, surface.faces, surface.edges)):
            return "the surface file itself intersects: repair it in a mesh tool (or remesh it)"
        return ("the surface file itself does not: the start's noise or push made it; lower scene.noise or "
                "scene.push.depth (or remesh: edges far shorter than the noise fold over)")

    def restrict(self, state: "State", x_old: np.ndarray, x_new: np.ndarray) -> int:
        """Cap, then back off the moves of vertices that come too close (module docstring); in place."""
        p: SelfIntersectionParams = self.params
        self._step_id += 1
        step = self._step_id
        cap = cap_moves_parallel_kernel if node_kernels_parallel(x_new.shape[0]) else cap_moves_kernel
        n_changed, excess = cap(x_old, x_new, self._limit, self._image, self._cy, self._allowed2, state.restricted,
                                self._changed, step)
        if not excess <= 0.0:
            self._refresh(x_old, x_new)
        if self.n_near_pairs == 0:
            return int(n_changed)
        n_touched = 0
        for round_ in range(p.max_rounds):
            self._mark_id += 1
            if round_ == 0:
                n_marked = mark_violations_kernel(x_new, x_old, self._quads, self._n_vt, self._min2, self._factor,
                                                  self._mark_stamp, self._mark_id, self._marked)
                n_measured = self.n_near_pairs
            else:
                n_marked, n_measured = mark_violations_near_kernel(
                    x_new, x_old, self._quads, self._n_vt, self._min2, self._pair_ptr, self._pair_idx,
                    self._moved, n_moved, self._pair_stamp, self._factor, self._mark_stamp, self._mark_id,
                    self._marked)
            self.n_pair_tests += n_measured
            if n_marked == 0:
                break
            self.n_rounds += 1
            n_touched, n_moved, newly = back_off_kernel(
                x_old, x_new, self._move, self._scale, self._level, self._marked, n_marked, self._factor,
                p.halvings, self._touched, n_touched, state.restricted, self._changed, step, self._moved)
            n_changed += newly
        else:
            n_changed += _withdraw_all_kernel(x_old, x_new, state.restricted, self._changed, step)
            self.n_withdrawn_steps += 1
        touched = self._touched[:n_touched]
        self._level[touched] = 0
        self._scale[touched] = 1.0
        return int(n_changed)

    def report(self, state: "State") -> dict[str, float]:
        """Near-list size and rebuild count, for snapshots."""
        return {"self_intersection_near_pairs": float(self.n_near_pairs),
                "self_intersection_rebuilds": float(self.n_rebuilds),
                "self_intersection_local_updates": float(self.n_local_updates)}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [SelfIntersection]


def _label(source: str) -> str:
    """``"FILE: "`` for errors about a surface read from a file ("" for arrays)."""
    return "" if source == "arrays" else f"{source}: "
