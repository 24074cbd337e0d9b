"""What an integrator is: a name, a pydantic parameter model, and one method that advances a step.

Integrators are plugins like the forces: a class with ``name`` and ``Params``
(:class:`foldframe.core.plugin_api.Params`, fields declared with
:func:`foldframe.core.plugin_api.param`), returned by the hook
``foldframe_register_plugins()`` of a module named by an entry point of the
``foldframe`` group.  The spec selects one by name::

    [integrator]
    name = "implicit-newmark"   # any registered integrator ("newmark" is built in)
    stability = "error"         # the core's start-of-run check (explicit family only)
    beta = 0.25                 # every other key is a parameter of that integrator
    gamma = 0.5

One step, as :class:`foldframe.core.simulation.Simulation` runs it
------------------------------------------------------------

1. ``integrator.step(ctx, dt)``: the integrator moves ``state.position``,
   ``state.velocity`` and ``state.acceleration`` from model time ``t`` to
   ``t + dt``.  It evaluates the forces as often as it needs through
   ``ctx.sum_forces()`` (stage ``forces``), passes **every** move it makes through
   ``ctx.constrain(x_old, x_new)`` (stage ``constrain``) before taking it, and, when
   :attr:`Integrator.calls_rest_update` is True, calls ``ctx.update_rest_state(h)``
   (stage ``rest-update``) itself where the rest state should change: the explicit
   Newmark step between its move and its force sum, a sub-stepping integrator once per
   accepted sub-step (the ``h`` summing to ``dt``);
2. when ``calls_rest_update`` is False, the core calls ``ctx.update_rest_state(dt)``
   once after the step;
3. the core advances ``state.step`` and ``state.t``; every ``check_every`` steps and
   at snapshots it runs the blow-up checks of :mod:`foldframe.core.health`, whatever the
   integrator.

:attr:`Integrator.stage_order` declares the order of those stages in one step
(:mod:`foldframe.core.stages`); ``tests/core/test_stages.py`` checks every integrator
against its declaration.

The contract of ``step``
------------------------
* on entry ``state.position`` satisfies every constraint and ``state.acceleration``
  is what the integrator left at the end of the previous step (at the very start:
  ``F(x_0, v_0) / M``, computed by the core);
* state arrays are changed in place, never rebound (plugins hold views of them);
* every position the state takes went through ``ctx.constrain`` first (a move
  that the constraints restricted is taken as restricted);
* on exit ``state.velocity`` agrees with the positions taken (the core's rule for
  a restricted vertex is ``(x_taken - x_old) / dt_move``) and ``state.force`` holds
  the last forces the integrator evaluated;
* it never calls a plugin's ``update`` directly and never changes ``state.t`` /
  ``state.step``; with ``calls_rest_update`` it calls ``ctx.update_rest_state(h)`` with
  ``h`` summing to ``dt`` over the step (the core then skips its own update);
* whatever it carries from one step to the next besides position, velocity and
  acceleration lives in ``state.extra`` arrays declared in ``provides`` (made in
  ``setup`` with ``state.extra.setdefault``, updated in place), so checkpoints hold it
  and a resumed run continues exactly;
* a user mistake in its parameters raises a one-line
  :class:`~foldframe.errors.FoldframeError`; a step that cannot be completed
  (a solver that diverged) raises :class:`~foldframe.errors.InstabilityError`.

The explicit family (:class:`ExplicitIntegrator`) splits ``step`` into the three
stages the core used before integrators were plugins: ``propose`` (returns
``x_old, x_new``), ``ctx.constrain``, ``accept``, ``ctx.sum_forces``, ``finish``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from foldframe.core.plugin_api import Params
from foldframe.core.stages import CONSTRAIN, FORCES, REST_UPDATE, StageOrder, describe
from foldframe.core.step_context import StepContext
from foldframe.core.variables import Variable

if TYPE_CHECKING:
    from foldframe.core.stability import StabilityReport
    from foldframe.core.state import State


class Integrator:
    """Base of every integrator plugin (see the module docstring for the contract of :meth:`step`).

    Class attributes an integrator sets:
    name : the name used in specs (``[integrator] name = "..."``)
    Params : its parameter model, a subclass of :class:`~foldframe.core.plugin_api.Params`
    explicit : True when the start-of-run stability bound (:mod:`foldframe.core.stability`)
        applies; the core then calls :meth:`check_stability`
    provides : arrays it keeps in ``state.extra`` between steps, with their declarations (the
        core allocates them before :meth:`setup`)
    calls_rest_update : True when :meth:`step` calls ``ctx.update_rest_state`` itself; False
        (the default) when the core updates the rest state once after the step
    stage_order : the stages of one step in order (:data:`foldframe.core.stages.StageOrder`),
        excluding the core's own rest-state update after the step (None: not declared)
    """

    kind: ClassVar[str] = "integrator"
    name: ClassVar[str]
    Params: ClassVar[type[Params]] = Params
    explicit: ClassVar[bool] = False
    provides: ClassVar[dict[str, Variable]] = {}
    calls_rest_update: bool = False
    stage_order: StageOrder | None = None

    def step_description(self) -> str:
        """One line: the stages of a step, the core's rest-state update included."""
        if self.stage_order is None:
            return "(not declared)"
        order = self.stage_order if self.calls_rest_update else (*self.stage_order, REST_UPDATE)
        return describe(order)

    def __init__(self, params: Params | None = None) -> None:
        self.params = params if params is not None else self.Params()
        self.stats: dict[str, Any] = {}
        """Counters the integrator keeps for diagnostics (solver iterations, relaxation residuals)."""

    @classmethod
    def from_params(cls, params: Params) -> "Integrator":
        """Build from a validated ``Params`` instance (how the spec builds it)."""
        return cls(params)

    def setup(self, ctx: StepContext) -> None:
        """Once, after every plugin's ``setup`` and the core's initial force sum
        (``state.force = F(x_0, v_0)``, ``state.acceleration = F / M``): allocate buffers."""

    def step(self, ctx: StepContext, dt: float) -> None:
        """Advance positions, velocities and accelerations by ``dt`` (model time)."""
        raise NotImplementedError

    def move_time(self, dt: float) -> float:
        """Model time of the longest single move within a step of ``dt`` (the blow-up checks
        compare a vertex's speed times this with the mesh size); ``dt`` unless it sub-steps."""
        return dt

    def check_stability(self, ctx: StepContext, dt: float) -> "StabilityReport | None":
        """The start-of-run stability report, or None when no such bound applies (the default)."""
        return None

    def stability_note(self) -> str:
        """One line saying why the start-of-run check does not apply (non-explicit integrators)."""
        return (f"integrator '{self.name}' is not of the explicit Newmark family: the start-of-run bound "
                "does not apply; the blow-up checks still run")


