"""`foldframe bench --run`: what one whole run costs per step, and where that time goes.

The bench's table (:mod:`foldframe.studies.speed_table`) times medians of a few hundred steps from
the start, the right measure to compare kernels on a shared machine, but not what a run
costs: early on nothing touches the skull, and the self-intersection constraint's near-list
refreshes (one step in about fifteen, each some milliseconds) are outliers a median drops.
Here the paper model (hypotheses/base.toml's forces and constraints), or the continuum
preset, runs its whole time span, 4,000 steps at the default size, without snapshots, and
the cost is the mean.

The run alternates blocks of :data:`BLOCK` untimed steps (observers paused), whose wall time
gives the mean ms/step, and timed ones (:meth:`~foldframe.core.simulation.Simulation.timed_step`), whose
per-component sums give the shares; both sample every phase of the run alike.  Each quarter
of the run is reported on its own: the skull's share grows as the surface reaches it.
"""
from __future__ import annotations

import time

import numba
import numpy as np

from foldframe.experiments.paper_model import paper_constraints, paper_model
from foldframe.studies.paper_yardstick import PaperYardstick
from foldframe.studies.simulations import build_paper_simulation, build_continuum_row_simulation, stable_dt

BLOCK = 25
"""Steps per block; untimed and timed blocks alternate."""

QUARTERS = 4

WARM_UP = 5
"""The run's first steps, which load (or compile) its kernels, are stepped but not timed."""


MODELS = ("paper", "continuum")
"""What :func:`run_whole_run` can run: the paper model (hypotheses/base.toml) or the continuum
preset (hypotheses/continuum/base.toml), both over t = 0..200."""


def paper_steps(subdivisions: int) -> int:
    """Steps of a paper run (hypotheses/base.toml's ``t_end``) at the bench's dt for ``subdivisions``."""
    return int(round(float(paper_model()["time"]["t_end"]) / stable_dt(subdivisions)))


def _simulation(model: str, subdivisions: int):
    if model == "paper":
        return build_paper_simulation(subdivisions, paper_constraints())
    if model == "continuum":
        return build_continuum_row_simulation(subdivisions)
    raise ValueError(f"run_whole_run: model must be one of {MODELS}, got {model!r}")


def run_whole_run(subdivisions: int = 5, n_steps: int | None = None, model: str = "paper") -> dict:
    """One run of ``model`` (:data:`MODELS`) over ``n_steps`` (default :func:`paper_steps`; the
    continuum's dt is the paper's) on the default scene, one thread.

    Returns ``n_vertices``, ``n_steps``, ``wall_s`` (the whole loop, timed blocks included),
    ``ms_per_step`` (mean over the untimed blocks; the first :data:`WARM_UP` steps are in no
    block), ``quarters`` (the same mean for each quarter of the run), ``components`` (mean
    ms/step per component over the timed blocks, slowest first), ``self_intersection`` (its
    near-list refreshes: ``local_updates``, ``full_rebuilds``, and ``near_pairs`` at the end),
    ``restricted_late`` (mean vertices the constraints restricted per step in the timed
    blocks of the last quarter) and, for the paper model, ``paper_yardstick_ms_per_step`` (the
    hand-written step of its forces, :mod:`foldframe.studies.paper_yardstick`, stepped on its own
    copy of the start for a block after every untimed block: measured beside the run) and
    ``over_paper_yardstick`` (the run's mean step over it).
    """
    sim = _simulation(model, subdivisions)
    n_steps = paper_steps(subdivisions) if n_steps is None else int(n_steps)
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    started = time.perf_counter()
    try:
        reference = PaperYardstick(build_paper_simulation(subdivisions, {})) if model == "paper" else None
        untimed, restricted_late, yardstick = _step_in_blocks(sim, n_steps, reference)
    finally:
        numba.set_num_threads(previous)
    wall = time.perf_counter() - started
    timed_steps = max(1, len(next(iter(sim.timings.values()), [])))
    components = {k: 1e3 * sum(v) / timed_steps for k, v in sim.timings.items()}
    components = {k: round(v, 4) for k, v in sorted(components.items(), key=lambda kv: -kv[1]) if v >= 5e-4}
    every = [s for q in untimed for s in q]
    si = next((c for c in sim.constraints if c.name == "self-intersection"), None)
    result = {
        "model": model,
        "n_vertices": sim.state.surface.n_vertices,
        "n_steps": n_steps,
        "wall_s": round(wall, 2),
        "ms_per_step": round(1e3 * float(np.mean(every)), 4),
        "quarters": [round(1e3 * float(np.mean(q)), 4) if q else None for q in untimed],
        "components": components,
        "self_intersection": None if si is None else {
            "local_updates": int(si.n_local_updates), "full_rebuilds": int(si.n_rebuilds),
            "near_pairs": int(si.n_near_pairs)},
        "restricted_late": round(float(np.mean(restricted_late)), 1) if restricted_late else None,
    }
    if yardstick:
        result["paper_yardstick_ms_per_step"] = round(1e3 * float(np.mean(yardstick)), 4)
        result["over_paper_yardstick"] = round(float(np.mean(every) / np.mean(yardstick)), 3)
    return result


