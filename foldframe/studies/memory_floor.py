"""The memory-traffic floor of a step: the least bytes a step must move, over the machine's bandwidth.

A step of the paper's model does a few floating-point operations per byte it touches, so
on large meshes it is bound by memory traffic, not arithmetic.  Its floor is

    floor_ms = step_bytes(...) / streaming bandwidth

with :func:`step_bytes` the bytes of every array a step must read or write, each counted
once per step (a hand-written step that moves less than this does not exist), and the
bandwidth measured by :func:`stream_bandwidth` on this machine.  Bytes are counted the way
STREAM counts them: a read is its bytes, a write is its bytes (the extra read a
write-allocating cache does before a store is not counted, in either).

The floor is a DRAM floor.  A working set that fits in the cache (the 10,242-vertex
default scene's 2.8 MB does) is served from the cache, faster than DRAM, and a step can
then beat the floor; from about 41k vertices on the working set leaves the private caches
and the floor binds.  docs/speed.md, "How to read the floor", has the numbers.
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np
from numba import njit, prange

STREAM_BYTES = 256 * 2**20
"""Default size of each streaming array: 256 MiB, well above the private caches (L2 4 MiB here)."""

MODELS = ("minimal", "paper")
"""The force sets :func:`step_bytes` counts: see its docstring."""


@njit(cache=True, parallel=True)
def stream_copy(src: np.ndarray, dst: np.ndarray) -> None:
    """``dst[:] = src`` (1-D float64, same length), split over numba's threads: 16 bytes per element."""
    for i in prange(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True, parallel=True)
def stream_triad(a: np.ndarray, b: np.ndarray, c: np.ndarray, s: float) -> None:
    """``a = b + s c`` (1-D float64, same length), split over numba's threads: 24 bytes per element."""
    for i in prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def _best_seconds(run, repeats: int) -> float:
    run()  # compile (first call) and touch every page before timing
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        samples.append(time.perf_counter() - t0)
    return min(samples)


