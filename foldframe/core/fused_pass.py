"""`FusedPass`: the numba pass over one element set that runs every element term acting on it.

The pass's source is generated when the simulation is built, from the terms' functions
(:mod:`foldframe.core.element_terms`), and compiled by numba like any kernel.  numba composes
functions only when they are known at compile time, and its on-disk cache needs a source file:
so the generated module is written once to a cache folder (``FOLDFRAME_CACHE_DIR``, default
``~/.cache/foldframe/fused``), named by a hash of the template and of the terms' modules' source,
and imported from there (``@njit(cache=True)``: later runs load the machine code).  This is
written here rather than taken from a library: numba has no composition of a variable list of
jitted functions (first-class function objects are called through pointers and not inlined).

Each pass has a serial kernel (elements in index order) and a parallel one (numba ``prange``
over blocks of elements whose vertices are disjoint, then the few elements between blocks
serially: :mod:`foldframe.core.partition`).  Both are deterministic; they differ from each other
only in the order of the sums.
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numba
import numpy as np

from foldframe.core import threads as _threads  # noqa: F401  (sets GOMP_SPINCOUNT before numba starts its threads)
from foldframe.core.element_terms import ELEMENT_SETS, ElementTerm
from foldframe.core.partition import element_blocks

if TYPE_CHECKING:
    from foldframe.core.state import State

TEMPLATE_VERSION = 9
PARALLEL_MIN_ELEMENTS = 40_000
"""Below this many elements the serial kernel runs. At 10k vertices (30,720 elements per set) the two
threads gained 0-16% on a quiet machine, and lost heavily on a busy one (docs/architecture.md)."""

_PAIR_GEOMETRY = """\
i = pairs[e, 0]
j = pairs[e, 1]
dx = x[i, 0] - x[j, 0]
dy = x[i, 1] - x[j, 1]
dz = x[i, 2] - x[j, 2]
d = math.sqrt(dx * dx + dy * dy + dz * dz)
"""

_PAIR_FORCE = """\
if d > 0.0:
    inv = 1.0 / d
    rate = ((v[i, 0] - v[j, 0]) * dx + (v[i, 1] - v[j, 1]) * dy + (v[i, 2] - v[j, 2]) * dz) * inv
    q = 0.0
{forces}
    s = q * inv
    f[i, 0] += s * dx
    f[i, 1] += s * dy
    f[i, 2] += s * dz
    f[j, 0] -= s * dx
    f[j, 1] -= s * dy
    f[j, 2] -= s * dz
