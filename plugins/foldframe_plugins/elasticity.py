"""Tangential elasticity of the cortical sheet: a spring on every edge (Nie et al. 2010, eq. 1-2).

``f_i += -Kc (d_ij - r_ij) u_ij`` and ``f_j -= the same`` for each edge ``(i, j)`` of the
surface, with the edge's rest length ``r_ij`` (``state.rest_edge_length``) relaxing
towards its current length, ``dr_ij/dt = (d_ij - r_ij) / tau_ce`` (plasticity), after
each step.  Kernels and the exact meaning of ``form`` and ``plasticity_update``:
:mod:`foldframe_plugins._spring_kernels`.
"""
from __future__ import annotations

from foldframe.plugin import Params, Variable, hookimpl, param
from foldframe_plugins._spring_kernels import PlasticityLength, PlasticityUpdate, SpringForce, SpringForm


class ElasticityParams(Params):
    Kc: float = param(1.0, "force/mm", "edge spring constant (force in the strain form)", ge=0)
    tau_ce: float = param(1000.0, "time", "relaxation time of the edge rest lengths (inf: no plasticity)", gt=0)
    form: SpringForm = param("length", "", "'length': force Kc (d - r); 'strain': force Kc (d - r) / r")
    plasticity_update: PlasticityUpdate = param(
        "exponential", "", "'exponential': exact r += (1 - exp(-dt/tau)) (d - r); "
        "'euler': r += dt/tau (d - r), refused for dt > tau")
    plasticity_lengths: PlasticityLength = param(
        "step-average", "", "length the rest length relaxes towards over a step: 'step-average' of its start "
        "and end (second order in dt) or 'end' (the paper's, first order)")


class Elasticity(SpringForce):
    """Edge springs with plastic rest lengths (eq. 1-2)."""

    name = "elasticity"
    Params = ElasticityParams
    reads = ("position", "rest_edge_length")
    writes = ("force", "rest_edge_length")
    provides = {"elasticity_last_length": Variable(("edge",), "mm", "edge lengths at the last plasticity update: the "
                                              "start of the next step's average")}
    pairs_name = "edges"
    rest_name = "rest_edge_length"
    constant_name = "Kc"
    tau_name = "tau_ce"


@hookimpl
def foldframe_register_plugins() -> list[type]:
    return [Elasticity]
