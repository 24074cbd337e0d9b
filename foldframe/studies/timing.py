"""Timing of step functions on a shared machine: medians, interleaved candidates, per-component costs.

Shared by :mod:`foldframe.studies.bench` and :mod:`foldframe.studies.bench_continuum`.
"""
from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numba


def _median_ms(samples: list[float]) -> float:
    return 1e3 * statistics.median(samples)


def thread_counts() -> tuple[int, ...]:
    """(1, all): one numba thread and all of numba's (``numba.config.NUMBA_NUM_THREADS``); (1,) on one core."""
    return tuple(sorted({1, int(numba.config.NUMBA_NUM_THREADS)}))


def time_interleaved_threads(steps: dict[str, Callable[[], None]], n_steps: int,
                             threads: tuple[int, ...] | None = None) -> dict[str, dict[int, float]]:
    """Median ms per call of each step function at each numba thread count, all timed in turn in one loop.

    Each round sets each thread count (``numba.set_num_threads``) and calls every step once;
    as in :func:`time_interleaved`, a burst of load hits every candidate alike.  Returns
    ``{name: {threads: ms}}``; numba's thread count is restored afterwards.
    """
    threads = thread_counts() if threads is None else threads
    previous = numba.get_num_threads()
    samples: dict[str, dict[int, list[float]]] = {name: {t: [] for t in threads} for name in steps}
    clock = time.perf_counter
    try:
        for t in threads:
            numba.set_num_threads(t)
            for step in steps.values():
                for _ in range(3):
                    step()  # compile, warm caches
        for _ in range(n_steps):
            for t in threads:
                numba.set_num_threads(t)
                for name, step in steps.items():
                    t0 = clock()
                    step()
                    samples[name][t].append(clock() - t0)
    finally:
        numba.set_num_threads(previous)
    return {name: {t: _median_ms(v) for t, v in per.items()} for name, per in samples.items()}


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
