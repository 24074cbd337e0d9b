"""`Fusion`: the fused passes of one simulation, and which force plugins they stand in for.

Built once from the force plugins (after their setup): every plugin whose
:meth:`~foldframe.core.plugin_api.Force.element_terms` returns terms joins; its terms are grouped
by element set, in spec order, one :class:`~foldframe.core.fused_pass.FusedPass` per set.  For
a joined plugin the core no longer calls ``add_force`` (its terms carry its whole force) and
calls ``fused_update`` instead of ``update`` (its terms carry the per-element part of the update).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from foldframe.core.element_terms import ELEMENT_SETS, ElementTerm
from foldframe.core.fused_pass import FusedPass

if TYPE_CHECKING:
    from foldframe.core.plugin_api import Force
    from foldframe.core.state import State


class Fusion:
    """The fused passes over ``forces``' element terms (none when ``enabled`` is False).

    ``others`` are the run's other plugins (constraints).  A force with terms stays out of the
    passes when a plugin outside them writes a rest-state variable it writes (besides the force):
    its updates run inside the next pass, after every plugin's own update, and so would no longer
    alternate their order with that plugin's (docs/architecture.md, "Fused passes").
    """

    def __init__(self, forces: Sequence["Force"], state: "State", enabled: bool = True,
                 others: Sequence[object] = ()) -> None:
        terms_of = {}
        for force in forces if enabled else ():
            terms = list(force.element_terms(state) or ())
            for term in terms:
                term.check(force.name)
            if terms:
                terms_of[id(force)] = terms
        plugins = [*forces, *others]
        changed = True
        while changed:  # leaving the passes may put another plugin in conflict: repeat until none
            changed = False
            for force in forces:
                if id(force) not in terms_of:
                    continue
                written = set(force.writes) - {"force"}
                if any(id(other) not in terms_of and written & set(getattr(other, "writes", ()))
                       for other in plugins if other is not force):
                    del terms_of[id(force)]
                    changed = True
        grouped: dict[str, tuple[list[ElementTerm], list[str]]] = {}
        self.members: list["Force"] = [force for force in forces if id(force) in terms_of]
        for force in self.members:
            for term in terms_of[id(force)]:
                group = grouped.setdefault(term.elements, ([], []))
                group[0].append(term)
                group[1].append(force.name)
        self.passes = [FusedPass(name, *grouped[name]) for name in ELEMENT_SETS if name in grouped]

    def __contains__(self, plugin: object) -> bool:
        return any(plugin is member for member in self.members)

    def run(self, state: "State", do_update: bool, forward: bool, do_force: bool) -> None:
        """Every pass: rest-state updates first (``do_update``, in spec order when ``forward``),
        then forces added into ``state.force`` (``do_force``)."""
        for fused in self.passes:
            fused.run(state, do_update, forward, do_force)
