"""`foldframe bench --scope`: a scene pays only for what it names, and self-intersection work
follows the part of the surface that is near itself.

Parts (a) and (b) are each timed **in turn within one loop** (as
:func:`foldframe.studies.bench.time_interleaved` does) so that load on a shared machine hits every
candidate alike; medians and differences of medians are quoted, and means where rare long
steps (near-list rebuilds) matter.

(a) :func:`run_component_costs`: the paper's force set alone (``hypotheses/base.toml``'s forces,
    explicit Newmark, default scene) against the same plus one component with nothing to do:
    the skull with ``mode = "none"`` on the scene *without* its mask (restrict returns at once),
    the skull with ``mode = "none"`` on the scene *with* the mask (the inner tissue still blocks,
    so it still looks up every vertex), the static skull, the self-intersection constraint on the
    smooth start (empty near list) and the ``contact`` force on the smooth start (a force that is
    named but adds nothing).  Each row gives the extra ms per step (difference of the medians
    of whole steps), that as a fraction of the paper step, and the component's own time from
    :meth:`~foldframe.core.simulation.Simulation.timed_step` (median and mean: a Verlet-list rebuild is
    a rare, long step that the median hides and the mean amortises).

(b) :func:`run_self_intersection_scaling`: the self-intersection constraint's ``restrict``
    (component ``constraint:self-intersection`` of ``timed_step``, paper forces, no skull) on the
    default scene at 2,562 / 10,242 / 40,962 vertices, on the smooth start and with a
    near-contact patch (:func:`near_contact_positions`): a disc of the upper sheet and the
    disc below it on the lower sheet pinched together to a gap of 0.25 mean edge lengths, which
    lies between ``min_separation`` (0.1) and the near-list distance ``min_separation + skin``
    (0.4), so every pair across the disc is on the near list and none violates.  The patch is
    given twice: a disc of fixed physical radius (mm; its vertex count grows 4x per subdivision
    like the mesh's) and a disc of fixed radius in edge lengths (the same number of vertices
    at every subdivision).  Steps are classed by what the plugin did (idle one pass, affine
    drift check, pressing back-off rounds, rebuild); rows give the near pairs, the median
    microseconds of each class, ns per vertex and per near pair of the idle steps, the rebuilds
    and their cost per vertex, and the mean per step (everything amortised).

(c) :func:`run_whole_run_cost`: the whole paper model (static skull, self-intersection) for the
    paper's 4,000 steps on the default scene, every step timed per component: how often the
    near list is rebuilt once the surface moves, and what that costs against the median step.

:func:`run_scope_bench` runs all three with defaults in about 70 s on two shared cores;
:func:`format_scope_bench` prints them as tables.
"""
from __future__ import annotations

import os
import platform
import statistics
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.experiments.paper_model import paper_constraints, paper_forces
from foldframe.studies.bench import stable_dt

if TYPE_CHECKING:
    from foldframe.core.registry import PluginRegistry
    from foldframe.core.scene import Scene
    from foldframe.core.simulation import Simulation

SI = "self-intersection"
SI_KEY = f"constraint:{SI}"

PATCH_CENTRE_MM = (-14.0, 0.0)
"""(x, y) mm of the near-contact disc: mid left hemisphere, clear of the interhemispheric groove
(|x| < 2.5 mm) and of the lateral rim (|x| > 27 mm) for discs up to about 6 mm plus the blend."""
PATCH_BLEND_MM = 5.0
"""mm over which the pinch fades from full (inside the disc) to nothing (a smoothstep)."""
PATCH_RADIUS_MM = 3.0
"""Radius of the fixed-physical-size patch, mm."""
PATCH_RADIUS_EDGES = 2.5
"""Radius of the fixed-vertex-count patch, in mean edge lengths."""

COMPONENT_CASES: dict[str, dict[str, Any]] = {
    "skull none, no mask": {"constraints": {"skull": {"mode": "none"}}, "mask": False, "component": "constraint:skull"},
    "skull none, default mask": {"constraints": {"skull": {"mode": "none"}}, "component": "constraint:skull"},
    "skull static, default mask": {"constraints": {"skull": {"mode": "static"}}, "component": "constraint:skull"},
    "self-intersection, smooth start": {"constraints": {SI: {}}, "component": SI_KEY},
    "contact force, smooth start": {"forces": {"contact": {}}, "component": "force:contact"},
}
"""Part (a): what is added to the paper force set, and which ``timed_step`` key is its own time.
``mask: False`` runs on the default scene with its voxel mask removed."""


