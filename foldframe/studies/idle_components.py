"""What an unused or idle component costs (`foldframe bench --scope`, part (a)): a scene pays only
for what it names.

:func:`run_component_costs`: the paper's force set alone (``hypotheses/base.toml``'s forces,
explicit Newmark, default scene) against the same plus one component with nothing to do:
the skull with ``mode = "none"`` on the scene *without* its mask (restrict returns at once),
the skull with ``mode = "none"`` on the scene *with* the mask (the inner tissue still blocks,
so it still looks up every vertex), the static skull, the self-intersection constraint on the
smooth start (empty near list) and the ``contact`` force on the smooth start (a force that is
named but adds nothing).  Each row gives the extra ms per step (difference of the medians
of whole steps), that as a fraction of the paper step, and the component's own time from
:meth:`~foldframe.core.simulation.Simulation.timed_step` (median and mean: a Verlet-list rebuild is
a rare, long step that the median hides and the mean amortises).
"""
from __future__ import annotations

from typing import Any

from foldframe.studies.simulations import SI, SI_KEY, build_scope_simulation, plugin_named
from foldframe.studies.timing import cell, mean, median, time_calls_interleaved, time_steps_interleaved

COMPONENT_CASES: dict[str, dict[str, Any]] = {
    "skull none, no mask": {"constraints": {"skull": {"mode": "none"}}, "mask": False, "component": "constraint:skull"},
    "skull none, default mask": {"constraints": {"skull": {"mode": "none"}}, "component": "constraint:skull"},
    "skull static, default mask": {"constraints": {"skull": {"mode": "static"}}, "component": "constraint:skull"},
    "self-intersection, smooth start": {"constraints": {SI: {}}, "component": SI_KEY},
    "contact force, smooth start": {"forces": {"contact": {}}, "component": "force:contact"},
}
"""Part (a): what is added to the paper force set, and which ``timed_step`` key is its own time.
``mask: False`` runs on the default scene with its voxel mask removed."""


def run_component_costs(n_steps: int = 300, subdivisions: int = 5,
                        cases: dict[str, dict[str, Any]] | None = None, direct_calls: int = 2000) -> dict[str, Any]:
    """Part (a): the paper step alone against the same plus each idle component, interleaved.

    Returns ``n_vertices``, ``n_steps``, ``base_ms_per_step`` (median ms of a whole paper step) and
    ``rows``: per case ``ms_per_step`` (median), ``extra_ms`` (its median minus the base's),
    ``extra_fraction`` (of the base), ``component`` (the ``timed_step`` key),
    ``component_us_median`` / ``component_us_mean`` (microseconds per step of that component alone,
    timing overhead of about a microsecond included), ``direct_us_median`` (microseconds per
    direct call of its ``restrict`` or ``add_force``, :func:`time_calls_interleaved`, after the
    steps) and ``rebuilds`` (near-list rebuilds during the timed steps, for plugins that keep one).
    """
    from foldframe.core.registry import discover
    from foldframe.io.scenes import builtin_scene

    registry = discover()
    cases = COMPONENT_CASES if cases is None else cases
    scene = builtin_scene("fetal22", subdivisions=subdivisions)
    sims = {"paper forces": build_scope_simulation(subdivisions, scene=scene, registry=registry)}
    for name, case in cases.items():
        sims[name] = build_scope_simulation(subdivisions, case.get("constraints"), case.get("forces"),
                                            mask=case.get("mask", True), scene=scene, registry=registry)
    plugins = {name: plugin_named(sims[name], case["component"].split(":", 1)[1]) for name, case in cases.items()}
    watch = {name: plugin for name, plugin in plugins.items() if hasattr(plugin, "n_rebuilds")}
    timed = time_steps_interleaved(sims, n_steps, watch=watch)
    direct = time_calls_interleaved(plugins, sims, direct_calls)
    base = 1e3 * median(timed["paper forces"]["step"])
    rows = []
    for name, case in cases.items():
        ms = 1e3 * median(timed[name]["step"])
        component = timed[name]["components"].get(case["component"], [])
        rows.append({
            "name": name,
            "adds": {"forces": case.get("forces", {}), "constraints": case.get("constraints", {}),
                     "mask": case.get("mask", True)},
            "ms_per_step": round(ms, 4),
            "extra_ms": round(ms - base, 4),
            "extra_fraction": round((ms - base) / base, 4),
            "component": case["component"],
            "component_us_median": round(1e6 * median(component), 2),
            "component_us_mean": round(1e6 * mean(component), 2),
            "direct_us_median": round(1e6 * direct[name], 3),
            "rebuilds": sum(timed[name]["counters"]["n_rebuilds"]) if name in watch else None,
        })
    return {"subdivisions": subdivisions, "n_vertices": scene.surface.n_vertices, "n_steps": n_steps,
            "base_ms_per_step": round(base, 4), "rows": rows}


def format_component_costs(c: dict[str, Any]) -> list[str]:
    """The lines of :func:`run_component_costs`'s table."""
    lines = [f"(a) idle components: default scene, {c['n_vertices']} vertices, medians of {c['n_steps']} "
             f"steps in turn; paper forces {c['base_ms_per_step']:.3f} ms/step",
             f"  {'added to the paper forces':34s} {'ms/step':>8s} {'extra ms':>9s} {'of step':>8s} "
             f"{'own us med':>10s} {'own us mean':>11s} {'direct us':>9s} {'rebuilds':>8s}"]
    for row in c["rows"]:
        lines.append(f"  {row['name']:34s} {row['ms_per_step']:8.3f} {row['extra_ms']:+9.3f} "
                     f"{100 * row['extra_fraction']:+7.1f}% {row['component_us_median']:10.1f} "
                     f"{row['component_us_mean']:11.1f} {cell(row.get('direct_us_median'), '9.2f'):>9s} "
                     f"{cell(row['rebuilds'], 'd'):>8s}")
    return lines
