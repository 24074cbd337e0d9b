"""`Fusion`: the fused passes of one simulation, and which force plugins they stand in for.

Built once from the force plugins (after their setup): every plugin whose
:meth:`~foldframe.core.plugin_api.Force.element_terms` returns terms joins; its terms are grouped
by element set, in spec order, one :class:`~foldframe.core.fusion.fused_pass.FusedPass` per set
(the edges and hinges in one joint pass when :func:`may_share_a_loop` allows it).  For a joined
plugin the core no longer calls ``add_force`` (its terms carry its whole force) and calls
``fused_update`` instead of ``update`` (its terms carry the per-element part of the update).
A plugin that must stay out (:class:`Fusion`) says so in a :class:`~foldframe.errors.FusionWarning`.
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from foldframe.core.fusion.fused_pass import FusedPass
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementTerm, TermForce, data_arrays, written_by_updates
from foldframe.errors import FusionWarning

if TYPE_CHECKING:
    from foldframe.core.state import State


def force_terms(force: "TermForce", state: "State") -> list[ElementTerm]:
    """``force.element_terms(state)``, checked, asked once per state (kept on the force): the fused
    passes of a simulation and the force's own pass (:mod:`foldframe.core.fusion.standalone`) run
    the same terms, whose data may hold arrays the plugin made when it returned them."""
    cached = force.__dict__.get("_foldframe_terms")
    if cached is None or cached[0] is not state:
        terms = list(force.element_terms(state) or ())
        for term in terms:
            term.check(force.name)
        cached = force._foldframe_terms = (state, terms)
    return cached[1]


def may_share_a_loop(first: Sequence[ElementTerm], second: Sequence[ElementTerm]) -> bool:
    """Whether the terms on two pair sets of one length (edges and hinges) may run in one loop,
    element ``e`` of the first set, then element ``e`` of the second, instead of one pass after the
    other: when no array that one set's updates may write is in the other set's data (the arrays of
    each term's data tuple, compared with ``np.may_share_memory``).  The values every term sees are
    then those of the two passes; only the order of the force sums differs."""
    def read(terms):
        return [a for t in terms for a in data_arrays(t)]

    return not any(np.may_share_memory(a, b) for a in written_by_updates(first) for b in read(second)) and \
        not any(np.may_share_memory(a, b) for a in written_by_updates(second) for b in read(first))


def _shared_in_passes(name: str, state: "State", written: list[np.ndarray]) -> bool:
    """Whether variable ``name`` is written inside the passes (an update term's data holds it); a
    name the state does not know counts as written there (the safe answer)."""
    try:
        array = state.get(name)
    except AttributeError:
        return True
    return not isinstance(array, np.ndarray) or any(np.may_share_memory(array, a) for a in written)


def _leave_conflicts(forces: Sequence["TermForce"], plugins: Sequence[object], terms_of: dict[int, list],
                     state: "State") -> None:
    """Drop from ``terms_of`` every force whose terms' updates write a rest-state variable that a
    plugin outside the passes also writes, with a :class:`FusionWarning` naming both and the
    variable; repeated, since a force that leaves may put another in conflict.  A variable both
    write only outside the passes (in ``fused_update`` and the other's ``update``, which keep the
    spec's order) is no conflict: regional growth's rates beside logistic growth."""
    changed = True
    while changed:
        changed = False
        for force in forces:
            if id(force) not in terms_of:
                continue
            in_passes = written_by_updates(terms_of[id(force)])
            written = set(force.writes) - {"force"}
            for other in plugins:
                if other is force or id(other) in terms_of:
                    continue
                shared = sorted(name for name in written & set(getattr(other, "writes", ()))
                                if _shared_in_passes(name, state, in_passes))
                if shared:
                    del terms_of[id(force)]
                    changed = True
                    warnings.warn(f"{force.name} runs on its own, not in the fused passes: {other.name}, which "
                                  f"runs on its own, also writes {shared[0]} (their updates must keep the "
                                  "spec's order)", FusionWarning, stacklevel=4)
                    break


class Fusion:
    """The fused passes over ``forces``' element terms (none when ``enabled`` is False).

    ``others`` are the run's other plugins (constraints).  A force with terms stays out of the
    passes, with a :class:`~foldframe.errors.FusionWarning`, when a plugin outside them writes a
    rest-state variable it writes (besides the force): its updates run inside the next pass,
    after every plugin's own update, and so would no longer alternate their order with that
    plugin's (docs/architecture.md, "Fused passes").  It then runs its own pass.
    """

    def __init__(self, forces: Sequence["TermForce"], state: "State", enabled: bool = True,
                 others: Sequence[object] = ()) -> None:
        terms_of = {}
        for force in forces if enabled else ():
            terms = force_terms(force, state)
            if terms:
                terms_of[id(force)] = terms
        _leave_conflicts(forces, [*forces, *others], terms_of, state)
        grouped: dict[str, tuple[list[ElementTerm], list[str]]] = {}
        self.members: list["TermForce"] = [force for force in forces if id(force) in terms_of]
        for force in self.members:
            for term in terms_of[id(force)]:
                group = grouped.setdefault(term.elements, ([], []))
                group[0].append(term)
                group[1].append(force.name)
        names = [name for name in ELEMENT_SETS if name in grouped]
        if "edges" in grouped and "hinges" in grouped and may_share_a_loop(grouped["edges"][0], grouped["hinges"][0]):
            edges, hinges = grouped.pop("edges"), grouped.pop("hinges")
            grouped["edges+hinges"] = (edges[0] + hinges[0], edges[1] + hinges[1])
            names = ["edges+hinges", *(name for name in names if name not in ("edges", "hinges"))]
        self.passes = [FusedPass(name, *grouped[name]) for name in names]

    def __contains__(self, plugin: object) -> bool:
        return any(plugin is member for member in self.members)

    def run(self, state: "State", do_update: bool, forward: bool, do_force: bool) -> None:
        """Every pass: rest-state updates first (``do_update``, in spec order when ``forward``),
        then forces added into ``state.force`` (``do_force``)."""
        for fused in self.passes:
            fused.run(state, do_update, forward, do_force)
