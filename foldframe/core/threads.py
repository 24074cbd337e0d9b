"""How many threads numba's parallel kernels of a run use: the one place that sets it.

A single run uses every core the process may run on (its CPU affinity, not the machine's
count); the local workers of a sweep share the cores, ``cores // workers`` threads each
(one per worker when there are as many workers as cores), set in each worker process as it
starts (:mod:`foldframe.experiments.sweep_runner`).  The count chosen is recorded in the
run's store (attribute ``numba_threads``).

Kernels that run over threads give bitwise the same results for any count (the node updates
have no reductions), so the count changes the speed of a run, never its numbers.

numba's OpenMP workers sleep soon after a parallel region ends unless told to keep polling
(``GOMP_SPINCOUNT``); a region that starts after they slept waits for them to wake.  So before its
first parallel kernel foldframe sets ``GOMP_SPINCOUNT`` to :data:`SPIN_COUNT` unless the user set it,
which halves the wait of a region that follows serial work (docs/speed.md, "Numbers behind design
choices").  The price is a worker polling for about a millisecond after each region.  On a machine whose other cores are busy no
setting helps: the region waits for the scheduler (docs/architecture.md, "Fused passes").

More threads than cores are refused: the kernels are bound by memory and a core's
arithmetic, and oversubscribing only adds switching; numba's own ceiling
(``NUMBA_NUM_THREADS``, the machine's count unless set) bounds the count too.
"""
from __future__ import annotations

import os
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numba

from foldframe.errors import FoldframeError

SPIN_COUNT = "1000000"
"""``GOMP_SPINCOUNT`` set when the user has not: OpenMP workers poll about a millisecond for the next region."""

# libgomp reads it when numba first starts its threads: before any parallel kernel of foldframe runs
os.environ.setdefault("GOMP_SPINCOUNT", SPIN_COUNT)

__all__ = ["available_cores", "max_threads", "resolve_threads", "set_threads", "use_threads",
           "threads_per_worker", "node_kernels_parallel", "serial_and_parallel", "PARALLEL_MIN_VERTICES"]

PARALLEL_MIN_VERTICES = 100_000
"""Smallest mesh on which per-vertex and per-face kernels (the integrator's node updates, uniform
growth of the areas and masses, the constraints' per-vertex checks) run over numba's threads.  Each
such kernel is a parallel region of its own, and each region waits for numba's workers to be
scheduled: at 41k vertices the five of a paper step besides its force pass (seven with the skull and
self-intersection) made two threads 2.8x slower than one under a load of 7 (36.6 against 13.2 ms;
with the force pass the only region, 12.8 against 12.9; docs/speed.md), for kernels that are a tenth
of the step's time.  On smaller meshes the force passes
run serially too (:data:`foldframe.core.fusion.fused_pass.PARALLEL_MIN_ELEMENTS`)."""


def node_kernels_parallel(n_vertices: int, minimum: int | None = None) -> bool:
    """Whether a per-vertex (or per-face) kernel on a mesh of ``n_vertices`` runs over numba's
    threads: with more than one thread and at least ``minimum`` (default
    :data:`PARALLEL_MIN_VERTICES`) vertices.  Such kernels have no reductions over the mesh, so
    both variants give bitwise the same results."""
    return n_vertices >= (PARALLEL_MIN_VERTICES if minimum is None else minimum) and numba.get_num_threads() > 1


def serial_and_parallel(loop: Callable) -> tuple[Callable, Callable]:
    """``(serial, parallel)``: one per-vertex kernel, written once with ``numba.prange``, compiled
    both ways with numba's on-disk cache: ``serial`` as ``@njit(cache=True)`` (where ``prange`` is
    ``range``) and ``parallel`` with ``parallel=True``.  For a loop whose iterations touch only
    their own rows (reductions only ``+=`` or ``max``), the two give bitwise the same results;
    pick one with :func:`node_kernels_parallel`.

    Written here rather than taken from numba: compiling one function twice would give both
    variants one entry of numba's cache (it is named by the function's qualified name and line),
    and a per-vertex call to a shared ``@njit`` body costs many times the loop (numba counts
    references to each array argument on every call; docs/speed.md, "Numbers behind design choices").  So the parallel
    variant is a copy of the function under the name ``NAME_parallel``."""
    twin = types.FunctionType(loop.__code__, loop.__globals__, loop.__name__ + "_parallel", loop.__defaults__,
                              loop.__closure__)
    twin.__qualname__ = loop.__qualname__ + "_parallel"
    twin.__doc__ = f"{loop.__name__} over numba's threads (bitwise the same results)."
    twin.__module__ = loop.__module__
    return numba.njit(cache=True)(loop), numba.njit(cache=True, parallel=True)(twin)


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one, else os.cpu_count())."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def max_threads() -> int:
    """The largest count :func:`set_threads` accepts: the cores available, at most numba's ``NUMBA_NUM_THREADS``."""
    return max(1, min(available_cores(), numba.config.NUMBA_NUM_THREADS))


def resolve_threads(n: int | None, what: str = "--threads") -> int:
    """``n`` checked (None: :func:`max_threads`); a bad value raises a one-line FoldframeError naming ``what``."""
    top = max_threads()
    if n is None:
        return top
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= top:
        limit = "the cores this process may use" if top == available_cores() else "numba's NUMBA_NUM_THREADS"
        raise FoldframeError(f"{what} {n!r}: expected a whole number from 1 to {top} ({limit})")
    return n


def set_threads(n: int | None = None) -> int:
    """Set numba's thread count for this thread's parallel kernels; return it (None: every core)."""
    n = resolve_threads(n)
    numba.set_num_threads(n)
    return n


@contextmanager
def use_threads(n: int | None = None) -> Iterator[int]:
    """Run the block with ``n`` numba threads (None: every core), then restore the previous count::

        with use_threads(1):
            sim.run()
    """
    previous = numba.get_num_threads()
    try:
        yield set_threads(n)
    finally:
        numba.set_num_threads(previous)


def threads_per_worker(n_workers: int, threads: int | None = None) -> int:
    """Threads for each of ``n_workers`` local processes sharing this machine: ``threads`` if given
    (checked), else ``cores // n_workers`` and at least 1."""
    if threads is not None:
        return resolve_threads(threads)
    return max(1, max_threads() // max(1, n_workers))
