"""Bending resistance of the cortical sheet: a spring across every hinge (Nie et al. 2010, eq. 3-4).

For each edge, the two vertices ``p, q`` opposite it in its two triangles (a hinge,
``surface.hinges``) are joined by a spring: ``f_p += -Kb (d_pq - r_pq) u_pq``,
``f_q -= the same``.  Folding the two triangles about their shared edge changes
``d_pq``, so this spring resists bending: the paper's cheap stand-in for the squared
difference of mean curvature.  Its rest distance ``r_pq`` (``state.rest_hinge_length``)
relaxes, ``dr_pq/dt = (d_pq - r_pq) / tau_cb`` (plasticity).  The spring force and the meaning
of ``form`` and ``plasticity_update``: :mod:`foldframe_plugins._spring_kernels` (``elasticity``
is the same force on the edges).
"""
from __future__ import annotations

from foldframe.plugin import hookimpl
from foldframe_plugins._spring_kernels import spring_force

Bending = spring_force("Bending", __name__, "bending", pairs="hinges", rest="rest_hinge_length",
                       constant="Kb", default=5.0, tau="tau_cb",
                       doc="Hinge springs with plastic rest distances (eq. 3-4).")
BendingParams = Bending.Params


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Bending]
