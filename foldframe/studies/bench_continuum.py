"""Cost per step of the continuum model (``hypotheses/continuum/base.toml``) against a fused yardstick.

The yardstick (:func:`fused_continuum_step`) is one numba function doing one explicit Newmark
step of exactly the continuum force set: St. Venant-Kirchhoff membrane, discrete-shell bending
with plastic rest angles, the Winkler foundation (no reference relaxation, as in the preset),
viscosity's edge and hinge dashpots, and logistic growth of the rest lengths, rest areas and
masses, with the rest state updated between the move and the force evaluation (the ``newmark``
integrator's default).  It makes the fewest passes the data dependencies allow:

1. vertices: Newmark predictor, zero the force and the masses;
2. faces: growth of the rest areas, the masses;
3. hinges (one per edge): the edge's rest length grows; the dihedral angle and its gradient,
   computed once, serve the plastic rest-angle update, the bending force and the hinge dashpot;
   the edge dashpot reuses the hinge's edge vector;
4. faces: the membrane (it needs every edge's new rest length, so it cannot share pass 2);
5. vertices: the foundation, then ``a = F / m`` and the corrector.

No constraints.  It is what a hand-written, non-extensible simulator of the same physics would
cost; :func:`run_continuum_bench` reports the framework's step as a ratio to it.
"""
from __future__ import annotations

import math
import os
import platform
from collections.abc import Callable

import numpy as np
from numba import njit

from foldframe.studies.timing import time_components, time_interleaved

BASE = "base.toml"


