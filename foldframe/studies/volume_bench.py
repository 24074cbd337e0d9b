"""`foldframe bench --volume`: a step of the volumetric preset against a hand-written numba step.

Rows, on a gmsh ball of about ``n_tets`` tets in normalised units (the presets' sphere meshes are
about 35,000), all timed in turn in one loop (:func:`foldframe.studies.timing.time_interleaved_threads`):

* the **hand-written step** (:class:`foldframe.studies.volume_yardstick.VolumeYardstick`): one numba
  function of VOLUME.md's equations, single-threaded, what a user writing the model by hand gets;
* **foldframe**: ``hypotheses/volume/braingrowth.toml``'s forces and integrator on the same mesh
  (:func:`foldframe.experiments.experiment.build_simulation` with the ball as its scene), on one
  thread and on all.

Both start from the same nodes and take the same steps (checked: their positions after the timed
steps are compared and the largest difference reported).  The one-thread rows are also timed in the
thread's CPU time (``cpu_ms_1_thread``, ``cpu_ratio_1_thread``), which a loaded machine inflates less than
wall time (only partly: other processes still share the caches).
``bytes_per_tet`` is the memory the
simulation's arrays hold per tet (state, plugin arrays and the neo-hookean's buffers).

On a loaded machine the wall-time medians say little (a row that runs just after the process slept gets
the core first; docs/speed.md, the volumetric step's second round), so a second loop times the rows again
in alternating order and keeps the **fastest** wall time of each (``fastest_ms``, ``fastest_ratio_1_thread``):
the steps no other process interrupted, which on a quiet machine are the medians.
"""
from __future__ import annotations

import numpy as np

import math
import time
from collections.abc import Callable

import numba

from foldframe.core.simulation import Simulation
from foldframe.studies.timing import machine, time_interleaved_threads, thread_counts

PRESET = "volume/braingrowth.toml"


def braingrowth_simulation(nodes: np.ndarray, tets: np.ndarray) -> Simulation:
    """The BrainGrowth preset's forces and integrator on the volume ``nodes`` (n, 3), ``tets`` (n_tets, 4)
    (normalised units), starting at rest from the nodes as given."""
    from foldframe.core.volume import Volume
    from foldframe.experiments.experiment import build_simulation
    from foldframe.experiments.paper_model import hypotheses_dir
    from foldframe.experiments.spec_loader import spec_from_file
    from foldframe.io.volume_scenes import volume_scene

    spec = spec_from_file(hypotheses_dir() / PRESET)
    scene = volume_scene(Volume.from_arrays(nodes, tets, source="ball"), name="ball")
    return build_simulation(spec, scene=scene, positions=scene.volume.nodes.copy())


def simulation_bytes(sim: Simulation) -> int:
    """Bytes of every array the simulation keeps between steps: the state's, the plugins' provided ones
    and the arrays the plugins hold as attributes (buffers, incidence)."""
    arrays = {id(a): a for a in sim.state.arrays().values() if isinstance(a, np.ndarray)}
    for plugin in [*sim.forces, *sim.constraints, sim.integrator]:
        for value in vars(plugin).values():
            if isinstance(value, np.ndarray):
                arrays.setdefault(id(value), value)
    return sum(a.nbytes for a in arrays.values())


def fastest_wall_times(rows: list[tuple[str, int, Callable[[], None]]], n_rounds: int) -> dict[tuple[str, int], float]:
    """The fastest wall time (ms) of each ``(name, threads, step)`` row over ``n_rounds`` rounds that call every
    row once, in turn, in spec order on even rounds and reversed on odd ones (no row always follows the same
    one); numba's thread count is set per row and restored after."""
    previous = numba.get_num_threads()
    fastest = {(name, threads): math.inf for name, threads, _ in rows}
    try:
        for round_ in range(n_rounds):
            for name, threads, step in (rows if round_ % 2 == 0 else rows[::-1]):
                numba.set_num_threads(threads)
                started = time.perf_counter()
                step()
                fastest[(name, threads)] = min(fastest[(name, threads)], 1e3 * (time.perf_counter() - started))
    finally:
        numba.set_num_threads(previous)
    return fastest


