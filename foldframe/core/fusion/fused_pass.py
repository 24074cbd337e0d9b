"""`FusedPass`: the numba pass over one element set that runs every element term acting on it.

The pass's module is generated when the simulation is built, from the terms' functions and the
code of the set's kind (:mod:`foldframe.core.fusion.kinds`), and loaded through the cache of
:mod:`foldframe.core.fusion.generated_module`.  A pass runs its serial kernel below
:data:`PARALLEL_MIN_ELEMENTS` elements or on one thread, else its parallel one over blocks of
elements with disjoint vertices (:mod:`foldframe.core.fusion.vertex_blocks`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np

from foldframe.core import threads as _threads  # noqa: F401  (sets GOMP_SPINCOUNT before numba starts its threads)
from foldframe.core.fusion.generated_module import KERNELS, load_pass_module
from foldframe.core.fusion.kinds import ELEMENT_KINDS
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementTerm, data_layout
from foldframe.core.fusion.vertex_blocks import element_blocks

if TYPE_CHECKING:
    from foldframe.core.state import State

PARALLEL_MIN_ELEMENTS = 40_000
"""Below this many elements the serial kernel runs: at 10k vertices (30,720 elements per set) two
threads gained little on a quiet machine and lost heavily on a busy one (docs/architecture.md)."""


class FusedPass:
    """One pass over the element set ``elements`` running ``terms`` (owners' names in ``owners``).

    ``elements`` is a key of :data:`ELEMENT_SETS`, or ``"edges+hinges"``: the joint pass over
    edge ``e`` and its hinge in one loop, each with its own terms
    (:func:`~foldframe.core.fusion.kinds.pair_pass_source`;
    :class:`~foldframe.core.fusion.passes.Fusion` decides when they may share a loop).  Call
    :meth:`run` with the state: it adds the terms' forces into ``state.force`` (``do_force``) and
    applies their rest-state updates first (``do_update``; ``forward``: in term order, else reversed).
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
        self._kind = ELEMENT_KINDS[kinds.pop()]
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.has_update = any(t.update is not None for t in terms)
        self.has_force = any(t.force is not None for t in terms)
        self._data = [term.data for term in terms]
        self._load()
        self._sets = [ELEMENT_SETS[lane] for lane in self.lanes]
        self._surface = None
        self._rows: list[np.ndarray] = []
        self._vertices: np.ndarray | None = None

    def _load(self) -> None:
        """Generate (or load) the pass's module for the terms' data as it is now (:func:`data_layout`)."""
        terms, kind = self.terms, self._kind
        modules = [fn.__module__ for t in terms for fn in (t.force, t.update) if fn is not None]
        self._layout = data_layout(terms)
        self.source = kind.source(terms)
        self._module = load_pass_module(self.source, modules + list(kind.modules))
        kernels = [k for k in KERNELS if hasattr(self._module, "serial_" + k)]
        self._serial = {k: getattr(self._module, "serial_" + k) for k in kernels}
        self._parallel = {k: getattr(self._module, "parallel_" + k) for k in kernels}
        first: dict[int, tuple[int, int]] = {}
        self._shared: list[tuple[int, int, int, int]] = []  # (term, item) holding the object of (term, item)
        self._literals: list[tuple[int, int, bool]] = []  # (term, item) written into the pass as this bool
        for k, row in enumerate(self._layout):
            for m, slot in enumerate(row):
                if type(slot) is bool:
                    self._literals.append((k, m, slot))
                elif slot in first:
                    self._shared.append((k, m, *first[slot]))
                else:
                    first[slot] = (k, m)
        self._firsts = [first[slot] for slot in range(len(first))]
        self._lengths = [len(row) for row in self._layout]

    def _data_items(self) -> list:
        """The terms' data items for this call, one per slot of the kernels' arguments; the module is
        made again if a term's data no longer has the layout it was made for (a term gave another
        array, another bool than the one written into the pass, or a tuple of another length)."""
        datas = [data() for data in self._data]
        if list(map(len, datas)) != self._lengths or any(datas[k][m] is not value for k, m, value in self._literals) \
                or any(datas[k][m] is not datas[k0][m0] for k, m, k0, m0 in self._shared):
            self._load()
        return [datas[k][m] for k, m in self._firsts]

    min_parallel_elements = PARALLEL_MIN_ELEMENTS
    """Below this many elements the serial kernel runs whatever numba's thread count (0: never)."""

    def threads(self, n_elements: int) -> int:
        """The threads the pass uses now: numba's count, or 1 below :attr:`min_parallel_elements`."""
        if n_elements < self.min_parallel_elements:  # asking numba first costs a lock, each call
            return 1
        n = numba.get_num_threads()
        return n if n > 1 else 1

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
            self._rows = [element_set.elements(state) for element_set in self._sets]
            self._vertices = self._rows[0] if len(self._rows) == 1 else np.hstack(self._rows)
        args = (state.position, state.velocity, *self._rows, state.force, *self._data_items())
        n_threads = self.threads(self._vertices.shape[0])  # element indices, however many lanes
        if n_threads == 1:
            self._serial[kernel](*args)
            return
        blocks = self._blocks.get(n_threads)
        if blocks is None:  # an element of a joint pass is in a block when all its vertices are
            blocks = self._blocks[n_threads] = element_blocks(state.position, self._vertices, n_threads)
        self._parallel[kernel](*blocks, *args)