def _step_in_blocks(sim, n_steps: int, reference=None) -> tuple[list[list[float]], list[int], list[float]]:
    """Step ``sim`` ``n_steps`` times: :data:`WARM_UP` steps, then untimed and timed blocks of
    :data:`BLOCK` in turn.  Returns the untimed blocks' seconds per step by quarter of the run, and
    the vertices the constraints restricted in each timed step of the last quarter; the timed
    blocks' components are in ``sim.timings``.  With ``reference`` (an object with ``step()``), also
    the seconds per step of a block of it after each untimed block."""
    untimed: list[list[float]] = [[] for _ in range(QUARTERS)]
    restricted_late: list[int] = []
    reference_steps: list[float] = []
    sim.timings = {}
    clock = time.perf_counter
    step = min(WARM_UP, n_steps)
    for _ in range(step):
        sim.step()
    while step < n_steps:
        quarter = min(QUARTERS - 1, QUARTERS * step // n_steps)
        block = min(BLOCK, n_steps - step)
        if (step // BLOCK) % 2 == 0:
            with sim.observers_paused():  # the stage timers would be part of the mean
                t0 = clock()
                for _ in range(block):
                    sim.step()
                untimed[quarter].append((clock() - t0) / block)
            if reference is not None:
                t0 = clock()
                for _ in range(block):
                    reference.step()
                reference_steps.append((clock() - t0) / block)
        else:
            for _ in range(block):
                sim.timed_step()
                if quarter == QUARTERS - 1:
                    restricted_late.append(int(np.count_nonzero(sim.state.restricted)))
        step += block
    return untimed, restricted_late, reference_steps


def format_whole_run(result: dict) -> str:
    """A readable summary of :func:`run_whole_run`'s result."""
    q = ", ".join("-" if v is None else f"{v:.3f}" for v in result["quarters"])
    lines = [f"a whole {result.get('model', 'paper')} run: {result['n_vertices']} vertices, {result['n_steps']} steps, 1 thread, "
             f"{result['wall_s']:.1f} s",
             f"  mean {result['ms_per_step']:.3f} ms/step; by quarter of the run: {q}",
             "  components (mean ms/step over the timed blocks):"]
    width = max(32, *(len(k) for k in result["components"]))
    lines += [f"    {k:{width}s} {v:8.4f}" for k, v in result["components"].items()]
    si = result.get("self_intersection")
    if si:
        lines.append(f"  self-intersection: {si['local_updates']} local near-list updates, {si['full_rebuilds']} "
                     f"whole rebuilds, {si['near_pairs']} near pairs at the end")
    if result.get("over_paper_yardstick") is not None:
        lines.append(f"  against the paper yardstick beside it ({result['paper_yardstick_ms_per_step']:.3f} ms/step): "
                     f"{result['over_paper_yardstick']:.2f}x")
    if result.get("restricted_late") is not None:
        lines.append(f"  vertices restricted per step in the last quarter: {result['restricted_late']:.0f}")
    return "\n".join(lines)
