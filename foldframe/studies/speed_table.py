"""`foldframe bench`: cost per step of the paper's model on the default scene, against yardsticks and a floor.

Rows (docs/speed.md, "What each row is"):

* the **minimal yardstick** (:mod:`foldframe.studies.yardstick`): a hand-written numba step of
  the simplest spring model, the plugins elasticity + bending + absolute damping with the
  paper's parameters: what a hand-written simulator of that model costs;
* the **paper yardstick** (:mod:`foldframe.studies.paper_yardstick`): a hand-written numba step
  of hypotheses/base.toml's force physics (springs with plastic, growing rest lengths, relative
  dashpots on every edge and hinge, explicit Newmark), the unit the paper rows are held to;
* the **own fused loop**: the paper's force set stepped by the framework's own kernels with
  nothing around them (:class:`foldframe.studies.kernel_steps.KernelStep`: the plugins' element
  terms in the core's fused pass, the growth's per-face update, the Newmark predictor and
  corrector);
* **paper forces**, the **whole model** (hypotheses/base.toml's forces, then with its
  constraints) and the **continuum** model (hypotheses/continuum/base.toml): the
  framework's own steps; the continuum row also against its own kernels' step.

Every row is timed on one numba thread and on all of them, all interleaved in one loop
(:func:`foldframe.studies.timing.time_interleaved_threads`), and compared with the single-thread
minimal yardstick, with the single-thread paper yardstick and with the memory-traffic floor
(:mod:`foldframe.studies.memory_floor`).
"""
from __future__ import annotations

import time

import numba

from foldframe.experiments.paper_model import paper_constraints, paper_forces
from foldframe.studies import memory_floor
from foldframe.studies.kernel_steps import KernelStep
from foldframe.studies.paper_yardstick import PaperYardstick
from foldframe.studies.simulations import (VERTEX_ORDER, build_paper_simulation, build_continuum_row_simulation,
                                           stable_dt)
from foldframe.studies.timing import cell, machine, median_ms, thread_counts, time_components, time_interleaved_threads
from foldframe.studies.yardstick import minimal_yardstick_for


def continuum_row(subdivisions: int) -> dict:
    """The continuum model's row (:func:`foldframe.studies.simulations.build_continuum_row_simulation`).

    Returns ``{"simulation", "step", "yardstick"}``: ``yardstick`` is the step of the continuum's
    forces by their own kernels (:class:`~foldframe.studies.kernel_steps.KernelStep`) on a private
    simulation of the same spec without its constraints.
    """
    sim = build_continuum_row_simulation(subdivisions)
    reference = KernelStep(build_continuum_row_simulation(subdivisions, constraints=False))
    return {"simulation": sim, "step": sim.step, "yardstick": reference.step}


ROWS = (("minimal_yardstick", "minimal yardstick"), ("paper_yardstick", "paper yardstick"),
        ("own_fused_loop", "own fused loop"),
        ("paper_forces", "paper forces"), ("whole_model", "whole model"), ("continuum", "continuum"))
"""The table's rows: JSON name and label, in order (docs/speed.md, "What each row is")."""

ROW_FLOOR = {"minimal_yardstick": "minimal", "paper_yardstick": "paper", "own_fused_loop": "paper",
             "paper_forces": "paper",
             "whole_model": "paper"}
"""Which :func:`foldframe.studies.memory_floor.step_bytes` model bounds each row (the continuum: none yet)."""


