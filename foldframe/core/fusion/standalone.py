"""A force's own ``add_force`` and ``update``, made from its element terms.

A force that declares element terms is written once, as those terms.  Called by itself (in a
test, by the stability bound's finite differences, in a simulation built with ``fuse = False``,
or when it has to stay out of the fused passes) it runs them in a pass whose one member it is
(:class:`~foldframe.core.fusion.passes.Fusion` of that force alone, built on first use and kept
on the force): :func:`add_own_force` is that pass's forces, :func:`update_own` the plugin's
``fused_update`` then that pass's updates: what the simulation's passes do with it among others.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from foldframe.core.fusion.passes import Fusion, force_terms
from foldframe.core.fusion.terms import TermForce

if TYPE_CHECKING:
    from foldframe.core.state import State


def own_pass(force: "TermForce", state: "State") -> Fusion | None:
    """The passes of ``force``'s terms alone on ``state`` (made once per state); None without terms."""
    cached = force.__dict__.get("_foldframe_own_pass")
    if cached is None or cached[0] is not state:
        fusion = Fusion([force], state) if force_terms(force, state) else None
        cached = force._foldframe_own_pass = (state, fusion)
    return cached[1]


def add_own_force(force: "TermForce", state: "State") -> None:
    """Add ``force``'s force into ``state.force`` through its own pass."""
    fusion = own_pass(force, state)
    if fusion is None:
        raise NotImplementedError(f"force plugin '{force.name}' has neither an add_force method nor element terms")
    fusion.run(state, False, True, True)


def update_own(force: "TermForce", state: "State", dt: float) -> None:
    """``force``'s whole rest-state update by ``dt``: its ``fused_update``, then its terms' updates
    in their order (nothing for a force without terms)."""
    fusion = own_pass(force, state)
    if fusion is None:
        return
    force.fused_update(state, dt)
    fusion.run(state, True, True, False)