# ------------------------------------------------------------------------------------------------
# building
# ------------------------------------------------------------------------------------------------


def scene_without_mask(scene: "Scene") -> "Scene":
    """The same scene (surface, regions) with no voxel mask: what a surface-only scene names."""
    return replace(scene, mask=None, name=f"{scene.name} without mask")


def near_contact_positions(vertices: np.ndarray, gap_mm: float, radius_mm: float,
                           centre_mm: tuple[float, float] = PATCH_CENTRE_MM,
                           blend_mm: float = PATCH_BLEND_MM) -> np.ndarray:
    """The default scene's vertices (n, 3) mm with a disc pinched shut to a gap: a near-contact patch.

    Within ``radius_mm`` of ``centre_mm`` in the (x, y) plane, the upper sheet (z > 0) is pushed
    down to ``z = +gap_mm / 2`` and the lower sheet up to ``z = -gap_mm / 2``; over the next
    ``blend_mm`` the push fades smoothly (smoothstep) to nothing.  Only z changes and its sign is
    kept, so where the surface is two graphs z(x, y) (away from the silhouette) each sheet stays a
    graph over the same (x, y) triangles and the two stay on either side of z = 0: the result does
    not intersect itself.  The self-intersection constraint's setup and the Simulation's start
    check confirm it with the exact checker.  Returns a new (n, 3) float64 array, mm.
    """
    x = np.array(vertices, dtype=np.float64)
    r = np.hypot(x[:, 0] - centre_mm[0], x[:, 1] - centre_mm[1])
    t = np.clip((r - radius_mm) / blend_mm, 0.0, 1.0)
    w = 1.0 - t * t * (3.0 - 2.0 * t)
    x[:, 2] = (1.0 - w) * x[:, 2] + w * np.sign(x[:, 2]) * 0.5 * gap_mm
    return x


def patch_gap_edges(registry: "PluginRegistry | None" = None) -> float:
    """The patch's gap in mean edge lengths: midway between the self-intersection constraint's
    ``min_separation`` and its near-list distance ``min_separation + skin`` (0.25 at the defaults)."""
    from foldframe.core.registry import discover

    p = (registry or discover()).constraint(SI).cls.Params()
    return p.min_separation + 0.5 * p.skin


def build_scope_simulation(subdivisions: int, constraints: dict[str, dict] | None = None,
                           forces: dict[str, dict] | None = None, *, mask: bool = True,
                           positions: np.ndarray | None = None, scene: "Scene | None" = None,
                           registry: "PluginRegistry | None" = None) -> "Simulation":
    """The paper force set (plus ``forces``) and ``constraints`` on the default scene at ``subdivisions``.

    As :func:`foldframe.studies.bench.build_bench_simulation` (explicit Newmark at
    :func:`foldframe.studies.bench.stable_dt`, the spec validated), but ``mask=False`` drops the scene's
    voxel mask and ``positions`` (n_vertices, 3) mm replaces the start (the rest state follows it).
    """
    from foldframe.experiments.experiment import build_simulation
    from foldframe.core.registry import discover
    from foldframe.io.scenes import builtin_scene
    from foldframe.experiments.spec_loader import spec_from_dict

    registry = registry or discover()
    dt = stable_dt(subdivisions)
    spec = spec_from_dict({"scene": {"builtin": "fetal22", "params": {"subdivisions": subdivisions}},
                           "time": {"dt": dt, "snapshot_every": 200 * dt},
                           "forces": {**paper_forces(), **(forces or {})}, "constraints": constraints or {}},
                          "bench-scope")
    scene = scene or builtin_scene("fetal22", subdivisions=subdivisions)
    if not mask:
        scene = scene_without_mask(scene)
    if positions is None:
        positions = scene.surface.vertices  # the bare start: no noise
    return build_simulation(spec, registry, scene=scene, positions=positions)


