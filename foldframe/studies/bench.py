"""`foldframe bench`: cost per step of the paper's model on the default scene, against a yardstick.

The yardstick (:func:`fused_paper_step`) is one numba function doing the same
arithmetic as the plugin pipeline (explicit Newmark, edge and hinge springs with
exponential plasticity, relative damping along edges and hinges, logistic growth
of the rest state and the masses) in the fewest passes over memory.  It is what a
hand-written, non-extensible simulator would cost; the framework's overhead is
the ratio to it.
"""
from __future__ import annotations

import math
import os
import platform
import statistics
import time

import numpy as np
from numba import njit

from foldframe.experiments.paper_model import paper_constraints, paper_forces


@njit(cache=True)
def fused_paper_step(x, v, a, f, mass, edges, hinges, edge_faces, faces, rest_e, rest_h, growth, growth_rate,
                     rest_area, area_factor, kc, kb, c, alpha_e, alpha_h, capacity, density, dt, gamma):
    """One whole step of the paper's force set, fused: the yardstick of the benchmark."""
    n = x.shape[0]
    half_dt2 = 0.5 * dt * dt
    for i in range(n):
        for k in range(3):
            x[i, k] += dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] += dt * (1.0 - gamma) * a[i, k]
            f[i, k] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        d0, d1, d2 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
        d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 1.0 / d
        u0, u1, u2 = d0 * inv, d1 * inv, d2 * inv
        rel = (v[i, 0] - v[j, 0]) * u0 + (v[i, 1] - v[j, 1]) * u1 + (v[i, 2] - v[j, 2]) * u2
        s = -kc * (d - rest_e[e]) - c * 0.5 * (mass[i] + mass[j]) * rel
        f[i, 0] += s * u0
        f[i, 1] += s * u1
        f[i, 2] += s * u2
        f[j, 0] -= s * u0
        f[j, 1] -= s * u1
        f[j, 2] -= s * u2
        rest_e[e] += alpha_e * (d - rest_e[e])
        p, q = hinges[e, 0], hinges[e, 1]
        h0, h1, h2 = x[p, 0] - x[q, 0], x[p, 1] - x[q, 1], x[p, 2] - x[q, 2]
        dh = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        rel_h = ((v[p, 0] - v[q, 0]) * h0 + (v[p, 1] - v[q, 1]) * h1 + (v[p, 2] - v[q, 2]) * h2) / dh
        sh = (-kb * (dh - rest_h[e]) - c * 0.5 * (mass[p] + mass[q]) * rel_h) / dh
        f[p, 0] += sh * h0
        f[p, 1] += sh * h1
        f[p, 2] += sh * h2
        f[q, 0] -= sh * h0
        f[q, 1] -= sh * h1
        f[q, 2] -= sh * h2
        rest_h[e] += alpha_h * (dh - rest_h[e])
    for i in range(n):
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = f[i, k] * inv_m
            v[i, k] += dt * gamma * a[i, k]
    for t in range(faces.shape[0]):
        size = growth[t]
        new = capacity / (1.0 + (capacity / size - 1.0) * math.exp(-growth_rate[t] * dt))
        area_factor[t] = new / size
        growth[t] = new
        rest_area[t] *= area_factor[t]
    for e in range(edges.shape[0]):
        g = math.sqrt(0.5 * (area_factor[edge_faces[e, 0]] + area_factor[edge_faces[e, 1]]))
        rest_e[e] *= g
        rest_h[e] *= g
    mass[:] = 0.0
    for t in range(faces.shape[0]):
        third = density * rest_area[t] / 3.0
        mass[faces[t, 0]] += third
        mass[faces[t, 1]] += third
        mass[faces[t, 2]] += third


def _median_ms(samples: list[float]) -> float:
    return 1e3 * statistics.median(samples)


