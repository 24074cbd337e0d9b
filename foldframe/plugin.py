"""Everything a plugin author needs, in one import.

A force plugin is a :class:`Force` subclass with a ``name``, a :class:`Params` model whose
fields are declared with :func:`param` (units and a description), and ``add_force``, returned
by a ``foldframe_register_plugins`` hook and named by an entry point of the ``foldframe``
group::

    from foldframe.plugin import Force, Params, hookimpl, param

    class Pull(Force):
        name = "pull"
        reads = ("position",)
        writes = ("force",)

        class Params(Params):
            strength: float = param(1.0, "mass*mm/time^2", "pull per vertex", ge=0)

        def add_force(self, state):
            state.force[:, 2] += self.params.strength

    @hookimpl
    def foldframe_register_plugins():
        return [Pull]

A force acting on each edge or hinge can instead declare :class:`ElementTerm` s
(``element_terms``): the core then runs it inside the one fused pass over that element set.
A kernel over the vertices or faces may run over numba's threads on large meshes
(:func:`node_kernels_parallel` says when, as the core's own node kernels do;
:func:`serial_and_parallel` compiles one ``prange`` loop both ways).
``docs/write_a_force_plugin.md`` walks through a whole package; :mod:`foldframe.testing`
has the checks its tests should run.

:data:`API_VERSION` is the version of this contract (``foldframe plugins`` prints it, with what
changed from the one before); a package written for API 1 (the first release: the hook
``foldframe_register_forces``, ``from foldframe import Force``) still loads for one release,
with a :class:`PluginDeprecationWarning` saying what to rename.
"""
from foldframe.core import stages
from foldframe.core.fusion.terms import ELEMENT_SETS, ElementTerm
from foldframe.core.hookspecs import API_VERSION, hookimpl
from foldframe.core.integrator_api import ExplicitIntegrator, Integrator, StepContext
from foldframe.core.param_types import RegionName
from foldframe.core.plugin_api import Constraint, Force, MatrixBlocks, Params, Plugin, param
from foldframe.core.scene import Scene
from foldframe.core.state import State
from foldframe.core.surface import Surface
from foldframe.core.threads import node_kernels_parallel, serial_and_parallel
from foldframe.core.variables import CORE_VARIABLES, Variable
from foldframe.errors import ConstraintError, FoldframeError, InstabilityError, PluginError
from foldframe.errors import PluginDeprecationWarning

__all__ = [
    "CORE_VARIABLES", "Constraint", "ConstraintError", "ELEMENT_SETS", "ElementTerm", "ExplicitIntegrator", "FoldframeError", "Force",
    "InstabilityError", "Integrator", "MatrixBlocks", "Params", "Plugin", "PluginError", "Scene", "State",
    "RegionName", "StepContext", "Surface", "Variable", "hookimpl", "node_kernels_parallel", "param", "serial_and_parallel", "stages",
    "API_VERSION", "PluginDeprecationWarning",
]