def run_volume_bench(n_tets: int = 35_000, n_steps: int = 60) -> dict:
    """Time the hand-written step and foldframe's on one ball, interleaved; returns one dict with
    ``rows`` (name, ms per step at each thread count, ns per tet-step), the ratio of foldframe's
    single-thread step to the hand-written one, ``max_difference`` of their positions after the
    same steps, ``fastest_ms`` (``"NAME THREADS"``: the fastest wall time of a second, alternating loop of
    ``n_steps`` rounds) and ``fastest_ratio_1_thread``, ``bytes_per_tet`` and the machine."""
    from foldframe.geometry.tetrahedralize import ball_mesh
    from foldframe.studies.volume_yardstick import BRAINGROWTH, VolumeYardstick

    nodes, tets = ball_mesh(n_tets)
    sim = braingrowth_simulation(nodes, tets)
    volume = sim.scene.volume
    faces = volume.boundary_faces
    hand = VolumeYardstick(volume.nodes, volume.tets, faces, BRAINGROWTH)
    threads = thread_counts()
    cpu: dict[str, float] = {}
    timed = time_interleaved_threads({"hand": hand.step, "foldframe": sim.step}, n_steps, threads, cpu=cpu)
    timed["hand"] = {1: timed["hand"][1]}  # the hand-written step is single-threaded: its other rows are the same
    n_hand, n_ours = hand.n, sim.state.step
    difference = float(np.abs(hand.positions - sim.state.position).max()) if n_hand == n_ours else None
    fastest = fastest_wall_times([("hand", 1, hand.step), *(("foldframe", t, sim.step) for t in threads)], n_steps)
    rows = [{"name": name, "ms": per, "ns_per_tet": {t: 1e6 * ms / volume.n_tets for t, ms in per.items()}}
            for name, per in timed.items()]
    return {"n_tets": volume.n_tets, "n_nodes": volume.n_nodes, "n_surface": volume.n_surface, "steps": n_steps,
            "rows": rows, "ratio_1_thread": timed["foldframe"][1] / timed["hand"][1],
            "cpu_ms_1_thread": cpu, "cpu_ratio_1_thread": cpu["foldframe"] / cpu["hand"],
            "fastest_ms": {f"{name} {t}": ms for (name, t), ms in fastest.items()},
            "fastest_ratio_1_thread": fastest[("foldframe", 1)] / fastest[("hand", 1)],
            "max_difference": difference, "bytes_per_tet": simulation_bytes(sim) / volume.n_tets,
            "threads": list(threads), "machine": machine()}


def format_volume_bench(result: dict) -> str:
    """The bench's table as text."""
    threads = result["threads"]
    lines = [f"volumetric step (BrainGrowth preset) on a ball of {result['n_tets']:,} tets, {result['n_nodes']:,} "
             f"nodes ({result['n_surface']:,} on the surface), median of {result['steps']} interleaved steps",
             f"{'row':<14}" + "".join(f"{f'{t} thread' + ('s' if t > 1 else ''):>22}" for t in threads)]
    for row in result["rows"]:
        cells = "".join(f"{row['ms'][t]:>9.2f} ms {row['ns_per_tet'][t]:>6.0f} ns/tet" if t in row["ms"] else
                        f"{'(one thread)':>22}" for t in threads)
        lines.append(f"{row['name']:<14}{cells}")
    cpu = result["cpu_ms_1_thread"]
    lines.append(f"foldframe / hand-written, one thread: {result['ratio_1_thread']:.2f}x in wall time, "
                 f"{result['cpu_ratio_1_thread']:.2f}x in the thread's CPU time ({cpu['foldframe']:.2f} / "
                 f"{cpu['hand']:.2f} ms, less sensitive to other processes' load than wall time); memory "
                 f"{result['bytes_per_tet']:.0f} bytes per tet")
    fast = ", ".join(f"{key} thread{'' if key.endswith(' 1') else 's'} {ms:.2f} ms"
                     for key, ms in result["fastest_ms"].items())
    lines.append(f"fastest steps (wall time; on a loaded machine, the ones no other process interrupted): {fast}; "
                 f"foldframe / hand-written on one thread {result['fastest_ratio_1_thread']:.2f}x")
    if result["max_difference"] is not None:
        lines.append(f"largest position difference after the same steps: {result['max_difference']:.2g}")
    return "\n".join(lines)