def plugin_named(sim: "Simulation", name: str) -> Any:
    """The force or constraint plugin of ``sim`` called ``name``."""
    for plugin in [*sim.forces, *sim.constraints]:
        if plugin.name == name:
            return plugin
    raise KeyError(name)


# ------------------------------------------------------------------------------------------------
# timing
# ------------------------------------------------------------------------------------------------


WATCHED_COUNTERS = ("n_rebuilds", "n_rounds", "n_pair_tests")
"""Cumulative counters of a near-list plugin whose per-step increments the timing loop records."""


def time_steps_interleaved(sims: dict[str, "Simulation"], n_steps: int, warmup: int = 3,
                           watch: dict[str, Any] | None = None, track_drift: bool = False) -> dict[str, dict[str, Any]]:
    """Time ``n_steps`` :meth:`~foldframe.core.simulation.Simulation.timed_step` of every simulation, in turn.

    Returns per name: ``step`` (list of seconds per whole step) and ``components`` (key -> list of
    seconds per step).  For simulations in ``watch`` (name -> a plugin) also ``counters``: for each
    of :data:`WATCHED_COUNTERS` the plugin has, its per-step increments (near-list rebuilds,
    back-off rounds, narrow-phase pair measurements); and with ``track_drift``, for a plugin with
    ``n_rebuilds`` and ``skin_distance`` (a Verlet list rebuilt at ``x_old``, as the
    self-intersection constraint's), ``beyond_skin``: per step, whether some
    vertex of ``x_old`` or of the positions taken was more than ``skin_distance / 2`` from the list's
    reference positions (tracked here from the start and from each rebuild's ``x_old``), which is
    when the self-intersection constraint also fits its affine drift bound.  ``warmup`` steps are
    taken first, the same way but not recorded (numba kernels loaded from their cache).
    """
    watch = watch or {}
    attrs = {name: [a for a in WATCHED_COUNTERS if hasattr(p, a)] for name, p in watch.items()}
    refs = {name: sims[name].state.position.copy() for name, p in watch.items()
            if track_drift and hasattr(p, "n_rebuilds") and hasattr(p, "skin_distance")}
    out: dict[str, dict[str, Any]] = {
        name: {"step": [], "counters": {a: [] for a in attrs.get(name, ())}} for name in sims}
    for name in refs:
        out[name]["beyond_skin"] = []
    clock = time.perf_counter
    for k in range(warmup + n_steps):
        record = k >= warmup
        if k == warmup:
            for sim in sims.values():
                sim.timings = {}
        for name, sim in sims.items():
            plugin = watch.get(name)
            before = [getattr(plugin, a) for a in attrs[name]] if plugin is not None else ()
            x_old = sim.state.position.copy() if name in refs else None
            t0 = clock()
            sim.timed_step()
            elapsed = clock() - t0
            if name in refs:
                if plugin.n_rebuilds > before[attrs[name].index("n_rebuilds")]:
                    refs[name][:] = x_old
                    beyond = True
                else:
                    limit2 = (0.5 * plugin.skin_distance) ** 2
                    beyond = bool(max(((x_old - refs[name]) ** 2).sum(axis=1).max(),
                                      ((sim.state.position - refs[name]) ** 2).sum(axis=1).max()) > limit2)
            if not record:
                continue
            out[name]["step"].append(elapsed)
            if plugin is not None:
                for a, b in zip(attrs[name], before):
                    out[name]["counters"][a].append(getattr(plugin, a) - b)
            if name in refs:
                out[name]["beyond_skin"].append(beyond)
    for name, sim in sims.items():
        out[name]["components"] = {key: list(values) for key, values in (sim.timings or {}).items()}
    return out