class ExplicitIntegrator(Integrator):
    """An integrator whose step is one proposal, one force evaluation and a correction.

    ``step`` runs, in this order:

    1. ``x_old, x_new = propose(state, dt)``: the move, from the current state only;
    2. ``ctx.constrain(x_old, x_new)``: the constraints restrict ``x_new`` in place;
    3. ``accept(state, dt)``: the state takes ``x_new`` and the velocities the forces see;
    4. with :attr:`calls_rest_update`: ``ctx.update_rest_state(dt)`` (with step 5 as one
       ``ctx.update_and_sum_forces(dt)``), so that the forces of
       step 5, which the next step starts from, see the rest state of the new time (else the
       core updates after the step, and the next step starts from forces of the old rest
       state: a first-order error, measured in docs/speed_vs_error.md);
    5. ``ctx.sum_forces()``: forces at the new positions;
    6. ``finish(state, dt)``: accelerations ``F / M`` and the final velocities.

    An integrator whose ``propose`` zeroes ``state.force`` in the pass it makes over the vertices
    anyway sets :attr:`zeroes_force`: the core then skips its own zeroing in that step's force sum
    (``zeroed=True``).
    """

    explicit: ClassVar[bool] = True
    zeroes_force: ClassVar[bool] = False
    """True when :meth:`propose` leaves ``state.force`` zeroed for the step's force sum."""

    @property
    def stage_order(self) -> StageOrder:
        return (CONSTRAIN, REST_UPDATE, FORCES) if self.calls_rest_update else (CONSTRAIN, FORCES)

    def propose(self, state: "State", dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(x_old, x_new)``, (n_vertices, 3) mm each: the positions before the step and the
        proposed ones, which the constraints restrict in place.  ``x_new`` may be ``state.position``
        itself (the built-in ``newmark`` moves the state's positions and velocities in place, so
        ``accept`` copies nothing); ``x_old`` is a buffer the integrator owns."""
        raise NotImplementedError

    def accept(self, state: "State", dt: float) -> None:
        """Copy the (possibly restricted) move into the state; restricted vertices get
        velocities consistent with the positions taken."""
        raise NotImplementedError

    def finish(self, state: "State", dt: float) -> None:
        """After the forces were summed at the new positions: accelerations and velocities."""
        raise NotImplementedError

    def step(self, ctx: StepContext, dt: float) -> None:
        state = ctx.state
        x_old, x_new = self.propose(state, dt)
        ctx.constrain(x_old, x_new)
        self.accept(state, dt)
        if self.calls_rest_update:
            ctx.update_and_sum_forces(dt, zeroed=self.zeroes_force)
        else:
            ctx.sum_forces(zeroed=self.zeroes_force)
        self.finish(state, dt)
