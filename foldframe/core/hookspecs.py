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

A module implementing a hook foldframe does not have is refused (a misspelt hook would
otherwise never be called); the three registration hooks of plugin API 1
(:data:`API_1_HOOKS`) are still called for one release, with a warning.
"""
from __future__ import annotations

import pluggy

PROJECT = "foldframe"
API_VERSION = 2
"""The plugin API's version.  2 differs from 1 (the first release) in :data:`API_CHANGES`."""
API_CHANGES = ("one registration hook, foldframe_register_plugins, replaces foldframe_register_forces, "
               "foldframe_register_constraints and foldframe_register_integrators (each class says its kind)",
               "an author imports Force, Params, param, hookimpl, State, ... from foldframe.plugin, not foldframe",
               "a module implementing a hook foldframe does not have is refused")
"""What changed from API 1, one line each (``foldframe plugins`` prints them)."""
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


#: The registration hooks of plugin API 1 (one hook, ``foldframe_register_plugins``, in API 2),
#: each with the kind of class it returned.  A module implementing one is still registered for
#: one release, with a :class:`~foldframe.errors.PluginDeprecationWarning` naming its
#: distribution and the new hook.
API_1_HOOKS = {"foldframe_register_forces": "force", "foldframe_register_constraints": "constraint",
               "foldframe_register_integrators": "integrator"}


class API1Hookspecs:
    """The hooks of :data:`API_1_HOOKS`, declared so that pluggy knows them (and checks their
    signature); the registry, not pluggy, calls them."""

    @hookspec
    def foldframe_register_forces(self) -> list[type]:
        """API 1: force classes.  Renamed ``foldframe_register_plugins``."""

    @hookspec
    def foldframe_register_constraints(self) -> list[type]:
        """API 1: constraint classes.  Renamed ``foldframe_register_plugins``."""

    @hookspec
    def foldframe_register_integrators(self) -> list[type]:
        """API 1: integrator classes.  Renamed ``foldframe_register_plugins``."""