"""

# The dihedral kind: the angle and its gradient from foldframe.geometry.hinge_kernels (inlined)
_DIHEDRAL_ROWS = """\
q0 = quads[e, 0]
q1 = quads[e, 1]
q2 = quads[e, 2]
q3 = quads[e, 3]
"""

_DIHEDRAL_ANGLE = """\
theta = hinge_angle(x, q0, q1, q2, q3)
if not math.isnan(theta):
{updates}
"""

_DIHEDRAL_FORCE = """\
theta, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb = hinge_angle_and_tip_gradients(x, q0, q1, q2, q3)
if not math.isnan(theta):
{updates}
    rate = hinge_rate(v, q0, q1, q2, q3, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
    q = 0.0
{forces}
    add_hinge_force(f, q0, q1, q2, q3, q, g2x, g2y, g2z, g3x, g3y, g3z, sa, sb)
"""

_DIHEDRAL_IMPORTS = ("from foldframe.geometry.hinge_kernels import add_hinge_force, hinge_angle, "
                     "hinge_angle_and_tip_gradients, hinge_rate")

_FACE_GEOMETRY = """\
c0 = faces[e, 0]
c1 = faces[e, 1]
c2 = faces[e, 2]
u0 = x[c1, 0] - x[c0, 0]
u1 = x[c1, 1] - x[c0, 1]
u2 = x[c1, 2] - x[c0, 2]
w0 = x[c2, 0] - x[c0, 0]
w1 = x[c2, 1] - x[c0, 1]
w2 = x[c2, 2] - x[c0, 2]
"""

_FACE_FORCE = """\
qu0 = qu1 = qu2 = qw0 = qw1 = qw2 = 0.0
{forces}
f[c1, 0] += qu0
f[c1, 1] += qu1
f[c1, 2] += qu2
f[c2, 0] += qw0
f[c2, 1] += qw1
f[c2, 2] += qw2
f[c0, 0] -= qu0 + qw0
f[c0, 1] -= qu1 + qw1
f[c0, 2] -= qu2 + qw2
"""

_FACE_TERM_FORCE = """\
t0, t1, t2, t3, t4, t5 = force_{k}(e, c0, c1, c2, u0, u1, u2, w0, w1, w2, data_{k})
qu0 += t0
qu1 += t1
qu2 += t2
qw0 += t3
qw1 += t4
qw2 += t5"""

KIND_MODULES = {"pair": [], "dihedral": ["foldframe.geometry.hinge_kernels"], "face": []}
"""Modules whose inlined functions a kind's generated pass uses (their source is in the cache key)."""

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


def _indent(text: str, spaces: int) -> str:
    return "".join(" " * spaces + line if line.strip() else line for line in text.splitlines(True))


def _loops(body: str, args: str, name: str, rows: str = "pairs") -> str:
    """Kernels running ``body`` (on element ``e``) over every element: ``serial_NAME`` in element
    order, ``parallel_NAME`` over the blocks of :func:`foldframe.core.partition.element_blocks`.

    The parallel loop calls ``block_NAME`` for each block rather than holding the body: inside a
    numba ``prange`` body, two names for one array (two terms' data holding the same rest
    lengths) were taken as distinct, and a term read a value another had just overwritten
    (found by tests/core/test_fused_pass.py); a plain function call keeps the serial semantics.
    """
    serial = (f"@njit(cache=True)\ndef serial_{name}({args}):\n"
              f"    for e in range({rows}.shape[0]):\n{_indent(body, 8)}")
    block = (f"@njit(cache=True)\ndef block_{name}(lo, hi, order, {args}):\n"
             f"    for k in range(lo, hi):\n"
             f"        e = order[k]\n{_indent(body, 8)}")
    parallel = (f"@njit(cache=True, parallel=True)\ndef parallel_{name}(block_start, order, {args}):\n"
                f"    n_blocks = block_start.shape[0] - 2\n"
                f"    for b in prange(n_blocks):\n"
                f"        block_{name}(block_start[b], block_start[b + 1], order, {args})\n"
                f"    block_{name}(block_start[n_blocks], block_start[n_blocks + 1], order, {args})\n")
    return "\n\n".join((serial, block, parallel))


def _term_imports(terms: list[ElementTerm]) -> tuple[list[str], list[int], list[int]]:
    """The import lines of the terms' functions, and which terms have a force and an update."""
    imports, with_force, with_update = [], [], []
    for k, term in enumerate(terms):
        if term.force is not None:
            imports.append(f"from {term.force.__module__} import {term.force.__name__} as force_{k}")
            with_force.append(k)
        if term.update is not None:
            imports.append(f"from {term.update.__module__} import {term.update.__name__} as update_{k}")
            with_update.append(k)
    return imports, with_force, with_update


KERNELS = ("force", "forward", "reverse", "forward_force", "reverse_force")
"""A pass module's kernels, each serial and parallel: ``force`` (the forces), ``forward`` and
``reverse`` (the updates in term order or reversed) and ``forward_force``, ``reverse_force`` (the
updates, then the forces).  Separate kernels, not flags: a branch inside the element loop, even on
a constant, cost as much as the spring itself (measured); numba compiles only those called."""


def _kernels(kind_imports: str, imports: list[str], rows: str, args: str, bodies: dict[str, str]) -> str:
    """The module of one pass from the body of each of its :data:`KERNELS` (``bodies``; a kernel
    without a body is left out)."""
    parts = ["# Generated by foldframe.core.fused_pass: one pass over an element set. Do not edit.",
             "import math\nfrom numba import njit, prange" + (f"\n{kind_imports}" if kind_imports else ""),
             "\n".join(imports)]
    parts += [_loops(bodies[name], args, name, rows) for name in KERNELS if name in bodies]
    return "\n\n\n".join(parts) + "\n"


def _bodies(force_body, update_body, updates: list[str]) -> dict[str, str]:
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


def pair_lanes(terms: list[ElementTerm]) -> list[list[int]]:
    """The indices of ``terms`` on each pair set they name, in :data:`ELEMENT_SETS` order (a
    *lane* each: one for a pass over one set, two for the joint pass over edges and hinges)."""
    return [[k for k, t in enumerate(terms) if t.elements == name] for name in ELEMENT_SETS
            if any(t.elements == name for t in terms)]


def pair_pass_source(terms: list[ElementTerm]) -> str:
    """The generated module's source for the pair sets these terms name (in order): per element
    index ``e`` and per lane (:func:`pair_lanes`), the pair's vector and length once, its updates,
    then its terms' forces summed and scattered once.  One lane reads its rows as ``pairs``; the
    joint pass over edges and hinges reads ``pairs_0`` (edge ``e``) and ``pairs_1`` (its hinge), so
    that one loop visits the four vertices of an edge's two faces together.  Kernels as
    :func:`_kernels` makes them; a lane takes part in those of its terms' roles (a lane of updates
    only is not in ``force``)."""
    imports, with_force, with_update = _term_imports(terms)
    lanes = pair_lanes(terms)
    rows = ["pairs"] if len(lanes) == 1 else [f"pairs_{n}" for n in range(len(lanes))]
    args = "x, v, " + ", ".join(rows) + ", f" + "".join(f", data_{k}" for k in range(len(terms)))
    any_force, any_update = bool(with_force), bool(with_update)
    bodies: dict[str, str] = {}
    for lane, pairs in zip(lanes, rows):
        geometry = _PAIR_GEOMETRY.replace("pairs[", pairs + "[")
        updates = [f"update_{k}(e, i, j, d, data_{k})\n" for k in lane if k in with_update]
        forces = [f"    q += force_{k}(e, i, j, d, rate, data_{k})" for k in lane if k in with_force]
        force = _PAIR_FORCE.format(forces="\n".join(forces)) if forces else ""
        parts = {"force": [force] if any_force else None,
                 "forward": updates if any_update else None,
                 "reverse": updates[::-1] if any_update else None,
                 "forward_force": [*updates, force] if any_update and any_force else None,
                 "reverse_force": [*updates[::-1], force] if any_update and any_force else None}
        for name, lines in parts.items():
            if lines is not None:
                body = "".join(lines)
                bodies[name] = bodies.get(name, "") + (geometry + body if body else "")
    return _kernels("", imports, rows[0], args, bodies)


def dihedral_pass_source(terms: list[ElementTerm]) -> str:
    """The generated module's source for the dihedral set (:mod:`foldframe.core.element_terms`):
    each hinge's angle and gradient computed once, its updates, then its terms' generalized forces
    summed and scattered along the gradient once.  Kernels as :func:`_kernels` makes them."""
    imports, with_force, with_update = _term_imports(terms)
    args = "x, v, quads, f" + "".join(f", data_{k}" for k in range(len(terms)))
    updates = [f"update_{k}(e, q0, q1, q2, q3, theta, data_{k})" for k in with_update]
    forces = "\n".join(f"    q += force_{k}(e, q0, q1, q2, q3, theta, rate, data_{k})" for k in with_force)

    def force_body(sequence: list[str]) -> str:
        lines = "\n".join("    " + line for line in sequence) if sequence else ""
        body = _DIHEDRAL_FORCE.format(updates=lines, forces=forces)
        return _DIHEDRAL_ROWS + body.replace("\n\n", "\n")

    def update_body(sequence: list[str]) -> str:
        return _DIHEDRAL_ROWS + _DIHEDRAL_ANGLE.format(updates="\n".join("    " + line for line in sequence))

    return _kernels(_DIHEDRAL_IMPORTS, imports, "quads", args,
                    _bodies(force_body if with_force else None, update_body, updates))


def face_pass_source(terms: list[ElementTerm]) -> str:
    """The generated module's source for the face set: each face's edge vectors once, its updates,
    then its terms' forces on the two edge vectors summed and scattered to the corners once."""
    imports, with_force, with_update = _term_imports(terms)
    args = "x, v, faces, f" + "".join(f", data_{k}" for k in range(len(terms)))
    updates = [f"update_{k}(e, c0, c1, c2, u0, u1, u2, w0, w1, w2, data_{k})" for k in with_update]
    forces = "\n".join(_FACE_TERM_FORCE.format(k=k) for k in with_force)

    def force_body(sequence: list[str]) -> str:
        return _FACE_GEOMETRY + "".join(line + "\n" for line in sequence) + _FACE_FORCE.format(forces=forces)

    def update_body(sequence: list[str]) -> str:
        return _FACE_GEOMETRY + "".join(line + "\n" for line in sequence)

    return _kernels("", imports, "faces", args, _bodies(force_body if with_force else None, update_body, updates))


PASS_SOURCES = {"pair": pair_pass_source, "dihedral": dihedral_pass_source, "face": face_pass_source}
"""The source generator of each element kind."""


def load_pass_module(source: str, modules: list[str]):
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


class FusedPass:
    """One pass over the element set ``elements`` running ``terms`` (owners' names in ``owners``).

    ``elements`` is a key of :data:`ELEMENT_SETS`, or ``"edges+hinges"``: the joint pass over
    edge ``e`` and its hinge in one loop, each with its own terms (:func:`pair_pass_source`;
    :class:`~foldframe.core.fusion.Fusion` decides when they may share a loop).  Call :meth:`run`
    with the state: it adds the terms' forces into ``state.force`` (``do_force``) and applies
    their rest-state updates first (``do_update``; ``forward``: in term order, else reversed).
    """

    def __init__(self, elements: str, terms: list[ElementTerm], owners: list[str]) -> None:
        self.elements = elements
        self.terms = terms
        self.owners = owners
        self.lanes = elements.split("+")
        kinds = {ELEMENT_SETS[lane].kind for lane in self.lanes}
        if len(self.lanes) > 1 and kinds != {"pair"}:
            raise ValueError(f"a joint pass runs pair sets only, not {elements!r}")
        self.name = "+".join(
            f"{lane}[{'+'.join(dict.fromkeys(o for t, o in zip(terms, owners) if t.elements == lane))}]"
            for lane in self.lanes)
        kind = kinds.pop()
        modules = [fn.__module__ for t in terms for fn in (t.force, t.update) if fn is not None]
        modules += KIND_MODULES[kind]
        self.source = PASS_SOURCES[kind](terms)
        self._module = load_pass_module(self.source, modules)
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.has_update = any(t.update is not None for t in terms)
        self.has_force = any(t.force is not None for t in terms)
        kernels = [k for k in KERNELS if hasattr(self._module, "serial_" + k)]
        self._serial = {k: getattr(self._module, "serial_" + k) for k in kernels}
        self._parallel = {k: getattr(self._module, "parallel_" + k) for k in kernels}
        self._data = [term.data for term in terms]
        self._connectivity = [ELEMENT_SETS[lane].elements for lane in self.lanes]
        self._surface = None
        self._rows: list[np.ndarray] = []
        self._vertices: np.ndarray | None = None

    min_parallel_elements = PARALLEL_MIN_ELEMENTS
    """Below this many elements the serial kernel runs whatever numba's thread count (0: never)."""

    def threads(self, n_elements: int) -> int:
        """The threads the pass uses now: numba's count, or 1 below :attr:`min_parallel_elements`."""
        n = numba.get_num_threads()
        return n if n > 1 and n_elements >= self.min_parallel_elements else 1

    def run(self, state: "State", do_update: bool, forward: bool, do_force: bool) -> None:
        do_force = do_force and self.has_force
        do_update = do_update and self.has_update
        if not (do_update or do_force):
            return
        if do_update:
            kernel = ("forward" if forward else "reverse") + ("_force" if do_force else "")
        else:
            kernel = "force"
        if state.surface is not self._surface:  # the rows are made once per surface (dihedrals: computed)
            self._surface, self._blocks = state.surface, {}
            self._rows = [connectivity(state.surface) for connectivity in self._connectivity]
            self._vertices = self._rows[0] if len(self._rows) == 1 else np.hstack(self._rows)
        args = (state.position, state.velocity, *self._rows, state.force, *[data() for data in self._data])
        n_threads = self.threads(self._vertices.shape[0])  # element indices, however many lanes
        if n_threads == 1:
            self._serial[kernel](*args)
            return
        blocks = self._blocks.get(n_threads)
        if blocks is None:  # an element of a joint pass is in a block when all its vertices are
            blocks = self._blocks[n_threads] = element_blocks(state.position, self._vertices, n_threads)
        self._parallel[kernel](*blocks, *args)
