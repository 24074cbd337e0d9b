"""Element terms: a force as its per-element contribution to the fused pass over an element set.

A force plugin declares its physics once, as *element terms*
(:meth:`foldframe.core.plugin_api.Force.element_terms`).  The core composes every term acting on
the same element set into one numba pass (:mod:`foldframe.core.fusion.fused_pass`): each
element's geometry is computed once, every term reads it, the generalized forces are summed and
scattered once, and the rest-state updates of the step (plasticity, growth) run in the same pass,
just before the forces read them.  The same terms make the force's own ``add_force`` and
``update`` (a pass with that one force: :mod:`foldframe.core.fusion.standalone`), so a force is
never written twice.

Element sets (:data:`ELEMENT_SETS`) are of one *kind* (:mod:`foldframe.core.fusion.kinds`), which
fixes the generalized coordinate the terms see.  The ``"pair"`` kind: two vertices ``i, j``, the
coordinate is their distance ``d = |x_i - x_j|`` (mm) and its rate ``rate = (v_i - v_j) . u``
(mm/time), with ``u = (x_i - x_j) / d``.  A pair term's functions are module-level ``@njit``
functions::

    force(e, i, j, d, rate, data) -> float
        the generalized force Q = -dE/dd (for a dissipative term -dR/d(rate)), force units:
        the pass adds Q u to vertex i and -Q u to vertex j.  A spring: -k (d - r[e]);
        a dashpot: -c rate.  A pair of coincident vertices (d = 0) gets no force.
    update(e, i, j, d, data) -> None
        the element's rest-state update at this pass's positions (plasticity: move r[e]
        towards d), called before any force of the pass reads it, in the step's update order.

``e`` is the element's row in the set's connectivity array, ``data`` the tuple of arrays and
scalars :attr:`ElementTerm.data` returns (called once per pass, so it may carry constants of the
step, such as a plasticity fraction that depends on dt).  Either function may be None.

Pair sets: ``"edges"`` (``surface.edges``) and ``"hinges"`` (``surface.hinges``: the two
vertices opposite each edge, the paper's bending springs).

The ``"dihedral"`` kind (set ``"dihedrals"``, one per edge, rows ``(x0, x1, x2, x3)`` of
:func:`foldframe.geometry.hinge_kernels.oriented_hinges`, ``e`` the edge's index): the coordinate
is the signed dihedral angle ``theta`` (rad) and ``rate = dtheta/dt = grad theta . v``::

    force(e, q0, q1, q2, q3, theta, rate, data) -> float
        Q = -dE/dtheta (force*mm); the pass adds Q grad theta to the four vertices.
    update(e, q0, q1, q2, q3, theta, data) -> None

A hinge with a degenerate face (zero area or edge) is skipped by both.

The ``"face"`` kind (set ``"faces"``, ``surface.faces``, corners ``c0, c1, c2``): the coordinate
is the face's two edge vectors ``u = x_c1 - x_c0`` and ``w = x_c2 - x_c0`` (mm), from which a
term makes its strain against its own rest shape (it has no rate: elastic terms only)::

    force(e, c0, c1, c2, u0, u1, u2, w0, w1, w2, data) -> (Qu0, Qu1, Qu2, Qw0, Qw1, Qw2)
        Q_u = -dE/du, Q_w = -dE/dw (force); the pass adds Q_u to c1, Q_w to c2, -(Q_u + Q_w) to c0.
    update(e, c0, c1, c2, u0, u1, u2, w0, w1, w2, data) -> None

Declare a term ``@njit(cache=True, inline="always")`` when it is more than a line or two: a face
term's tuple went through memory when the pass called it rather than inlining it (measured:
docs/speed.md, "The fused passes").

Passes run in the order of :data:`ELEMENT_SETS` (edges, hinges, dihedrals, faces), each with its
updates before its forces: a term of a later set reads rest lengths that an earlier set's
update (growth on the edges) has already brought to the step's time.  The edge and hinge sets
share one loop (edge ``e``, then its hinge) when neither's updates write what the other reads
(:func:`foldframe.core.fusion.passes.may_share_a_loop`), which gives every term the same values.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from foldframe.errors import PluginError
from foldframe.geometry.hinge_kernels import oriented_hinges

if TYPE_CHECKING:
    from foldframe.core.state import State


def _dihedral_rows(state: "State") -> np.ndarray:
    surface = state.surface
    return oriented_hinges(surface.faces, surface.edge_faces, surface.hinges)


def _tet_rows(state: "State") -> np.ndarray:
    volume = state.scene.volume
    if volume is None:
        raise PluginError(f"element terms on 'tets' need a volumetric scene; scene '{state.scene.name}' is a "
                          "surface only (give [scene] mesh = \"FILE.mesh\" or a tetrahedralized scene)")
    return volume.tets


@dataclass(frozen=True)
class ElementSet:
    """A family of elements the core can run a fused pass over.

    name : the name terms use (``"edges"``)
    kind : the generalized coordinate's kind, a key of
        :data:`foldframe.core.fusion.kinds.ELEMENT_KINDS` (``"pair"``, ``"dihedral"``, ``"face"``)
    rows : the (n_elements, k) int64 vertex (node) indices of the elements of a state's scene (k the
        kind's number of vertices), made once per surface
    """

    name: str
    kind: str
    rows: Callable[["State"], np.ndarray]

    def elements(self, state: "State") -> np.ndarray:
        return self.rows(state)


ELEMENT_SETS: dict[str, ElementSet] = {
    "edges": ElementSet("edges", "pair", lambda state: state.surface.edges),
    "hinges": ElementSet("hinges", "pair", lambda state: state.surface.hinges),
    "dihedrals": ElementSet("dihedrals", "dihedral", _dihedral_rows),
    "faces": ElementSet("faces", "face", lambda state: state.surface.faces),
    "tets": ElementSet("tets", "tet", _tet_rows),
}
"""The element sets a term may name, in the order their passes run."""


@dataclass(frozen=True)
class ElementTerm:
    """One plugin's per-element contribution to the fused pass over ``elements``.

    elements : a key of :data:`ELEMENT_SETS`
    data : called once per pass, returns the tuple handed to ``force`` and ``update`` as their
        last argument (arrays, floats, bools; the same types on every call)
    force : ``@njit`` function, the generalized force (see the module docstring), or None
    update : ``@njit`` function, the rest-state update, or None
    """

    elements: str
    data: Callable[[], tuple]
    force: Any = None
    update: Any = None

    def check(self, who: str) -> None:
        """Raise :class:`PluginError` (one line naming ``who``) unless this term can be composed."""
        if self.elements not in ELEMENT_SETS:
            raise PluginError(f"{who}: element term on {self.elements!r}: expected one of {sorted(ELEMENT_SETS)}")
        if self.force is None and self.update is None:
            raise PluginError(f"{who}: element term on {self.elements!r} has neither a force nor an update")
        for role in ("force", "update"):
            fn = getattr(self, role)
            if fn is None:
                continue
            if not hasattr(fn, "py_func"):
                raise PluginError(f"{who}: the {role} of its term on {self.elements!r} is not a numba @njit function")
            module = __import__(fn.__module__, fromlist=[fn.__name__])
            if getattr(module, fn.__name__, None) is not fn:
                raise PluginError(f"{who}: the {role} of its term on {self.elements!r}, {fn.__name__}, must be a "
                                  f"module-level @njit function of {fn.__module__} (the core imports it by name)")


class TermForce(Protocol):
    """What the fusion machinery asks of a force (:class:`foldframe.core.plugin_api.Force` is one):
    its name, the variables it writes, its terms, and the part of its update they do not do.
    A protocol, so that the passes need not import the plugin contract that builds on them."""

    name: str
    writes: tuple[str, ...]

    def element_terms(self, state: "State") -> Sequence[ElementTerm]: ...

    def fused_update(self, state: "State", dt: float) -> None: ...


def data_arrays(term: ElementTerm) -> list[np.ndarray]:
    """The arrays in ``term``'s data tuple (what its functions may read or write)."""
    return [item for item in term.data() if isinstance(item, np.ndarray)]


