"""The pluggy hook specifications of foldframe (one module, as in pytest and datasette).

Two kinds of hooks:

* **registration** (:func:`foldframe_register_plugins`): a plugin distribution declares, in
  its ``pyproject.toml``::

      [project.entry-points.foldframe]
      my_force = "my_package.my_module"

  and the module returns its plugin classes (forces, constraints, integrators: each class
  says its own ``kind``) from ``foldframe_register_plugins`` decorated with
  ``@foldframe.plugin.hookimpl``;
* **observers** (:func:`foldframe_stage_done`): objects registered on a
  :class:`~foldframe.core.simulation.Simulation` (``simulation.observe(obj)``) hear every
  plugin call of every stage of a step with its wall time; the component timings of
  ``foldframe bench`` are such an observer.  With no observer registered the core calls no
  hook and reads no clock during a step.
"""
from __future__ import annotations

import pluggy

PROJECT = "foldframe"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def foldframe_register_plugins() -> list[type]:
    """Return plugin classes: subclasses of :class:`foldframe.plugin.Force`,
    :class:`foldframe.plugin.Constraint` or :class:`foldframe.plugin.Integrator`.

    The explicit ``newmark`` integrator is built into the core and always registered.
    """


@hookspec
def foldframe_stage_done(simulation: object, stage: str, name: str, seconds: float) -> None:
    """Observer: one call of one stage of a step has finished.

    simulation : the :class:`~foldframe.core.simulation.Simulation` running the step
    stage : one of :data:`foldframe.core.stages.STAGES` (``"forces"``, ``"constrain"``,
        ``"rest-update"``, ``"integrator"``)
    name : the plugin's name (``"elasticity"``), or the integrator's for ``"integrator"``
        (its own work in the step, the plugin calls it made excluded)
    seconds : wall time of the call, s
    """