def run_bench(n_steps: int = 400, subdivisions: int = 5, stream_bytes: int = memory_floor.STREAM_BYTES,
              continuum: bool = True, vertex_order: str = "as-built") -> dict:
    """Time every row on one numba thread and on all, interleaved, against the minimal yardstick and the floor.

    Returns one dict.  ``rows``: per row (:data:`ROWS`) ``name``, ``label``, ``ms_1_thread``,
    ``ms_all_cores`` (medians of ``n_steps`` calls), ``over_minimal`` (both over the minimal
    yardstick's single-thread time: ``over_minimal`` and ``over_minimal_all_cores``), the same over
    the paper yardstick's (``over_paper_yardstick``, ``over_paper_yardstick_all_cores``),
    ``floor_ms`` / ``over_floor`` (single thread; ``*_all_cores`` with all threads' bandwidth;
    None for the continuum) and, for the continuum, ``own_yardstick_ms`` and ``over_own_yardstick``
    (its own kernels' step, :func:`continuum_row`).  ``bandwidth_gb_s`` and ``floor``: the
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
    forces_only = build_paper_simulation(subdivisions, {})
    whole = build_paper_simulation(subdivisions, paper_constraints())
    own = KernelStep(build_paper_simulation(subdivisions, {}))
    steps = {"minimal_yardstick": minimal_yardstick_for(forces_only),
             "paper_yardstick": PaperYardstick(forces_only).step, "own_fused_loop": own.step,
             "paper_forces": forces_only.step, "whole_model": whole.step}
    cont = continuum_row(subdivisions) if continuum else None
    if cont is not None:
        steps["continuum"] = cont["step"]
        steps["continuum_yardstick"] = cont["yardstick"]
    threads = thread_counts()
    one, every = threads[0], threads[-1]
    before = {t: memory_floor.stream_bandwidth(stream_bytes, repeats=4, threads=t) for t in threads}
    ms = time_interleaved_threads(steps, n_steps, threads)
    bandwidth = {t: _faster(before[t], memory_floor.stream_bandwidth(stream_bytes, repeats=4, threads=t))
                 for t in threads}
    surface = forces_only.state.surface
    floors = {}
    for model in memory_floor.MODELS:
        counted = memory_floor.surface_step_bytes(surface, model)
        floors[model] = {"bytes": counted, "ms_1_thread": _floor(counted, bandwidth[one]),
                         "ms_all_cores": _floor(counted, bandwidth[every])}
    rows = _rows(ms, floors, one, every)
    result = _single_thread_summary(forces_only, whole, ms, one, n_steps)
    result.update({
        "subdivisions": subdivisions,
        "dt": forces_only.time.dt,
        "threads": {"one": one, "all": every},
        "rows": rows,
        "minimal_yardstick_ms_per_step": round(ms["minimal_yardstick"][one], 4),
        "paper_yardstick_ms_per_step": round(ms["paper_yardstick"][one], 4),
        "bandwidth_gb_s": {str(t): {k: round(v, 2) for k, v in bw.items() if k in ("copy", "triad")}
                           for t, bw in bandwidth.items()},
        "stream_array_bytes": bandwidth[one]["array_bytes"],
        "floor": {m: {"bytes": f["bytes"]["total"], "bytes_by_array": f["bytes"],
                      "ms_1_thread": round(f["ms_1_thread"], 4), "ms_all_cores": round(f["ms_all_cores"], 4)}
                  for m, f in floors.items()},
        "working_set_bytes": memory_floor.working_set_bytes(surface.n_vertices, surface.edges.shape[0]),
    })
    if cont is not None:
        result["continuum_components"] = time_components(cont["simulation"], max(20, n_steps // 4))
    return result


def _rows(ms: dict, floors: dict, one: int, every: int) -> list[dict]:
    """The table's rows (:data:`ROWS`, those timed) from the medians ``ms`` and the ``floors``."""
    minimal_ms, paper_ms = ms["minimal_yardstick"][one], ms["paper_yardstick"][one]
    rows = []
    for name, label in ROWS:
        if name not in ms:
            continue
        row = {"name": name, "label": label, "ms_1_thread": round(ms[name][one], 4),
               "ms_all_cores": round(ms[name][every], 4), "over_minimal": round(ms[name][one] / minimal_ms, 3),
               "over_minimal_all_cores": round(ms[name][every] / minimal_ms, 3),
               "over_paper_yardstick": round(ms[name][one] / paper_ms, 3),
               "over_paper_yardstick_all_cores": round(ms[name][every] / paper_ms, 3),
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
    return rows


def _faster(first: dict, second: dict) -> dict:
    """The best rates of two bandwidth measurements (before and after the timing loop)."""
    return {**first, "copy": max(first["copy"], second["copy"]), "triad": max(first["triad"], second["triad"])}


def _floor(counted: dict[str, int], bandwidth: dict) -> float:
    """The floor at the faster of the copy and triad rates (the lowest floor this machine shows)."""
    return memory_floor.floor_ms(counted["total"], max(bandwidth["copy"], bandwidth["triad"]))


def _single_thread_summary(forces_only, whole, ms: dict, one: int, n_steps: int) -> dict:
    """The keys the bench had before its rows (docs/speed.md), single thread: the whole model's
    ``ms_per_step``, its and the paper forces' ``components``, the constraints' share, the machine;
    ``yardstick`` in their names is the own fused loop."""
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
        "paper_forces_over_paper_yardstick": round(paper / ms["paper_yardstick"][one], 3),
        "whole_model_over_paper_yardstick": round(total / ms["paper_yardstick"][one], 3),
        "us_per_vertex_step": round(1e3 * total / n, 4),
        "machine": {**machine(), "numba": numba.__version__, "numba_threads": int(numba.config.NUMBA_NUM_THREADS)},
    }


def run_scaling(subdivisions: tuple[int, ...] = (4, 5, 6, 7), rounds: int = 40) -> list[dict]:
    """Cost per vertex-step of the whole model (static skull, self-intersection) on finer subdivisions
    of the default scene (2,562 / 10,242 / 40,962 / 163,842 vertices).

    The sizes are timed in turn within each round (smaller meshes several steps a round), so
    load on a shared machine hits every size alike.
    """
    sims = {sub: build_paper_simulation(sub, paper_constraints()) for sub in subdivisions}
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
        ms = median_ms(samples[sub])
        components = time_components(sim, 10)
        constraint_ms = sum(v for k, v in components.items() if k.startswith("constraint:"))
        rows.append({"n_vertices": n, "n_steps": len(samples[sub]), "dt": stable_dt(sub),
                     "ms_per_step": round(ms, 4), "us_per_vertex_step": round(1e3 * ms / n, 4),
                     "constraint_share": round(constraint_ms / max(sum(components.values()), 1e-12), 3)})
    return rows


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
             f"{'x minimal':>10s} {'x paper':>10s} {'x paper':>10s} {'x floor':>8s}",
             f"  {'':20s} {'ms/step':>10s} {'ms/step':>10s} {'yardstick':>10s} {'yardstick':>10s} "
             f"{'all':>10s} {'':>8s}"]
    for row in result.get("rows", []):
        lines.append(f"  {row['label']:20s} {row['ms_1_thread']:10.3f} {row['ms_all_cores']:10.3f} "
                     f"{row['over_minimal']:10.2f} {cell(row.get('over_paper_yardstick'), '10.2f'):>10s} "
                     f"{cell(row.get('over_paper_yardstick_all_cores'), '10.2f'):>10s} "
                     f"{cell(row.get('over_floor'), '8.2f'):>8s}")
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