def written_by_updates(terms: Sequence[ElementTerm]) -> list[np.ndarray]:
    """The arrays the terms' updates may write: every array in the data of a term with an update."""
    return [a for t in terms if t.update is not None for a in data_arrays(t)]


def data_layout(terms: Sequence[ElementTerm]) -> list[list[int | bool]]:
    """Per term, the argument slot of each item of its data tuple (as :meth:`ElementTerm.data`
    returns it now): an array that is the same object as an earlier term's item shares its slot,
    every other item has a slot of its own (:func:`foldframe.core.fusion.generated_module.data_arguments`),
    but for a Python ``bool``, which stands in the layout as itself: the pass is written with it as
    a literal, so the compiler drops the code it switches off (a spring's ``average`` read as an
    argument cost 3-5% of the paper pass, docs/speed.md), and is made again if it changes."""
    slots: list[object] = []
    layout: list[list[int | bool]] = []
    for term in terms:
        row: list[int | bool] = []
        for item in term.data():
            if type(item) is bool:
                row.append(item)
                continue
            slot = next((n for n, other in enumerate(slots) if other is item), None) \
                if isinstance(item, np.ndarray) else None
            if slot is None:
                slots.append(item)
                slot = len(slots) - 1
            row.append(slot)
        layout.append(row)
    return layout
