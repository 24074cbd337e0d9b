"""The `skull` constraint: no vertex may enter a constraint voxel (paper section 2.2.3, eq. 7).

Modes:
- ``static``: every nonzero voxel of the scene's mask blocks (skull, ventricles,
  basal ganglia / thalami).
- ``none``: no skull; the inner tissue (every nonzero label but the skull's) still blocks.
- ``dynamic``: eq. 7.  Each skull voxel carries ``L_v`` (``L_v(0) = 1``); at every
  skull update (``update_interval`` time units) ``L_v -= lambda_L`` for every voxel a
  vertex tried to enter since the last update; a voxel with ``L_v <= 0`` is free.
  Inner tissue never opens.  The grown intracranial volume is reported at snapshots.

A vertex whose proposed position lies in a blocked voxel first slides: the part of
its move that points into the blocked region (estimated from the blocked voxels
around the target, in world mm) is removed; if that position is blocked too it
backs off along the slid move (halving three times) and finally stays where it
was, which is free by induction.  A target within its vertex's free ball (around an earlier
free target, its radius the distance from there to the nearest blocked voxel) is free without a
voxel look-up, which saves nearly every look-up of a step; next to the skull the ball's radius
is the target's own distance to the blocked voxels around it.  A vertex pressed on the skull
meets the same voxel step after step: its target in the voxel it last pressed on is blocked
without a look-up, and with an axis-aligned mask the four tries are decided from the first and
the last (when both are in one blocked voxel, so are the ones between): a vertex blocked at
every try costs one look-up or none.  Only vertices are tested, as in the paper's
vertex rule; with voxels smaller than an edge a triangle can graze a voxel corner.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit, prange

from foldframe.plugin import (Constraint, Params, PluginError, Variable, hookimpl, node_kernels_parallel, param,
                              serial_and_parallel)
from foldframe.geometry.voxel_mask import SKULL, lookup_labels


class SkullParams(Params):
    mode: Literal["static", "none", "dynamic"] = param("static", "", "static skull, no skull, or growing skull (eq. 7)")
    lambda_L: float = param(0.1, "1/update", "decrease of L per update for a voxel pushed on (eq. 7)", gt=0)
    update_interval: float = param(1.0, "time", "model time between dynamic-skull updates", gt=0)
    skull_labels: tuple[int, ...] = param((SKULL,), "", "mask labels that form the skull; other nonzero labels are inner tissue")


# The helpers below are inline="always": called per vertex with array arguments, a compiled call
# costs numba a reference count per array, which was a quarter of the kernel in contact (measured).
@njit(inline="always")
def _voxel_index(p0: float, p1: float, p2: float, a: np.ndarray, shape: tuple) -> tuple:
    fi = a[0, 0] * p0 + a[0, 1] * p1 + a[0, 2] * p2 + a[0, 3]
    fj = a[1, 0] * p0 + a[1, 1] * p1 + a[1, 2] * p2 + a[1, 3]
    fk = a[2, 0] * p0 + a[2, 1] * p1 + a[2, 2] * p2 + a[2, 3]
    if -0.5 <= fi < shape[0] - 0.5 and -0.5 <= fj < shape[1] - 0.5 and -0.5 <= fk < shape[2] - 0.5:
        return int(np.floor(fi + 0.5)), int(np.floor(fj + 0.5)), int(np.floor(fk + 0.5)), True
    return 0, 0, 0, False


@njit(inline="always")
def _is_blocked(p0: float, p1: float, p2: float, a: np.ndarray, blocked: np.ndarray) -> bool:
    i, j, k, inside = _voxel_index(p0, p1, p2, a, blocked.shape)
    return inside and blocked[i, j, k] != 0


@njit(inline="always")
def _into_blocked(i: int, j: int, k: int, affine: np.ndarray, blocked: np.ndarray) -> tuple:
    """The direction into the blocked region at voxel ``(i, j, k)``: the summed world offsets of its
    blocked neighbours (mm, not normalised)."""
    nx, ny, nz = blocked.shape
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            for dk in range(-1, 2):
                ii, jj, kk = i + di, j + dj, k + dk
                if 0 <= ii < nx and 0 <= jj < ny and 0 <= kk < nz and blocked[ii, jj, kk] != 0:
                    g0 += affine[0, 0] * di + affine[0, 1] * dj + affine[0, 2] * dk
                    g1 += affine[1, 0] * di + affine[1, 1] * dj + affine[1, 2] * dk
                    g2 += affine[2, 0] * di + affine[2, 1] * dj + affine[2, 2] * dk
    return g0, g1, g2


@njit(inline="always")
def _stays(v: int, voxel: int, x_old: np.ndarray, d0: float, d1: float, d2: float, inv_affine: np.ndarray,
           blocked: np.ndarray) -> bool:
    """Whether every try of :func:`_move_to_free` (``x_old[v] + s d``, s = 1, 1/2, 1/4, 1/8) is blocked,
    decided from the first and the last alone: when both fall in the same blocked voxel, so do the
    ones between.  Exact for a diagonal ``inv_affine`` only: then each voxel index is a monotone
    function of one coordinate, and each computed coordinate ``x_old + s d`` of ``s`` (rounding is
    monotone), so the middle tries' indices lie between the ends'.  ``voxel``: the linear index of a
    voxel known to be blocked (the target's), read without a look-up.  False: try one by one."""
    i, j, k, inside = _voxel_index(x_old[v, 0] + d0, x_old[v, 1] + d1, x_old[v, 2] + d2, inv_affine, blocked.shape)
    if not inside:
        return False
    i8, j8, k8, inside8 = _voxel_index(x_old[v, 0] + 0.125 * d0, x_old[v, 1] + 0.125 * d1, x_old[v, 2] + 0.125 * d2,
                                       inv_affine, blocked.shape)
    if not inside8 or i8 != i or j8 != j or k8 != k:
        return False
    return (i * blocked.shape[1] + j) * blocked.shape[2] + k == voxel or blocked[i, j, k] != 0


@njit(inline="always")
def _near_free_radius(p0: float, p1: float, p2: float, i: int, j: int, k: int, inv_affine: np.ndarray,
                      voxel_size: np.ndarray, blocked: np.ndarray) -> float:
    """Distance (mm) from the point ``p`` in the free voxel ``(i, j, k)`` to the nearest blocked voxel's
    cube, at most one voxel (the cubes beyond the 26 neighbours are at least one voxel away along
    some axis); for a diagonal affine with voxel sizes ``voxel_size`` (3,) mm.  The free ball of a
    vertex next to the skull, where the chessboard clearance gives none."""
    f0 = inv_affine[0, 0] * p0 + inv_affine[0, 3]
    f1 = inv_affine[1, 1] * p1 + inv_affine[1, 3]
    f2 = inv_affine[2, 2] * p2 + inv_affine[2, 3]
    best = min(voxel_size[0], voxel_size[1], voxel_size[2])
    best2 = best * best
    nx, ny, nz = blocked.shape
    for di in range(-1, 2):
        for dj in range(-1, 2):
            for dk in range(-1, 2):
                ii, jj, kk = i + di, j + dj, k + dk
                if not (0 <= ii < nx and 0 <= jj < ny and 0 <= kk < nz) or blocked[ii, jj, kk] == 0:
                    continue
                g0 = voxel_size[0] * max(abs(f0 - ii) - 0.5, 0.0)
                g1 = voxel_size[1] * max(abs(f1 - jj) - 0.5, 0.0)
                g2 = voxel_size[2] * max(abs(f2 - kk) - 0.5, 0.0)
                best2 = min(best2, g0 * g0 + g1 * g1 + g2 * g2)
    return np.sqrt(best2)


@njit(inline="always")
def _move_to_free(v: int, i: int, j: int, k: int, x_old: np.ndarray, x_new: np.ndarray, inv_affine: np.ndarray,
                  affine: np.ndarray, blocked: np.ndarray, pressed_voxel: np.ndarray, pressed_g: np.ndarray,
                  monotone: bool) -> None:
    """Move vertex ``v``, whose target ``x_new[v]`` is in the blocked voxel ``(i, j, k)``, to a free
    position: slide along the blocked region, back off along the slid move, or stay at ``x_old[v]``.

    ``pressed_voxel`` (n_vertices,) int64 and ``pressed_g`` (n_vertices, 3) mm cache each vertex's last
    voxel and its :func:`_into_blocked` direction: a vertex pressed on the skull meets the same voxel
    step after step, and the 27 neighbours lie on 9 cache lines of a mask of megabytes (-1: none;
    the owner clears the cache whenever ``blocked`` changes).  ``monotone``: the affine is diagonal
    (:func:`_stays` may decide the four tries at once)."""
    voxel = (i * blocked.shape[1] + j) * blocked.shape[2] + k
    if pressed_voxel[v] == voxel:
        g0, g1, g2 = pressed_g[v, 0], pressed_g[v, 1], pressed_g[v, 2]
    else:
        g0, g1, g2 = _into_blocked(i, j, k, affine, blocked)
        pressed_voxel[v] = voxel
        pressed_g[v, 0] = g0
        pressed_g[v, 1] = g1
        pressed_g[v, 2] = g2
    d0 = x_new[v, 0] - x_old[v, 0]
    d1 = x_new[v, 1] - x_old[v, 1]
    d2 = x_new[v, 2] - x_old[v, 2]
    norm = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if norm > 0.0:
        g0 /= norm
        g1 /= norm
        g2 /= norm
        inward = d0 * g0 + d1 * g1 + d2 * g2
        if inward > 0.0:
            d0 -= inward * g0
            d1 -= inward * g1
            d2 -= inward * g2
    if monotone and _stays(v, voxel, x_old, d0, d1, d2, inv_affine, blocked):
        x_new[v, 0] = x_old[v, 0]
        x_new[v, 1] = x_old[v, 1]
        x_new[v, 2] = x_old[v, 2]
        return
    scale = 1.0
    for _ in range(4):
        p0 = x_old[v, 0] + scale * d0
        p1 = x_old[v, 1] + scale * d1
        p2 = x_old[v, 2] + scale * d2
        if not _is_blocked(p0, p1, p2, inv_affine, blocked):
            x_new[v, 0] = p0
            x_new[v, 1] = p1
            x_new[v, 2] = p2
            return
        scale *= 0.5
    x_new[v, 0] = x_old[v, 0]
    x_new[v, 1] = x_old[v, 1]
    x_new[v, 2] = x_old[v, 2]


def _restrict_to_free(x_old: np.ndarray, x_new: np.ndarray, inv_affine: np.ndarray, affine: np.ndarray,
                      blocked: np.ndarray, attempts: np.ndarray, record: bool, restricted: np.ndarray,
                      clearance: np.ndarray, voxel_mm: float, free_centre: np.ndarray, free_radius2: np.ndarray,
                      pressed_voxel: np.ndarray, pressed_g: np.ndarray, voxel_size: np.ndarray,
                      monotone: bool) -> int:
    """Move every vertex whose target ``x_new[i]`` is in a blocked voxel to a free position.

    x_old, x_new : (n_vertices, 3) float64 mm (x_old free); blocked, attempts : (nx, ny, nz) uint8;
    record : mark attempted voxels in ``attempts`` (dynamic skull); restricted : (n_vertices,) bool.
    Free balls skip the voxel look-up of targets that cannot be blocked: no point closer than
    ``sqrt(free_radius2[v])`` mm to ``free_centre[v]`` (n_vertices, 3) is in a blocked voxel.
    A target found free becomes its vertex's centre, the radius from ``clearance`` (nx, ny, nz)
    uint8, the chessboard distance in voxels from a voxel to the nearest blocked one (a
    lower bound of it where voxels opened since), times ``voxel_mm``, the smallest scale of
    the affine (mm per voxel); next to a blocked voxel (clearance 1) and with a diagonal affine
    (``monotone``; ``voxel_size`` (3,) mm per index step) the target's own distance to the
    blocked cubes around (:func:`_near_free_radius`).  A target in the voxel its vertex last pressed
    on (``pressed_voxel``, :func:`_move_to_free`'s cache) is blocked without a look-up.
    Returns the number of vertices moved.
    """
    n_moved = 0
    for v in prange(x_new.shape[0]):
        e0 = x_new[v, 0] - free_centre[v, 0]
        e1 = x_new[v, 1] - free_centre[v, 1]
        e2 = x_new[v, 2] - free_centre[v, 2]
        if e0 * e0 + e1 * e1 + e2 * e2 < free_radius2[v]:
            continue
        i, j, k, inside = _voxel_index(x_new[v, 0], x_new[v, 1], x_new[v, 2], inv_affine, blocked.shape)
        if not inside:
            free_radius2[v] = 0.0
            continue
        if pressed_voxel[v] != (i * blocked.shape[1] + j) * blocked.shape[2] + k and blocked[i, j, k] == 0:
            c = clearance[i, j, k]
            if c == 1 and monotone:
                r = 0.999 * _near_free_radius(x_new[v, 0], x_new[v, 1], x_new[v, 2], i, j, k, inv_affine,
                                              voxel_size, blocked)
            else:
                # the voxel's cube and a blocked voxel's cube are (chessboard distance - 1) voxels apart
                r = 0.999 * (c - 1.0) * voxel_mm
            free_radius2[v] = r * r if r > 0.0 else 0.0
            free_centre[v, 0] = x_new[v, 0]
            free_centre[v, 1] = x_new[v, 1]
            free_centre[v, 2] = x_new[v, 2]
            continue
        free_radius2[v] = 0.0
        if record:
            attempts[i, j, k] = 1
        _move_to_free(v, i, j, k, x_old, x_new, inv_affine, affine, blocked, pressed_voxel, pressed_g, monotone)
        restricted[v] = True
        n_moved += 1
    return n_moved


restrict_to_free_kernel, restrict_to_free_parallel_kernel = serial_and_parallel(_restrict_to_free)
"""The skull's kernel on one thread and over numba's threads (each vertex alone: bitwise the same)."""


def clearance_field(blocked: np.ndarray) -> np.ndarray:
    """Chessboard distance (voxels, at most 255) from every voxel to the nearest blocked one; 0 in
    blocked voxels.  (nx, ny, nz) uint8, from scipy's chamfer distance transform."""
    from scipy.ndimage import distance_transform_cdt

    if not blocked.any():
        return np.full(blocked.shape, 255, dtype=np.uint8)
    distance = distance_transform_cdt(blocked == 0, metric="chessboard")
    return np.minimum(distance, 255).astype(np.uint8)


class SkullConstraint(Constraint):
    """Skull and inner tissue from the scene's voxel mask: static, none or dynamic (eq. 7)."""

    name = "skull"
    Params = SkullParams
    reads = ("position",)
    writes = ("position", "restricted")
    provides = {
        "skull_level": Variable(("i", "j", "k"), "", "L_v of eq. 7 per voxel; a skull voxel blocks while L_v > 0",
                                dtype="float32"),
        "skull_attempts": Variable(("i", "j", "k"), "", "1 where a vertex tried to enter since the last update",
                                   dtype="uint8"),
        "skull_time_since_update": Variable(("one",), "time", "model time since the last update of L_v"),
    }
    reports = {"intracranial_volume": Variable(("time",), "mm^3", "volume of the mask grid not blocked by skull")}

    def setup(self, state) -> None:
        p: SkullParams = self.params
        mask = state.scene.mask
        self.active = mask is not None
        if mask is None:
            if p.mode != "none":
                raise PluginError(f"constraints.skull.mode = '{p.mode}' needs a scene with a voxel mask; scene "
                                  f"'{state.scene.name}' has none (give scene.mask, or use mode = 'none')")
            return
        if p.mode != "none":
            mask.check_covers(state.position, state.surface.source)
        self.mask = mask
        is_skull = np.isin(mask.labels, np.asarray(p.skull_labels, dtype=np.uint8))
        self.is_skull = is_skull
        self.inner = (mask.labels != 0) & ~is_skull
        self.voxel_volume = float(abs(np.linalg.det(mask.affine[:3, :3])))
        level = state.extra["skull_level"]
        level[...] = np.where(is_skull, 1.0, 0.0)
        self._level = level
        self.blocked = np.zeros(mask.shape, dtype=np.uint8)
        self._voxel_mm = float(np.linalg.svd(mask.affine[:3, :3], compute_uv=False).min())
        linear = mask.inverse_affine[:3, :3]
        self._monotone = bool(np.count_nonzero(linear - np.diag(np.diag(linear))) == 0)
        self._voxel_size = np.ascontiguousarray(np.abs(np.diag(mask.affine[:3, :3])), dtype=np.float64)
        n = state.position.shape[0]
        self._free_centre = np.zeros((n, 3))
        self._free_radius2 = np.zeros(n)
        self._pressed_voxel = np.full(n, -1, dtype=np.int64)
        self._pressed_g = np.zeros((n, 3))
        self._refresh_blocked(state)
        self._refresh_clearance()
        self._time_since_update = state.extra["skull_time_since_update"]

    def restored(self, state) -> None:
        if self.active:
            self._refresh_blocked(state)
            self._refresh_clearance()

    def _refresh_clearance(self) -> None:
        """The clearance of every voxel from the blocked ones, and no free ball yet.  Needed when
        voxels may have closed; when they only open (a skull update) the old field stays a lower bound."""
        self._clearance = clearance_field(self.blocked)
        self._free_radius2.fill(0.0)

    def _refresh_blocked(self, state) -> None:
        mode = self.params.mode
        skull_blocks = (self.is_skull & (state.extra["skull_level"] > 0)) if mode == "dynamic" else (
            self.is_skull if mode == "static" else np.zeros_like(self.is_skull))
        np.copyto(self.blocked, (skull_blocks | self.inner).astype(np.uint8))
        self._pressed_voxel.fill(-1)  # the directions into the blocked region may have changed

    def check(self, state, positions: np.ndarray) -> str | None:
        if not self.active:
            return None
        out = np.empty(len(positions), dtype=np.uint8)
        lookup_labels(np.ascontiguousarray(positions), self.mask.inverse_affine, self.blocked, out)
        inside = np.flatnonzero(out)
        if inside.size:
            v = int(inside[0])
            label = int(self.mask.lookup(positions[v:v + 1])[0])
            name = self.mask.label_names.get(label, str(label))
            return (f"vertex {v} at {np.round(positions[v], 2).tolist()} mm lies inside a '{name}' voxel of "
                    f"{self.mask.source} ({inside.size} vertices inside the mask)")
        return None

    def restrict(self, state, x_old: np.ndarray, x_new: np.ndarray) -> int:
        if not self.active:
            return 0
        kernel = restrict_to_free_parallel_kernel if node_kernels_parallel(x_new.shape[0]) else restrict_to_free_kernel
        return kernel(x_old, x_new, self.mask.inverse_affine, self.mask.affine, self.blocked,
                      state.extra["skull_attempts"], self.params.mode == "dynamic", state.restricted, self._clearance,
                      self._voxel_mm, self._free_centre, self._free_radius2, self._pressed_voxel, self._pressed_g,
                      self._voxel_size, self._monotone)

    def update(self, state, dt: float) -> None:
        if not self.active or self.params.mode != "dynamic":
            return
        self._time_since_update[0] += dt  # model time, not steps: sub-stepping integrators pass varying dt
        if self._time_since_update[0] + 1e-9 < self.params.update_interval:
            return
        self._time_since_update[0] = 0.0
        attempts = state.extra["skull_attempts"]
        pushed = (attempts != 0) & self.is_skull
        if pushed.any():
            state.extra["skull_level"][pushed] -= self.params.lambda_L
            self._refresh_blocked(state)
        attempts.fill(0)

    def report(self, state) -> dict[str, float]:
        if not self.active:
            return {}
        open_voxels = self.blocked.size - int(np.count_nonzero(self.blocked & self.is_skull))
        return {"intracranial_volume": open_voxels * self.voxel_volume}


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [SkullConstraint]
