"""The stability bound of the explicit Newmark scheme, computed from the mesh at the start of a run.

MODEL.md, "Stability": for an oscillator ``x'' = -w^2 x - c x'`` the explicit
Newmark step of :mod:`foldframe.newmark` is a linear map of ``(x, v, a)``; it is
stable when that map's spectral radius is at most 1.  ``w_max`` per vertex is
bounded by Gershgorin, ``w_i^2 <= 2 S_i / m_i`` with ``S_i`` the stiffness row
sums the force plugins report (:meth:`Force.add_stiffness`), and the damping a
vertex's highest mode feels is ``c_i = D_i / m_i`` (:meth:`Force.add_damping`).

Relative (edge-wise) damping acts like stiffness-proportional damping: a mode
whose stiffness is a fraction ``s`` of the highest also gets about that fraction
of its damping.  So the check scans ``(s w_i^2, s c_rel_i + c_abs)`` for ``s`` in
(0, 1], not only the highest mode.

The bound is about the explicit family only (``beta = 0``); implicit and
quasi-static integrators skip it (:attr:`Integrator.explicit`).  They may still
use :func:`gershgorin_w_max` to pick an inner step (FIRE) or a ``dt_max``.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from foldframe.plugin_api import Force
    from foldframe.state import State

MODE_FRACTIONS = np.concatenate([np.logspace(-4, 0, 25), [0.0]])


def step_matrices(w2: np.ndarray, c: np.ndarray, dt: float, gamma: float) -> np.ndarray:
    """The (…, 3, 3) step matrices on ``(x, v, a)`` of the scalar oscillator, for arrays w2, c."""
    w2, c = np.broadcast_arrays(np.asarray(w2, float), np.asarray(c, float))
    m = np.zeros(w2.shape + (3, 3))
    x1 = np.stack([np.ones_like(w2), np.full_like(w2, dt), np.full_like(w2, 0.5 * dt * dt)], -1)
    vp = np.stack([np.zeros_like(w2), np.ones_like(w2), np.full_like(w2, (1 - gamma) * dt)], -1)
    a1 = -w2[..., None] * x1 - c[..., None] * vp
    m[..., 0, :] = x1
    m[..., 1, :] = vp + gamma * dt * a1
    m[..., 2, :] = a1
    return m


def amplification(w2: np.ndarray, c: np.ndarray, dt: float, gamma: float) -> np.ndarray:
    """Spectral radius of the step matrix: > 1 means the mode grows every step."""
    return np.abs(np.linalg.eigvals(step_matrices(w2, c, dt, gamma))).max(axis=-1)


@dataclass(frozen=True)
class StabilityReport:
    """Outcome of the start-of-run check.

    w_max : Gershgorin bound of the highest angular frequency, 1/time
    worst_vertex : vertex with the largest amplification
    amplification : the largest spectral radius found (<= 1 + tol is stable)
    c_abs, c_rel_at_worst : damping rates, 1/time
    dt_max : largest stable dt for the undamped central-difference scheme, 2 / w_max
    """

    w_max: float
    worst_vertex: int
    amplification: float
    c_abs: float
    c_rel_at_worst: float
    dt: float
    gamma: float
    stable: bool

    def explain(self) -> str:
        """One line naming the bound and the setting to change."""
        w2 = self.w_max ** 2
        if self.gamma == 0.0:
            need = f"damping c with w_max^2 dt/2 = {w2 * self.dt / 2:.3g} < c < 2/dt = {2 / self.dt:.3g} 1/time"
            fix = "add the 'damping' force with c in that range, or use integrator.gamma = 0.5"
        else:
            need = f"w_max dt < 2 (w_max = {self.w_max:.3g} 1/time, so dt < {2 / self.w_max:.3g})"
            fix = "lower time.dt, soften the springs, or add damping"
        return (f"Newmark beta=0 gamma={self.gamma:g} dt={self.dt:g} is unstable on this mesh: amplification "
                f"{self.amplification:.6f} per step at vertex {self.worst_vertex} (c_abs={self.c_abs:.3g}, "
                f"c_rel={self.c_rel_at_worst:.3g}); it needs {need}; {fix}")


def check_stability(stiffness: np.ndarray, damping_rel: np.ndarray, c_abs: np.ndarray, mass: np.ndarray,
                    dt: float, gamma: float, tol: float = 1e-9) -> StabilityReport:
    """Bound the amplification of every mode of the mesh.

    stiffness : (n_vertices,) Gershgorin row sums S_i, force/mm
    damping_rel : (n_vertices,) relative-damping coefficients D_i, mass/time
    c_abs : (n_vertices,) absolute damping rate per vertex, 1/time
    mass : (n_vertices,) lumped masses
    """
    w2 = 2.0 * stiffness / mass
    c_rel = damping_rel / mass
    s = MODE_FRACTIONS[:, None]
    rho = amplification(s * w2[None, :], s * c_rel[None, :] + c_abs[None, :], dt, gamma)  # (n_s, n_vertices)
    worst_s, worst_v = np.unravel_index(int(np.argmax(rho)), rho.shape)
    top = float(rho[worst_s, worst_v])
    return StabilityReport(w_max=float(np.sqrt(w2.max())), worst_vertex=int(worst_v), amplification=top,
                           c_abs=float(c_abs[worst_v]), c_rel_at_worst=float(c_rel[worst_v]), dt=dt,
                           gamma=gamma, stable=top <= 1.0 + tol)


def gershgorin_rates(forces: Sequence["Force"], state: "State") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-vertex ``(stiffness row sums S_i force/mm, relative damping D_i mass/time, c_abs_i 1/time)``,
    (n_vertices,) each, summed over the force plugins' ``add_stiffness`` / ``add_damping`` /
    ``add_absolute_damping`` at the current state."""
    n = state.position.shape[0]
    stiffness, d_rel, c_abs = np.zeros(n), np.zeros(n), np.zeros(n)
    for force in forces:
        force.add_stiffness(state, stiffness)
        force.add_damping(state, d_rel)
        force.add_absolute_damping(state, c_abs)
    return stiffness, d_rel, c_abs


def gershgorin_w_max(forces: Sequence["Force"], state: "State") -> float:
    """Gershgorin bound of the highest angular frequency, ``sqrt(max 2 S_i / m_i)``, 1/time."""
    stiffness, _, _ = gershgorin_rates(forces, state)
    return float(np.sqrt(np.max(2.0 * stiffness / state.mass)))


def explicit_newmark_report(forces: Sequence["Force"], state: "State", dt: float, gamma: float) -> StabilityReport:
    """:func:`check_stability` for the explicit Newmark step at ``dt`` and ``gamma`` on the current state."""
    stiffness, d_rel, c_abs = gershgorin_rates(forces, state)
    return check_stability(stiffness, d_rel, c_abs, state.mass, dt, gamma)
