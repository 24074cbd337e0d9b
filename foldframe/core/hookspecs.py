"""The pluggy hook specifications of foldframe (one module, as in pytest and datasette).

A plugin distribution declares, in its ``pyproject.toml``::

    [project.entry-points.foldframe]
    my_force = "my_package.my_module"

and the module implements any of these hooks with ``@foldframe.hookimpl``.
"""
from __future__ import annotations

import pluggy

PROJECT = "foldframe"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def foldframe_register_forces() -> list[type]:
    """Return force plugin classes (subclasses of :class:`foldframe.core.plugin_api.Force`)."""


@hookspec
def foldframe_register_constraints() -> list[type]:
    """Return constraint plugin classes (subclasses of :class:`foldframe.core.plugin_api.Constraint`)."""


@hookspec
def foldframe_register_integrators() -> list[type]:
    """Return integrator classes (subclasses of :class:`foldframe.core.integrator_api.Integrator`).

    The explicit ``newmark`` integrator is built into the core and always registered.
    """
