"""`foldframe bench`: cost per step of the paper's model on the default scene, against yardsticks and a floor.

Rows (docs/speed.md, "What each row is"):

* the **minimal yardstick** (:func:`minimal_fused_step`): one numba function doing one
  explicit Newmark step (gamma = 1/2) of the edge and hinge springs with exponential
  plasticity of both rest lengths and absolute damping, in three passes over memory;
  it does the arithmetic of the plugins elasticity + bending + damping (``mode =
  "absolute"``) with the paper's parameters, so it is what a hand-written simulator of
  the simplest such model costs;
* the **own fused loop** (:func:`fused_paper_step`): foldframe's own fused step of the
  paper's force set as it is (relative dashpots along edges and hinges, logistic
  growth of the rest state and the masses), in the fewest passes foldframe's data allow;
* **paper forces**, the **whole model** (hypotheses/base.toml's forces, then with its
  constraints) and the **continuum** model (hypotheses/continuum/base.toml): the
  framework's own steps.

Every row is timed on one numba thread and on all of them, all interleaved in one loop
(:func:`time_interleaved_threads`), and compared with the single-thread minimal yardstick
and with the memory-traffic floor (:mod:`foldframe.studies.bench_floor`).
"""
from __future__ import annotations

import math
import os
import platform
import time
from typing import Callable

import numba
import numpy as np
from numba import njit

from foldframe.experiments.paper_model import hypotheses_dir, paper_constraints, paper_forces, paper_model
from foldframe.studies import bench_floor
from foldframe.studies.timing import (_median_ms, thread_counts, time_components,  # noqa: F401
                                     time_interleaved, time_interleaved_threads)

def minimal_params() -> dict[str, float]:
    """The minimal yardstick's parameters, read from the paper model (hypotheses/base.toml): ``Kc``,
    ``Kb`` (force/mm), ``tau_ce``, ``tau_cb``, ``dt`` (time), ``c`` (1/time); today 1, 5, 1000, 1000, 0.05, 0.5."""
    model = paper_model()
    forces = model["forces"]
    return {"Kc": float(forces["elasticity"]["Kc"]), "Kb": float(forces["bending"]["Kb"]),
            "tau_ce": float(forces["elasticity"]["tau_ce"]), "tau_cb": float(forces["bending"]["tau_cb"]),
            "c": float(forces["damping"]["c"]), "dt": float(model["time"]["dt"])}


LENGTH_GUARD = 1e-12
"""As the spring plugins': a spring shorter than this fraction of its rest length gets no force."""


