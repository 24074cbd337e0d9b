"""foldframe: a framework for testing hypotheses of cerebral cortex folding (after Nie et al. 2010).

The core owns the mesh (:class:`Surface`), the integrator
(:class:`NewmarkIntegrator`), the constraint manager (:class:`Simulation`'s
stage order) and the plugin system; forces and constraints are plugins found
through the ``foldframe`` entry-point group.
"""
from foldframe.errors import FoldframeError
from foldframe.core.hookspecs import hookimpl
from foldframe.core.newmark import NewmarkIntegrator
from foldframe.core.plugin_api import Constraint, Force, Params, param
from foldframe.core.scene import Scene
from foldframe.core.simulation import Simulation, TimeSettings
from foldframe.core.state import State
from foldframe.core.surface import Surface

__version__ = "0.1.0"

__all__ = [
    "Constraint", "FoldframeError", "Force", "NewmarkIntegrator", "Params", "Scene", "Simulation",
    "State", "Surface", "TimeSettings", "hookimpl", "param", "__version__",
]
