"""foldframe: a framework for testing hypotheses of cerebral cortex folding (after Nie et al. 2010).

The core owns the mesh (:class:`Surface`), the integrator
(:class:`NewmarkIntegrator`), the constraint manager (:class:`Simulation`'s
stage order) and the plugin system; forces and constraints are plugins found
through the ``foldframe`` entry-point group.
"""
from foldframe.errors import FoldframeError
from foldframe.hookspecs import hookimpl
from foldframe.newmark import NewmarkIntegrator
from foldframe.plugin_api import Constraint, Force, Params, param
from foldframe.scene import Scene
from foldframe.simulation import Simulation, TimeSettings
from foldframe.state import State
from foldframe.surface import Surface

__version__ = "0.1.0"

__all__ = [
    "Constraint", "FoldframeError", "Force", "NewmarkIntegrator", "Params", "Scene", "Simulation",
    "State", "Surface", "TimeSettings", "hookimpl", "param", "__version__",
]