@njit(cache=True)
def minimal_fused_step(x, v, a, mass, edges, hinges, rest_e, rest_h, last_e, last_h, kc, kb, c, alpha_e, alpha_h,
                       dt):
    """One explicit Newmark step (beta = 0, gamma = 1/2) of edge and hinge springs, in place.

    x (mm), v (mm/time), a (mm/time^2): (n_vertices, 3) float64; mass (n_vertices,);
    edges, hinges: (n_edges, 2) int64, row ``e`` of both belonging to edge ``e``
    (``surface.edges``, ``surface.hinges``); rest_e, rest_h: rest lengths (n_edges,) mm;
    last_e, last_h: the lengths at the last plasticity update (n_edges,) mm; kc, kb
    force/mm; c 1/time; alpha_e, alpha_h = 1 - exp(-dt / tau); dt time.

    The same arithmetic, operation for operation, as the plugins elasticity + bending
    (length form, exponential step-average plasticity) + damping (``mode = "absolute"``,
    ``f -= c m v`` at the predicted velocity) under the explicit ``newmark`` integrator
    with the rest update before the forces; only the order in which the springs' forces
    are summed differs.  Three passes: predict (the acceleration array is then zeroed and
    sums the forces), one loop over the edges (the edge's length, its plasticity and
    spring, the same for its hinge), correct (drag, ``a = f / m``, velocities).
    """
    n = x.shape[0]
    half_dt = 0.5 * dt
    half_dt2 = 0.5 * dt * dt
    for i in range(n):
        for k in range(3):
            x[i, k] += dt * v[i, k] + half_dt2 * a[i, k]
            v[i, k] += half_dt * a[i, k]
            a[i, k] = 0.0
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        dx, dy, dz = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        r = rest_e[e]
        r += alpha_e * (0.5 * (d + last_e[e]) - r)
        rest_e[e] = r
        last_e[e] = d
        if d > LENGTH_GUARD * r:
            scale = kc * (d - r) / d
            a[i, 0] -= scale * dx
            a[i, 1] -= scale * dy
            a[i, 2] -= scale * dz
            a[j, 0] += scale * dx
            a[j, 1] += scale * dy
            a[j, 2] += scale * dz
        p, q = hinges[e, 0], hinges[e, 1]
        dx, dy, dz = x[p, 0] - x[q, 0], x[p, 1] - x[q, 1], x[p, 2] - x[q, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        r = rest_h[e]
        r += alpha_h * (0.5 * (d + last_h[e]) - r)
        rest_h[e] = r
        last_h[e] = d
        if d > LENGTH_GUARD * r:
            scale = kb * (d - r) / d
            a[p, 0] -= scale * dx
            a[p, 1] -= scale * dy
            a[p, 2] -= scale * dz
            a[q, 0] += scale * dx
            a[q, 1] += scale * dy
            a[q, 2] += scale * dz
    for i in range(n):
        drag = c * mass[i]
        inv_m = 1.0 / mass[i]
        for k in range(3):
            a[i, k] = (a[i, k] - drag * v[i, k]) * inv_m
            v[i, k] += half_dt * a[i, k]


@njit(cache=True)
def fused_paper_step(x, v, a, f, mass, edges, hinges, edge_faces, faces, rest_e, rest_h, growth, growth_rate,
                     rest_area, area_factor, kc, kb, c, alpha_e, alpha_h, capacity, density, dt, gamma):
    """The own fused loop: one whole step of the paper's force set (relative dashpots, growth), fused.

    Plasticity relaxes towards the end-of-step length after the forces (the paper's order);
    the plugins' default relaxes towards the step average before them (the same passes).
    """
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


def minimal_arrays(sim) -> list[np.ndarray]:
    """Private copies of ``sim``'s state in :func:`minimal_fused_step`'s argument order (x to last_h)."""
    s = sim.state
    surf = s.surface
    lengths = [s.extra[name].copy() if name in s.extra else _pair_lengths(s.position, pairs)
               for name, pairs in (("elasticity_last_length", surf.edges), ("bending_last_length", surf.hinges))]
    return [s.position.copy(), s.velocity.copy(), s.acceleration.copy(), s.mass.copy(), surf.edges, surf.hinges,
            s.rest_edge_length.copy(), s.rest_hinge_length.copy(), *lengths]


def _pair_lengths(x: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)


def minimal_parameters(dt: float) -> tuple[float, ...]:
    """:func:`minimal_fused_step`'s scalars (kc, kb, c, alpha_e, alpha_h, dt) for step ``dt``."""
    p = minimal_params()
    return (p["Kc"], p["Kb"], p["c"], -math.expm1(-dt / p["tau_ce"]), -math.expm1(-dt / p["tau_cb"]), dt)


def minimal_yardstick_for(sim) -> Callable[[], None]:
    """A closure running one :func:`minimal_fused_step` on a private copy of ``sim``'s state, at its dt."""
    args = minimal_arrays(sim)
    params = minimal_parameters(sim.time.dt)

    def step() -> None:
        minimal_fused_step(*args, *params)

    return step


def build_minimal_simulation(subdivisions: int, dt: float | None = None):
    """The plugins doing what :func:`minimal_fused_step` does: elasticity, bending and absolute damping
    with :func:`minimal_params`, explicit newmark (gamma = 1/2), no growth, no constraints."""
    p = minimal_params()
    forces = {"elasticity": {"Kc": p["Kc"], "tau_ce": p["tau_ce"]}, "bending": {"Kb": p["Kb"], "tau_cb": p["tau_cb"]},
              "damping": {"mode": "absolute", "c": p["c"]}}
    return _build(subdivisions, forces, {}, p["dt"] if dt is None else dt)


def time_simulation(sim, n_steps: int) -> tuple[float, dict[str, float]]:
    """Median ms per whole step, and median ms per component."""
    ms = time_interleaved({"step": sim.step}, n_steps)["step"]
    return ms, time_components(sim, max(20, n_steps // 4))


def stable_dt(subdivisions: int) -> float:
    """The paper's dt = 0.05 up to 5 subdivisions, halved per finer level: halving the edge length
    quarters the masses and doubles w_max, so the explicit bound w_max dt < 2 halves too."""
    return 0.05 * 2.0 ** min(0, 5 - subdivisions)


VERTEX_ORDER = {"vertex_order": "as-built"}
"""The default scene's vertex order for every row (``foldframe bench --vertex-order``; the
yardsticks run on the same mesh as the model)."""


def _build(subdivisions: int, forces: dict, constraints: dict, dt: float, extra: dict | None = None):
    from foldframe.experiments.experiment import build_simulation
    from foldframe.core.registry import discover
    from foldframe.experiments.spec_loader import spec_from_dict

    data = {"scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions, **VERTEX_ORDER}},
            "time": {"dt": dt, "snapshot_every": 200 * dt}, "forces": forces, "constraints": constraints}
    data.update(extra or {})
    return build_simulation(spec_from_dict(data, "bench"), discover())


def build_bench_simulation(subdivisions: int, constraints: dict, skull_mode: str = "static"):
    from foldframe.core.registry import discover

    registry = discover()
    cons = {name: dict(p) for name, p in constraints.items() if name in registry.constraints}
    if "skull" in cons:
        cons["skull"]["mode"] = skull_mode
    return _build(subdivisions, paper_forces(), cons, stable_dt(subdivisions))


CONTINUUM_SPEC = ("continuum", "base.toml")
"""The continuum row's spec, under :func:`foldframe.experiments.paper_model.hypotheses_dir`."""


def continuum_row(subdivisions: int) -> dict:
    """The continuum model's row: hypotheses/continuum/base.toml's forces, constraints, integrator and
    health on the default scene at ``subdivisions``, its dt (0.05) up to 5 subdivisions and
    :func:`stable_dt` above.

    Returns ``{"simulation", "step", "yardstick"}``: ``yardstick`` is the continuum's own-physics
    fused step, a closure like :func:`yardstick_for`'s, from
    ``foldframe.studies.bench_continuum.yardstick_for(simulation)`` when that module exists
    (None until then: the row then has its ms/step and no ratio to its own yardstick).
    """
    import tomllib

    with (hypotheses_dir().joinpath(*CONTINUUM_SPEC)).open("rb") as fh:
        spec = tomllib.load(fh)
    extra = {key: spec[key] for key in ("integrator", "health", "density") if key in spec}
    dt = min(float(spec["time"]["dt"]), stable_dt(subdivisions))
    sim = _build(subdivisions, spec["forces"], spec.get("constraints", {}), dt, extra)
    try:
        from foldframe.studies import bench_continuum
    except ImportError:
        bench_continuum = None
    make = getattr(bench_continuum, "yardstick_for", None)
    return {"simulation": sim, "step": sim.step, "yardstick": make(sim) if make is not None else None}


ROWS = (("minimal_yardstick", "minimal yardstick"), ("own_fused_loop", "own fused loop"),
        ("paper_forces", "paper forces"), ("whole_model", "whole model"), ("continuum", "continuum"))
"""The table's rows: JSON name and label, in order (docs/speed.md, "What each row is")."""

ROW_FLOOR = {"minimal_yardstick": "minimal", "own_fused_loop": "paper", "paper_forces": "paper",
             "whole_model": "paper"}
"""Which :func:`foldframe.studies.bench_floor.step_bytes` model bounds each row (the continuum: none yet)."""


def run_bench(n_steps: int = 400, subdivisions: int = 5, stream_bytes: int = bench_floor.STREAM_BYTES,
              continuum: bool = True, vertex_order: str = "as-built") -> dict:
    """Time every row on one numba thread and on all, interleaved, against the minimal yardstick and the floor.

    Returns one dict.  ``rows``: per row (:data:`ROWS`) ``name``, ``label``, ``ms_1_thread``,
    ``ms_all_cores`` (medians of ``n_steps`` calls), ``over_minimal`` (both over the minimal
    yardstick's single-thread time: ``over_minimal`` and ``over_minimal_all_cores``),
    ``floor_ms`` / ``over_floor`` (single thread; ``*_all_cores`` with all threads' bandwidth;
    None for the continuum) and, for the continuum, ``over_own_yardstick`` when
    ``foldframe.studies.bench_continuum`` provides one.  ``bandwidth_gb_s`` and ``floor``: the
    streaming bandwidths (the best passes on ``stream_bytes`` arrays, measured before and after
    the timing loop, so that a burst of load during one leaves the other) and the bytes counted.
    The keys of the earlier bench keep their meaning: ``yardstick_*`` is the own fused loop,
    ``ms_per_step`` the whole model, all on one thread.  ``vertex_order``: the scene's
    (:mod:`foldframe.geometry.vertex_order`), for every row.
    """
    previous = dict(VERTEX_ORDER)
    VERTEX_ORDER["vertex_order"] = vertex_order
    try:
        result = _run_bench(n_steps, subdivisions, stream_bytes, continuum)
    finally:
        VERTEX_ORDER.update(previous)
    result["vertex_order"] = vertex_order
    return result


def _run_bench(n_steps: int, subdivisions: int, stream_bytes: int, continuum: bool) -> dict:
    forces_only = build_bench_simulation(subdivisions, {})
    whole = build_bench_simulation(subdivisions, paper_constraints())
    steps = {"minimal_yardstick": minimal_yardstick_for(forces_only), "own_fused_loop": yardstick_for(forces_only),
             "paper_forces": forces_only.step, "whole_model": whole.step}
    cont = continuum_row(subdivisions) if continuum else None
    if cont is not None:
        steps["continuum"] = cont["step"]
        if cont["yardstick"] is not None:
            steps["continuum_yardstick"] = cont["yardstick"]
    threads = thread_counts()
    one, every = threads[0], threads[-1]
    before = {t: bench_floor.stream_bandwidth(stream_bytes, repeats=4, threads=t) for t in threads}
    ms = time_interleaved_threads(steps, n_steps, threads)
    bandwidth = {t: _faster(before[t], bench_floor.stream_bandwidth(stream_bytes, repeats=4, threads=t))
                 for t in threads}
    surface = forces_only.state.surface
    floors = {}
    for model in bench_floor.MODELS:
        counted = bench_floor.surface_step_bytes(surface, model)
        floors[model] = {"bytes": counted, "ms_1_thread": _floor(counted, bandwidth[one]),
                         "ms_all_cores": _floor(counted, bandwidth[every])}
    minimal_ms = ms["minimal_yardstick"][one]
    rows = []
    for name, label in ROWS:
        if name not in ms:
            continue
        row = {"name": name, "label": label, "ms_1_thread": round(ms[name][one], 4),
               "ms_all_cores": round(ms[name][every], 4), "over_minimal": round(ms[name][one] / minimal_ms, 3),
               "over_minimal_all_cores": round(ms[name][every] / minimal_ms, 3),
               "floor_ms": None, "over_floor": None, "over_floor_all_cores": None}
        floor = floors.get(ROW_FLOOR.get(name))
        if floor is not None:
            row.update(floor_ms=round(floor["ms_1_thread"], 4),
                       over_floor=round(ms[name][one] / floor["ms_1_thread"], 3),
                       over_floor_all_cores=round(ms[name][every] / floor["ms_all_cores"], 3))
        if name == "continuum" and "continuum_yardstick" in ms:
            row["own_yardstick_ms"] = round(ms["continuum_yardstick"][one], 4)
            row["over_own_yardstick"] = round(ms[name][one] / ms["continuum_yardstick"][one], 3)
        rows.append(row)
    result = _legacy_fields(forces_only, whole, ms, one, n_steps)
    result.update({
        "subdivisions": subdivisions,
        "dt": forces_only.time.dt,
        "threads": {"one": one, "all": every},
        "rows": rows,
        "minimal_yardstick_ms_per_step": round(minimal_ms, 4),
        "bandwidth_gb_s": {str(t): {k: round(v, 2) for k, v in bw.items() if k in ("copy", "triad")}
                           for t, bw in bandwidth.items()},
        "stream_array_bytes": bandwidth[one]["array_bytes"],
        "floor": {m: {"bytes": f["bytes"]["total"], "bytes_by_array": f["bytes"],
                      "ms_1_thread": round(f["ms_1_thread"], 4), "ms_all_cores": round(f["ms_all_cores"], 4)}
                  for m, f in floors.items()},
        "working_set_bytes": bench_floor.working_set_bytes(surface.n_vertices, surface.edges.shape[0]),
    })
    if cont is not None:
        result["continuum_components"] = time_components(cont["simulation"], max(20, n_steps // 4))
    return result


def _faster(first: dict, second: dict) -> dict:
    """The best rates of two bandwidth measurements (before and after the timing loop)."""
    return {**first, "copy": max(first["copy"], second["copy"]), "triad": max(first["triad"], second["triad"])}


def _floor(counted: dict[str, int], bandwidth: dict) -> float:
    """The floor at the faster of the copy and triad rates (the lowest floor this machine shows)."""
    return bench_floor.floor_ms(counted["total"], max(bandwidth["copy"], bandwidth["triad"]))


def _legacy_fields(forces_only, whole, ms: dict, one: int, n_steps: int) -> dict:
    """The earlier bench's keys, single thread; ``yardstick`` there is the own fused loop."""
    w_components = time_components(whole, max(20, n_steps // 4))
    f_components = time_components(forces_only, max(20, n_steps // 4))
    n = forces_only.state.surface.n_vertices
    constraint_ms = sum(v for k, v in w_components.items() if k.startswith("constraint:"))
    own, paper, total = (ms[k][one] for k in ("own_fused_loop", "paper_forces", "whole_model"))
    return {
        "n_vertices": n,
        "n_steps": n_steps,
        "ms_per_step": round(total, 4),
        "components": w_components,
        "constraint_share": round(constraint_ms / max(sum(w_components.values()), 1e-12), 3),
        "model": {"forces": list(paper_forces()), "constraints": [c.name for c in whole.constraints]},
        "paper_forces_ms_per_step": round(paper, 4),
        "paper_forces_components": f_components,
        "yardstick_ms_per_step": round(own, 4),
        "paper_forces_over_yardstick": round(paper / own, 3),
        "whole_model_over_yardstick": round(total / own, 3),
        "us_per_vertex_step": round(1e3 * total / n, 4),
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numba": numba.__version__, "numba_threads": int(numba.config.NUMBA_NUM_THREADS),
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


def _cell(value, spec: str, width: int) -> str:
    return f"{'-':>{width}s}" if value is None else f"{value:{width}{spec}}"


def _component_lines(components: dict[str, float]) -> list[str]:
    """One line per component, slowest first, the names in a column as wide as the longest."""
    width = max(32, *(len(key) for key in components))
    return [f"    {key:{width}s} {value:8.4f}" for key, value in sorted(components.items(), key=lambda kv: -kv[1])]


def format_bench(result: dict) -> str:
    """A readable table of :func:`run_bench`'s result (the JSON dict it returns)."""
    threads = result.get("threads", {"one": 1, "all": 1})
    order = result.get("vertex_order", "as-built")
    lines = [f"default scene, {result['n_vertices']} vertices"
             + (f" in the {order} vertex order" if order != "as-built" else "")
             + f", median of {result['n_steps']} steps per row and thread count, all interleaved",
             f"  {'':20s} {'1 thread':>10s} {'all (' + str(threads['all']) + ')':>10s} "
             f"{'x minimal':>10s} {'x floor':>8s}",
             f"  {'':20s} {'ms/step':>10s} {'ms/step':>10s} {'yardstick':>10s} {'':>8s}"]
    for row in result.get("rows", []):
        lines.append(f"  {row['label']:20s} {row['ms_1_thread']:10.3f} {row['ms_all_cores']:10.3f} "
                     f"{row['over_minimal']:10.2f} {_cell(row.get('over_floor'), '.2f', 8)}")
        if row.get("over_own_yardstick") is not None:
            lines.append(f"  {'':20s} ({row['over_own_yardstick']:.2f}x its own yardstick, "
                         f"{row['own_yardstick_ms']:.3f} ms/step)")
    for model, floor in result.get("floor", {}).items():
        lines.append(f"  floor, {model} model: {floor['bytes'] / 1e6:.2f} MB/step -> {floor['ms_1_thread']:.3f} ms "
                     f"(1 thread), {floor['ms_all_cores']:.3f} ms (all cores)")
    for t, bw in result.get("bandwidth_gb_s", {}).items():
        lines.append(f"  streaming bandwidth, {t} thread(s): copy {bw['copy']:.1f} GB/s, triad {bw['triad']:.1f} GB/s")
    if "working_set_bytes" in result:
        lines.append(f"  working set of the minimal step: {result['working_set_bytes'] / 1e6:.2f} MB")
    lines.append(f"  constraints' share of a whole-model step: {100 * result['constraint_share']:.0f}%")
    for model, key in (("whole", "components"), ("continuum", "continuum_components")):
        if result.get(key):
            lines.append(f"  components of the {model} model (ms/step, 1 thread):")
            lines += _component_lines(result[key])
    for row in result.get("scaling", []):
        lines.append(f"  {row['n_vertices']:>7d} vertices: {row['ms_per_step']:9.3f} ms/step, "
                     f"{row['us_per_vertex_step']:.3f} us per vertex-step, constraints {100 * row['constraint_share']:.0f}%")
    return "\n".join(lines)