def time_calls_interleaved(plugins: dict[str, Any], sims: dict[str, "Simulation"], n_calls: int) -> dict[str, float]:
    """Median seconds of one direct call of each plugin's work, the plugins in turn within one loop.

    A constraint's ``restrict(state, x_old, x_new)`` is called with ``x_old`` its simulation's
    positions (n, 3) mm and ``x_new`` a fresh copy of them (made outside the timed call; nothing
    moves, so the state is left as it was but for the plugin's step counters); a force's
    ``add_force(state)`` adds into ``state.force``.  Run it after the stepping, not between steps.
    """
    from foldframe.core.plugin_api import Constraint

    clock = time.perf_counter
    samples: dict[str, list[float]] = {name: [] for name in plugins}
    for k in range(n_calls + 5):
        for name, plugin in plugins.items():
            state = sims[name].state
            if isinstance(plugin, Constraint):
                x_new = state.position.copy()
                t0 = clock()
                plugin.restrict(state, state.position, x_new)
            else:
                t0 = clock()
                plugin.add_force(state)
            if k >= 5:
                samples[name].append(clock() - t0)
    return {name: _median(values) for name, values in samples.items()}


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def _mean(values: list[float]) -> float:
    return statistics.fmean(values) if values else float("nan")


def _machine() -> dict[str, Any]:
    return {"cpu_count": os.cpu_count(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "load_average_1min": round(os.getloadavg()[0], 2)}


# ------------------------------------------------------------------------------------------------
# (a) what an unused or idle component costs
# ------------------------------------------------------------------------------------------------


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
    watch = {}
    for name, case in cases.items():
        plugin = plugin_named(sims[name], case["component"].split(":", 1)[1])
        if hasattr(plugin, "n_rebuilds"):
            watch[name] = plugin
    timed = time_steps_interleaved(sims, n_steps, watch=watch)
    direct = time_calls_interleaved({name: plugin_named(sims[name], case["component"].split(":", 1)[1])
                                     for name, case in cases.items()}, sims, direct_calls)
    base = 1e3 * _median(timed["paper forces"]["step"])
    rows = []
    for name, case in cases.items():
        ms = 1e3 * _median(timed[name]["step"])
        component = timed[name]["components"].get(case["component"], [])
        rows.append({
            "name": name,
            "adds": {"forces": case.get("forces", {}), "constraints": case.get("constraints", {}),
                     "mask": case.get("mask", True)},
            "ms_per_step": round(ms, 4),
            "extra_ms": round(ms - base, 4),
            "extra_fraction": round((ms - base) / base, 4),
            "component": case["component"],
            "component_us_median": round(1e6 * _median(component), 2),
            "component_us_mean": round(1e6 * _mean(component), 2),
            "direct_us_median": round(1e6 * direct[name], 3),
            "rebuilds": sum(timed[name]["counters"]["n_rebuilds"]) if name in watch else None,
        })
    return {"subdivisions": subdivisions, "n_vertices": scene.surface.n_vertices, "n_steps": n_steps,
            "base_ms_per_step": round(base, 4), "rows": rows}


# ------------------------------------------------------------------------------------------------
# (b) self-intersection work against the near part of the surface
# ------------------------------------------------------------------------------------------------


def run_self_intersection_scaling(subdivisions: tuple[int, ...] = (4, 5, 6), n_steps: int = 400,
                                  radius_mm: float = PATCH_RADIUS_MM,
                                  radius_edges: float | None = PATCH_RADIUS_EDGES) -> dict[str, Any]:
    """Part (b): ``restrict`` of the self-intersection constraint on the smooth start and with a
    near-contact patch, at each subdivision of the default scene, all simulations stepped in turn.

    Every simulation is the paper force set plus the constraint (no skull: the pinched disc
    passes through the inner tissue), run from t = 0 for ``n_steps`` (after 3 untimed ones).
    Patches: a disc of ``radius_mm`` and, unless ``radius_edges`` is None, one of
    ``radius_edges`` mean edge lengths h (:func:`near_contact_positions`, gap
    :func:`patch_gap_edges`).  Each step is classed by the plugin's counters: *rebuild* (the
    near list was rebuilt: a search over the whole mesh), *pressing* (no rebuild, but back-off
    rounds: walls closer than ``min_separation`` after the proposed move), *affine* (neither, but
    a vertex had drifted beyond ``skin / 2`` from the list's reference, so the affine drift bound
    was fitted: a few more passes over the vertices) or *idle* (the cap-and-drift pass plus, with
    a patch, one measurement of every listed pair).

    Returns ``n_steps``, ``gap_edges``, the patch's centre and blend, and ``rows``, one per
    (mesh, situation): ``n_vertices``, ``situation``, ``edge_length_mm``, ``patch_radius_mm``
    (None on the smooth start), ``near_pairs`` / ``near_pairs_end`` (list size at the start and
    the end); for idle steps ``idle_steps``, ``us_idle`` (median microseconds of ``restrict``),
    ``ns_per_vertex`` (over the whole mesh), ``idle_tests_per_step`` (pairs measured, mean),
    ``near_us`` (``us_idle`` minus the smooth start's on the same mesh) and ``ns_per_near_pair``;
    ``affine_steps`` and ``us_affine`` (median) likewise;
    for pressing steps ``pressing_steps``, ``us_pressing`` (median), ``rounds_per_pressing_step``
    and ``tests_per_pressing_step`` (means); ``rebuilds``, ``us_per_rebuild`` (median) and
    ``us_per_vertex_rebuild``; and ``us_mean`` (mean over all steps: rebuilds amortised).
    """
    from foldframe.core.registry import discover
    from foldframe.io.scenes import builtin_scene

    registry = discover()
    gap = patch_gap_edges(registry)
    sims: dict[str, "Simulation"] = {}
    meta: dict[str, dict[str, Any]] = {}
    for sub in subdivisions:
        scene = builtin_scene("fetal22", subdivisions=sub)
        vertices = scene.surface.vertices
        h = scene.surface.mean_edge_length(vertices)
        situations: list[tuple[str, float | None]] = [("smooth start", None), (f"patch r = {radius_mm:g} mm", radius_mm)]
        if radius_edges is not None:
            situations.append((f"patch r = {radius_edges:g} h", radius_edges * h))
        for label, radius in situations:
            positions = None if radius is None else near_contact_positions(vertices, gap * h, radius)
            key = f"{sub}:{label}"
            sims[key] = build_scope_simulation(sub, {SI: {}}, positions=positions, scene=scene, registry=registry)
            plugin = plugin_named(sims[key], SI)
            meta[key] = {"subdivisions": sub, "situation": label, "n_vertices": scene.surface.n_vertices,
                         "edge_length_mm": round(h, 4),
                         "patch_radius_mm": None if radius is None else round(radius, 3),
                         "near_pairs": plugin.n_near_pairs}
    watch = {key: plugin_named(sim, SI) for key, sim in sims.items()}
    timed = time_steps_interleaved(sims, n_steps, watch=watch, track_drift=True)
    rows = []
    for key, m in meta.items():
        values = timed[key]["components"][SI_KEY]
        counters = timed[key]["counters"]
        kinds = ["rebuild" if rb else "pressing" if rd else "affine" if beyond else "idle"
                 for rb, rd, beyond in zip(counters["n_rebuilds"], counters["n_rounds"], timed[key]["beyond_skin"])]

        def of(kind: str, series: list) -> list:
            return [v for v, k in zip(series, kinds) if k == kind]

        idle, affine = of("idle", values), of("affine", values)
        pressing, rebuild = of("pressing", values), of("rebuild", values)
        n = m["n_vertices"]
        us_idle = 1e6 * _median(idle)
        row = {**m, "near_pairs_end": watch[key].n_near_pairs,
               "idle_steps": len(idle), "us_idle": round(us_idle, 2), "ns_per_vertex": round(1e3 * us_idle / n, 3),
               "idle_tests_per_step": round(_mean(of("idle", counters["n_pair_tests"])), 1),
               "affine_steps": len(affine),
               "us_affine": round(1e6 * _median(affine), 2) if affine else None,
               "pressing_steps": len(pressing),
               "us_pressing": round(1e6 * _median(pressing), 2) if pressing else None,
               "rounds_per_pressing_step": round(_mean(of("pressing", counters["n_rounds"])), 2) if pressing else None,
               "tests_per_pressing_step": round(_mean(of("pressing", counters["n_pair_tests"])), 1) if pressing else None,
               "rebuilds": len(rebuild),
               "us_per_rebuild": round(1e6 * _median(rebuild), 1) if rebuild else None,
               "us_per_vertex_rebuild": round(1e6 * _median(rebuild) / n, 3) if rebuild else None,
               "us_mean": round(1e6 * _mean(values), 2)}
        rows.append(row)
    smooth = {row["subdivisions"]: row["us_idle"] for row in rows if row["patch_radius_mm"] is None}
    for row in rows:
        if row["patch_radius_mm"] is not None and row["subdivisions"] in smooth:
            near_us = row["us_idle"] - smooth[row["subdivisions"]]
            row["near_us"] = round(near_us, 2)
            row["ns_per_near_pair"] = round(1e3 * near_us / row["near_pairs"], 2) if row["near_pairs"] else None
    return {"n_steps": n_steps, "gap_edges": gap, "patch_centre_mm": list(PATCH_CENTRE_MM),
            "patch_blend_mm": PATCH_BLEND_MM, "rows": rows}


# ------------------------------------------------------------------------------------------------
# (c) a whole run: what the near list costs when the surface moves for thousands of steps
# ------------------------------------------------------------------------------------------------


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
    from foldframe.studies.bench import build_bench_simulation

    sim = build_bench_simulation(subdivisions, paper_constraints())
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
    components = {key: {"total_s": round(sum(v), 3), "mean_ms": round(1e3 * _mean(v), 4),
                        "median_ms": round(1e3 * _median(v), 4)} for key, v in timings.items()}
    total = sum(sum(v) for v in timings.values())
    si = timings.get(SI_KEY, [])
    return {"subdivisions": subdivisions, "n_vertices": sim.state.surface.n_vertices, "n_steps": n_steps,
            "wall_s": round(wall, 2), "components": components,
            "self_intersection_share": round(sum(si) / max(total, 1e-12), 3),
            "rebuilds": len(rebuild_steps), "rebuild_steps": rebuild_steps,
            "median_steps_between_rebuilds": float(np.median(np.diff(rebuild_steps))) if len(rebuild_steps) > 1 else None,
            "us_per_rebuild": round(1e6 * _median([si[k] for k in rebuild_steps]), 1) if rebuild_steps else None,
            "near_pairs_end": plugin.n_near_pairs, "pair_tests": plugin.n_pair_tests - tests0}


# ------------------------------------------------------------------------------------------------
# both, and the tables
# ------------------------------------------------------------------------------------------------


def run_scope_bench(n_steps: int = 300, subdivisions: int = 5, scaling_subdivisions: tuple[int, ...] = (4, 5, 6),
                    scaling_steps: int = 400, radius_mm: float = PATCH_RADIUS_MM,
                    radius_edges: float | None = PATCH_RADIUS_EDGES, whole_run_steps: int = 4000) -> dict[str, Any]:
    """Parts (a), (b) and (c) (module docstring) with their machine; about 70 s with the defaults (2 shared cores).

    n_steps, subdivisions : steps and mesh of part (a) (:func:`run_component_costs`);
    scaling_subdivisions, scaling_steps, radius_mm, radius_edges : part (b)
    (:func:`run_self_intersection_scaling`); whole_run_steps : part (c) (:func:`run_whole_run_cost`
    at ``subdivisions``; 0 leaves it out).  Returns ``{"components": ..., "self_intersection": ...,
    "whole_run": ... or None, "machine": ..., "wall_s": ...}``; the load average is read at the
    start and the end.
    """
    t0 = time.perf_counter()
    machine = _machine()
    components = run_component_costs(n_steps, subdivisions)
    scaling = run_self_intersection_scaling(scaling_subdivisions, scaling_steps, radius_mm, radius_edges)
    whole = run_whole_run_cost(subdivisions, whole_run_steps) if whole_run_steps > 0 else None
    machine["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    return {"components": components, "self_intersection": scaling, "whole_run": whole, "machine": machine,
            "wall_s": round(time.perf_counter() - t0, 1)}


def _fmt(value: Any, spec: str, missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


def format_scope_bench(result: dict[str, Any]) -> str:
    """Two readable tables of :func:`run_scope_bench`'s result (either part may be absent)."""
    lines: list[str] = []
    c = result.get("components")
    if c:
        lines.append(f"(a) idle components: default scene, {c['n_vertices']} vertices, medians of {c['n_steps']} "
                     f"steps in turn; paper forces {c['base_ms_per_step']:.3f} ms/step")
        lines.append(f"  {'added to the paper forces':34s} {'ms/step':>8s} {'extra ms':>9s} {'of step':>8s} "
                     f"{'own us med':>10s} {'own us mean':>11s} {'direct us':>9s} {'rebuilds':>8s}")
        for row in c["rows"]:
            lines.append(f"  {row['name']:34s} {row['ms_per_step']:8.3f} {row['extra_ms']:+9.3f} "
                         f"{100 * row['extra_fraction']:+7.1f}% {row['component_us_median']:10.1f} "
                         f"{row['component_us_mean']:11.1f} {_fmt(row.get('direct_us_median'), '9.2f'):>9s} "
                         f"{_fmt(row['rebuilds'], 'd'):>8s}")
    s = result.get("self_intersection")
    if s:
        if lines:
            lines.append("")
        lines.append(f"(b) self-intersection restrict, microseconds per step, paper forces, {s['n_steps']} steps "
                     f"in turn; patch gap {s['gap_edges']:g} h")
        lines.append(f"  {'':8s} {'':17s} {'':5s} {'idle: one pass':-^38s} {'affine':-^12s} "
                     f"{'pressing':-^20s} {'rebuilds':-^13s} {'all':>7s}")
        lines.append(f"  {'vertices':>8s} {'situation':17s} {'pairs':>5s} {'n':>3s} {'us':>6s} {'ns/vert':>7s} "
                     f"{'tests':>5s} {'near us':>7s} {'ns/pair':>7s} {'n':>3s} {'us':>8s} {'n':>3s} {'us':>7s} "
                     f"{'rounds':>8s} {'n':>2s} {'us/vert':>10s} {'us mean':>7s}")
        for row in s["rows"]:
            lines.append(f"  {row['n_vertices']:8d} {row['situation']:17s} {row['near_pairs']:5d} "
                         f"{row['idle_steps']:3d} {row['us_idle']:6.1f} {row['ns_per_vertex']:7.2f} "
                         f"{row['idle_tests_per_step']:5.0f} {_fmt(row.get('near_us'), '7.1f'):>7s} "
                         f"{_fmt(row.get('ns_per_near_pair'), '7.1f'):>7s} {row.get('affine_steps', 0):3d} "
                         f"{_fmt(row.get('us_affine'), '8.1f'):>8s} {row['pressing_steps']:3d} "
                         f"{_fmt(row['us_pressing'], '7.1f'):>7s} {_fmt(row['rounds_per_pressing_step'], '8.2f'):>8s} "
                         f"{row['rebuilds']:2d} {_fmt(row['us_per_vertex_rebuild'], '10.2f'):>10s} "
                         f"{row['us_mean']:7.1f}")
    w = result.get("whole_run")
    if w:
        if lines:
            lines.append("")
        si = w["components"].get(SI_KEY, {})
        lines.append(f"(c) whole paper model (static skull, self-intersection), {w['n_vertices']} vertices, "
                     f"{w['n_steps']} steps from t = 0: {w['wall_s']:.1f} s of stepping")
        lines.append(f"  self-intersection: {si.get('total_s', 0):.2f} s in all, {100 * w['self_intersection_share']:.0f}% "
                     f"of the components' time; mean {si.get('mean_ms', 0):.3f} ms/step against a median of "
                     f"{si.get('median_ms', 0):.3f}")
        lines.append(f"  near-list rebuilds: {w['rebuilds']} (median {_fmt(w['median_steps_between_rebuilds'], 'g')} "
                     f"steps apart, {_fmt(w['us_per_rebuild'], '.0f')} us each); near pairs at the end "
                     f"{w['near_pairs_end']}, pair measurements in the run {w['pair_tests']}")
        lines.append("  components (total s, mean / median ms per step):")
        for key, value in sorted(w["components"].items(), key=lambda kv: -kv[1]["total_s"]):
            if value["total_s"] >= 0.01:
                lines.append(f"    {key:32s} {value['total_s']:7.2f} {value['mean_ms']:8.3f} {value['median_ms']:8.3f}")
    m = result.get("machine")
    if m:
        lines.append(f"machine: {m['cpu_count']} cores, Python {m['python']}, load average {m['load_average_1min']}"
                     + (f" (end {m['load_average_1min_end']})" if "load_average_1min_end" in m else "")
                     + (f"; {result['wall_s']} s" if "wall_s" in result else ""))
    return "\n".join(lines)
