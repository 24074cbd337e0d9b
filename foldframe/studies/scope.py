"""`foldframe bench --scope`: a scene pays only for what it names, and self-intersection work
follows the part of the surface that is near itself.

Three studies, run one after the other with their machine:

(a) :mod:`foldframe.studies.idle_components`: the paper's force set alone against the same plus one
    component with nothing to do (the skull with and without a mask, the self-intersection
    constraint and the contact force on the smooth start);
(b) :mod:`foldframe.studies.self_intersection_scaling`: the self-intersection constraint's work on
    the smooth start and with a near-contact patch, on three meshes;
(c) :mod:`foldframe.studies.near_list_run`: how often the near list is rebuilt over a whole paper
    run, and what that costs.

Parts (a) and (b) are each timed in turn within one loop (:mod:`foldframe.studies.timing`), so
that load on a shared machine hits every candidate alike; medians and differences of medians are
quoted, and means where rare long steps (near-list rebuilds) matter.  docs/speed.md, "Only what
the scene names", has the numbers and how long the whole takes.
"""
from __future__ import annotations

import os
import time
from typing import Any

from foldframe.studies.idle_components import format_component_costs, run_component_costs
from foldframe.studies.near_list_run import format_whole_run_cost, run_whole_run_cost
from foldframe.studies.self_intersection_scaling import (PATCH_RADIUS_EDGES, PATCH_RADIUS_MM,
                                                         format_self_intersection_scaling,
                                                         run_self_intersection_scaling)
from foldframe.studies.timing import machine


def run_scope_bench(n_steps: int = 300, subdivisions: int = 5, scaling_subdivisions: tuple[int, ...] = (4, 5, 6),
                    scaling_steps: int = 400, radius_mm: float = PATCH_RADIUS_MM,
                    radius_edges: float | None = PATCH_RADIUS_EDGES, whole_run_steps: int = 4000) -> dict[str, Any]:
    """Parts (a), (b) and (c) (module docstring) with their machine.

    n_steps, subdivisions : steps and mesh of part (a) (:func:`run_component_costs`);
    scaling_subdivisions, scaling_steps, radius_mm, radius_edges : part (b)
    (:func:`run_self_intersection_scaling`); whole_run_steps : part (c) (:func:`run_whole_run_cost`
    at ``subdivisions``; 0 leaves it out).  Returns ``{"components": ..., "self_intersection": ...,
    "whole_run": ... or None, "machine": ..., "wall_s": ...}``; the load average is read at the
    start and the end.
    """
    t0 = time.perf_counter()
    where = machine()
    components = run_component_costs(n_steps, subdivisions)
    scaling = run_self_intersection_scaling(scaling_subdivisions, scaling_steps, radius_mm, radius_edges)
    whole = run_whole_run_cost(subdivisions, whole_run_steps) if whole_run_steps > 0 else None
    where["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    return {"components": components, "self_intersection": scaling, "whole_run": whole, "machine": where,
            "wall_s": round(time.perf_counter() - t0, 1)}


def format_scope_bench(result: dict[str, Any]) -> str:
    """The tables of :func:`run_scope_bench`'s result (any part may be absent), a blank line between."""
    parts = [formatter(result[key]) for key, formatter in (("components", format_component_costs),
                                                     ("self_intersection", format_self_intersection_scaling),
                                                     ("whole_run", format_whole_run_cost)) if result.get(key)]
    lines = [line for part in parts for line in ([""] if part is not parts[0] else []) + part]
    m = result.get("machine")
    if m:
        lines.append(f"machine: {m['cpu_count']} cores, Python {m['python']}, load average {m['load_average_1min']}"
                     + (f" (end {m['load_average_1min_end']})" if "load_average_1min_end" in m else "")
                     + (f"; {result['wall_s']} s" if "wall_s" in result else ""))
    return "\n".join(lines)
