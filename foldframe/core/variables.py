"""Declared state variables: name, dims, units, description (as in xarray-simlab).

Every array in a :class:`~foldframe.core.state.State` is declared here (core
variables) or by the plugin that provides it (``Plugin.provides``).  The
declarations flow into the output Dataset's attrs and into ``foldframe plugins``.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variable:
    """Declaration of one state array.

    dims : names of its axes: ``vertex``, ``edge``, ``face``, ``xyz`` (3), ``one`` (1), ``i``, ``j``,
        ``k`` (the scene mask's voxel axes); in a volumetric scene also ``node``, ``tet`` and ``i3``,
        ``j3`` (3 each: a tensor's rows and columns); ``time`` for a scalar series a plugin reports
    units : physical units ("mm", "1/time", "" for dimensionless)
    description : one line
    dtype : numpy dtype of the array the core allocates for a provided variable
    fill : the value the core fills it with before the plugin's ``setup``
    shared : several plugins may write it, their changes composing (the force every force adds
        into, the rest lengths that growth scales and plasticity relaxes); a variable that is not
        shared has at most one writer per run, checked when the simulation is built
    """

    dims: tuple[str, ...]
    units: str
    description: str
    dtype: str = "float64"
    fill: float = 0.0
    shared: bool = False


CORE_VARIABLES: dict[str, Variable] = {
    "position": Variable(("vertex", "xyz"), "mm", "vertex positions; constraints restrict the integrator's "
                         "proposed positions in turn", shared=True),
    "velocity": Variable(("vertex", "xyz"), "mm/time", "vertex velocities"),
    "acceleration": Variable(("vertex", "xyz"), "mm/time^2", "vertex accelerations at the current positions"),
    "force": Variable(("vertex", "xyz"), "mass*mm/time^2", "net force, zeroed by the core before forces add to it",
                      shared=True),
    "mass": Variable(("vertex",), "mass", "lumped vertex mass: density times a third of incident rest areas"),
    "rest_edge_length": Variable(("edge",), "mm", "rest length r_ij of each edge spring (eq. 1-2); "
                                 "growth scales it, plasticity relaxes it", shared=True),
    "rest_hinge_length": Variable(("edge",), "mm", "rest distance r_pq between the two vertices opposite "
                                  "each edge (eq. 3-4); growth scales it, plasticity relaxes it", shared=True),
    "rest_face_area": Variable(("face",), "mm^2", "rest area of each face: initial area times growth S_f"),
    "growth": Variable(("face",), "", "relative size S_f of each face, S_f(0) = 1 (eq. 6)"),
    "growth_rate": Variable(("face",), "1/time", "Malthusian parameter m_f of each face (eq. 6); "
                           "logistic-growth sets it, regional growth changes it in a region", shared=True),
}

CORE_EXTRA_VARIABLES: dict[str, Variable] = {
    "rest_updates": Variable(("one",), "", "rest-state updates so far; their parity sets the next update's plugin "
                             "order (foldframe.core.simulation.Simulation.update_rest_state)", dtype="int64"),
}
"""Arrays the core itself keeps in ``State.extra`` (so checkpoints hold them)."""

STEP_VARIABLES: dict[str, Variable] = {
    "restricted": Variable(("vertex",), "", "vertices a constraint moved in this step's move", dtype="bool",
                           shared=True),
}
"""Arrays of the core that live only within a step (not in checkpoints)."""

KINEMATIC = frozenset({"position", "velocity", "acceleration"})
"""Variables only integrators and constraints change: a force plugin that declares it writes one
of them is refused (forces add into ``force``)."""