@njit(cache=True)
def fused_continuum_step(x, v, a, f, mass, faces, face_edges, edge_faces, quads, rest_e, rest_h, growth,
                         growth_rate, rest_area, area_factor, theta0, x_ref, normals, curvature, centre,
                         initial_area, fixed_reference, lam, mu, thickness, D, alpha, k_f, eta_m, eta_b,
                         capacity, density, dt, gamma):
    """One explicit Newmark step of the continuum force set, in place; returns nothing.

    x, v, a, f (n, 3) mm, mm/time, mm/time^2, force; mass (n,); faces, face_edges (n_faces, 3)
    int64; edge_faces (n_edges, 2) and quads (n_edges, 4) int64 (``oriented_hinges``); rest_e,
    rest_h (n_edges,) mm; growth, growth_rate (1/time), rest_area (mm^2), area_factor (scratch)
    (n_faces,); theta0 (n_edges,) rad; x_ref, normals (n, 3) and curvature (n,) 1/mm the
    foundation's reference, centre (3,), initial_area mm^2 (its growth scale), fixed_reference
    (scale 1); lam, mu force/mm^2 and thickness mm (membrane); D force*mm and alpha the rest
    angles' relaxation factor per step (shell bending); k_f force/mm^3; eta_m force*time/mm,
    eta_b force*mm*time; capacity, density (growth); dt, gamma (Newmark).
    """
    n = x.shape[0]
    half_dt2 = 0.5 * dt * dt
    w_pred = dt * (1.0 - gamma)
    for i in range(n):
        for k in range(3):
            x[i, k] = x[i, k] + dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] = v[i, k] + w_pred * a[i, k]
            f[i, k] = 0.0
        mass[i] = 0.0
    total_area = 0.0
    for t in range(faces.shape[0]):
        size = growth[t]
        new = capacity / (1.0 + (capacity / size - 1.0) * math.exp(-growth_rate[t] * dt))
        area_factor[t] = new / size
        growth[t] = new
        rest_area[t] *= area_factor[t]
        total_area += rest_area[t]
        third = density * rest_area[t] / 3.0
        mass[faces[t, 0]] += third
        mass[faces[t, 1]] += third
        mass[faces[t, 2]] += third
    for e in range(quads.shape[0]):
        fa = edge_faces[e, 0]
        fb = edge_faces[e, 1]
        g = math.sqrt(0.5 * (area_factor[fa] + area_factor[fb]))
        rest_e[e] *= g
        rest_h[e] *= g
        w = rest_e[e] * rest_e[e] / (rest_area[fa] + rest_area[fb])
        q0 = quads[e, 0]
        q1 = quads[e, 1]
        q2 = quads[e, 2]
        q3 = quads[e, 3]
        e0 = x[q1, 0] - x[q0, 0]
        e1 = x[q1, 1] - x[q0, 1]
        e2 = x[q1, 2] - x[q0, 2]
        le2 = e0 * e0 + e1 * e1 + e2 * e2
        if le2 == 0.0:
            continue
        # edge dashpot along the hinge's edge
        rate_e = (v[q0, 0] - v[q1, 0]) * -e0 + (v[q0, 1] - v[q1, 1]) * -e1 + (v[q0, 2] - v[q1, 2]) * -e2
        se = 2.0 * eta_m * w * rate_e / le2
        f[q0, 0] += se * e0
        f[q0, 1] += se * e1
        f[q0, 2] += se * e2
        f[q1, 0] -= se * e0
        f[q1, 1] -= se * e1
        f[q1, 2] -= se * e2
        a0 = x[q2, 0] - x[q0, 0]
        a1 = x[q2, 1] - x[q0, 1]
        a2 = x[q2, 2] - x[q0, 2]
        b0 = x[q3, 0] - x[q0, 0]
        b1 = x[q3, 1] - x[q0, 1]
        b2 = x[q3, 2] - x[q0, 2]
        na0 = e1 * a2 - e2 * a1
        na1 = e2 * a0 - e0 * a2
        na2 = e0 * a1 - e1 * a0
        nb0 = b1 * e2 - b2 * e1
        nb1 = b2 * e0 - b0 * e2
        nb2 = b0 * e1 - b1 * e0
        la2 = na0 * na0 + na1 * na1 + na2 * na2
        lb2 = nb0 * nb0 + nb1 * nb1 + nb2 * nb2
        if la2 == 0.0 or lb2 == 0.0:
            continue
        le = math.sqrt(le2)
        cx = na1 * nb2 - na2 * nb1
        cy = na2 * nb0 - na0 * nb2
        cz = na0 * nb1 - na1 * nb0
        theta = math.atan2(cx * e0 + cy * e1 + cz * e2, le * (na0 * nb0 + na1 * nb1 + na2 * nb2))
        d = theta - theta0[e]
        if d > math.pi:
            d -= 2.0 * math.pi
        elif d <= -math.pi:
            d += 2.0 * math.pi
        theta0[e] += alpha * d
        ka = -le / la2
        kb = -le / lb2
        sa = (a0 * e0 + a1 * e1 + a2 * e2) / le2
        sb = (b0 * e0 + b1 * e1 + b2 * e2) / le2
        g20 = ka * na0
        g21 = ka * na1
        g22 = ka * na2
        g30 = kb * nb0
        g31 = kb * nb1
        g32 = kb * nb2
        g00 = -(1.0 - sa) * g20 - (1.0 - sb) * g30
        g01 = -(1.0 - sa) * g21 - (1.0 - sb) * g31
        g02 = -(1.0 - sa) * g22 - (1.0 - sb) * g32
        g10 = -sa * g20 - sb * g30
        g11 = -sa * g21 - sb * g31
        g12 = -sa * g22 - sb * g32
        rate = (g00 * v[q0, 0] + g01 * v[q0, 1] + g02 * v[q0, 2] + g10 * v[q1, 0] + g11 * v[q1, 1]
                + g12 * v[q1, 2] + g20 * v[q2, 0] + g21 * v[q2, 1] + g22 * v[q2, 2] + g30 * v[q3, 0]
                + g31 * v[q3, 1] + g32 * v[q3, 2])
        s = -w * (D * (theta - theta0[e]) + eta_b * rate)
        f[q0, 0] += s * g00
        f[q0, 1] += s * g01
        f[q0, 2] += s * g02
        f[q1, 0] += s * g10
        f[q1, 1] += s * g11
        f[q1, 2] += s * g12
        f[q2, 0] += s * g20
        f[q2, 1] += s * g21
        f[q2, 2] += s * g22
        f[q3, 0] += s * g30
        f[q3, 1] += s * g31
        f[q3, 2] += s * g32
    wt = thickness
    for t in range(faces.shape[0]):
        L01 = rest_e[face_edges[t, 0]]
        L12 = rest_e[face_edges[t, 1]]
        L20 = rest_e[face_edges[t, 2]]
        px = (L01 * L01 + L20 * L20 - L12 * L12) / (2.0 * L01)
        py2 = L20 * L20 - px * px
        if not (py2 > 0.0):
            continue
        py = math.sqrt(py2)
        m00 = 1.0 / L01
        m01 = -px / (L01 * py)
        m11 = 1.0 / py
        c0 = faces[t, 0]
        c1 = faces[t, 1]
        c2 = faces[t, 2]
        u0 = x[c1, 0] - x[c0, 0]
        u1 = x[c1, 1] - x[c0, 1]
        u2 = x[c1, 2] - x[c0, 2]
        v0 = x[c2, 0] - x[c0, 0]
        v1 = x[c2, 1] - x[c0, 1]
        v2 = x[c2, 2] - x[c0, 2]
        F00 = u0 * m00
        F10 = u1 * m00
        F20 = u2 * m00
        F01 = u0 * m01 + v0 * m11
        F11 = u1 * m01 + v1 * m11
        F21 = u2 * m01 + v2 * m11
        E00 = 0.5 * (F00 * F00 + F10 * F10 + F20 * F20 - 1.0)
        E01 = 0.5 * (F00 * F01 + F10 * F11 + F20 * F21)
        E11 = 0.5 * (F01 * F01 + F11 * F11 + F21 * F21 - 1.0)
        tr = lam * (E00 + E11)
        S00 = 2.0 * mu * E00 + tr
        S01 = 2.0 * mu * E01
        S11 = 2.0 * mu * E11 + tr
        k = -(0.5 * L01 * py) * wt
        p0 = F00 * S00 + F01 * S01
        p1 = F00 * S01 + F01 * S11
        f1 = k * (p0 * m00 + p1 * m01)
        f2 = k * (p1 * m11)
        f[c1, 0] += f1
        f[c2, 0] += f2
        f[c0, 0] -= f1 + f2
        p0 = F10 * S00 + F11 * S01
        p1 = F10 * S01 + F11 * S11
        f1 = k * (p0 * m00 + p1 * m01)
        f2 = k * (p1 * m11)
        f[c1, 1] += f1
        f[c2, 1] += f2
        f[c0, 1] -= f1 + f2
        p0 = F20 * S00 + F21 * S01
        p1 = F20 * S01 + F21 * S11
        f1 = k * (p0 * m00 + p1 * m01)
        f2 = k * (p1 * m11)
        f[c1, 2] += f1
        f[c2, 2] += f2
        f[c0, 2] -= f1 + f2
    scale = 1.0 if fixed_reference else math.sqrt(total_area / initial_area)
    w_corr = dt * gamma
    for i in range(n):
        d0 = x[i, 0] - centre[0] - scale * (x_ref[i, 0] - centre[0])
        d1 = x[i, 1] - centre[1] - scale * (x_ref[i, 1] - centre[1])
        d2 = x[i, 2] - centre[2] - scale * (x_ref[i, 2] - centre[2])
        dn = normals[i, 0] * d0 + normals[i, 1] * d1 + normals[i, 2] * d2
        t0 = d0 - dn * normals[i, 0]
        t1 = d1 - dn * normals[i, 1]
        t2 = d2 - dn * normals[i, 2]
        h = curvature[i] / scale
        phi = dn + 0.5 * h * (t0 * t0 + t1 * t1 + t2 * t2)
        sf = -k_f * (mass[i] / density) * phi
        f[i, 0] += sf * (normals[i, 0] + h * t0)
        f[i, 1] += sf * (normals[i, 1] + h * t1)
        f[i, 2] += sf * (normals[i, 2] + h * t2)
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = f[i, k] * inv_m
            v[i, k] = v[i, k] + w_corr * a[i, k]


