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


def diagnose(x: np.ndarray, v: np.ndarray, edges: np.ndarray, rest: np.ndarray, dt: float,
             mean_edge: float, limits: HealthLimits = HealthLimits()) -> str | None:
    """A one-line cause if the state has blown up, else None."""
    finite, speed, fastest, max_r, longest, min_r, shortest = motion_health_kernel(x, v, edges, rest)
    if not finite:
        return "positions or velocities became non-finite"
    if speed * dt > limits.max_step_fraction * mean_edge:
        return (f"runaway motion: vertex {fastest} moves {speed * dt:.3g} mm per step, more than "
                f"{limits.max_step_fraction:g} of the mean edge length ({mean_edge:.3g} mm)")
    if max_r > limits.max_stretch:
        return f"mesh crumpled: edge {longest} is stretched to {max_r:.3g} times its rest length"
    if min_r < limits.min_stretch:
        return f"mesh crumpled: edge {shortest} is compressed to {min_r:.3g} of its rest length"
    return None
