"""The generated module of a fused pass: its loops, written once to a cache folder and imported.

numba composes functions only when they are known at compile time, and its on-disk cache needs a
source file: so a pass's module (:mod:`foldframe.core.fusion.kinds` writes its element body) is
written once to a cache folder (``FOLDFRAME_CACHE_DIR``, default ``~/.cache/foldframe/fused``),
named by a hash of the template and of the terms' modules' source, and imported from there
(``@njit(cache=True)``: later runs load the machine code).  This is written here rather than
taken from a library: numba has no composition of a variable list of jitted functions
(first-class function objects are called through pointers and not inlined).

Each kernel has a serial loop (elements in index order) and a parallel one (numba ``prange``
over blocks of elements whose vertices are disjoint, then the few elements between blocks
serially: :mod:`foldframe.core.fusion.vertex_blocks`).  Both are deterministic; they differ from
each other only in the order of the sums.
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

TEMPLATE_VERSION = 14

KERNELS = ("force", "forward", "reverse", "forward_force", "reverse_force")
"""A pass module's kernels, each serial and parallel: ``force`` (the forces), ``forward`` and
``reverse`` (the updates in term order or reversed) and ``forward_force``, ``reverse_force`` (the
updates, then the forces).  Separate kernels, not flags: a branch inside the element loop, even on
a constant, cost as much as the spring itself (docs/speed.md); numba compiles only those called."""


def cache_dir() -> Path:
    """Where generated pass modules live: ``FOLDFRAME_CACHE_DIR`` or ``~/.cache/foldframe/fused``."""
    root = os.environ.get("FOLDFRAME_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "foldframe" / "fused"
    try:
        path.mkdir(parents=True, exist_ok=True)
        return path
    except OSError:
        fallback = Path(tempfile.gettempdir()) / "foldframe-fused"
        fallback.mkdir(parents=True, exist_ok=True)
        return fallback


def _module_fingerprint(module_name: str) -> str:
    module = sys.modules[module_name]
    try:
        return hashlib.sha256(inspect.getsource(module).encode()).hexdigest()
    except (OSError, TypeError):
        return module_name


def indent(text: str, spaces: int) -> str:
    """``text`` with every non-blank line indented by ``spaces``."""
    return "".join(" " * spaces + line if line.strip() else line for line in text.splitlines(True))


def _loops(body: str, args: str, name: str, rows: str, prelude: str) -> str:
    """Kernels running ``body`` (on element ``e``) over every element: ``serial_NAME`` in element
    order, ``parallel_NAME`` over the blocks of :func:`foldframe.core.fusion.vertex_blocks.element_blocks`;
    ``prelude`` (the terms' data tuples made from the arguments) runs once before the loop.

    The parallel loop calls ``block_NAME`` for each block rather than holding the body: inside a
    numba ``prange`` body, two names for one array (two terms' data holding the same rest
    lengths) were taken as distinct, and a term read a value another had just overwritten
    (found by tests/core/fusion/test_fused_pass.py); a plain function call keeps the serial semantics.
    """
    serial = (f"@njit(cache=True)\ndef serial_{name}({args}):\n{indent(prelude, 4)}"
              f"    for e in range({rows}.shape[0]):\n{indent(body, 8)}")
    block = (f"@njit(cache=True)\ndef block_{name}(lo, hi, order, {args}):\n{indent(prelude, 4)}"
             f"    for k in range(lo, hi):\n"
             f"        e = order[k]\n{indent(body, 8)}")
    parallel = (f"@njit(cache=True, parallel=True)\ndef parallel_{name}(block_start, order, {args}):\n"
                f"    n_blocks = block_start.shape[0] - 2\n"
                f"    for b in prange(n_blocks):\n"
                f"        block_{name}(block_start[b], block_start[b + 1], order, {args})\n"
                f"    block_{name}(block_start[n_blocks], block_start[n_blocks + 1], order, {args})\n")
    return "\n\n".join((serial, block, parallel))


def data_arguments(layout: list[list[int | bool]]) -> tuple[str, str]:
    """The kernels' data arguments ``u_0, u_1, ...`` (one per slot of ``layout``, which gives each
    term's data items their slots) and the prelude making each term's tuple ``data_k`` of them; a
    ``bool`` of the layout goes into its tuple as the literal ``True`` or ``False``.

    A pass takes the items of its terms' data tuples one by one, an array that several terms hold
    once: the compiler then knows that a rest length one term stores is the one the next term
    loads, and passes the value on in a register instead of through memory (measured: the paper
    pass's plasticity-then-growth order 0.96 -> 0.79 ms at 10k vertices, docs/speed.md, "The
    paper yardstick")."""
    def item(slot: int | bool) -> str:
        return repr(slot) if type(slot) is bool else f"u_{slot}"

    n_slots = 1 + max((slot for row in layout for slot in row if type(slot) is not bool), default=-1)
    args = ", ".join(f"u_{slot}" for slot in range(n_slots))
    prelude = "".join(f"data_{k} = ({''.join(f'{item(slot)}, ' for slot in row).rstrip(' ')})\n"
                      for k, row in enumerate(layout))
    return args, prelude


def module_source(kind_imports: str, imports: list[str], rows: str, args: str, bodies: dict[str, str],
                  layout: list[list[int | bool]]) -> str:
    """The module of one pass from the body of each of its :data:`KERNELS` (``bodies``; a kernel
    without a body is left out); ``rows`` names the argument holding the elements' vertices,
    ``args`` the arguments before the terms' data, ``layout`` the slots of the terms' data items
    (:func:`data_arguments`; :func:`foldframe.core.fusion.terms.data_layout`)."""
    data_args, prelude = data_arguments(layout)
    args = f"{args}, {data_args}" if data_args else args
    parts = ["# Generated by foldframe.core.fusion: one pass over an element set. Do not edit.",
             "import math\nfrom numba import njit, prange" + (f"\n{kind_imports}" if kind_imports else ""),
             "\n".join(imports)]
    parts += [_loops(bodies[name], args, name, rows, prelude) for name in KERNELS if name in bodies]
    return "\n\n\n".join(parts) + "\n"


def kernel_bodies(force_body, update_body, updates: list[str]) -> dict[str, str]:
    """Each kernel's body from a kind's ``force_body(update_lines)`` (None when its terms have no
    force) and ``update_body(update_lines)``, given the update calls in term order."""
    bodies = {}
    if force_body is not None:
        bodies["force"] = force_body([])
    for name, sequence in (("forward", updates), ("reverse", updates[::-1])):
        if updates:
            bodies[name] = update_body(sequence)
            if force_body is not None:
                bodies[name + "_force"] = force_body(sequence)
    return bodies


def load_pass_module(source: str, modules: list[str]) -> ModuleType:
    """Write ``source`` to the cache folder (once; named by its hash and the terms' modules') and import it."""
    key = hashlib.sha256(
        "\n".join([f"v{TEMPLATE_VERSION}", source, *(_module_fingerprint(m) for m in sorted(set(modules)))]).encode()
    ).hexdigest()[:20]
    name = f"foldframe_fused_{key}"
    if name in sys.modules:
        return sys.modules[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as handle:
            handle.write(source)
        os.replace(tmp, path)  # atomic: sweep workers may write the same file at once
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