def continuum_spec_dict(subdivisions: int = 5) -> dict:
    """``hypotheses/continuum/base.toml`` as data (``extends`` resolved), on the default scene at
    ``subdivisions`` (5: 10,242 vertices), with the start-of-run stability check off (a benchmark
    times steps, not the check)."""
    from foldframe.experiments.paper_model import hypotheses_dir
    from foldframe.experiments.spec import read_spec_dict

    data = read_spec_dict(hypotheses_dir() / "continuum" / BASE)
    data.setdefault("scene", {}).setdefault("params", {})["subdivisions"] = subdivisions
    data.setdefault("integrator", {})["stability"] = "off"
    return data



def build_continuum_simulation(subdivisions: int = 5, constraints: bool = True, fuse: bool = True):
    """The continuum model's :class:`~foldframe.core.simulation.Simulation` (``constraints=False``:
    its forces only; ``fuse=False``: every force plugin runs its own kernels, no fused passes)."""
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.spec_loader import spec_from_dict

    data = continuum_spec_dict(subdivisions)
    if not constraints:
        data["constraints"] = {}
    return build_simulation(spec_from_dict(data, f"continuum bench ({subdivisions} subdivisions)"), fuse=fuse)


class ContinuumYardstick:
    """:func:`fused_continuum_step` on a private copy of a continuum simulation's state.

    The copy is taken when the yardstick is made; :attr:`arrays` names the arrays it advances
    (``position``, ``velocity``, ``acceleration``, ``force``, ``mass``, ``rest_edge_length``,
    ``rest_hinge_length``, ``growth``, ``rest_face_area``, ``shell_bending_rest_angle``).
    """

    def __init__(self, sim) -> None:
        from foldframe.plugin import PluginError

        forces = {force.name: force for force in sim.forces}
        expected = {"membrane", "shell-bending", "foundation", "viscosity", "logistic-growth"}
        if set(forces) != expected:
            raise PluginError(f"continuum yardstick: the simulation's forces are {sorted(forces)}, expected "
                              f"{sorted(expected)}")
        integrator = sim.integrator
        if integrator.name != "newmark" or not integrator.calls_rest_update or integrator.lam is not None:
            raise PluginError("continuum yardstick: expected the explicit 'newmark' integrator with its default "
                              "rest_update and damping_velocity")
        membrane, shell, foundation = forces["membrane"], forces["shell-bending"], forces["foundation"]
        viscosity, growth = forces["viscosity"], forces["logistic-growth"]
        if not (math.isinf(foundation.params.tau) or foundation.params.tau == 0.0):
            raise PluginError("continuum yardstick: the foundation's reference relaxation (tau) is not fused")
        s = sim.state
        surf = s.surface
        dt = sim.time.dt
        tau = float(shell.params.tau)
        alpha = 0.0 if tau == 0.0 or math.isinf(tau) else float(-math.expm1(-dt / tau))
        lam, mu = _lame(membrane.params.E_c, membrane.params.nu)
        self.arrays = {
            "position": s.position.copy(), "velocity": s.velocity.copy(), "acceleration": s.acceleration.copy(),
            "force": np.zeros_like(s.force), "mass": s.mass.copy(), "rest_edge_length": s.rest_edge_length.copy(),
            "rest_hinge_length": s.rest_hinge_length.copy(), "growth": s.growth.copy(),
            "rest_face_area": s.rest_face_area.copy(), "shell_bending_rest_angle": shell.theta0.copy(),
        }
        a = self.arrays
        self._arrays = (a["position"], a["velocity"], a["acceleration"], a["force"], a["mass"], surf.faces,
                        surf.face_edges, surf.edge_faces, shell.quads, a["rest_edge_length"],
                        a["rest_hinge_length"], a["growth"], s.growth_rate.copy(), a["rest_face_area"],
                        np.empty(surf.n_faces), a["shell_bending_rest_angle"], foundation.x0.copy(),
                        foundation.normals, foundation.curvature, foundation.centre,
                        float(foundation.initial_area[0]), foundation.params.reference == "fixed")
        self.coefficients = {
            "lam": lam, "mu": mu, "thickness": float(membrane.params.thickness), "D": float(shell.D),
            "alpha": alpha, "k_f": float(foundation.params.k_f), "eta_m": float(viscosity.params.eta_m),
            "eta_b": float(viscosity.params.eta_b), "capacity": float(growth.params.k), "density": float(s.density),
            "dt": float(dt), "gamma": float(integrator.gamma)}
        """The scalar arguments of :func:`fused_continuum_step`, by name (in its order)."""

    def step(self) -> None:
        """One fused step."""
        fused_continuum_step(*self._arrays, *self.coefficients.values())