def yardstick_for(sim):
    """A closure running one :func:`fused_paper_step` on a private copy of ``sim``'s state."""
    s = sim.state
    surf = s.surface
    args = [s.position.copy(), s.velocity.copy(), s.acceleration.copy(), np.zeros_like(s.force), s.mass.copy(),
            surf.edges, surf.hinges, surf.edge_faces, surf.faces, s.rest_edge_length.copy(),
            s.rest_hinge_length.copy(), s.growth.copy(), np.full(surf.n_faces, 0.002), s.rest_face_area.copy(),
            np.empty(surf.n_faces)]
    dt = sim.time.dt
    alpha = 1.0 - math.exp(-dt / 1000.0)
    params = (1.0, 5.0, 0.5, alpha, alpha, 3.0, 1.0, dt, 0.5)

    def step() -> None:
        fused_paper_step(*args, *params)

    return step


def time_interleaved(steps: dict, n_steps: int) -> dict[str, float]:
    """Median ms per call of each step function, timed in turn within one loop.

    Interleaving makes the ratios robust on a shared machine: a burst of load hits
    every candidate alike instead of whichever happened to be running.
    """
    for step in steps.values():
        for _ in range(5):
            step()  # compile, warm caches
    samples: dict[str, list[float]] = {name: [] for name in steps}
    clock = time.perf_counter
    for _ in range(n_steps):
        for name, step in steps.items():
            t0 = clock()
            step()
            samples[name].append(clock() - t0)
    return {name: _median_ms(values) for name, values in samples.items()}


def time_components(sim, n_steps: int) -> dict[str, float]:
    """Median ms per step of each component (from :meth:`Simulation.timed_step`)."""
    sim.timings = {}
    for _ in range(n_steps):
        sim.timed_step()
    components: dict[str, float] = {}
    for key, values in sim.timings.items():
        per_step = len(values) // n_steps
        steps = [sum(values[k * per_step:(k + 1) * per_step]) for k in range(n_steps)]
        components[key] = round(_median_ms(steps), 4)
    return components


