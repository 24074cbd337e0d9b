"""Bending resistance of the cortical sheet: a spring across every hinge (Nie et al. 2010, eq. 3-4).

For each edge, the two vertices ``p, q`` opposite it in its two triangles (a hinge,
``surface.hinges``) are joined by a spring: ``f_p += -Kb (d_pq - r_pq) u_pq``,
``f_q -= the same``.  Folding the two triangles about their shared edge changes
``d_pq``, so this spring resists bending: the paper's cheap stand-in for the squared
difference of mean curvature.  Its rest distance ``r_pq`` (``state.rest_hinge_length``)
relaxes, ``dr_pq/dt = (d_pq - r_pq) / tau_cb`` (plasticity).  Kernels and the meaning of
``form`` and ``plasticity_update``: :mod:`foldframe_plugins._spring_kernels`.
"""
from __future__ import annotations

from foldframe.plugin import Params, Variable, hookimpl, param
from foldframe_plugins._spring_kernels import PlasticityLength, PlasticityUpdate, SpringForce, SpringForm


class BendingParams(Params):
    Kb: float = param(5.0, "force/mm", "hinge spring constant (force in the strain form)", ge=0)
    tau_cb: float = param(1000.0, "time", "relaxation time of the hinge rest distances (inf: no plasticity)", gt=0)
    form: SpringForm = param("length", "", "'length': force Kb (d - r); 'strain': force Kb (d - r) / r")
    plasticity_update: PlasticityUpdate = param(
        "exponential", "", "'exponential': exact r += (1 - exp(-dt/tau)) (d - r); "
        "'euler': r += dt/tau (d - r), refused for dt > tau")
    plasticity_lengths: PlasticityLength = param(
        "step-average", "", "length the rest length relaxes towards over a step: 'step-average' of its start "
        "and end (second order in dt) or 'end' (the paper's, first order)")


class Bending(SpringForce):
    """Hinge springs with plastic rest distances (eq. 3-4)."""

    name = "bending"
    Params = BendingParams
    reads = ("position", "rest_hinge_length")
    writes = ("force", "rest_hinge_length")
    provides = {"bending_last_length": Variable(("edge",), "mm", "hinge distances at the last plasticity update: the "
                                              "start of the next step's average")}
    pairs_name = "hinges"
    rest_name = "rest_hinge_length"
    constant_name = "Kb"
    tau_name = "tau_cb"


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Bending]
