"""Blow-up detection: one numba pass over vertices and edges, run every few steps."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@njit(cache=True)
def motion_health_kernel(x: np.ndarray, v: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> tuple:
    """(all finite, max speed mm/time and its vertex, max and min of d/r over edges and their edge)."""
    finite = True
    max_speed2 = 0.0
    fastest = 0
    for i in range(x.shape[0]):
        s2 = 0.0
        for k in range(3):
            if not (np.isfinite(x[i, k]) and np.isfinite(v[i, k])):
                finite = False
            s2 += v[i, k] * v[i, k]
        if s2 > max_speed2:
            max_speed2 = s2
            fastest = i
    max_ratio = 0.0
    min_ratio = np.inf
    longest = 0
    shortest = 0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        d = np.sqrt((x[i, 0] - x[j, 0]) ** 2 + (x[i, 1] - x[j, 1]) ** 2 + (x[i, 2] - x[j, 2]) ** 2)
        ratio = d / rest[e]
        if ratio > max_ratio:
            max_ratio = ratio
            longest = e
        if ratio < min_ratio:
            min_ratio = ratio
            shortest = e
    return finite, np.sqrt(max_speed2), fastest, max_ratio, longest, min_ratio, shortest


@dataclass(frozen=True)
class HealthLimits:
    """When a run counts as blown up.

    max_step_fraction : a vertex may move at most this fraction of the mean edge length per step
    max_stretch, min_stretch : bounds on an edge's length over its rest length (crumpling)
    """

    max_step_fraction: float = 0.25
    max_stretch: float = 3.0
    min_stretch: float = 1.0 / 3.0


@dataclass(frozen=True)
class Diagnosis:
    """Why a run counts as blown up.

    kind : ``"non-finite"`` / ``"runaway"`` (symptoms of an unstable step) or ``"crumpled"``
        (the mesh no longer resolves the shape: a step size does not cause it by itself)
    message : one line naming the vertex or edge, the value and the spec setting of the limit
    """

    kind: str
    message: str

    def __str__(self) -> str:
        return self.message


def diagnose(x: np.ndarray, v: np.ndarray, edges: np.ndarray, rest: np.ndarray, dt: float,
             mean_edge: float, limits: HealthLimits = HealthLimits()) -> Diagnosis | None:
    """The cause if the state has blown up, else None.

    x, v : (n_vertices, 3) mm, mm/time; edges (n_edges, 2); rest (n_edges,) mm;
    dt : model time of one move; mean_edge : mm.
    """
    finite, speed, fastest, max_r, longest, min_r, shortest = motion_health_kernel(x, v, edges, rest)
    if not finite:
        return Diagnosis("non-finite", "positions or velocities became non-finite")
    if speed * dt > limits.max_step_fraction * mean_edge:
        return Diagnosis("runaway", f"runaway motion: vertex {fastest} moves {speed * dt:.3g} mm per step, more "
                         f"than health.max_step_fraction = {limits.max_step_fraction:g} of the mean edge length "
                         f"({mean_edge:.3g} mm)")
    if max_r > limits.max_stretch:
        return Diagnosis("crumpled", f"mesh crumpled: edge {longest} is stretched to {max_r:.3g} times its rest "
                         f"length (limit health.max_stretch = {limits.max_stretch:g})")
    if min_r < limits.min_stretch:
        return Diagnosis("crumpled", f"mesh crumpled: edge {shortest} is compressed to {min_r:.3g} of its rest "
                         f"length (limit health.min_stretch = {limits.min_stretch:.3g})")
    return None
