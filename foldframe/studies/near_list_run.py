"""What the near list costs over a whole run (`foldframe bench --scope`, part (c)).

:func:`run_whole_run_cost`: the whole paper model (static skull, self-intersection) for the
paper's 4,000 steps on the default scene, every step timed per component: how often the
near list is rebuilt once the surface moves, and what that costs against the median step.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from foldframe.experiments.paper_model import paper_constraints
from foldframe.studies.simulations import SI, SI_KEY, build_paper_simulation, plugin_named
from foldframe.studies.timing import cell, mean, median


def run_whole_run_cost(subdivisions: int = 5, n_steps: int = 4000) -> dict[str, Any]:
    """The whole paper model (``hypotheses/base.toml``'s constraints: static skull, self-intersection)
    for ``n_steps`` from t = 0 (4,000: the paper's t = 0..200), every step through ``timed_step``.

    One simulation, so nothing is interleaved: the numbers are shares within the same steps.
    Returns ``n_vertices``, ``n_steps``, ``wall_s`` (the stepping), ``components`` (key ->
    ``{"total_s", "mean_ms", "median_ms"}``), ``self_intersection_share`` (of the summed
    component time), ``rebuilds``, ``rebuild_steps`` (the step numbers), ``median_steps_between_rebuilds``,
    ``us_per_rebuild`` (median), ``near_pairs_end`` and ``pair_tests`` (narrow-phase pair
    measurements over the run).
    """
    sim = build_paper_simulation(subdivisions, paper_constraints())
    plugin = plugin_named(sim, SI)
    tests0 = plugin.n_pair_tests
    sim.timings = {}
    rebuild_steps = []
    t0 = time.perf_counter()
    for k in range(n_steps):
        before = plugin.n_rebuilds
        sim.timed_step()
        if plugin.n_rebuilds > before:
            rebuild_steps.append(k)
    wall = time.perf_counter() - t0
    timings = sim.timings or {}
    components = {key: {"total_s": round(sum(v), 3), "mean_ms": round(1e3 * mean(v), 4),
                        "median_ms": round(1e3 * median(v), 4)} for key, v in timings.items()}
    total = sum(sum(v) for v in timings.values())
    si = timings.get(SI_KEY, [])
    return {"subdivisions": subdivisions, "n_vertices": sim.state.surface.n_vertices, "n_steps": n_steps,
            "wall_s": round(wall, 2), "components": components,
            "self_intersection_share": round(sum(si) / max(total, 1e-12), 3),
            "rebuilds": len(rebuild_steps), "rebuild_steps": rebuild_steps,
            "median_steps_between_rebuilds": float(np.median(np.diff(rebuild_steps))) if len(rebuild_steps) > 1 else None,
            "us_per_rebuild": round(1e6 * median([si[k] for k in rebuild_steps]), 1) if rebuild_steps else None,
            "near_pairs_end": plugin.n_near_pairs, "pair_tests": plugin.n_pair_tests - tests0}


def format_whole_run_cost(w: dict[str, Any]) -> list[str]:
    """The lines of :func:`run_whole_run_cost`'s summary."""
    lines = []
    si = w["components"].get(SI_KEY, {})
    lines.append(f"(c) whole paper model (static skull, self-intersection), {w['n_vertices']} vertices, "
                 f"{w['n_steps']} steps from t = 0: {w['wall_s']:.1f} s of stepping")
    lines.append(f"  self-intersection: {si.get('total_s', 0):.2f} s in all, {100 * w['self_intersection_share']:.0f}% "
                 f"of the components' time; mean {si.get('mean_ms', 0):.3f} ms/step against a median of "
                 f"{si.get('median_ms', 0):.3f}")
    lines.append(f"  near-list rebuilds: {w['rebuilds']} (median {cell(w['median_steps_between_rebuilds'], 'g')} "
                 f"steps apart, {cell(w['us_per_rebuild'], '.0f')} us each); near pairs at the end "
                 f"{w['near_pairs_end']}, pair measurements in the run {w['pair_tests']}")
    lines.append("  components (total s, mean / median ms per step):")
    for key, value in sorted(w["components"].items(), key=lambda kv: -kv[1]["total_s"]):
        if value["total_s"] >= 0.01:
            lines.append(f"    {key:32s} {value['total_s']:7.2f} {value['mean_ms']:8.3f} {value['median_ms']:8.3f}")
    return lines