def stream_bandwidth(n_bytes: int = STREAM_BYTES, repeats: int = 7, threads: int | None = None) -> dict[str, float]:
    """The machine's streaming bandwidth in GB/s (1e9 bytes per second), the best of ``repeats`` passes.

    The best pass, as STREAM reports it, not the median: a floor needs the rate the machine
    can reach, and on a shared machine most passes share the memory bus with other work.

    ``n_bytes``: the size of each array (the copy uses two, the triad three); ``threads``:
    numba threads for the passes (None: numba's current setting), restored afterwards.
    Returns ``{"copy": GB/s, "triad": GB/s, "array_bytes": n_bytes, "threads": threads}``.

    The kernels are numba loops, not ``np.copyto``: ``np.copyto`` is one pass too (it calls
    ``memcpy``, which for large arrays may use non-temporal stores that skip the
    write-allocate read), but it always runs on one thread and has no triad, and a floor for
    numba kernels is best measured with numba's own code generation and threads.  The two
    copies were compared once on this machine (docs/speed.md, "How to read the floor");
    :func:`numpy_copy_bandwidth` repeats that comparison.
    """
    n = max(1, n_bytes // 8)
    a = np.zeros(n)
    b = np.ones(n)
    c = np.full(n, 2.0)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        copy_s = _best_seconds(lambda: stream_copy(b, a), repeats)
        triad_s = _best_seconds(lambda: stream_triad(a, b, c, 3.0), repeats)
        used = numba.get_num_threads()
    finally:
        numba.set_num_threads(previous)
    return {"copy": 16.0 * n / copy_s / 1e9, "triad": 24.0 * n / triad_s / 1e9, "array_bytes": 8 * n,
            "threads": used}


def numpy_copy_bandwidth(n_bytes: int = STREAM_BYTES, repeats: int = 7) -> float:
    """GB/s of ``np.copyto`` between two float64 arrays of ``n_bytes`` each (16 bytes per element), best pass."""
    n = max(1, n_bytes // 8)
    dst = np.zeros(n)
    src = np.ones(n)
    return 16.0 * n / _best_seconds(lambda: np.copyto(dst, src), repeats) / 1e9


def step_bytes(n_vertices: int, n_edges: int, n_faces: int, model: str = "paper", float_bytes: int = 8,
               index_bytes: int = 8) -> dict[str, int]:
    """The least bytes one explicit step must move, per array, with their ``"total"``.

    Every array the step needs is read once, and written once if the step changes it; a
    value is never re-read.  Sizes: ``n_vertices``, ``n_edges`` (each edge carries one edge
    spring and the hinge spring across it, as in ``surface.edges`` / ``surface.hinges``),
    ``n_faces``; ``float_bytes`` of a real (8: float64), ``index_bytes`` of a vertex or face
    index (8: int64).

    * ``model = "minimal"``: the minimal yardstick (:func:`foldframe.studies.yardstick.minimal_fused_step`):
      positions, velocities and accelerations (the forces are summed into the
      acceleration array) read and written, masses read; edge and hinge index pairs read;
      the edge and hinge rest lengths and plasticity's last lengths read and written.
      Absolute damping reads only masses and velocities, which are already counted.
    * ``model = "paper"``: the paper's force set (hypotheses/base.toml's forces): the same,
      plus logistic growth: each face's growth variable and rest area read and written,
      the growth rate read (one per face, as ``state.growth_rate``), the faces' vertex
      indices read and the masses written (the masses are recomputed from the rest areas),
      the edges' two faces (``surface.edge_faces``) read to scale the rest lengths.
      Relative dashpots read positions, velocities and masses, already counted.
      The constraints (skull look-ups in the voxel mask, the self-intersection pass) are
      not counted: for the whole model the floor is lower than the strict one.
    """
    if model not in MODELS:
        raise ValueError(f"model = {model!r}: expected one of {MODELS}")
    vec = 3 * float_bytes * n_vertices
    edge_real = float_bytes * n_edges
    read_write = 2
    counts = {
        "position": read_write * vec,
        "velocity": read_write * vec,
        "acceleration": read_write * vec,
        "mass": float_bytes * n_vertices,
        "edges": 2 * index_bytes * n_edges,
        "hinges": 2 * index_bytes * n_edges,
        "rest_edge_length": read_write * edge_real,
        "rest_hinge_length": read_write * edge_real,
        "edge_last_length": read_write * edge_real,
        "hinge_last_length": read_write * edge_real,
    }
    if model == "paper":
        face_real = float_bytes * n_faces
        counts["mass"] += float_bytes * n_vertices
        counts.update({"growth": read_write * face_real, "growth_rate": face_real,
                       "rest_face_area": read_write * face_real, "faces": 3 * index_bytes * n_faces,
                       "edge_faces": 2 * index_bytes * n_edges})
    counts["total"] = sum(counts.values())
    return counts


def surface_step_bytes(surface, model: str = "paper") -> dict[str, int]:
    """:func:`step_bytes` of a :class:`~foldframe.core.surface.Surface`, with its own index dtype."""
    return step_bytes(surface.n_vertices, surface.edges.shape[0], surface.n_faces, model,
                      float_bytes=np.dtype(np.float64).itemsize, index_bytes=surface.edges.dtype.itemsize)


def working_set_bytes(n_vertices: int, n_edges: int, float_bytes: int = 8, index_bytes: int = 8) -> int:
    """The distinct bytes the minimal step touches (each array once): what must fit in cache for
    the step to run from it.  Positions, velocities, accelerations, masses, edge and hinge pairs,
    two rest-length and two last-length arrays."""
    return (10 * float_bytes * n_vertices + 4 * index_bytes * n_edges + 4 * float_bytes * n_edges)


def floor_ms(n_bytes: float, gb_per_s: float) -> float:
    """Milliseconds to stream ``n_bytes`` at ``gb_per_s`` (1e9 bytes/s); inf for no bandwidth."""
    if not gb_per_s > 0 or not math.isfinite(gb_per_s):
        return math.inf
    return 1e3 * n_bytes / (gb_per_s * 1e9)
