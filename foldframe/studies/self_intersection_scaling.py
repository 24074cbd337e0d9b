"""Self-intersection work against the near part of the surface (`foldframe bench --scope`, part (b)).

:func:`run_self_intersection_scaling`: the self-intersection constraint's ``restrict``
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
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from foldframe.studies.simulations import SI, SI_KEY, build_scope_simulation, plugin_named
from foldframe.studies.timing import cell, mean, median, time_steps_interleaved

if TYPE_CHECKING:
    from foldframe.core.registry import PluginRegistry
    from foldframe.core.simulation import Simulation

PATCH_CENTRE_MM = (-14.0, 0.0)
"""(x, y) mm of the near-contact disc: mid left hemisphere, clear of the interhemispheric groove
(|x| < 2.5 mm) and of the lateral rim (|x| > 27 mm) for discs up to about 6 mm plus the blend."""
PATCH_BLEND_MM = 5.0
"""mm over which the pinch fades from full (inside the disc) to nothing (a smoothstep)."""
PATCH_RADIUS_MM = 3.0
"""Radius of the fixed-physical-size patch, mm."""
PATCH_RADIUS_EDGES = 2.5
"""Radius of the fixed-vertex-count patch, in mean edge lengths."""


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

    registry = discover()
    gap = patch_gap_edges(registry)
    sims, meta = _patched_simulations(subdivisions, radius_mm, radius_edges, gap, registry)
    watch = {key: plugin_named(sim, SI) for key, sim in sims.items()}
    timed = time_steps_interleaved(sims, n_steps, watch=watch, track_drift=True)
    rows = [{**m, "near_pairs_end": watch[key].n_near_pairs, **_step_classes(timed[key], m["n_vertices"])}
            for key, m in meta.items()]
    smooth = {row["subdivisions"]: row["us_idle"] for row in rows if row["patch_radius_mm"] is None}
    for row in rows:
        if row["patch_radius_mm"] is not None and row["subdivisions"] in smooth:
            near_us = row["us_idle"] - smooth[row["subdivisions"]]
            row["near_us"] = round(near_us, 2)
            row["ns_per_near_pair"] = round(1e3 * near_us / row["near_pairs"], 2) if row["near_pairs"] else None
    return {"n_steps": n_steps, "gap_edges": gap, "patch_centre_mm": list(PATCH_CENTRE_MM),
            "patch_blend_mm": PATCH_BLEND_MM, "rows": rows}


def _patched_simulations(subdivisions: tuple[int, ...], radius_mm: float, radius_edges: float | None, gap: float,
                         registry: "PluginRegistry") -> tuple[dict[str, "Simulation"], dict[str, dict[str, Any]]]:
    """The paper forces plus the constraint on each mesh, on the smooth start and with each patch:
    simulations and their rows' descriptions, by ``"subdivisions:situation"``."""
    from foldframe.io.scenes import builtin_scene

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
            meta[key] = {"subdivisions": sub, "situation": label, "n_vertices": scene.surface.n_vertices,
                         "edge_length_mm": round(h, 4),
                         "patch_radius_mm": None if radius is None else round(radius, 3),
                         "near_pairs": plugin_named(sims[key], SI).n_near_pairs}
    return sims, meta


def _step_classes(timed: dict[str, Any], n_vertices: int) -> dict[str, Any]:
    """A row's columns from one simulation's timed steps (:func:`time_steps_interleaved` with the
    plugin watched), each step classed as rebuild, pressing, affine or idle."""
    values = timed["components"][SI_KEY]
    counters = timed["counters"]
    kinds = ["rebuild" if rb else "pressing" if rd else "affine" if beyond else "idle"
             for rb, rd, beyond in zip(counters["n_rebuilds"], counters["n_rounds"], timed["beyond_skin"])]

    def of(kind: str, series: list) -> list:
        return [v for v, k in zip(series, kinds) if k == kind]

    def us(series: list, digits: int, per: float = 1.0) -> float | None:
        return round(1e6 * median(series) / per, digits) if series else None

    idle, affine = of("idle", values), of("affine", values)
    pressing, rebuild = of("pressing", values), of("rebuild", values)
    us_idle = 1e6 * median(idle)
    return {"idle_steps": len(idle), "us_idle": round(us_idle, 2), "ns_per_vertex": round(1e3 * us_idle / n_vertices, 3),
            "idle_tests_per_step": round(mean(of("idle", counters["n_pair_tests"])), 1),
            "affine_steps": len(affine), "us_affine": us(affine, 2),
            "pressing_steps": len(pressing), "us_pressing": us(pressing, 2),
            "rounds_per_pressing_step": round(mean(of("pressing", counters["n_rounds"])), 2) if pressing else None,
            "tests_per_pressing_step": round(mean(of("pressing", counters["n_pair_tests"])), 1) if pressing else None,
            "rebuilds": len(rebuild), "us_per_rebuild": us(rebuild, 1),
            "us_per_vertex_rebuild": us(rebuild, 3, n_vertices),
            "us_mean": round(1e6 * mean(values), 2)}


def format_self_intersection_scaling(s: dict[str, Any]) -> list[str]:
    """The lines of :func:`run_self_intersection_scaling`'s table."""
    lines = [f"(b) self-intersection restrict, microseconds per step, paper forces, {s['n_steps']} steps "
             f"in turn; patch gap {s['gap_edges']:g} h",
             f"  {'':8s} {'':17s} {'':5s} {'idle: one pass':-^38s} {'affine':-^12s} "
             f"{'pressing':-^20s} {'rebuilds':-^13s} {'all':>7s}",
             f"  {'vertices':>8s} {'situation':17s} {'pairs':>5s} {'n':>3s} {'us':>6s} {'ns/vert':>7s} "
             f"{'tests':>5s} {'near us':>7s} {'ns/pair':>7s} {'n':>3s} {'us':>8s} {'n':>3s} {'us':>7s} "
             f"{'rounds':>8s} {'n':>2s} {'us/vert':>10s} {'us mean':>7s}"]
    for row in s["rows"]:
        lines.append(f"  {row['n_vertices']:8d} {row['situation']:17s} {row['near_pairs']:5d} "
                     f"{row['idle_steps']:3d} {row['us_idle']:6.1f} {row['ns_per_vertex']:7.2f} "
                     f"{row['idle_tests_per_step']:5.0f} {cell(row.get('near_us'), '7.1f'):>7s} "
                     f"{cell(row.get('ns_per_near_pair'), '7.1f'):>7s} {row.get('affine_steps', 0):3d} "
                     f"{cell(row.get('us_affine'), '8.1f'):>8s} {row['pressing_steps']:3d} "
                     f"{cell(row['us_pressing'], '7.1f'):>7s} {cell(row['rounds_per_pressing_step'], '8.2f'):>8s} "
                     f"{row['rebuilds']:2d} {cell(row['us_per_vertex_rebuild'], '10.2f'):>10s} "
                     f"{row['us_mean']:7.1f}")
    return lines