def time_simulation(sim, n_steps: int) -> tuple[float, dict[str, float]]:
    """Median ms per whole step, and median ms per component."""
    ms = time_interleaved({"step": sim.step}, n_steps)["step"]
    return ms, time_components(sim, max(20, n_steps // 4))


def stable_dt(subdivisions: int) -> float:
    """The paper's dt = 0.05 up to 5 subdivisions, halved per finer level: halving the edge length
    quarters the masses and doubles w_max, so the explicit bound w_max dt < 2 halves too."""
    return 0.05 * 2.0 ** min(0, 5 - subdivisions)


def build_bench_simulation(subdivisions: int, constraints: dict, skull_mode: str = "static"):
    from foldframe.experiments.experiment import build_simulation
    from foldframe.core.registry import discover
    from foldframe.experiments.spec_loader import spec_from_dict

    registry = discover()
    cons = {name: dict(p) for name, p in constraints.items() if name in registry.constraints}
    if "skull" in cons:
        cons["skull"]["mode"] = skull_mode
    dt = stable_dt(subdivisions)
    spec = spec_from_dict({"scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}},
                           "time": {"dt": dt, "snapshot_every": 200 * dt},
                           "forces": paper_forces(), "constraints": cons}, "bench")
    return build_simulation(spec, registry)


def run_bench(n_steps: int = 400, subdivisions: int = 5) -> dict:
    """Time the paper's force set and the whole model (with constraints) on the default scene,
    interleaved with the fused yardstick so that the ratios survive a noisy machine."""
    forces_only = build_bench_simulation(subdivisions, {})
    whole = build_bench_simulation(subdivisions, paper_constraints())
    ms = time_interleaved({"yardstick": yardstick_for(forces_only), "paper_forces": forces_only.step,
                           "whole_model": whole.step}, n_steps)
    w_components = time_components(whole, max(20, n_steps // 4))
    f_components = time_components(forces_only, max(20, n_steps // 4))
    n = forces_only.state.surface.n_vertices
    constraint_ms = sum(v for k, v in w_components.items() if k.startswith("constraint:"))
    return {
        "n_vertices": n,
        "n_steps": n_steps,
        "ms_per_step": round(ms["whole_model"], 4),
        "components": w_components,
        "constraint_share": round(constraint_ms / max(sum(w_components.values()), 1e-12), 3),
        "model": {"forces": list(paper_forces()), "constraints": [c.name for c in whole.constraints]},
        "paper_forces_ms_per_step": round(ms["paper_forces"], 4),
        "paper_forces_components": f_components,
        "yardstick_ms_per_step": round(ms["yardstick"], 4),
        "paper_forces_over_yardstick": round(ms["paper_forces"] / ms["yardstick"], 3),
        "whole_model_over_yardstick": round(ms["whole_model"] / ms["yardstick"], 3),
        "us_per_vertex_step": round(1e3 * ms["whole_model"] / n, 4),
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "processor": platform.processor() or platform.machine(),
                    "load_average_1min": round(os.getloadavg()[0], 2)},
    }


def run_scaling(subdivisions: tuple[int, ...] = (4, 5, 6, 7), rounds: int = 40) -> list[dict]:
    """Cost per vertex-step of the whole model (static skull, self-intersection) on finer subdivisions
    of the default scene (2,562 / 10,242 / 40,962 / 163,842 vertices).

    The sizes are timed in turn within each round (smaller meshes several steps a round), so
    load on a shared machine hits every size alike.
    """
    sims = {sub: build_bench_simulation(sub, paper_constraints()) for sub in subdivisions}
    n_max = max(sim.state.surface.n_vertices for sim in sims.values())
    samples: dict[int, list[float]] = {sub: [] for sub in sims}
    for sim in sims.values():
        for _ in range(5):
            sim.step()
    clock = time.perf_counter
    for _ in range(rounds):
        for sub, sim in sims.items():
            for _ in range(max(1, n_max // (8 * sim.state.surface.n_vertices))):
                t0 = clock()
                sim.step()
                samples[sub].append(clock() - t0)
    rows = []
    for sub, sim in sims.items():
        n = sim.state.surface.n_vertices
        ms = _median_ms(samples[sub])
        components = time_components(sim, 10)
        constraint_ms = sum(v for k, v in components.items() if k.startswith("constraint:"))
        rows.append({"n_vertices": n, "n_steps": len(samples[sub]), "dt": stable_dt(sub),
                     "ms_per_step": round(ms, 4), "us_per_vertex_step": round(1e3 * ms / n, 4),
                     "constraint_share": round(constraint_ms / max(sum(components.values()), 1e-12), 3)})
    return rows


def format_bench(result: dict) -> str:
    """A readable table of :func:`run_bench`'s result."""
    lines = [f"default scene, {result['n_vertices']} vertices, median of {result['n_steps']} steps",
             f"  whole model      {result['ms_per_step']:8.3f} ms/step  ({result['whole_model_over_yardstick']:.2f}x yardstick)",
             f"  paper forces     {result['paper_forces_ms_per_step']:8.3f} ms/step  ({result['paper_forces_over_yardstick']:.2f}x yardstick)",
             f"  fused yardstick  {result['yardstick_ms_per_step']:8.3f} ms/step",
             f"  constraints' share of a whole-model step: {100 * result['constraint_share']:.0f}%",
             "  components of the whole model (ms/step):"]
    for key, value in sorted(result["components"].items(), key=lambda kv: -kv[1]):
        lines.append(f"    {key:32s} {value:8.4f}")
    for row in result.get("scaling", []):
        lines.append(f"  {row['n_vertices']:>7d} vertices: {row['ms_per_step']:9.3f} ms/step, "
                     f"{row['us_per_vertex_step']:.3f} us per vertex-step, constraints {100 * row['constraint_share']:.0f}%")
    return "\n".join(lines)
