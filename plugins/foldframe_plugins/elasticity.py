"""Tangential elasticity of the cortical sheet: a spring on every edge (Nie et al. 2010, eq. 1-2).

``f_i += -Kc (d_ij - r_ij) u_ij`` and ``f_j -= the same`` for each edge ``(i, j)`` of the
surface, with the edge's rest length ``r_ij`` (``state.rest_edge_length``) relaxing
towards its current length, ``dr_ij/dt = (d_ij - r_ij) / tau_ce`` (plasticity), after
each step.  The spring force and the exact meaning of ``form`` and ``plasticity_update``:
:mod:`foldframe_plugins._spring_kernels` (``bending`` is the same force on the hinges).
"""
from __future__ import annotations

from foldframe.plugin import hookimpl
from foldframe_plugins._spring_kernels import spring_force

Elasticity = spring_force("Elasticity", __name__, "elasticity", pairs="edges", rest="rest_edge_length",
                          constant="Kc", default=1.0, tau="tau_ce",
                          doc="Edge springs with plastic rest lengths (eq. 1-2).")
ElasticityParams = Elasticity.Params


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Elasticity]