def yardstick_for(sim) -> Callable[[], None]:
    """A closure running one :func:`fused_continuum_step` on a private copy of ``sim``'s state (the
    continuum force set; the simulation's constraints, if any, are not part of the yardstick)."""
    return ContinuumYardstick(sim).step


def _lame(E_c: float, nu: float) -> tuple[float, float]:
    """Plane-stress ``(lambda, mu)`` (force/mm^2), as the membrane's."""
    return E_c * nu / (1.0 - nu * nu), E_c / (2.0 * (1.0 + nu))


def run_continuum_bench(subdivisions: int = 5, n_steps: int = 300, threads: int = 1) -> dict:
    """Time the continuum model's step (its forces only, and the whole model with its constraints)
    interleaved with the fused yardstick on the default scene; ms per step (medians) and the ratios.

    The yardstick runs on its own copy of the forces-only simulation's start, so all three advance
    the same model from the same state.  ``threads``: numba's thread count while timing (1: the
    framework's passes run serially, as the yardstick does; restored afterwards)."""
    import numba

    forces_only = build_continuum_simulation(subdivisions, constraints=False)
    whole = build_continuum_simulation(subdivisions, constraints=True)
    yardstick = ContinuumYardstick(forces_only)
    previous = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        ms = time_interleaved({"yardstick": yardstick.step, "continuum_forces": forces_only.step,
                               "whole_model": whole.step}, n_steps)
        n_components = max(20, n_steps // 4)
        forces_components = time_components(forces_only, n_components)
        whole_components = time_components(whole, n_components)
    finally:
        numba.set_num_threads(previous)
    return {
        "n_vertices": forces_only.state.surface.n_vertices,
        "n_steps": n_steps,
        "numba_threads": min(threads, numba.config.NUMBA_NUM_THREADS),
        "model": {"forces": [f.name for f in whole.forces], "constraints": [c.name for c in whole.constraints]},
        "yardstick_ms_per_step": round(ms["yardstick"], 4),
        "continuum_forces_ms_per_step": round(ms["continuum_forces"], 4),
        "whole_model_ms_per_step": round(ms["whole_model"], 4),
        "continuum_forces_over_yardstick": round(ms["continuum_forces"] / ms["yardstick"], 3),
        "whole_model_over_yardstick": round(ms["whole_model"] / ms["yardstick"], 3),
        "continuum_forces_components": forces_components,
        "whole_model_components": whole_components,
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "processor": platform.processor() or platform.machine(),
                    "load_average_1min": round(os.getloadavg()[0], 2)},
    }
