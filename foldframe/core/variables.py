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

    dims : names of its axes, from ``vertex``, ``edge``, ``face``, ``xyz``, ``voxel``
    units : physical units ("mm", "1/time", "" for dimensionless)
    description : one line
    """

    dims: tuple[str, ...]
    units: str
    description: str


CORE_VARIABLES: dict[str, Variable] = {
    "position": Variable(("vertex", "xyz"), "mm", "vertex positions"),
    "velocity": Variable(("vertex", "xyz"), "mm/time", "vertex velocities"),
    "acceleration": Variable(("vertex", "xyz"), "mm/time^2", "vertex accelerations at the current positions"),
    "force": Variable(("vertex", "xyz"), "mass*mm/time^2", "net force, zeroed by the core before forces add to it"),
    "mass": Variable(("vertex",), "mass", "lumped vertex mass: density times a third of incident rest areas"),
    "rest_edge_length": Variable(("edge",), "mm", "rest length r_ij of each edge spring (eq. 1-2)"),
    "rest_hinge_length": Variable(("edge",), "mm", "rest distance r_pq between the two vertices opposite each edge (eq. 3-4)"),
    "rest_face_area": Variable(("face",), "mm^2", "rest area of each face: initial area times growth S_f"),
    "growth": Variable(("face",), "", "relative size S_f of each face, S_f(0) = 1 (eq. 6)"),
    "growth_rate": Variable(("face",), "1/time", "Malthusian parameter m_f of each face (eq. 6)"),
}

CORE_EXTRA_VARIABLES: dict[str, Variable] = {
    "rest_updates": Variable(("one",), "", "rest-state updates so far; their parity sets the next update's plugin "
                             "order (foldframe.core.simulation.Simulation.update_rest_state)"),
}
"""Arrays the core itself keeps in ``State.extra`` (so checkpoints hold them)."""
