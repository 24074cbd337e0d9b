"""The stages of a step, named once: the simulation runs them, integrators declare their order,
observers hear them, and the docs describe them from here.

A step of model time ``dt`` is the integrator's :meth:`~foldframe.core.integrator_api.Integrator.step`
plus, for integrators that leave it to the core, one rest-state update after it.  Within it the
plugins are called in four kinds of stage:

``constrain``
    every constraint, in spec order: ``restrict(state, x_old, x_new)`` on a proposed move;
``forces``
    the core zeroes ``state.force``, then every force, in spec order: ``add_force(state)``;
``rest-update``
    every plugin, forces then constraints: ``update(state, dt)`` (growth, plasticity, the dynamic
    skull), in spec order on the first update and reversed on every second one (growth and
    plasticity do not commute; alternating cancels the splitting error over two updates);
``integrator``
    the integrator's own work between those calls (predictor, corrector, linear solves).

Each integrator says in which order its step calls them (:attr:`Integrator.stage_order`, a
:data:`StageOrder`); the test ``tests/core/test_stages.py`` records the calls a plugin sees
under every integrator and setting and compares them with that declaration.
"""
from __future__ import annotations

CONSTRAIN = "constrain"
FORCES = "forces"
REST_UPDATE = "rest-update"
INTEGRATOR = "integrator"
STAGES = (CONSTRAIN, FORCES, REST_UPDATE, INTEGRATOR)
"""Every stage name an observer hears (``foldframe_stage_done``)."""

StageOrder = tuple[str | tuple[str, ...], ...]
"""The plugin stages of one step in order; a nested tuple is a group repeated zero or more times
(iterations, sub-steps, an optional call).  Example, explicit Newmark with ``rest_update = "before-forces"``:
``(CONSTRAIN, REST_UPDATE, FORCES)``."""


def matches(order: StageOrder, calls: list[str]) -> bool:
    """Whether the recorded stage ``calls`` of one step follow ``order`` (groups match greedily)."""
    def match(pattern: tuple, i: int) -> int | None:
        """Index after ``pattern`` matched from ``calls[i]``, or None."""
        for item in pattern:
            if isinstance(item, tuple):  # zero or more repetitions
                while (j := match(item, i)) is not None and j > i:
                    i = j
            elif i < len(calls) and calls[i] == item:
                i += 1
            else:
                return None
        return i

    return match(tuple(order), 0) == len(calls)


def describe(order: StageOrder) -> str:
    """One line: ``constrain -> rest-update -> forces``; repeated groups as ``(a -> b)*``."""
    parts = [f"({describe(item)})*" if isinstance(item, tuple) else item for item in order]
    return " -> ".join(parts)
