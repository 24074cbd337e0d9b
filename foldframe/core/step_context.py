"""`StepContext`: what the core offers an integrator during a step (the Simulation is one).

Its own module so that the integrator contract (:mod:`foldframe.core.integrator_api`) and the
stability bound (:mod:`foldframe.core.stability`), which both take a context, need not import
each other.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

if TYPE_CHECKING:
    from foldframe.core.plugin_api import Constraint, Force
    from foldframe.core.state import State


class StepContext(Protocol):
    """What the core offers an integrator during :meth:`Integrator.step` (the Simulation is one)."""

    state: "State"
    forces: Sequence["Force"]
    constraints: Sequence["Constraint"]

    def sum_forces(self, zeroed: bool = False) -> None:
        """Zero ``state.force`` (unless ``zeroed``: the integrator just did); every force plugin adds its
        force at ``state.position`` and ``state.velocity`` (n_vertices, 3), in spec order."""

    def constrain(self, x_old: np.ndarray, x_new: np.ndarray) -> int:
        """Clear ``state.restricted``; every constraint restricts ``x_new`` (n_vertices, 3) mm in place,
        given ``x_old`` (which satisfies every constraint).  Returns the number of restrictions made."""

    def update_rest_state(self, dt: float) -> None:
        """Stage ``rest-update``: every plugin's ``update(state, dt)``, forces first, then
        constraints, in spec order on odd updates and reversed on even ones; called by integrators
        with :attr:`Integrator.calls_rest_update`, else by the core after the step."""

    def update_and_sum_forces(self, dt: float, zeroed: bool = False) -> None:
        """``update_rest_state(dt)`` then ``sum_forces(zeroed)`` with no move between: the core runs the
        fused passes' per-element updates inside their force pass."""
